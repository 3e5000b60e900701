"""The insertion's control loop, one definition for INSERT (:mod:`skills.insert.skill`) and its
training environment (:mod:`skills.insert.env`).

Per control step, in this order: read the wrist wrench; stop on a jam (the force above
``jam_force`` for ``jam_steps`` steps in a row) or a slip (the fingers closed by more than
``SLIP_WIDTH`` since the start: what the robot can sense, in training as at run time); at every
``action_repeat``-th step, build the policy's observation (:func:`build_observation`) from the
wrench as the policy sees it (``observed``: the training environment adds its sensor noise
there, and nowhere else); apply the twist command through the controller; the caller then steps
the physics. Start: settle ``SETTLE_STEPS`` steps holding still, then tare the wrist sensor with
the part hanging free.

What stays with the callers: when the part is home (INSERT: the world model's poses; the
environment: ground truth, for its reward), the policy (INSERT asks its strategy; the
environment is given the action), and the domain randomisation of the scene (friction, mass,
clearance, goal error, grasp offset), which the environment applies around this loop.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass

import numpy as np

from arch_bt.backend import Backend
from arch_bt.reasons import Reason
from skills.insert.controller import ControllerConfig, TwistController
from skills.insert.observation import InsertFrames, build_observation, wrench_in_goal

#: control steps held still before the wrist sensor is tared
SETTLE_STEPS = 5
#: m the fingers may close from their width at the start before the part counts as slipping
SLIP_WIDTH = 0.004


@dataclass(frozen=True)
class StepLimits:
    jam_force: float  # N
    jam_steps: int  # consecutive control steps above jam_force

    def __post_init__(self) -> None:
        if self.jam_force <= 0 or self.jam_steps < 1:
            raise ValueError(f"jam_force > 0 and jam_steps >= 1 are required, got "
                             f"{self.jam_force}, {self.jam_steps}")


class InsertionStepper:
    """One insertion attempt's control loop on a :class:`Backend` (see the module docstring)."""

    def __init__(self, backend: Backend, frames: InsertFrames, controller: ControllerConfig,
                 limits: StepLimits, action_repeat: int,
                 observed: Callable[[np.ndarray], np.ndarray] | None = None):
        if action_repeat < 1:
            raise ValueError(f"action_repeat must be at least 1, got {action_repeat}")
        self.backend, self.frames, self.limits = backend, frames, limits
        self.action_repeat = action_repeat
        self.controller = TwistController(backend, frames.goal, frames.tcp_from_tip, controller)
        self._observed = observed if observed is not None else (lambda w: w)
        self.steps = 0
        self.peak_force = 0.0
        self.wrench = np.zeros(6)
        self.force = 0.0
        self._jam = 0
        self._grasp_width = backend.gripper_width()

    def settle(self) -> Generator[None, None, None]:
        """Hold still ``SETTLE_STEPS`` control steps (the caller steps the physics), then tare
        the wrist sensor. (The slip test compares with the width at construction.)"""
        for _ in range(SETTLE_STEPS):
            self.controller.hold()
            yield
        self.backend.tare_wrench()
        self.controller.reset()

    def read(self) -> np.ndarray:
        """Read the wrench of this control step (world axes, tared)."""
        self.wrench = self.backend.wrench()
        self.force = float(np.linalg.norm(self.wrench[:3]))
        self.peak_force = max(self.peak_force, self.force)
        return self.wrench

    def sense(self) -> str:
        """Read the wrench of this control step; the reason to stop (``jam``, ``slip``) or ""."""
        be = self.backend
        self.read()
        self._jam = self._jam + 1 if self.force > self.limits.jam_force else 0
        if self._jam >= self.limits.jam_steps:
            return Reason.JAM
        if be.gripper_width() < self._grasp_width - SLIP_WIDTH:
            return Reason.SLIP
        return ""

    @property
    def jam_count(self) -> int:
        return self._jam

    @property
    def grasp_width(self) -> float:
        return self._grasp_width

    def policy_due(self) -> bool:
        """Whether this control step is one where the policy acts (every ``action_repeat``)."""
        return self.steps % self.action_repeat == 0

    def observation(self, prev_action: np.ndarray) -> np.ndarray:
        """The policy's observation of this control step (the wrench as the policy sees it)."""
        return build_observation(self.backend, self.frames, self._observed(self.wrench.copy()),
                                 prev_action)

    def act(self, cmd: np.ndarray) -> str:
        """Apply the twist command for this control step; ``no_ik`` or ""."""
        self.steps += 1
        if not self.controller.apply(cmd, wrench_in_goal(self.frames, self.wrench)):
            return Reason.NO_IK
        return ""

    def hold(self) -> None:
        self.controller.hold()


__all__ = ["InsertionStepper", "StepLimits", "SETTLE_STEPS", "SLIP_WIDTH"]
