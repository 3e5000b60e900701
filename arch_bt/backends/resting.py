"""Resting parts are made static until something moving comes near them (PyBullet only).

Why: Bullet's sleeping does not help PyBullet's multibody parts. Measured on the Stool scene (2
cores, arm idle, every part at rest with zero velocity): 4.0x real time with sleeping enabled,
3.9x with the parts forced asleep, 12.3x once the four 19-piece feet have mass 0. The narrow phase
between a resting compound part and the table runs every physics step whether the part sleeps or
not.

What: a part that has been still (below ``lin_speed`` and ``ang_speed``) for ``still_steps``
control steps, with no mover near (as below), is *frozen*: its mass is set to 0, so Bullet treats
it as static. Before every control step, a frozen part with a mover's geometry within ``margin``
of its own (the true distance, ``getClosestPoints``, asked only of movers whose bounding boxes
overlap the part's grown by ``margin``) is *woken*: its mass and inertia come back and it is
dynamic again, before the moving body can reach it (the hand moves at most ~1 cm per control
step; the margin is 3 cm). The boxes alone were a coarse test: a robot link's box is far larger
than the link, and measured on the Stool, 64 % of the time parts were awake belonged to parts
that never moved. A *mover* is the robot, or a part that is moving (faster than the
thresholds): two awake parts at rest side by side must not keep each other awake. Forces applied to a part, set-up placements and state restores wake it
first.

This is what sleeping means physically (a body at rest stays at rest until touched), done at a
granularity PyBullet's multibody pipeline honours. Nothing is moved: a frozen part keeps its pose
exactly, and contact forces only ever act between dynamic bodies and what they touch.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pybullet as p

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RestConfig:
    lin_speed: float = 0.002  # m/s: slower than this counts as still
    ang_speed: float = 0.02  # rad/s
    still_steps: int = 5  # control steps (40 ms at 125 Hz) still before freezing
    margin: float = 0.03  # m added around a frozen part's box when looking for movers

    def __post_init__(self) -> None:
        if not (self.lin_speed > 0 and self.ang_speed > 0 and self.still_steps >= 1
                and self.margin > 0):
            raise ValueError(f"RestConfig: every field must be positive, got {self}")


class RestingParts:
    """Freezes resting dynamic parts and wakes them when a mover comes near."""

    def __init__(self, client_id: int, robot_uid: int, config: RestConfig | None = None):
        self.cid = client_id
        self.robot_uid = robot_uid
        self.config = config or RestConfig()
        self._parts: list[int] = []
        self._still: dict[int, int] = {}
        self._frozen: dict[int, tuple[float, tuple[float, float, float]]] = {}  # uid -> mass, inertia
        self._moving: set[int] = set()  # awake parts faster than the thresholds at the last step
        self.freezes = 0
        self.wakes = 0

    def add(self, uid: int) -> None:
        """A dynamic part to manage."""
        self._parts.append(uid)
        self._still[uid] = 0

    def is_frozen(self, uid: int) -> bool:
        return uid in self._frozen

    @property
    def frozen(self) -> tuple[int, ...]:
        return tuple(self._frozen)

    # ------------------------------------------------------------------ per control step
    def before_step(self) -> None:
        """Wake every frozen part a mover is near (call before the physics substeps)."""
        if not self._frozen:
            return
        for uid in list(self._frozen):
            if self._mover_near(uid):
                self.wake(uid)

    def _mover_near(self, uid: int) -> bool:
        """Whether a mover's geometry is within the margin of part ``uid``: the true distance,
        asked only of movers whose bounding boxes overlap the part's grown by the margin."""
        m = self.config.margin
        movers = {self.robot_uid} | self._moving
        lo, hi = p.getAABB(uid, -1, physicsClientId=self.cid)
        near = p.getOverlappingObjects(np.subtract(lo, m).tolist(), np.add(hi, m).tolist(),
                                       physicsClientId=self.cid) or ()
        candidates = {other for other, _ in near if other != uid and other in movers}
        return any(p.getClosestPoints(uid, other, m, physicsClientId=self.cid)
                   for other in candidates)

    def after_step(self) -> None:
        """Count still steps; freeze parts that have rested long enough with no mover near (the
        wake test: a part a mover is near stays dynamic, instead of freezing and waking by
        turns)."""
        c = self.config
        self._moving = set()
        for uid in self._parts:
            if uid in self._frozen:
                continue
            lin, ang = p.getBaseVelocity(uid, physicsClientId=self.cid)
            if np.linalg.norm(lin) < c.lin_speed and np.linalg.norm(ang) < c.ang_speed:
                self._still[uid] += 1
            else:
                self._still[uid] = 0
                self._moving.add(uid)
        for uid in self._parts:
            if uid in self._frozen:
                continue
            if self._still[uid] >= c.still_steps and not self._mover_near(uid):
                self._freeze(uid)

    # ------------------------------------------------------------------ transitions
    def _freeze(self, uid: int) -> None:
        info = p.getDynamicsInfo(uid, -1, physicsClientId=self.cid)
        self._frozen[uid] = (float(info[0]), tuple(float(v) for v in info[2]))
        p.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
        p.changeDynamics(uid, -1, mass=0.0, physicsClientId=self.cid)
        self.freezes += 1

    def wake(self, uid: int) -> None:
        """Make a frozen part dynamic again (no-op for a part that is not frozen)."""
        state = self._frozen.pop(uid, None)
        if uid in self._still:
            self._still[uid] = 0
        if state is None:
            return
        mass, inertia = state
        p.changeDynamics(uid, -1, mass=mass, localInertiaDiagonal=list(inertia),
                         physicsClientId=self.cid)
        p.changeDynamics(uid, -1, activationState=p.ACTIVATION_STATE_WAKE_UP,
                         physicsClientId=self.cid)
        self.wakes += 1

    def wake_all(self) -> None:
        for uid in list(self._frozen):
            self.wake(uid)
        for uid in self._still:
            self._still[uid] = 0


__all__ = ["RestConfig", "RestingParts"]
