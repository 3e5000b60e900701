"""Bounded twist -> joint position commands at the control rate (125 Hz), with force limiting.

The INSERT policy (learned or scripted) commands a twist of the held part's *tip* expressed in the
goal frame ``g``. This controller turns it into a TCP target and joint positions by differential
IK (``backend.solve_ik`` seeded at the current joints, one iteration: the step is small), used
identically by the training environment and by the skill so that what was trained is what runs.

Why the force-limiting layer: PyBullet position control is stiff (measured: 0.2 mm of command
into a surface already gives ~34 N and the friction grasp slips at ~32 N), so a twist integrated
blindly rams the part. Per axis of the goal frame, when the measured contact force exceeds its
limit the controller refuses to move further into it and backs off at a rate proportional to the
excess (a damper, ``backoff_damping`` N s/m). The target is also kept within ``max_lead`` of the
measured pose so that a blocked motion cannot wind up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arch_bt.backend import Backend
from arch_bt.geometry import Pose, matrix_to_quat, quat_to_matrix

ACTION_DIM = 6  # (vx, vy, vz, wx, wy, wz) of the part tip in the goal frame, each in [-1, 1]


@dataclass(frozen=True)
class ControllerConfig:
    # m/s at |action| = 1. 30 mm/s: the spiral search covers three times the area per second of
    # the 10 mm/s it had, and still catches the hole (Hexagon at 3 mm / 3 deg, 50 seeds, scripted:
    # 84 % at 10 mm/s, 94 % at 20, 96 % at 30; star 80 / 90 / 92 %; 3prong 60 / 78 / 82 %)
    max_linear_xy: float = 0.030
    max_linear_z: float = 0.030  # m/s
    max_angular: float = 0.10  # rad/s
    force_limit_xy: float = 10.0  # N, contact force above which no further push sideways
    force_limit_z: float = 15.0  # N, along the goal z (pressing down)
    backoff_damping: float = 3000.0  # N s/m: back-off speed = excess force / damping
    max_backoff: float = 0.010  # m/s
    max_lead: float = 0.002  # m, target never further than this from the measured TCP
    max_lead_rot: float = 0.035  # rad

    def __post_init__(self) -> None:
        for name in ("max_linear_xy", "max_linear_z", "max_angular", "force_limit_xy",
                     "force_limit_z", "backoff_damping", "max_backoff", "max_lead", "max_lead_rot"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ControllerConfig.{name} must be > 0, got {getattr(self, name)}")


def rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = float(np.arccos(c))
    if th < 1e-9:
        return np.zeros(3)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.pi - th < 1e-6:  # 180 deg: axis from the symmetric part
        M = (R + np.eye(3)) / 2
        axis = M[:, int(np.argmax(np.diag(M)))]
        return th * axis / np.linalg.norm(axis)
    return th * v / (2 * np.sin(th))


def _pose(R: np.ndarray, p: np.ndarray) -> Pose:
    return Pose(tuple(np.asarray(p, float).tolist()), tuple(matrix_to_quat(R).tolist()))


class TwistController:
    """Integrates tip twists in the goal frame into a TCP target and commands joint positions.

    ``tcp_from_tip``: the (nominal) pose of the tip in the TCP frame, from the grasp convention.
    ``goal``: the goal frame g (world) whose axes the twist is expressed in.
    """

    def __init__(self, backend: Backend, goal: Pose, tcp_from_tip: Pose,
                 config: ControllerConfig | None = None):
        self.backend = backend
        self.goal = goal
        self.tcp_from_tip = tcp_from_tip
        self.config = config or ControllerConfig()
        self._Rg = goal.rotation
        self.reset()

    def reset(self) -> None:
        self._target = self.backend.ee_pose()
        self._q = self.backend.joint_positions()
        self.backing_off = False

    def twist_from_action(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        a = np.clip(np.asarray(action, float), -1.0, 1.0)
        v = a[:3] * np.array([c.max_linear_xy, c.max_linear_xy, c.max_linear_z])
        w = a[3:] * c.max_angular
        return v, w

    def apply(self, action: np.ndarray, wrench_goal: np.ndarray) -> bool:
        """One control period: update the target from ``action`` (in [-1, 1]^6) and the contact
        wrench (6,) in goal axes; command the joints. False when IK found no solution (the last
        command is held)."""
        c = self.config
        dt = self.backend.control_dt
        v, w = self.twist_from_action(action)
        f = np.asarray(wrench_goal[:3], float)
        limits = np.array([c.force_limit_xy, c.force_limit_xy, c.force_limit_z])
        self.backing_off = False
        for i in range(3):
            excess = abs(f[i]) - limits[i]
            if excess > 0:
                s = np.sign(f[i])  # the environment pushes the hand along +s
                if v[i] * s < 0:
                    v[i] = 0.0  # refuse to push further into the contact
                v[i] += s * min(c.max_backoff, excess / c.backoff_damping)
                self.backing_off = True
        Rg = self._Rg
        v_w, w_w = Rg @ v, Rg @ w  # world axes
        # target tip frame, rotated about the tip point
        T = self._target @ self.tcp_from_tip
        R_new = rotvec_to_matrix(w_w * dt) @ T.rotation
        p_new = T.p + v_w * dt
        tcp_new = _pose(R_new, p_new) @ self.tcp_from_tip.inverse()
        tcp_new = self._clamp_lead(tcp_new)
        self._target = tcp_new
        q = self.backend.solve_ik(tcp_new, seed=self._q, tol_pos=2e-3, tol_rot=2e-2, iterations=1)
        if q is None:
            q = self.backend.solve_ik(tcp_new, seed=self._q, tol_pos=2e-3, tol_rot=2e-2, iterations=4)
        if q is None:
            return False
        self._q = q
        self.backend.command_joint_positions(q)
        return True

    def _clamp_lead(self, target: Pose) -> Pose:
        c = self.config
        meas = self.backend.ee_pose()
        d = target.p - meas.p
        n = float(np.linalg.norm(d))
        p = target.p if n <= c.max_lead else meas.p + d * (c.max_lead / n)
        dR = meas.rotation.T @ target.rotation
        rv = matrix_to_rotvec(dR)
        th = float(np.linalg.norm(rv))
        R = target.rotation if th <= c.max_lead_rot else meas.rotation @ rotvec_to_matrix(rv * (c.max_lead_rot / th))
        return _pose(R, p)

    def hold(self) -> None:
        """Stop: command the measured joints (clean-up after a halt or a failure)."""
        self.backend.command_joint_positions(self.backend.joint_positions())


__all__ = ["ACTION_DIM", "ControllerConfig", "TwistController", "matrix_to_rotvec", "rotvec_to_matrix",
           "quat_to_matrix"]


def nominal_action(obs: np.ndarray) -> np.ndarray:
    """The prior the learned policy is a residual on: servo the tip onto g's axis and orientation
    and descend, slowing near the opening. Alone it inserts whenever the goal error is inside the
    clearance; the learned residual adds what it cannot do (search and correct from the
    force-torque signal). Residual RL on a simple servo is the standard way to make insertion
    learning sample-efficient (Johannink et al., ICRA 2019). Units: normalized action (6,) from
    the observation layout of :mod:`skills.insert.observation`."""
    o = np.asarray(obs, float)
    a = np.zeros(ACTION_DIM)
    a[0:2] = -1.0 * o[0:2]  # 5 mm of error -> full lateral speed
    # slow to 30 % within ~3 mm of the opening, full speed again once 3 mm inside
    a[2] = -np.clip(0.3 + max(0.0, o[2]) + max(0.0, -o[2] - 0.3), 0.3, 1.0)
    # roll/pitch: keep the part's axis vertical (gravity in the tip frame, idx 7-9); every
    # receptacle of the shipped tasks opens upward, and a tilt estimate is the least reliable
    # part of a pose estimate. Yaw: servo to g (idx 6).
    a[3] = 20.0 * o[8]
    a[4] = -20.0 * o[7]
    a[5] = -1.0 * o[6]
    return np.clip(a, -1.0, 1.0)


def compose_action(base_action: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """The twist command (normalized, in [-1, 1]^6): a base controller's action plus the
    learned residual."""
    return np.clip(np.asarray(base_action, float) + np.asarray(residual, float), -1.0, 1.0)


class ServoBase:
    """:func:`nominal_action` as a base controller object (stateless)."""

    residual = False

    def reset(self) -> None:
        return None

    def act(self, obs: np.ndarray) -> np.ndarray:
        return nominal_action(obs)


def make_base(name: str, dt: float, params: dict | None = None):
    """The base controller a residual policy was trained on: ``servo`` (:class:`ServoBase`) or
    ``spiral`` (the scripted baseline, :class:`skills.insert.scripted.ScriptedInsert`, with the
    :class:`~skills.insert.scripted.SpiralConfig` fields ``params``; a checkpoint records them
    so that later changes to the defaults cannot change a shipped policy)."""
    if name == "servo":
        return ServoBase()
    if name == "spiral":
        from skills.insert.scripted import ScriptedInsert, SpiralConfig

        return ScriptedInsert(SpiralConfig.from_dict(params or {}), dt=dt)
    raise ValueError(f"unknown INSERT base controller {name!r}; known: servo, spiral")


def base_params(name: str) -> dict:
    """The current parameters of base ``name`` (what a new checkpoint records)."""
    if name == "spiral":
        from dataclasses import asdict

        from skills.insert.scripted import SpiralConfig

        return asdict(SpiralConfig())
    return {}
