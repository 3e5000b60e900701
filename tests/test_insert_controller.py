"""The INSERT twist controller: rotations, the nominal servo and the force-limiting layer.

These run without a simulator: a fake backend records the poses the controller asks IK for.
"""

from __future__ import annotations

import numpy as np
import pytest

from arch_bt.geometry import Pose
from skills.insert.controller import (ControllerConfig, TwistController, compose_action, make_base,
                                      matrix_to_rotvec,
                                      nominal_action, rotvec_to_matrix)
from skills.insert.observation import OBS_DIM


class FakeBackend:
    control_dt = 0.008

    def __init__(self):
        self.pose = Pose((0.5, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0))  # TCP pointing down
        self.asked: list[Pose] = []
        self.commanded = None

    def ee_pose(self):
        return self.pose

    def joint_positions(self):
        return np.zeros(7)

    def solve_ik(self, pose, seed=None, **kw):
        self.asked.append(pose)
        return np.zeros(7)

    def command_joint_positions(self, q, qd=None):
        self.commanded = q


@pytest.mark.parametrize("w", [[0.1, 0.0, 0.0], [0.0, -0.3, 0.2], [1.0, 2.0, -0.5], [0.0, 0.0, 3.0]])
def test_rotation_vector_round_trips(w):
    assert np.allclose(matrix_to_rotvec(rotvec_to_matrix(np.array(w))), w, atol=1e-9)


def test_nominal_servo_moves_the_tip_towards_the_goal_axis_and_down():
    obs = np.zeros(OBS_DIM)
    obs[7:10] = (0.0, 0.0, -1.0)  # upright
    obs[0:2] = (0.4, -0.2)  # tip 2 mm +x, 1 mm -y of g's axis
    obs[2] = 1.0  # 10 mm above the opening
    a = nominal_action(obs)
    assert a[0] < 0 and a[1] > 0 and a[2] == pytest.approx(-1.0)
    assert np.allclose(a[3:], 0.0)


def test_nominal_servo_slows_near_the_opening_and_speeds_up_inside():
    obs = np.zeros(OBS_DIM)
    obs[7:10] = (0.0, 0.0, -1.0)
    obs[2] = 0.05
    near = nominal_action(obs)[2]
    obs[2] = -2.0
    inside = nominal_action(obs)[2]
    assert -0.5 < near < 0 and inside == pytest.approx(-1.0)


def test_a_residual_is_added_and_the_command_stays_bounded():
    obs = np.zeros(OBS_DIM)
    obs[7:10] = (0.0, 0.0, -1.0)
    obs[2] = 5.0
    cmd = compose_action(nominal_action(obs), np.array([0.5, 0, -1.0, 0, 0, 0]))
    assert cmd[0] == pytest.approx(0.5) and cmd[2] == pytest.approx(-1.0)
    assert np.all(np.abs(cmd) <= 1.0)


def test_free_motion_integrates_the_twist_in_the_goal_frame():
    be = FakeBackend()
    goal = Pose((0.5, 0.0, 0.1), tuple(np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])))  # yaw 90
    cfg = ControllerConfig()
    ctl = TwistController(be, goal, Pose((0, 0, 0.07)), cfg)
    assert ctl.apply(np.array([1.0, 0, 0, 0, 0, 0]), np.zeros(6))
    step = be.asked[-1].p - be.pose.p
    # +x of g is +y of the world; full lateral speed for 8 ms
    assert np.allclose(step, [0.0, cfg.max_linear_xy * 0.008, 0.0], atol=1e-9)


def test_the_controller_refuses_to_push_into_a_contact_above_its_limit_and_backs_off():
    be = FakeBackend()
    cfg = ControllerConfig()
    ctl = TwistController(be, Pose((0.5, 0.0, 0.1)), Pose((0, 0, 0.07)), cfg)
    below = np.zeros(6)
    below[2] = cfg.force_limit_z - 1.0
    ctl.apply(np.array([0, 0, -1.0, 0, 0, 0]), below)
    assert be.asked[-1].p[2] < be.pose.p[2]  # under the limit: keeps pressing
    ctl.reset()
    above = np.zeros(6)
    above[2] = cfg.force_limit_z + 15.0  # the surface pushes the hand up, hard
    ctl.apply(np.array([0, 0, -1.0, 0, 0, 0]), above)
    assert ctl.backing_off
    assert be.asked[-1].p[2] > be.pose.p[2]  # backs off instead of pushing


def test_the_target_never_runs_ahead_of_the_measured_pose():
    be = FakeBackend()
    cfg = ControllerConfig()
    ctl = TwistController(be, Pose((0.5, 0.0, 0.1)), Pose((0, 0, 0.07)), cfg)
    for _ in range(200):  # blocked: the fake arm never moves
        ctl.apply(np.array([0, 0, -1.0, 0, 0, 0]), np.zeros(6))
    assert np.linalg.norm(be.asked[-1].p - be.pose.p) <= cfg.max_lead + 1e-12


def test_a_bad_controller_config_is_rejected_with_its_name():
    with pytest.raises(ValueError, match="max_lead"):
        ControllerConfig(max_lead=0.0)


def test_an_unknown_base_controller_is_named():
    with pytest.raises(ValueError, match="unknown INSERT base controller 'pid'"):
        make_base("pid", 0.016)
