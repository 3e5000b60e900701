"""Per-part pose estimation from one observation: masked cloud -> global estimate -> Chamfer
refinement -> symmetry canonicalisation, with a confidence and a ``poor`` flag.

A poor estimate is still returned (it may be the best there is), but flagged with reason codes, so
that a caller can re-observe or refuse to grasp; an estimate is never silently good.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from arch_bt.geometry import Pose
from perception.cloud import part_cloud
from perception.errors import PerceptionConfigError
from perception.global_reg import GlobalConfig, global_estimate
from perception.models import ModelCloud
from perception.refine import RefineConfig, chamfer_refine
from perception.sensor import Observation
from perception.symmetry import canonicalize
from perception.verify import Evidence, ModelIndex, ViewContext, evaluate

log = logging.getLogger(__name__)

# reason codes of a poor estimate
NOT_VISIBLE = "not_visible"  # empty mask
TOO_FEW_POINTS = "too_few_points"
LOW_FITNESS = "low_fitness"
HIGH_RESIDUAL = "high_residual"
INCONSISTENT_VIEW = "inconsistent_view"  # the posed model contradicts the image
AMBIGUOUS = "ambiguous"  # a clearly different pose explains the view about as well


@dataclass(frozen=True)
class EstimatorConfig:
    voxel_m: float = 0.002
    min_points: int = 40
    min_fitness: float = 0.85
    max_residual_m: float = 0.0025
    max_violation: float = 0.12
    ambiguity_margin: float = 0.02  # score gap to a distinct runner-up below which it's ambiguous
    global_cfg: GlobalConfig = field(default_factory=GlobalConfig)
    refine_cfg: RefineConfig = field(default_factory=RefineConfig)
    refine_top: int = 2  # hypotheses refined before the final choice

    def __post_init__(self) -> None:
        if not 0 < self.voxel_m <= 0.01:
            raise PerceptionConfigError(f"voxel_m: {self.voxel_m} is out of range (0, 0.01]")
        if self.min_points < 10:
            raise PerceptionConfigError(f"min_points: {self.min_points} must be >= 10")
        for k in ("min_fitness", "max_violation"):
            if not 0 <= getattr(self, k) <= 1:
                raise PerceptionConfigError(f"{k}: {getattr(self, k)} is out of range [0, 1]")
        if not self.max_residual_m > 0:
            raise PerceptionConfigError(f"max_residual_m: must be > 0, got {self.max_residual_m}")
        if self.refine_top < 1:
            raise PerceptionConfigError(f"refine_top: must be >= 1, got {self.refine_top}")


@dataclass(frozen=True)
class PoseEstimate:
    """One part's estimated pose (part frame in world) and how much to trust it."""

    name: str
    pose: Pose | None  # None only when there was nothing to estimate from
    fitness: float  # fraction of observed points on the posed model
    residual_m: float  # RMS of those points' distances
    violation: float  # fraction of the posed model the image contradicts
    n_points: int  # observed points used
    poor: bool
    reasons: tuple[str, ...]  # why poor (empty when good)
    seconds: float

    @property
    def confidence(self) -> float:
        """A single number in [0, 1]: fitness discounted by the contradicted fraction."""
        return float(max(0.0, min(1.0, self.fitness * (1.0 - self.violation))))


class PoseEstimator:
    """Estimates parts from their model clouds; build once, call per observation."""

    def __init__(self, models: dict[str, ModelCloud], config: EstimatorConfig | None = None):
        if not models:
            raise PerceptionConfigError("PoseEstimator needs at least one model")
        self.config = config if config is not None else EstimatorConfig()
        self.models = dict(models)
        self._index = {n: ModelIndex(m) for n, m in self.models.items()}

    def estimate(self, obs: Observation, name: str, reference: Pose | None = None) -> PoseEstimate:
        """Estimate part ``name`` from ``obs``; symmetric parts are reported nearest
        ``reference`` (default: the part axes aligned with the world's)."""
        if name not in self.models:
            raise PerceptionConfigError(f"no model for part {name!r}; known: {sorted(self.models)}")
        t0 = time.perf_counter()
        cfg = self.config
        cloud = part_cloud(obs, name, cfg.voxel_m)
        n = len(cloud)

        def poor(reasons, pose=None, ev: Evidence | None = None) -> PoseEstimate:
            return PoseEstimate(name, pose, ev.fitness if ev else 0.0,
                                ev.residual_m if ev else float("inf"), ev.violation if ev else 1.0,
                                n, True, tuple(reasons), time.perf_counter() - t0)

        if cloud.raw_count == 0:
            return poor([NOT_VISIBLE])
        if n < cfg.min_points:
            return poor([TOO_FEW_POINTS])
        index = self._index[name]
        view = ViewContext.build(obs.depth, obs.masks[name], obs.intrinsics, obs.world_from_camera)
        hyps = global_estimate(cloud.points, index, view, cfg.global_cfg)
        refined = []
        for h in hyps[: cfg.refine_top]:
            r = chamfer_refine(cloud.points, index.model, h.T_wm, cloud.camera_position,
                               cfg.refine_cfg)
            refined.append((evaluate(cloud.points, index, r.T_wm, view), r.T_wm))
        refined.sort(key=lambda e: -e[0].score())
        ev, T = refined[0]
        reasons = []
        if ev.fitness < cfg.min_fitness:
            reasons.append(LOW_FITNESS)
        if ev.residual_m > cfg.max_residual_m:
            reasons.append(HIGH_RESIDUAL)
        if ev.violation > cfg.max_violation:
            reasons.append(INCONSISTENT_VIEW)
        runner = [e for e in refined[1:] + [(h.evidence, h.T_wm) for h in hyps[cfg.refine_top:]]
                  if not self._equivalent(index.model, e[1], T)]
        if runner and ev.score() - max(e[0].score() for e in runner) < cfg.ambiguity_margin:
            reasons.append(AMBIGUOUS)
        pose = canonicalize(Pose.from_matrix(T), index.model, reference)
        est = PoseEstimate(name, pose, ev.fitness, ev.residual_m, ev.violation, n,
                           bool(reasons), tuple(reasons), time.perf_counter() - t0)
        if est.poor:
            log.info("poor estimate of %s: %s (fitness %.2f, residual %.1f mm, violation %.2f)",
                     name, ", ".join(reasons), ev.fitness, ev.residual_m * 1e3, ev.violation)
        return est

    @staticmethod
    def _equivalent(model: ModelCloud, A: np.ndarray, B: np.ndarray, tol_m: float = 0.004) -> bool:
        """Two poses put the model's surface in (nearly) the same place (symmetry-aware)."""
        from perception.symmetry import add_s

        return add_s(Pose.from_matrix(A), Pose.from_matrix(B), model, max_points=300) < tol_m


__all__ = ["PoseEstimator", "PoseEstimate", "EstimatorConfig", "NOT_VISIBLE", "TOO_FEW_POINTS",
           "LOW_FITNESS", "HIGH_RESIDUAL", "INCONSISTENT_VIEW", "AMBIGUOUS"]
