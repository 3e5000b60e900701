"""Every goal of the three tasks is reachable: the robot has a collision-free-by-construction IK
solution for the top-down TCP pose at the goal and at the pre-pose above it."""

from __future__ import annotations

import numpy as np
import pytest

from arch_bt.backends.pybullet import PyBulletBackend
from arch_bt.geometry import Pose
from arch_bt.grasp import tcp_pose_for_grasp
from tests.test_physics_contact import task

pytestmark = pytest.mark.sim


@pytest.mark.parametrize("tname", ["fmb", "beam", "stool"])
def test_ik_exists_for_every_goal_pre_pose_and_goal(tname):
    t = task(tname)
    be = PyBulletBackend(t.workcell)
    try:
        home = np.array(t.workcell.robot.home)
        for name in t.movable_parts:
            tcp_goal = tcp_pose_for_grasp(t.goal_pose(name), t.geometry(name).sites["grasp"])
            pre = Pose((tcp_goal.p + [0, 0, t.approach_height]).tolist(), tcp_goal.orientation)
            q_pre = be.solve_ik(pre, seed=home)
            assert q_pre is not None, f"{tname}/{name}: no IK for the pre-pose {pre.position}"
            q_goal = be.solve_ik(tcp_goal, seed=q_pre)
            assert q_goal is not None, f"{tname}/{name}: no IK for the goal {tcp_goal.position}"
            dt, dr = be.forward_kinematics(q_goal).distance_to(tcp_goal)
            assert dt < 1e-4 and dr < 1e-3
    finally:
        be.close()


@pytest.mark.parametrize("tname", ["fmb", "beam", "stool"])
def test_ik_exists_over_the_grasp_region(tname):
    """Top-down grasps anywhere in the grasp region, any yaw the spawner may pick."""
    t = task(tname)
    be = PyBulletBackend(t.workcell)
    try:
        region = t.workcell.grasp_region
        home = np.array(t.workcell.robot.home)
        rng = np.random.default_rng(0)
        for _ in range(20):
            xy = rng.uniform(region.lo, region.hi)
            yaw = rng.uniform(-np.pi / 2, np.pi / 2)  # a parallel gripper needs only half a turn
            site = Pose.from_xyz_rpy((xy[0], xy[1], 0.03), (0.0, 0.0, yaw))
            tcp = tcp_pose_for_grasp(site, Pose())
            q = be.solve_ik(tcp, seed=home, restarts=10)
            assert q is not None, f"no IK at {xy}, yaw {yaw:.2f}"
    finally:
        be.close()
