"""Cartesian straight-line motion of the end effector, optionally under a force guard.

A small servo used by the model-based primitives (the generator :func:`linear`) and by scripts
and contact-physics tests (the blocking :func:`move_linear`): each control step it interpolates
the next TCP waypoint along the line, solves IK seeded at the current joints and commands it. An integral term on the TCP position error removes the steady-state sag of
position control; it is frozen while in contact (windup makes the arm lunge).
"""

from __future__ import annotations

import enum
from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

from arch_bt.backend import Backend
from arch_bt.geometry import Pose


class MoveOutcome(enum.Enum):
    REACHED = "reached"
    FORCE_GUARD = "force_guard"
    NO_IK = "no_ik"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class MoveResult:
    outcome: MoveOutcome
    steps: int
    peak_force: float  # N, largest guarded force component seen (above baseline)
    final: Pose


@dataclass(frozen=True)
class ForceGuard:
    """Stop when the load along ``axis`` (world) rises more than ``threshold`` N above the
    reading taken at the start of the move."""

    threshold: float = 15.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)


def hold_position(backend: Backend) -> None:
    """Stop the arm where it is (every motion's ``finally``)."""
    backend.command_joint_positions(backend.joint_positions())


def linear(backend: Backend, target: Pose, speed: float = 0.05, guard: ForceGuard | None = None,
           settle_steps: int = 25, integral_gain: float = 0.05) -> Generator[None, None, MoveResult]:
    """Straight-line TCP motion (position lerp, orientation slerp), one IK-servo step per
    control step. A generator for skills: it yields once per step (the caller steps the
    backend) and returns a MoveResult; closing it holds the arm where it is."""
    start = backend.ee_pose()
    dist = float(np.linalg.norm(target.p - start.p))
    n = max(1, int(np.ceil(dist / (speed * backend.control_dt))))
    axis = np.asarray(guard.axis, float) if guard else None
    base = float(backend.wrench()[:3] @ axis) if guard else 0.0
    integ, q, peak = np.zeros(3), backend.joint_positions(), 0.0
    finished = False
    try:
        for k in range(n + settle_steps):
            s = min(1.0, (k + 1) / n)
            want = _interpolate(start, target, s)
            if guard is not None:
                f = float(backend.wrench()[:3] @ axis) - base
                peak = max(peak, f)
                if f > guard.threshold:
                    finished = True
                    hold_position(backend)
                    return MoveResult(MoveOutcome.FORCE_GUARD, k, peak, backend.ee_pose())
            err = want.p - backend.ee_pose().p
            if guard is None or peak < 0.3 * guard.threshold:
                integ = np.clip(integ + integral_gain * err, -0.005, 0.005)
            cmd = Pose(tuple(want.p + integ), want.orientation)
            q_new = backend.solve_ik(cmd, seed=q, tol_pos=2e-3, tol_rot=2e-2, iterations=1)
            if q_new is None:
                q_new = backend.solve_ik(cmd, seed=q, tol_pos=2e-3, tol_rot=2e-2, iterations=4)
            if q_new is None:  # near a joint limit the damped steps converge slowly
                q_new = backend.solve_ik(cmd, seed=q, tol_pos=2e-3, tol_rot=2e-2, iterations=50)
            if q_new is None:
                return MoveResult(MoveOutcome.NO_IK, k, peak, backend.ee_pose())
            q = q_new
            backend.command_joint_positions(q)
            yield
            if s >= 1.0 and k >= n + 2:
                dt, dr = backend.ee_pose().distance_to(target)
                if dt < 5e-4 and dr < 5e-3:
                    finished = True
                    return MoveResult(MoveOutcome.REACHED, k + 1, peak, backend.ee_pose())
        dt, dr = backend.ee_pose().distance_to(target)
        finished = True
        outcome = MoveOutcome.REACHED if dt < 2e-3 and dr < 2e-2 else MoveOutcome.TIMEOUT
        return MoveResult(outcome, n + settle_steps, peak, backend.ee_pose())
    finally:
        if not finished:
            hold_position(backend)


def move_linear(backend: Backend, target: Pose, speed: float = 0.05,
                guard: ForceGuard | None = None, settle_steps: int = 25,
                integral_gain: float = 0.05) -> MoveResult:
    """Blocking form of :func:`linear` for scripts and tests: steps the backend itself."""
    run = linear(backend, target, speed, guard, settle_steps, integral_gain)
    try:
        while True:
            next(run)
            backend.step()
    except StopIteration as stop:
        return stop.value


def _interpolate(a: Pose, b: Pose, s: float) -> Pose:
    p = (1 - s) * a.p + s * b.p
    qa, qb = a.q, b.q
    if qa @ qb < 0:
        qb = -qb
    theta = np.arccos(np.clip(qa @ qb, -1.0, 1.0))
    if theta < 1e-6:
        q = qa
    else:
        q = (np.sin((1 - s) * theta) * qa + np.sin(s * theta) * qb) / np.sin(theta)
    return Pose(tuple(p), tuple(q / np.linalg.norm(q)))
