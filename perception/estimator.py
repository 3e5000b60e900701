"""Per-part pose estimation from one observation: masked cloud -> global estimate -> Chamfer
refinement -> symmetry canonicalisation, with a confidence and a ``poor`` flag.

A poor estimate is still returned (it may be the best there is), but flagged with reason codes, so
that a caller can re-observe or refuse to grasp; an estimate is never silently good.

Flow per part: the global stage's best hypotheses are Chamfer-refined and the best by view score
kept; its look-alikes (:func:`perception.symmetry.alternative_maps`: end for end, upside down,
half a symmetry step; never a symmetry of the shape) and the global stage's other classes are
ICP-polished, and the close ones refined as well. A rival within ``ambiguity_margin`` of the
winner's view score is decided by the one-way Chamfer distance; when that is within
``chamfer_margin_m`` too, the view cannot tell them apart and the estimate is flagged
``ambiguous`` (measured: a foot lying on its side with neither end face in view fits itself end
for end to within 0.05 mm RMS; such estimates used to come back 180 deg wrong and unflagged).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from perception.cloud import part_cloud
from perception.errors import PerceptionConfigError
from perception.global_reg import GlobalConfig, Hypothesis, coarse_source, global_estimate, icp_polish
from perception.models import ModelCloud
from perception.refine import RefineConfig, chamfer_refine
from perception.sensor import Observation
from perception.symmetry import alternative_maps, canonicalize, pose_error
from perception.verify import Evidence, ModelIndex, ViewContext, evaluate

log = logging.getLogger(__name__)

# reason codes of a poor estimate (documented in arch_bt.reasons)
NOT_VISIBLE = Reason.NOT_VISIBLE  # empty mask
TOO_FEW_POINTS = Reason.TOO_FEW_POINTS
LOW_FITNESS = Reason.LOW_FITNESS
HIGH_RESIDUAL = Reason.HIGH_RESIDUAL
INCONSISTENT_VIEW = Reason.INCONSISTENT_VIEW  # the posed model contradicts the image
AMBIGUOUS = Reason.AMBIGUOUS  # a clearly different pose explains the view about as well


@dataclass(frozen=True)
class EstimatorConfig:
    voxel_m: float = 0.002
    min_points: int = 40
    min_fitness: float = 0.85
    max_residual_m: float = 0.0025
    max_violation: float = 0.2
    # A distinct runner-up (not a symmetry-equivalent of the winner: another face assignment,
    # the part end for end, upside down) whose score is within `ambiguity_margin` of the
    # winner's leaves the choice to the one-way Chamfer distance; when that differs by less than
    # `chamfer_margin_m` (RMS) as well, the view cannot tell them apart: ambiguous.
    ambiguity_margin: float = 0.15
    chamfer_margin_m: float = 0.00015
    global_cfg: GlobalConfig = field(default_factory=GlobalConfig)
    refine_cfg: RefineConfig = field(default_factory=RefineConfig)
    refine_seeds: int = 2  # best global hypotheses refined (the best refined one is the pick)
    refine_top: int = 3  # distinct hypotheses (modulo symmetry) refined before the final choice
    refine_window: float = 0.15  # ... if their score is within this of the refined best's
    flip_hypotheses: bool = True  # also try the winner's look-alikes (symmetry.alternative_maps)

    def __post_init__(self) -> None:
        if not 0 < self.voxel_m <= 0.01:
            raise PerceptionConfigError(f"voxel_m: {self.voxel_m} is out of range (0, 0.01]")
        if self.min_points < 10:
            raise PerceptionConfigError(f"min_points: {self.min_points} must be >= 10")
        for k in ("min_fitness", "max_violation"):
            if not 0 <= getattr(self, k) <= 1:
                raise PerceptionConfigError(f"{k}: {getattr(self, k)} is out of range [0, 1]")
        if not self.chamfer_margin_m >= 0:
            raise PerceptionConfigError(f"chamfer_margin_m: must be >= 0, got {self.chamfer_margin_m}")
        if not self.max_residual_m > 0:
            raise PerceptionConfigError(f"max_residual_m: must be > 0, got {self.max_residual_m}")
        if self.refine_top < 1 or self.refine_seeds < 1:
            raise PerceptionConfigError(f"refine_top, refine_seeds: must be >= 1, got "
                                        f"{self.refine_top}, {self.refine_seeds}")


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
    reasons: tuple[Reason, ...]  # why poor (empty when good)
    seconds: float
    # separation from the best distinct rival (not a symmetry-equivalent): view-score gap and
    # one-way Chamfer gap (m); inf when there was none
    rival_score_gap: float = math.inf
    rival_chamfer_gap_m: float = math.inf
    #: (m) how far the pose was moved along world z onto the table top after the fit
    #: (:func:`perception.support.onto_table`: > 0 lifted out of it, < 0 lowered onto it)
    support_dz_m: float = 0.0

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
        pool = global_estimate(cloud.points, index, view, cfg.global_cfg)
        # the best global hypotheses are refined even when they are near one another: a one-way
        # Chamfer fit has flat directions (a large face slides in its plane), where the
        # refinement stops depends on its start, and the view score picks the better end point
        refined = sorted((self._refine(cloud, index, view, h) for h in pool[: cfg.refine_seeds]),
                         key=lambda h: -h.evidence.score())
        best = refined[0]
        refined = [best] + [h for h in refined[1:]
                            if not self._equivalent(index.model, h.T_wm, best.T_wm)]
        # rivals: the other classes of the global stage and the refined pose's look-alikes (end
        # for end, upside down, ...: a partial view may fit both); the close ones are refined
        # too, so that the choice is between refined poses
        others = list(pool)
        if cfg.flip_hypotheses:
            others = others + self._look_alikes(cloud.points, index, view, best.T_wm)
        others = self._classes(index.model, [h for h in others if not any(
            self._equivalent(index.model, h.T_wm, r.T_wm) for r in refined)])
        for h in others[: max(0, cfg.refine_top - len(refined))]:
            if best.evidence.score() - h.evidence.score() < cfg.refine_window:
                r = self._refine(cloud, index, view, h)
                if not self._equivalent(index.model, r.T_wm, best.T_wm):
                    refined.append(r)
        refined.sort(key=lambda h: -h.evidence.score())
        rivals = refined[1:] + [h for h in others if not any(
            self._equivalent(index.model, h.T_wm, r.T_wm) for r in refined)]
        winner, ambiguous, gaps = self._decide(refined[0], rivals)
        ev, T = winner.evidence, winner.T_wm
        reasons = []
        if ev.fitness < cfg.min_fitness:
            reasons.append(LOW_FITNESS)
        if ev.residual_m > cfg.max_residual_m:
            reasons.append(HIGH_RESIDUAL)
        if ev.violation > cfg.max_violation:
            reasons.append(INCONSISTENT_VIEW)
        if ambiguous:
            reasons.append(AMBIGUOUS)
        pose = canonicalize(Pose.from_matrix(T), index.model, reference)
        est = PoseEstimate(name, pose, ev.fitness, ev.residual_m, ev.violation, n,
                           bool(reasons), tuple(reasons), time.perf_counter() - t0, *gaps)
        if est.poor:
            log.info("poor estimate of %s: %s (fitness %.2f, residual %.1f mm, violation %.2f)",
                     name, ", ".join(reasons), ev.fitness, ev.residual_m * 1e3, ev.violation)
        return est

    def _classes(self, model: ModelCloud, hyps: list[Hypothesis]) -> list[Hypothesis]:
        """The best hypothesis of each class modulo the part's symmetry, best first."""
        out: list[Hypothesis] = []
        for h in sorted(hyps, key=lambda h: -h.evidence.score()):
            if not any(self._equivalent(model, h.T_wm, c.T_wm) for c in out):
                out.append(h)
        return out

    def _refine(self, cloud, index: ModelIndex, view: ViewContext, h: Hypothesis) -> Hypothesis:
        r = chamfer_refine(cloud.points, index.model, h.T_wm, cloud.camera_position,
                           self.config.refine_cfg)
        return Hypothesis(r.T_wm, evaluate(cloud.points, index, r.T_wm, view))

    def _look_alikes(self, points: np.ndarray, index: ModelIndex, view: ViewContext,
                     T_wm: np.ndarray) -> list[Hypothesis]:
        """The pose ``T_wm`` turned by each look-alike map of the part (end for end, upside
        down, half a symmetry step; those the shape's symmetry explains are left out), each
        ICP-polished: a partial view often fits both a pose and its flip, and the grid may
        converge to the wrong one; these make sure both are refined and compared."""
        gcfg = self.config.global_cfg
        src = coarse_source(points, gcfg)
        out = []
        for A in alternative_maps(index.model):
            _, T = icp_polish(src, index, T_wm @ A, gcfg)
            out.append(Hypothesis(T, evaluate(points, index, T, view)))
        return out

    def _decide(self, best: Hypothesis, rivals: list[Hypothesis]
                ) -> tuple[Hypothesis, bool, tuple[float, float]]:
        """(winner, ambiguous, (score gap, Chamfer gap m) to the nearest rival). ``best`` has the
        best view score; a rival whose score is within the ambiguity margin is compared by the
        one-way Chamfer distance instead, and when that is within the Chamfer margin too,
        nothing in the view separates the two: ambiguous."""
        cfg = self.config
        if not rivals:
            return best, False, (math.inf, math.inf)
        top = max(rivals, key=lambda h: h.evidence.score())
        gap = best.evidence.score() - top.evidence.score()
        close = [r for r in rivals
                 if best.evidence.score() - r.evidence.score() < cfg.ambiguity_margin]
        if not close:
            return best, False, (gap, abs(top.evidence.chamfer_m - best.evidence.chamfer_m))
        cands = sorted([best] + close, key=lambda h: h.evidence.chamfer_m)
        winner, second = cands[0], cands[1]
        dc = second.evidence.chamfer_m - winner.evidence.chamfer_m
        return winner, dc < cfg.chamfer_margin_m, (gap, dc)

    @staticmethod
    def _equivalent(model: ModelCloud, A: np.ndarray, B: np.ndarray, tol_m: float = 0.008,
                    tol_rad: float = math.radians(10)) -> bool:
        """Two poses are the same up to the part's symmetry (the symmetry-aware pose distance;
        not ADD-S, which calls a box with a socket and the same box end for end "the same"
        because their surfaces nearly coincide). The translation tolerance is generous: a
        one-way Chamfer fit lets a large flat face slide in its plane by the mask's erosion
        (measured: two fits of an upright foot 4.5 mm apart, both within 3 mm of the truth);
        that is accuracy, not a discrete look-alike, and must not count as ambiguity."""
        t, r = pose_error(Pose.from_matrix(A), Pose.from_matrix(B), model)
        return t < tol_m and r < tol_rad


__all__ = ["PoseEstimator", "PoseEstimate", "EstimatorConfig", "NOT_VISIBLE", "TOO_FEW_POINTS",
           "LOW_FITNESS", "HIGH_RESIDUAL", "INCONSISTENT_VIEW", "AMBIGUOUS"]
