"""A WorldModel whose part poses come from perception (arch_bt/world.py's protocol).

Poses are estimated from one camera frame at construction and again on request:
``refresh(names)`` after a failed grasp or when a part has moved (re-estimation relaxes the
paper's fixed-base assumption). Fixed parts (the board, a base, the fixture) are where the task
file puts them (the paper's assumption 2). Ground truth is read only by :meth:`score`.
"""

from __future__ import annotations

import logging

from arch_bt.geometry import Pose
from arch_bt.world import AssemblyState
from perception.errors import PartNotPerceived
from perception.estimator import PoseEstimate, PoseEstimator
from perception.models import model_from_geometry
from perception.sensor import Sensor
from perception.symmetry import add_s, pose_error

log = logging.getLogger(__name__)


class PerceptionWorld:
    source = "perception"

    def __init__(self, backend, task, sensor: Sensor | None = None,
                 estimator: PoseEstimator | None = None, state: AssemblyState | None = None):
        self._backend = backend
        self._task = task
        self.sensor = sensor if sensor is not None else Sensor()
        self.estimator = estimator if estimator is not None else PoseEstimator(
            {n: model_from_geometry(task.geometry(n)) for n in task.movable_parts})
        self.state = state if state is not None else AssemblyState()
        self._estimates: dict[str, PoseEstimate] = {}
        self.refresh()

    def refresh(self, names: list[str] | None = None) -> None:
        """Capture a new frame and re-estimate ``names`` (default: every movable part)."""
        todo = list(self._task.movable_parts) if names is None else list(names)
        unknown = [n for n in todo if n not in self.estimator.models]
        if unknown:
            raise PartNotPerceived(f"no model for {unknown}; perceivable parts: "
                                   f"{sorted(self.estimator.models)}")
        obs = self.sensor.capture(self._backend)
        for n in todo:
            self._estimates[n] = self.estimator.estimate(obs, n)
            e = self._estimates[n]
            if e.poor:
                log.warning("perception: %s is a poor estimate (%s)", n, ", ".join(e.reasons))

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
