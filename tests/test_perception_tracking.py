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
