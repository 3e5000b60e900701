"""Fault injection and pose noise for suites. Every fault acts through the physics or through
what the robot believes; nothing teleports a part.

* ``grasp_slip`` — right after a GRASP succeeds, with probability p, the finger force drops to
  a fraction of a newton for a moment: the part slips out of the hand under gravity.
* ``push`` — at a sim time, or after a primitive succeeds on a part, a horizontal force pushes a
  part (a person bumping the workcell).
* ``knock_out_of_fixture`` — each time a part has been released in the re-orientation fixture,
  with probability p, a push knocks it out again.
* ``insert_fail`` — each of the first N INSERT attempts on a part, with probability p, sees its
  receptacle's pose estimate shifted by ``shift_mm`` (default four times the clearance; a bad
  pose estimate): the attempt fails physically, the robot must recover. Measured on the Beam:
  at the default 37 of 49 forced attempts went home anyway (the spiral search reaches 6 mm).
  Entries for the same part cover attempts one after the other.

:class:`FaultyBackend` wraps the real backend (by delegation) to schedule these each control step;
:class:`NoisyWorld` adds seeded, per-part pose-estimation error to a world model and re-draws it
when the part is re-estimated (``refresh``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arch_bt.geometry import Pose, quat_multiply
from arch_bt.suite.spec import Fault, PoseNoise
from arch_bt.tasks.joints import joint_clearance

log = logging.getLogger(__name__)

SLIP_FORCE = 0.05  # N: far below the ~0.5 N a 0.1 kg part needs to stay in a friction grasp
SLIP_S = 0.3


@dataclass
class FaultLog:
    """What was injected, for the trace and the suite report."""

    events: list[dict[str, Any]] = field(default_factory=list)

    def add(self, kind: str, t: float, **info: Any) -> None:
        log.info("fault %s at %.2f s %s", kind, t, info)
        self.events.append({"kind": kind, "t": round(t, 3), **info})


class FaultyBackend:
    """Delegates to ``inner``; ``step`` injects the configured faults. ``notify`` receives engine
    events (primitive starts and ends) through :class:`ListeningEvents`."""

    def __init__(self, inner: Any, faults: tuple[Fault, ...], rng: np.random.Generator,
                 world: Any, task: Any):
        self._inner = inner
        self._faults = faults
        self._rng = rng
        self._world = world
        self._task = task
        self.log = FaultLog()
        self._slip_until: float | None = None
        self._pushed_at: set[int] = set()
        self._knocked: set[str] = set()
        self._last_held: str | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    # --- hooks ---------------------------------------------------------------------------
    def gripper_command(self, width: float, force: float) -> None:
        if self._slip_until is not None:
            force = min(force, SLIP_FORCE)
        self._inner.gripper_command(width, force)

    def notify(self, kind: str, data: dict[str, Any]) -> None:
        if kind != "primitive_end" or data.get("outcome") != "success":
            return
        skill, part = data.get("skill"), (data.get("params") or {}).get("part")
        for k, f in enumerate(self._faults):
            if f.kind == "push" and f.after and k not in self._pushed_at:
                want_skill, _, want_part = f.after.partition(":")
                if skill == want_skill and part == want_part:
                    self._push(k, f, f.part or part)
        if skill == "GRASP" and part is not None:
            for f in self._faults:
                if f.kind == "grasp_slip" and (f.part in (None, part)) \
                        and self._rng.random() < f.probability:
                    self._slip_until = self.sim_time + SLIP_S
                    # The fingers keep closing but with almost no force: the part slides out
                    # and the fingers close on nothing, as a force-controlled gripper would.
                    self._inner.gripper_command(0.0, SLIP_FORCE)
                    self.log.add("grasp_slip", self.sim_time, part=part)

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            t = self.sim_time
            if self._slip_until is not None and t >= self._slip_until:
                self._slip_until = None
                g = getattr(self._inner, "workcell", None)
                self._inner.gripper_command(0.0, g.gripper.grasp_force if g else 30.0)
            for k, f in enumerate(self._faults):
                if f.kind == "push" and f.at_s is not None and k not in self._pushed_at \
                        and t >= f.at_s:
                    self._push(k, f, f.part)
                elif f.kind == "knock_out_of_fixture":
                    self._maybe_knock(f)
            self._inner.step()

    # --- faults --------------------------------------------------------------------------
    def _push(self, k: int, f: Fault, part: str | None) -> None:
        self._pushed_at.add(k)
        names = [n for n in self._task.movable_parts if part in (None, n)]
        if not names:
            return
        target = names[int(self._rng.integers(len(names)))]
        ang = float(self._rng.uniform(-math.pi, math.pi))
        force = np.array([math.cos(ang), math.sin(ang), 0.0]) * f.force_n
        self._inner.apply_force(target, force, f.duration_s)
        self.log.add("push", self.sim_time, part=target, force_n=f.force_n)

    def _maybe_knock(self, f: Fault) -> None:
        if "fixture" not in self._inner.body_names():
            return
        held = self._world.state.held
        for name in self._task.movable_parts:
            if name == held:
                self._knocked.discard(name)  # picked up: its next placement is a new chance
                continue
            if name in self._knocked or f.part not in (None, name):
                continue
            pose = self._inner.body_pose(name)
            slot = self._fixture_slot()
            if slot is None or np.linalg.norm(pose.p[:2] - slot.p[:2]) > 0.06:
                continue
            if np.linalg.norm(self._inner.body_velocity(name)) > 0.01:
                continue  # still moving: wait until it rests in the fixture
            self._knocked.add(name)
            if self._rng.random() < f.probability:
                away = pose.p[:2] - slot.p[:2]
                away = away / (np.linalg.norm(away) + 1e-9)
                force = np.array([away[0], away[1], 0.3]) * max(f.force_n, 15.0)
                self._inner.apply_force(name, force, f.duration_s)
                self.log.add("knock_out_of_fixture", self.sim_time, part=name)

    def _fixture_slot(self) -> Pose | None:
        try:
            geom = self._task.geometry("fixture")
        except KeyError:
            return None
        site = geom.sites.get("slot")
        return None if site is None else self._inner.body_pose("fixture") @ site


class NoisyWorld:
    """A world model whose part poses carry seeded estimation error (translation uniform in a
    ball of ``translation_mm``, rotation about a random axis up to ``rotation_deg``), drawn
    per part and re-drawn on ``refresh``. Fixed receptacles get noise too: INSERT goals carry
    the error, as they would from a pose estimate. ``insert_fail`` faults shift a receptacle's
    estimate for the first attempts on a part."""

    def __init__(self, inner: Any, noise: PoseNoise, rng: np.random.Generator,
                 task: Any, faults: tuple[Fault, ...] = (), clock: Any = None):
        self._inner = inner
        self._noise = noise
        self._rng = rng
        self._task = task
        self._clock = clock  # () -> sim time (s), for the fault log
        self._offsets: dict[str, Pose] = {}
        # insert_fail entries by part (None: every part); entries for the same part add up
        self._fail_specs: dict[str | None, list[Fault]] = {}
        for f in faults:
            if f.kind == "insert_fail":
                self._fail_specs.setdefault(f.part, []).append(f)
        self._attempts: dict[str, int] = {}  # INSERT attempts started, per part
        self._inserting: str | None = None
        self._failing: Fault | None = None  # the entry forcing the attempt under way
        self.log = FaultLog()

    @property
    def source(self) -> str:
        return getattr(self._inner, "source", "ground_truth")

    @property
    def state(self):
        return self._inner.state

    def _offset(self, name: str) -> Pose:
        if name not in self._offsets:
            n = self._noise
            if n.translation_mm <= 0 and n.rotation_deg <= 0:
                self._offsets[name] = Pose()
            else:
                d = self._rng.normal(size=3)
                d *= self._rng.uniform(0, 1) ** (1 / 3) * n.translation_mm / 1000 / np.linalg.norm(d)
                axis = self._rng.normal(size=3)
                axis /= np.linalg.norm(axis)
                ang = math.radians(self._rng.uniform(0, n.rotation_deg))
                q = np.concatenate([axis * math.sin(ang / 2), [math.cos(ang / 2)]])
                self._offsets[name] = Pose(tuple(d.tolist()), tuple(q.tolist()))
        return self._offsets[name]

    def part_pose(self, name: str) -> Pose:
        true, off = self._inner.part_pose(name), self._offset(name)
        noisy = Pose(tuple((true.p + off.p).tolist()),
                     tuple(quat_multiply(true.q, off.q).tolist()))
        if self._inserting is not None and self._failing is not None:
            spec = self._task.part(self._inserting)
            if spec.goal is not None and name == spec.goal.receptacle:
                shift = (self._failing.shift_mm / 1000.0 if self._failing.shift_mm is not None
                         else 4.0 * joint_clearance(self._task, self._inserting))
                noisy = Pose(tuple((noisy.p + [shift, 0.0, 0.0]).tolist()), noisy.orientation)
        return noisy

    def _fail_entry(self, part: str, attempt: int) -> Fault | None:
        """The entry that covers INSERT attempt ``attempt`` (0-based) on ``part``: the entries
        for the part (else those for every part) cover their ``attempts`` one after the other,
        each with its own probability and shift."""
        specs = self._fail_specs.get(part) or self._fail_specs.get(None) or []
        k = attempt
        for f in specs:
            if k < f.attempts:
                return f
            k -= f.attempts
        return None

    def refresh(self, names: list[str] | None = None) -> None:
        for n in names if names is not None else list(self._offsets):
            self._offsets.pop(n, None)
        self._inner.refresh(names)

    def seen(self, name: str) -> bool:
        return self._inner.seen(name)

    def grasped(self, name: str, tcp_from_part: Pose) -> None:
        self._inner.grasped(name, tcp_from_part)

    def assembled(self, name: str, pose: Pose) -> None:
        self._inner.assembled(name, pose)

    def disassembled(self, name: str) -> None:
        self._inner.disassembled(name)

    def needs_look(self, name: str) -> bool:
        return self._inner.needs_look(name)

    def invalidate(self, names: list[str] | None = None) -> None:
        self._inner.invalidate(names)

    def contradicted(self, name: str) -> dict | None:
        return self._inner.contradicted(name)

    def camera_checks(self) -> dict[str, dict]:
        return self._inner.camera_checks()

    def withdraw(self, name: str) -> None:
        self._inner.withdraw(name)

    def pose_source(self, name: str) -> str:
        return self._inner.pose_source(name)

    def belief(self, name: str):
        return self._inner.belief(name)

    @property
    def held_pose_uncertainty(self) -> tuple[float, float]:
        """The inner model's, plus this model's own noise bound (it also moves held parts)."""
        lat, ang = self._inner.held_pose_uncertainty
        return (lat + self._noise.translation_mm / 1000.0,
                ang + math.radians(self._noise.rotation_deg))

    def notify(self, kind: str, data: dict[str, Any]) -> None:
        skill, part = data.get("skill"), (data.get("params") or {}).get("part")
        if skill != "INSERT" or part is None:
            return
        if kind == "primitive_start":
            self._inserting = part
            k = self._attempts.get(part, 0)
            self._attempts[part] = k + 1
            f = self._fail_entry(part, k)
            p = f.probability if f is not None else 0.0
            # (no draw for a certain fault: the noise stream stays what it was without one)
            forced = p >= 1.0 or (p > 0.0 and bool(self._rng.random() < p))
            self._failing = f if forced else None
            if forced:
                t = float(self._clock()) if self._clock is not None else 0.0
                self.log.add("insert_fail", t, part=part, attempt=k + 1)
        elif kind == "primitive_end":
            self._inserting = None
            self._failing = None
