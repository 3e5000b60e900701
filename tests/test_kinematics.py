"""The numpy arm chain: its forward kinematics is the simulator's, its Jacobian the derivative
of it, and its Newton IK answers the servo loops' small moves as precisely as PyBullet's IK."""

from __future__ import annotations

import numpy as np
import pytest

from arch_bt.backends.pybullet import NEWTON_REACH, NEWTON_STEPS, NEWTON_TOL
from arch_bt.geometry import Pose, rpy_to_quat
from arch_bt.kinematics import ArmChain, RobotModel, _rotvec

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def chain(workcell_module):
    return ArmChain(workcell_module)


@pytest.fixture(scope="module")
def workcell_module():
    from arch_bt.workcell import load_workcell
    from tests.conftest import WORKCELL

    return load_workcell(WORKCELL)


def _configs(chain: ArmChain, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(chain.lower, chain.upper, (n, len(chain.lower)))


def test_the_tcp_is_the_collision_model_s_and_the_simulator_s(chain, workcell_module, backend):
    model = RobotModel(workcell_module)
    for q in _configs(chain, 20):
        T = chain.tcp_matrix(q)
        assert np.abs(T - model.tcp_matrix(q)).max() < 1e-12
        backend.reset_robot(q)
        dt, dr = backend.ee_pose().distance_to(Pose.from_matrix(T))
        assert dt < 1e-6 and dr < 1e-6


def test_the_jacobian_is_the_derivative_of_the_tcp_pose(chain):
    eps = 1e-7
    for q in _configs(chain, 5, seed=1):
        T, J = chain.jacobian(q)
        for i in range(len(q)):
            dq = np.zeros_like(q)
            dq[i] = eps
            T2 = chain.tcp_matrix(q + dq)
            lin = (T2[:3, 3] - T[:3, 3]) / eps
            ang = _rotvec(T2[:3, :3] @ T[:3, :3].T) / eps
            assert np.allclose(J[:3, i], lin, atol=1e-5) and np.allclose(J[3:, i], ang, atol=1e-5)


def test_newton_reaches_a_servo_step_s_target_in_a_few_steps(chain, workcell_module):
    q0 = np.array(workcell_module.robot.home)
    ee = Pose.from_matrix(chain.tcp_matrix(q0))
    rng = np.random.default_rng(2)
    for _ in range(50):
        d = rng.normal(0.0, 0.003, 3)
        turn = Pose((0, 0, 0), tuple(rpy_to_quat(*rng.normal(0.0, 0.01, 3)).tolist()))
        target = Pose(tuple(ee.p + d), (ee @ turn).orientation)
        q, dp, dr = chain.newton_ik(target, q0, *NEWTON_TOL, iterations=NEWTON_STEPS)
        assert dp < NEWTON_TOL[0] and dr < NEWTON_TOL[1]
        got = Pose.from_matrix(chain.tcp_matrix(q)).distance_to(target)
        assert got[0] < 2 * NEWTON_TOL[0] and got[1] < 2 * NEWTON_TOL[1]


def test_a_target_beyond_the_reach_returns_the_seed_untouched(chain, workcell_module):
    q0 = np.array(workcell_module.robot.home)
    ee = Pose.from_matrix(chain.tcp_matrix(q0))
    far = Pose(tuple(ee.p + np.array([0.0, 0.0, 2 * NEWTON_REACH[0]])), ee.orientation)
    q, dp, _ = chain.newton_ik(far, q0, *NEWTON_TOL, iterations=NEWTON_STEPS, reach=NEWTON_REACH)
    assert np.array_equal(q, q0) and dp == pytest.approx(2 * NEWTON_REACH[0])


def test_the_backend_s_servo_ik_agrees_with_pybullet_s_and_leaves_the_state_alone(backend):
    q0 = np.array(backend.workcell.robot.home)
    backend.reset_robot(q0)
    ee = backend.ee_pose()
    rng = np.random.default_rng(3)
    for _ in range(20):
        target = Pose(tuple(ee.p + rng.normal(0.0, 0.002, 3)), ee.orientation)
        q = backend.solve_ik(target, seed=q0, tol_pos=2e-3, tol_rot=2e-2, iterations=1)
        ref = backend._pybullet_ik(target, q0, 2e-3, 2e-2, 1)
        assert q is not None and ref is not None
        assert np.abs(q - ref).max() < 1e-4  # the redundant arm lands where PyBullet's IK does
        assert np.allclose(backend.joint_positions(), q0)  # nothing moved
        backend.reset_robot(q)
        dt, dr = backend.ee_pose().distance_to(target)
        assert dt < 1e-6 and dr < 1e-5
        backend.reset_robot(q0)


def test_a_far_target_is_still_solved_by_pybullet_s_ik(backend):
    q0 = np.array(backend.workcell.robot.home)
    backend.reset_robot(q0)
    ee = backend.ee_pose()
    target = Pose(tuple(ee.p + np.array([0.10, 0.05, -0.10])), ee.orientation)
    q = backend.solve_ik(target, seed=q0)
    assert q is not None
    backend.reset_robot(q)
    assert backend.ee_pose().distance_to(target)[0] < 1e-4
