"""What lets a recovery start again after something went wrong: the collision model follows a
part that turned in the hand, and a part lying where its grasp site is blocked can be taken
further along its axis."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from arch_bt.geometry import Pose, rpy_to_quat
from arch_bt.tasks import load_task
from arch_bt.world import AssemblyState
from skills.grasp import SIDE_PAD, grasp_candidates
from skills.motion import MotionServices

TASKS = Path(__file__).resolve().parents[1] / "tasks"


class _World:
    def __init__(self, poses: dict[str, Pose], held: str | None = None):
        self.poses = dict(poses)
        self.state = AssemblyState(done=set(), held=held)

    def part_pose(self, name: str) -> Pose:
        return self.poses[name]


class _Hand:
    def __init__(self, tcp: Pose):
        self.tcp = tcp

    def ee_pose(self) -> Pose:
        return self.tcp


@pytest.fixture(scope="module")
def beam():
    return load_task(TASKS / "beam.yaml")


def _rest_poses(task):
    return {n: task.world_pose(n) for n in task.parts}


def _holding_leg(task):
    """Motion services that have attached leg_1, held 3 cm below a downward TCP."""
    mo = MotionServices.build(task)
    tcp = Pose((0.5, 0.0, 0.3), tuple(rpy_to_quat(math.pi, 0.0, 0.0).tolist()))
    held = tcp @ Pose((0.0, 0.0, 0.03))
    world = _World({**_rest_poses(task), "leg_1": held}, held="leg_1")
    mo.sync(world, _Hand(tcp))
    return mo, world, tcp, held


def test_the_collision_model_follows_a_part_that_turned_in_the_hand(beam):
    mo, world, tcp, held = _holding_leg(beam)
    first = mo.tcp_from_held
    tilted = held @ Pose((0.0, 0.0, 0.0), tuple(rpy_to_quat(math.radians(6.0), 0.0, 0.0).tolist()))
    world.poses["leg_1"] = tilted
    mo.sync(world, _Hand(tcp))
    dt, dr = mo.tcp_from_held.distance_to(first)
    assert math.degrees(dr) == pytest.approx(6.0, abs=0.1)
    assert mo.tcp_from_held.distance_to(tcp.inverse() @ tilted)[0] < 1e-9


def test_the_collision_model_keeps_a_grasp_that_only_jitters(beam):
    mo, world, tcp, held = _holding_leg(beam)
    first = mo.tcp_from_held
    world.poses["leg_1"] = held @ Pose((0.0002, 0.0, 0.0))
    mo.sync(world, _Hand(tcp))
    assert mo.tcp_from_held is first


def test_a_lying_leg_is_offered_the_grasp_site_first_then_points_along_its_axis(beam):
    lying = Pose((0.45, -0.25, 0.03), tuple(rpy_to_quat(math.pi / 2, 0.0, 0.2).tolist()))
    ctx = SimpleNamespace(task=beam, world=_World({**_rest_poses(beam), "leg_2": lying}))
    cands, why = grasp_candidates(ctx, "leg_2")
    assert why == ""
    modes = {c[2] for c in cands}
    shifts = [c[3] for c in cands]
    assert modes == {"side"}
    assert shifts[:2] == [0.0, 0.0]  # the site, both finger orders, before anything else
    assert len(set(shifts)) > 2
    geom = beam.geometry("leg_2")
    z = np.concatenate(geom.collision)[:, 2]
    site_z = geom.sites["grasp"].p[2]
    for s in set(shifts) - {0.0}:  # the finger pads stay on the part
        assert z.min() <= site_z + s - SIDE_PAD and site_z + s + SIDE_PAD <= z.max()
    axis = (lying @ geom.sites["grasp"]).rotation[:, 2]
    site_w = (lying @ geom.sites["grasp"]).p
    for tcp, _, _, s in cands:  # each candidate sits on the axis, s from the site
        d = tcp.p[:2] - site_w[:2]
        assert np.linalg.norm(d - axis[:2] * s) < 1e-6


def test_a_leg_leaning_on_a_neighbour_is_grasped_square_to_its_axis(beam):
    # 45 deg from upright: neither a top grasp nor a straight-down side grasp fits it
    leaning = Pose((0.45, -0.25, 0.05), tuple(rpy_to_quat(math.pi / 4, 0.0, 0.3).tolist()))
    ctx = SimpleNamespace(task=beam, world=_World({**_rest_poses(beam), "leg_2": leaning}))
    cands, why = grasp_candidates(ctx, "leg_2")
    assert why == "" and {c[2] for c in cands} == {"tilted"}
    axis = (leaning @ beam.geometry("leg_2").sites["grasp"]).rotation[:, 2]
    for tcp, *_ in cands:
        R = tcp.rotation
        assert abs(R[:, 1] @ axis) < 1e-9 and abs(R[:, 2] @ axis) < 1e-9  # square to the axis
        assert abs(R[2, 1]) < 1e-9  # the fingers close level
        assert R[2, 2] < -0.5  # and come from above
