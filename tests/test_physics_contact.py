"""Contact physics is honest: holes are real holes and parts rest where they fall.

For every FMB peg and every Beam/Stool joint the part is held by friction aligned above its
receptacle and pushed straight down under a force guard: it must reach the goal depth. Offset
sideways by twice the clearance it must be stopped at the receptacle's top. No weld, no teleport:
the only set-up placement is the part put between the open fingers before they close.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from arch_bt.backends.pybullet import PyBulletBackend
from arch_bt.backends.scene import build_scene
from arch_bt.geometry import Pose
from arch_bt.grasp import part_in_tcp, tcp_pose_for_grasp
from arch_bt.tasks import load_task
from arch_bt.tasks.joints import joint_clearance
from skills.cartesian import ForceGuard, MoveOutcome, move_linear
from tests.conftest import REPO

pytestmark = pytest.mark.sim

START_ABOVE = 0.006  # m: the insertion end starts this far above the receptacle opening
PUSH_SPEED = 0.01  # m/s
GUARD = ForceGuard(threshold=15.0)


@lru_cache(maxsize=None)
def task(name: str):
    return load_task(REPO / "tasks" / f"{name}.yaml")


def _joint_cases():
    cases = []
    for tname in ("fmb", "beam", "stool"):
        t = task(tname)
        seen_kinds = set()
        for part in t.movable_parts:
            spec = t.part(part)
            recep = t.part(spec.goal.receptacle)
            key = (spec.cad.kind, tuple(sorted(spec.cad.params.items())), recep.cad.kind)
            if key in seen_kinds:  # one case per joint kind (all four stool legs are alike)
                continue
            seen_kinds.add(key)
            cases.append((tname, part))
    return cases


JOINTS = _joint_cases()


def push_down(t, part: str, offset_xy=(0.0, 0.0)):
    """Hold ``part`` aligned above its receptacle (shifted by ``offset_xy``), push it down.
    Returns (remaining depth to the goal in m, lateral error in m, the move result)."""
    be = PyBulletBackend(t.workcell)
    try:
        for name in t.fixed_parts:
            be.add_part(name, t.geometry(name), t.fixed_pose(name), fixed=True,
                        friction=t.part(name).friction)
        recep = t.part(part).goal.receptacle
        if not t.part(recep).fixed:  # a foot goes onto a leg already in place
            be.add_part(recep, t.geometry(recep), t.goal_pose(recep), fixed=True,
                        friction=t.part(recep).friction)
        spec, geom = t.part(part), t.geometry(part)
        goal = t.goal_pose(part)
        start = Pose((goal.p + np.array([offset_xy[0], offset_xy[1], spec.goal.depth + START_ABOVE])).tolist(),
                     goal.orientation)
        be.add_part(part, geom, Pose((0.3, 0.3, 0.5)), density=spec.density, friction=spec.friction)
        tcp_start = tcp_pose_for_grasp(start, geom.sites["grasp"])
        above = Pose((tcp_start.p + [0, 0, 0.06]).tolist(), tcp_start.orientation)
        assert move_linear(be, above, speed=0.3).outcome is MoveOutcome.REACHED
        be.spawn_in_hand(part, part_in_tcp(geom.sites["grasp"]))
        assert move_linear(be, tcp_start, speed=0.05).outcome is MoveOutcome.REACHED
        be.step(25)
        be.tare_wrench()
        end = Pose((tcp_start.p - [0, 0, spec.goal.depth + START_ABOVE + 0.004]).tolist(),
                   tcp_start.orientation)
        result = move_linear(be, end, speed=PUSH_SPEED, guard=GUARD)
        be.step(25)
        pose = be.body_pose(part)
        remaining = float(pose.p[2] - goal.p[2])
        lateral = float(np.linalg.norm(pose.p[:2] - goal.p[:2]))
        return remaining, lateral, result
    finally:
        be.close()


@pytest.mark.parametrize("tname,part", JOINTS, ids=[f"{a}-{b}" for a, b in JOINTS])
def test_aligned_part_reaches_goal_depth(tname, part):
    t = task(tname)
    remaining, lateral, result = push_down(t, part)
    tol = t.part(part).tolerances
    assert result.outcome in (MoveOutcome.FORCE_GUARD, MoveOutcome.REACHED)
    assert remaining < tol.depth, f"stopped {remaining * 1000:.1f} mm short ({result})"
    assert lateral < joint_clearance(t, part) + 1e-3


@pytest.mark.parametrize("tname,part", JOINTS, ids=[f"{a}-{b}" for a, b in JOINTS])
def test_part_offset_by_twice_the_clearance_is_blocked(tname, part):
    t = task(tname)
    c = joint_clearance(t, part)
    remaining, _, result = push_down(t, part, offset_xy=(2 * c, 0.0))
    assert result.outcome is MoveOutcome.FORCE_GUARD
    depth = t.part(part).goal.depth
    assert remaining > depth - 0.002, f"went {(depth - remaining) * 1000:.1f} mm in"


@pytest.mark.parametrize("tname", ["fmb", "beam", "stool"])
def test_parts_dropped_in_the_grasp_region_come_to_rest_inside_it(tname):
    t = task(tname)
    scene = build_scene(t, seed=3, settle_s=1.5)
    try:
        region = t.workcell.grasp_region
        for name in t.movable_parts:
            pose = scene.backend.body_pose(name)
            assert region.contains_xy(pose.p), f"{name} rolled out to {pose.p}"
            assert np.linalg.norm(scene.backend.body_velocity(name)) < 5e-3, f"{name} still moving"
            moved = np.linalg.norm(pose.p[:2] - scene.placements[name].pose.p[:2])
            assert moved < 0.01, f"{name} slid {moved * 1000:.1f} mm while settling"
            turned = np.degrees(pose.distance_to(scene.placements[name].pose)[1])
            assert turned < 3.0, f"{name} ({scene.placements[name].orientation}) turned {turned:.1f} deg"
    finally:
        scene.close()
