"""The scripted compliant INSERT baseline: straight down under a force guard, then a spiral.

It sees the same observation and drives the same force-limited twist controller as the learned
policy, so the comparison is about the strategy only. Phases:

1. *descend*: servo the tip onto g's axis (yaw to g, axis kept vertical) and go down;
2. *search*: once the force along g's z exceeds ``contact_force`` above the opening, keep
   pressing lightly and move the tip along an Archimedean spiral about g's axis in g's xy plane
   (pitch ``pitch`` per turn, ``speed`` along the path, out to ``max_radius``, then back in);
3. *insert*: when the tip has dropped ``drop`` below the height where contact was made, the
   part is in the hole: go straight down, laterally compliant (the tip moves along the walls'
   push, ``comply_force`` for full speed) so that a hole axis off the drop point cannot wedge
   it. A drop can be false (the part slides up in the friction grasp, or a corner catches the
   rim): if the tip stops going down under force for ``stall_s`` while less than ``in_hole``
   below the contact height, the search resumes where it left off, with the contact height
   re-measured.

The normal force is regulated around ``press_force`` (less friction drag on the spiral, less
grasp slip).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from skills.insert.controller import ACTION_DIM, nominal_action


@dataclass(frozen=True)
class SpiralConfig:
    contact_force: float = 6.0  # N along g's z that means "on the surface"
    press_force: float = 6.0  # N the search presses with
    pitch: float = 0.0022  # m between spiral turns (below twice the per-side clearance)
    speed: float = 0.030  # m/s along the spiral (the controller's lateral speed limit)
    max_radius: float = 0.006  # m
    drop: float = 0.0015  # m below the contact height that means "in the hole"
    stall_s: float = 0.4  # s without descending under force in *insert* -> back to search
    stall_progress: float = 0.001  # m of descent that counts as progress
    in_hole: float = 0.004  # m below the contact height: surely in the hole (no false drop)

    @staticmethod
    def from_dict(d: dict) -> "SpiralConfig":
        known = {f.name for f in fields(SpiralConfig)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"SpiralConfig: unknown parameter(s) {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(known))}")
        return SpiralConfig(**{k: float(v) for k, v in d.items()})
    comply_force: float = 4.0  # N of lateral force in the hole -> full lateral speed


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
        self._stall_t = 0.0
        self._stall_h = 0.0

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
        if self.phase == "insert":
            self._track_stall(h, fz)
        if self.phase == "insert" and self._stall_t >= c.stall_s:
            if h > self._contact_h - c.in_hole:  # the drop was false: search on from here
                self.phase = "search"
                self._contact_h = h
        if self.phase == "search":
            if h < self._contact_h - c.drop:
                self.phase = "insert"
                self._stall_h, self._stall_t = h, 0.0
            else:
                a[0:2] = self._spiral_step(xy)
                a[2] = self._press(fz)
        if self.phase == "insert":
            # laterally compliant in the hole: move along the walls' push (an admittance), so a
            # hole axis that is not where the drop happened cannot wedge the part
            a[0:2] = np.clip(o[10:12] * 20.0 / c.comply_force, -1.0, 1.0)
            a[2] = -1.0 if fz < c.press_force + 4.0 else 0.0
        return np.clip(a, -1.0, 1.0).reshape(ACTION_DIM)

    # ------------------------------------------------------------------ phase helpers
    def _press(self, fz: float) -> float:
        """Normalized z command that holds the normal force near ``press_force``."""
        c = self.config
        return -0.3 if fz < c.press_force else (0.2 if fz > c.press_force + 4.0 else 0.0)

    def _track_stall(self, h: float, fz: float) -> None:
        c = self.config
        if fz <= c.contact_force or h < self._stall_h - c.stall_progress:
            self._stall_h, self._stall_t = h, 0.0
        else:
            self._stall_t += self.dt

    def _spiral_step(self, xy: np.ndarray) -> np.ndarray:
        c = self.config
        r = c.pitch * self._theta / (2 * np.pi)
        self._theta += self._sign * c.speed * self.dt / max(r, c.pitch / 2)
        if r > c.max_radius:
            self._sign = -1.0
        elif self._theta <= 0:
            self._sign = 1.0
        r = c.pitch * self._theta / (2 * np.pi)
        target = self._center + r * np.array([np.cos(self._theta), np.sin(self._theta)])
        return np.clip((target - xy) / 0.001, -1.0, 1.0)  # 1 mm error -> full speed
