"""A WorldModel whose part poses come from perception (arch_bt/world.py's protocol).

Poses are estimated from one camera frame at construction and again on request:
``refresh(names)`` after a failed grasp or when a part has moved (re-estimation relaxes the
paper's fixed-base assumption). A part that is not seen in a new frame (occluded by the hand or
the arm) keeps its last estimate; only a part never seen has no pose. Fixed parts (the board, a
base, the fixture) are where the task file puts them (the paper's assumption 2). Ground truth is
read only by :meth:`score`.

A part in the hand is tracked by kinematics, as a robot does: GRASP books its grasp with
:meth:`grasped` (the estimate taken as the fingers closed, or the last one if the hand hid the
part; estimates of a part lifted in the fingers are poor), and from then on its pose is the end effector's pose composed with that
grasp. When it is released, it stays where the hand left it until it is re-estimated.
"""

from __future__ import annotations

import logging
import math

from arch_bt.geometry import Pose
from arch_bt.world import AssemblyState
from perception.errors import PartNotPerceived
from perception.estimator import PoseEstimate, PoseEstimator
from perception.models import model_from_geometry
from perception.sensor import Sensor
from perception.symmetry import add_s, pose_error

log = logging.getLogger(__name__)

#: (m, rad) how far a held part's pose may be off: the grasp is booked from one estimate, whose
#: error bound (p95) is 4 mm and 5 deg (bench/pose_eval.py, with the noise model on)
HELD_POSE_UNCERTAINTY = (0.004, math.radians(5.0))


class _TrackingState(AssemblyState):
    """Assembly state that tells its world the moment ``held`` changes."""

    def __init__(self, on_held_change, base: AssemblyState | None = None):
        super().__init__(set(base.done) if base else set(), base.held if base else None)
        object.__setattr__(self, "_on_held_change", on_held_change)

    def __setattr__(self, key, value):
        old = getattr(self, "held", None) if key == "held" else None
        super().__setattr__(key, value)
        if key == "held" and value != old and hasattr(self, "_on_held_change"):
            self._on_held_change(old, value)


class PerceptionWorld:
    source = "perception"

    def __init__(self, backend, task, sensor: Sensor | None = None,
                 estimator: PoseEstimator | None = None, state: AssemblyState | None = None):
        self._backend = backend
        self._task = task
        self.sensor = sensor if sensor is not None else Sensor()
        self.estimator = estimator if estimator is not None else PoseEstimator(
            {n: model_from_geometry(task.geometry(n)) for n in task.movable_parts})
        self.state = _TrackingState(self._held_changed, state)
        self._estimates: dict[str, PoseEstimate] = {}
        self._tcp_from_held: Pose | None = None  # grasp of the held part, from perception
        self._placed: dict[str, Pose] = {}  # released parts: where the hand left them
        self._seen: set[str] = set()  # parts the last refresh observed
        self.refresh()

    def _held_changed(self, old: str | None, new: str | None) -> None:
        ee = self._backend.ee_pose()
        if old is not None and self._tcp_from_held is not None:
            self._placed[old] = ee @ self._tcp_from_held
        self._tcp_from_held = None
        if new is not None:
            e = self._estimates.get(new)
            if e is not None and e.pose is not None:
                self._tcp_from_held = ee.inverse() @ e.pose
            else:
                log.warning("perception: %s is held but was never estimated; using its grasp site",
                            new)
                from arch_bt.grasp import part_in_tcp

                self._tcp_from_held = part_in_tcp(self._task.geometry(new).sites["grasp"])

    def refresh(self, names: list[str] | None = None) -> None:
        """Capture a new frame and re-estimate ``names`` (default: every movable part)."""
        todo = list(self._task.movable_parts) if names is None else list(names)
        unknown = [n for n in todo if n not in self.estimator.models]
        if unknown:
            raise PartNotPerceived(f"no model for {unknown}; perceivable parts: "
                                   f"{sorted(self.estimator.models)}")
        obs = self.sensor.capture(self._backend)
        for n in todo:
            e = self.estimator.estimate(obs, n)
            if e.pose is not None and not e.poor:
                self._seen.add(n)
            else:
                self._seen.discard(n)
            last = self._estimates.get(n)
            known = n in self._placed or (last is not None and last.pose is not None
                                          and (e.poor or not last.poor))
            if (e.pose is None or e.poor) and known:
                # Not seen this time, or seen too little to trust (the hand over it while
                # grasping, an arm in the view): keep what was known, as a tracker holds its
                # last pose under occlusion. A poor estimate of a part half hidden by the
                # fingers was 40-60 mm off (Beam legs), and replaced a good one.
                log.warning("perception: %s not seen well (%s); keeping its last estimate", n,
                            ", ".join(e.reasons))
                continue
            self._placed.pop(n, None)
            self._estimates[n] = e
            if e.poor:
                log.warning("perception: %s is a poor estimate (%s)", n, ", ".join(e.reasons))

    def seen(self, name: str) -> bool:
        """Whether the last refresh of ``name`` gave a usable (seen, not poor) estimate."""
        return name in self._seen

    def grasped(self, name: str, tcp_from_part: Pose) -> None:
        """Book ``name`` held with the grasp GRASP measured (see the module docstring)."""
        self.state.held = name
        self._tcp_from_held = tcp_from_part

    @property
    def held_pose_uncertainty(self) -> tuple[float, float]:
        return HELD_POSE_UNCERTAINTY

    def estimate(self, name: str) -> PoseEstimate:
        """The latest estimate with its confidence and ``poor`` flag."""
        if name not in self._estimates:
            raise PartNotPerceived(f"no estimate of {name!r}; estimated: {sorted(self._estimates)}")
        return self._estimates[name]

    def part_pose(self, name: str) -> Pose:
        """Estimated pose of a movable part (check :meth:`estimate` for ``poor``), or the task's
        pose of a fixed part. Raises PartNotPerceived for a part never seen."""
        if name in self._task.fixed_parts:
            return self._task.fixed_pose(name)
        if name == self.state.held and self._tcp_from_held is not None:
            return self._backend.ee_pose() @ self._tcp_from_held
        if name in self._placed:
            return self._placed[name]
        e = self.estimate(name)
        if e.pose is None:
            raise PartNotPerceived(f"{name!r} was not seen ({', '.join(e.reasons)})")
        return e.pose

    def score(self) -> dict[str, dict[str, float]]:
        """Errors of every estimate against the simulator's ground truth (evaluation only)."""
        out = {}
        for n, e in self._estimates.items():
            if e.pose is None:
                continue
            truth = self._backend.body_pose(n)
            model = self.estimator.models[n]
            t, r = pose_error(e.pose, truth, model)
            out[n] = {"t_m": t, "r_rad": r, "add_s_m": add_s(e.pose, truth, model),
                      "poor": float(e.poor)}
        return out


__all__ = ["PerceptionWorld"]
