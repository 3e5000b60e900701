"""A held part is tracked by kinematics; a released part stays where the hand left it."""

import numpy as np
import pytest

from arch_bt.backends.scene import build_scene
from arch_bt.geometry import Pose
from arch_bt.tasks import load_task
from perception.world import PerceptionWorld
from skills.cartesian import move_linear
from tests.conftest import REPO

pytestmark = pytest.mark.sim


def test_held_part_follows_the_hand_and_stays_where_released():
    task = load_task(REPO / "tasks" / "beam.yaml")
    scene = build_scene(task, seed=0)
    try:
        be = scene.backend
        world = PerceptionWorld(be, task)
        est0 = world.part_pose("leg_1")
        world.state.held = "leg_1"  # as GRASP books it, right after re-estimating
        ee0 = be.ee_pose()
        up = Pose(tuple((ee0.p + [0.0, 0.05, 0.1]).tolist()), ee0.orientation)
        move_linear(be, up, speed=0.2)
        moved = world.part_pose("leg_1")
        expect = be.ee_pose() @ (ee0.inverse() @ est0)
        assert moved.distance_to(expect)[0] < 1e-9
        assert np.linalg.norm(moved.p - est0.p) > 0.08  # it moved with the hand, not the estimate
        world.state.held = None
        move_linear(be, ee0, speed=0.2)
        assert world.part_pose("leg_1").distance_to(moved)[0] < 1e-3  # frozen at release
        world.refresh(["leg_1"])  # a new estimate replaces the kinematic one
        assert world.part_pose("leg_1").distance_to(moved)[0] > 1e-3
    finally:
        scene.close()


def test_a_poor_estimate_does_not_replace_a_good_one():
    # A Beam leg half hidden by the closing fingers was estimated 48 mm into the table (flagged
    # poor); it replaced the good estimate, GRASP booked the grasp from it, and INSERT then
    # "seated" a leg that stood 23 mm proud and tilted 14 deg.
    from perception.estimator import PoseEstimate

    task = load_task(REPO / "tasks" / "beam.yaml")
    scene = build_scene(task, seed=0)
    try:
        world = PerceptionWorld(scene.backend, task)
        good = world.part_pose("leg_1")
        sunk = Pose(tuple((good.p - [0.0, 0.0, 0.048]).tolist()), good.orientation)
        estimate = world.estimator.estimate
        world.estimator.estimate = lambda obs, n: (PoseEstimate(
            n, sunk, 0.3, 0.004, 0.4, 120, True, ("low fitness",), 0.01) if n == "leg_1"
            else estimate(obs, n))
        world.refresh(["leg_1"])
        assert not world.seen("leg_1")
        assert world.part_pose("leg_1").distance_to(good)[0] < 1e-9
        assert world.estimate("leg_1").poor is False
    finally:
        scene.close()
