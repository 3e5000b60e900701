"""One definition of "inserted" (arch_bt.tasks.joints): INSERT's booking of a part home, the
engine's ``inserted`` condition (which the privileged oracle reads with true poses) and the
suite's scorer give the same verdict on every pose of a sweep around the goal, a leg inserted end
for end included; and a seated part's yaw is not part of it."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from arch_bt.engine.conditions import default_conditions
from arch_bt.geometry import Pose
from arch_bt.suite.episode import RecordedPoses, truly_assembled
from arch_bt.tasks import load_task
from arch_bt.tasks.joints import (InsertionError, joint_error, joint_goal, nearest_symmetric_goal,
                                  yaw_in_goal)
from arch_bt.world import AssemblyState
from skills.insert.skill import InsertSkill
from tests.conftest import REPO


class _Poses:
    """A world model that is a table of poses (what the robot believes, or the truth)."""

    def __init__(self, poses: dict[str, Pose]):
        self.poses, self.state = poses, AssemblyState()

    def part_pose(self, name: str) -> Pose:
        return self.poses[name]


@pytest.fixture(scope="module")
def beam():
    return load_task(REPO / "tasks" / "beam.yaml")


def _assembled(task) -> dict[str, Pose]:
    return {n: task.world_pose(n) for n in (*task.fixed_parts, *task.movable_parts)}


def _offset(depth: float, lateral: float, tilt_deg: float, yaw_deg: float) -> Pose:
    """A displacement in the goal frame: up the axis, sideways, tilted about x, turned about z."""
    return Pose.from_xyz_rpy((lateral, 0.0, depth), (math.radians(tilt_deg), 0.0, math.radians(yaw_deg)))


def _verdicts(task, poses: dict[str, Pose], part: str) -> dict[str, bool]:
    world = _Poses(poses)
    ctx = SimpleNamespace(task=task, world=world)
    tol = task.part(part).tolerances
    condition, _ = default_conditions().get("inserted").check(ctx, {"part": part})
    recorded = RecordedPoses({n: [*p.p, *p.orientation] for n, p in poses.items()
                              if n in task.movable_parts}, task)
    return {
        "INSERT": InsertSkill._believed_error(ctx, part).within(tol),
        "condition (and the oracle)": condition,
        "scorer": part in truly_assembled(task, recorded),
    }


SWEEP = list(itertools.product((0.0, 0.002, 0.006), (0.0, 0.0015, 0.004), (0.0, 2.0, 6.0), (0.0, 20.0)))


@pytest.mark.parametrize("part", ["leg_1", "foot_1"])
@pytest.mark.parametrize("leg_end_for_end", [False, True])
def test_insert_the_conditions_and_the_scorer_agree_on_a_sweep_of_poses(beam, part, leg_end_for_end):
    base = _assembled(beam)
    if leg_end_for_end:  # the same leg under its other name: every verdict must be unchanged
        base["leg_1"] = base["leg_1"] @ beam.geometry("leg_1").flip
    kinds = set()
    for depth, lateral, tilt, yaw in SWEEP:
        poses = dict(base)
        goal = joint_goal(beam, _Poses(base), part)
        poses[part] = goal @ _offset(depth, lateral, tilt, yaw)
        if part == "leg_1" and leg_end_for_end:
            poses[part] = poses[part] @ beam.geometry("leg_1").flip
        v = _verdicts(beam, poses, part)
        assert len(set(v.values())) == 1, (depth, lateral, tilt, yaw, v)
        kinds.add(next(iter(v.values())))
    assert kinds == {True, False}  # the sweep crosses the tolerance


def test_a_foot_on_a_leg_inserted_end_for_end_has_its_goal_on_the_leg(beam):
    """The goal a foot is inserted at, and judged at, follows its leg in either of its frames."""
    poses = _assembled(beam)
    nominal = joint_goal(beam, _Poses(poses), "foot_1")
    poses["leg_1"] = poses["leg_1"] @ beam.geometry("leg_1").flip
    assert joint_goal(beam, _Poses(poses), "foot_1").distance_to(nominal)[0] < 1e-9


def test_a_part_home_but_turned_in_its_joint_is_inserted_and_a_tilted_one_is_not(beam):
    """The yaw of a seated part is what its joint's clearance gives it (real FMB pegs home 0.1 mm
    short came out turned 4.2 deg in the real board's holes, against a 3 deg tolerance)."""
    tol = SimpleNamespace(depth=0.003, lateral=0.002, angle=math.radians(3.0))
    goal = beam.goal_pose("leg_1")
    turned = joint_error(beam, "leg_1", goal @ _offset(0.0001, 0.0, 0.0, 4.2), goal)
    assert turned.within(tol) and turned.tilt < 1e-9
    tilted = joint_error(beam, "leg_1", goal @ _offset(0.0001, 0.0, 4.0, 0.0), goal)
    assert not tilted.within(tol) and math.degrees(tilted.tilt) == pytest.approx(4.0, abs=1e-6)
    assert isinstance(tilted, InsertionError)


def test_the_goal_inserted_at_is_the_symmetry_equivalent_nearest_the_parts_yaw():
    fmb = load_task(REPO / "tasks" / "fmb.yaml")
    goal = fmb.goal_pose("hexagon")
    held = goal @ Pose.from_xyz_rpy((0.0, 0.0, 0.02), (0.0, 0.0, math.radians(50.0)))
    chosen = nearest_symmetric_goal(fmb, "hexagon", goal, held)
    assert math.degrees(yaw_in_goal(fmb, "hexagon", chosen, held)) == pytest.approx(-10.0, abs=1e-6)
    assert np.allclose(chosen.p, goal.p, atol=1e-9)  # turned about the axis, not moved


def test_a_fixed_receptacle_is_read_from_the_world_so_a_bad_estimate_of_it_moves_the_goal(beam):
    """The fault injection's ``insert_fail`` shifts the base's estimate: INSERT must aim at the
    goal that estimate carries (the world models otherwise put a fixed part where the task does)."""
    poses = _assembled(beam)
    nominal = joint_goal(beam, _Poses(poses), "leg_1")
    assert nominal.distance_to(beam.goal_pose("leg_1"))[0] < 1e-9
    poses["base"] = Pose((0.004, 0.0, 0.0)) @ poses["base"]
    assert np.linalg.norm(joint_goal(beam, _Poses(poses), "leg_1").p - nominal.p) == pytest.approx(0.004)
