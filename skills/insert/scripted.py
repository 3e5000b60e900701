"""The scripted compliant INSERT baseline: straight down under a force guard, then a spiral.

It sees the same observation and drives the same force-limited twist controller as the learned
policy, so the comparison is about the strategy only. Phases:

1. *descend*: servo the tip onto g's axis (yaw to g, axis kept vertical) and go down;
2. *search*: once the force along g's z exceeds ``contact_force`` above the opening, keep
   pressing lightly and move the tip along an Archimedean spiral about g's axis in g's xy plane
   (pitch ``pitch`` per turn, ``speed`` along the path, out to ``max_radius``, then back in);
3. *insert*: when the tip has dropped ``drop`` below the height where contact was made, the
   part is in the hole: hold the lateral position and go straight down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skills.insert.controller import ACTION_DIM, nominal_action


@dataclass(frozen=True)
class SpiralConfig:
    contact_force: float = 6.0  # N along g's z that means "on the surface"
    press_force: float = 8.0  # N the search presses with
    pitch: float = 0.0012  # m between spiral turns (about the clearance)
    speed: float = 0.008  # m/s along the spiral
    max_radius: float = 0.006  # m
    drop: float = 0.0015  # m below the contact height that means "in the hole"


class ScriptedInsert:
    """Stateful scripted policy: ``reset()`` per attempt, ``act(obs) -> action`` (absolute
    normalized twist, not a residual), at the policy rate ``dt``."""

    residual = False

    def __init__(self, config: SpiralConfig | None = None, dt: float = 2 / 125):
        self.config = config or SpiralConfig()
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        self.phase = "descend"
        self._contact_h = 0.0
        self._center = np.zeros(2)
        self._theta = 0.0
        self._sign = 1.0

    def act(self, obs: np.ndarray) -> np.ndarray:
        c = self.config
        o = np.asarray(obs, float)
        a = nominal_action(o)  # lateral servo onto g's axis, vertical axis, yaw to g, descend
        xy = o[0:2] * 0.005  # m
        h = o[2] * 0.010  # m above the opening
        fz = o[12] * 20.0  # N along g's z (the surface pushes the hand up: positive)
        if self.phase == "descend" and fz > c.contact_force and h > -0.005:
            self.phase = "search"
            self._contact_h = h
            self._center = xy.copy()
        if self.phase == "search":
            if h < self._contact_h - c.drop:
                self.phase = "insert"
                self._center = xy.copy()
            else:
                r = c.pitch * self._theta / (2 * np.pi)
                self._theta += self._sign * c.speed * self.dt / max(r, c.pitch / 2)
                if r > c.max_radius:
                    self._sign = -1.0
                elif self._theta <= 0:
                    self._sign = 1.0
                r = c.pitch * self._theta / (2 * np.pi)
                target = self._center + r * np.array([np.cos(self._theta), np.sin(self._theta)])
                # the spiral is around where contact was made, which is g's axis
                a[0:2] = np.clip((target - xy) / 0.001, -1.0, 1.0)  # 1 mm error -> full speed
                a[2] = -0.3 if fz < c.press_force else 0.0
        if self.phase == "insert":
            a[0:2] = np.clip((self._center - xy) / 0.002, -1.0, 1.0)
            a[2] = -1.0
        return np.clip(a, -1.0, 1.0).reshape(ACTION_DIM)
