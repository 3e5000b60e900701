"""Joint-space motion planning with OMPL, validity checked by a caller-supplied function.

* **RRTConnect** by default (a fresh planner per query).
* **PRM**, multi-query: one roadmap per :class:`JointPlanner` (that is, per workcell), grown on
  its first query and extended by every later one. OMPL's PRM checks an edge only when it adds it,
  and parts move between queries, so every PRM answer is re-checked densely against the current
  world; when a stale edge fails, the query falls back to RRTConnect for the rest of its budget
  (``PlanResult.fallback``). This is the nearest the OMPL 2.0.1 wheel comes to the paper's
  lazyPRM (LazyPRM is not exposed to Python).
* **Bounded, sliced solving.** ``solve()`` holds the GIL, so a query never runs in one call: a
  :class:`PlanningJob` advances by a slice of planner work per :meth:`PlanningJob.step` and the
  caller (a skill generator, i.e. the behaviour tree's tick) yields between slices. RRTConnect and
  PRM keep their trees/roadmap between ``solve()`` calls, so slicing loses no work. Each query has a
  total budget; running out is ``no_plan``.
* **Budgets count work, not wall time.** A slice and a query are bounded by the number of
  state-validity checks (``slice_checks``, ``check_budget``; ~80 us each here, so the default
  12,000 is about a second), and each RRTConnect query re-seeds OMPL's random seed generator from
  the planner's ``seed`` and its query count. The same scene and seed therefore give the same path
  on a loaded machine and on an idle one, in one process or in many: a wall-clock budget made suite
  results depend on the number of workers. (PRM is the exception: OMPL grows its roadmap for a
  time and checks for solutions in a second thread, so PRM answers are not reproducible.)
* After a solution: shortcut simplification bounded by a number of segment tests
  (:func:`shortcut`, batched checks; OMPL's simplifier ignores its time budget on the first pass),
  then densification to at most ``densify_step`` rad per joint between waypoints (the TOPP-RA
  spline through sparse waypoints would otherwise leave the checked polyline), then a dense
  re-check at ``check_step`` rad.

Gotchas of the OMPL wheel met here: a PRM needs its ProblemDefinition *before* ``setup()`` (it
segfaults in ``growRoadmap`` otherwise); states are read with ``s[0:dof]`` (no bounds check);
``bool(status)`` is true for approximate solutions, so ``hasExactSolution()`` is used.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from arch_bt.errors import ArchError
from arch_bt.reasons import Reason

log = logging.getLogger(__name__)
ou.setLogLevel(ou.LOG_ERROR)

ALGORITHMS = ("rrtconnect", "prm")
NOMINAL_CHECK_S = 80e-6  # measured cost of one validity check (FK + FCL), for timed PRM slices


class PlanningError(ArchError):
    """Bad planner input (unknown algorithm, wrong dimensions)."""


class PlanStatus(enum.Enum):
    RUNNING = "running"
    SOLVED = "solved"
    FAILED = "failed"


@dataclass(frozen=True)
class PlannerConfig:
    algorithm: str = "rrtconnect"
    check_budget: int = 12_000  # validity checks per query (slices summed), simplification excluded
    slice_checks: int = 50  # validity checks per PlanningJob.step (one control tick, ~4 ms)
    edge_resolution: float = 0.02  # rad: OMPL's motion-validity step along edges
    simplify_segments: int = 40  # straight-segment tests of the shortcut pass
    densify_step: float = 0.05  # rad: max joint change between output waypoints (spline deviation ~0.005 rad)
    check_step: float = 0.01  # rad: dense re-check of the final path (and of a straight line)
    prm_roadmap_s: float = 0.5  # roadmap growth on the first PRM query (not counted per query)
    range: float = 0.0  # RRTConnect extension length (rad); 0 = OMPL default (20% of extent)

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise PlanningError(f"unknown planner {self.algorithm!r}; expected one of {ALGORITHMS}")
        for name in ("check_budget", "slice_checks", "simplify_segments", "edge_resolution",
                     "densify_step", "check_step", "prm_roadmap_s"):
            if not getattr(self, name) > 0:
                raise PlanningError(f"PlannerConfig.{name} must be positive")


@dataclass(frozen=True)
class PlanResult:
    status: PlanStatus
    path: np.ndarray | None  # (N, dof) densified joint waypoints, start first; None on failure
    reason: Reason | Literal[""]  # "" when solved; NO_PLAN | COLLISION (start or goal invalid)
    message: str
    algorithm: str
    planning_s: float  # wall time inside solve() (all slices): measured, never a budget
    simplify_s: float  # wall time of simplification + densification + re-check
    slices: int
    fallback: bool = False  # PRM answer failed the re-check and RRTConnect finished the query
    checks: int = 0  # validity checks spent by the planner (the budgeted quantity)
    waypoints: np.ndarray | None = None  # (M, dof) simplified corners of the path, before densifying

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.SOLVED

    @property
    def total_s(self) -> float:
        return self.planning_s + self.simplify_s


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Insert points so that no joint moves more than ``step`` between consecutive rows."""
    path = np.asarray(path, float)
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.array(out)


def shortcut(W: np.ndarray, segment_free, step: float, max_segments: int,
             rng: np.random.Generator) -> np.ndarray:
    """Bounded path shortening: greedy vertex reduction (from each kept vertex, jump to the
    farthest one reachable in a straight line), then random shortcuts between points on the
    path, ``max_segments`` straight-segment tests in all. ``segment_free(Q)`` checks a batch of
    states. OMPL's own ``PathSimplifier.simplify(path, t)`` finishes a full first pass whatever
    ``t`` is (0.4 s measured here with a Python checker), hence this. A count, not a time, bounds
    it, so the result does not depend on the machine's load."""
    tests = 0

    def free(a: np.ndarray, b: np.ndarray) -> bool:
        nonlocal tests
        tests += 1
        return segment_free(densify(np.array([a, b]), step))

    out = [W[0]]
    i = 0
    while i < len(W) - 1:
        j = len(W) - 1
        while j > i + 1 and not free(W[i], W[j]):
            j -= 1
            if tests >= max_segments:
                j = i + 1
        out.append(W[j])
        i = j
    W = np.array(out)
    while len(W) > 2 and tests < max_segments:
        i, j = sorted(rng.choice(len(W), 2, replace=False))
        tests += 1  # a draw that cannot shorten still counts: the loop always ends
        if j - i < 2:
            continue
        if free(W[i], W[j]):
            W = np.concatenate([W[:i + 1], W[j:]])
    return W


class JointPlanner:
    """Plans between joint configurations; ``is_valid(q)`` is the state validity test."""

    def __init__(self, lower: Sequence[float], upper: Sequence[float],
                 is_valid: Callable[[np.ndarray], bool], config: PlannerConfig | None = None,
                 first_invalid: Callable[[np.ndarray], int] | None = None, seed: int = 0):
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        self.dof = len(self.lower)
        self.config = config or PlannerConfig()
        self.is_valid = is_valid
        #: batch check of many states (index of the first invalid one, -1 if none); optional
        self.first_invalid = first_invalid or (
            lambda Q: next((i for i, q in enumerate(Q) if not is_valid(q)), -1))
        space = ob.RealVectorStateSpace(self.dof)
        bounds = ob.RealVectorBounds(self.dof)
        for i in range(self.dof):
            bounds.setLow(i, float(self.lower[i]))
            bounds.setHigh(i, float(self.upper[i]))
        space.setBounds(bounds)
        self._space, self._bounds = space, bounds
        si = ob.SpaceInformation(space)
        dof = self.dof
        self.checks = 0  # validity checks made through OMPL (the budgeted work)
        self.seed = int(seed)
        self.queries = 0

        def checker(s) -> bool:
            self.checks += 1
            return bool(is_valid(np.array(s[0:dof])))

        si.setStateValidityChecker(checker)
        si.setStateValidityCheckingResolution(self.config.edge_resolution / space.getMaximumExtent())
        si.setup()
        self._si = si
        self._prm = None
        self._prm_pdefs: list = []  # keep every ProblemDefinition the PRM saw alive

    # ------------------------------------------------------------------ helpers
    def _state(self, q: np.ndarray):
        s = self._si.allocState()
        s[0:self.dof] = [float(v) for v in q]
        return s

    def path_is_valid(self, path: np.ndarray, step: float | None = None) -> bool:
        """Dense re-check: every state at most ``step`` rad (per joint) apart is valid."""
        dense = densify(path, step or self.config.check_step)
        return self.first_invalid(dense) < 0

    def _pdef(self, q_start: np.ndarray, goals: Sequence[np.ndarray]):
        pdef = ob.ProblemDefinition(self._si)
        pdef.addStartState(self._state(q_start))
        if len(goals) == 1:
            pdef.setGoalState(self._state(goals[0]))
        else:
            g = ob.GoalStates(self._si)
            for q in goals:
                g.addState(self._state(q))
            pdef.setGoal(g)
        return pdef

    def _prm_planner(self, pdef):
        if self._prm is None:
            prm = og.PRM(self._si)
            prm.setProblemDefinition(pdef)  # before setup(): see module docstring
            prm.setup()
            t0 = time.perf_counter()
            prm.growRoadmap(self.config.prm_roadmap_s)
            log.info("PRM roadmap: %d milestones in %.2f s", prm.milestoneCount(),
                     time.perf_counter() - t0)
            self._prm = prm
        else:
            self._prm.clearQuery()
            self._prm.setProblemDefinition(pdef)
        self._prm_pdefs.append(pdef)
        return self._prm

    def warm_up(self, q_start: np.ndarray, q_goal: np.ndarray) -> None:
        """Build the PRM roadmap now (scene set-up) instead of on the first PRM query."""
        if self._prm is None:
            self._prm_planner(self._pdef(q_start, [q_goal]))

    @property
    def roadmap_size(self) -> int:
        return 0 if self._prm is None else int(self._prm.milestoneCount())

    # ------------------------------------------------------------------ queries
    def reseed(self, seed: int) -> None:
        """Restart the query count from ``seed`` (a new episode in the same scene)."""
        self.seed, self.queries = int(seed), 0

    def start(self, q_start: np.ndarray, goals: Sequence[np.ndarray], algorithm: str | None = None,
              budget_checks: int | None = None) -> "PlanningJob":
        algorithm = algorithm or self.config.algorithm
        if algorithm not in ALGORITHMS:
            raise PlanningError(f"unknown planner {algorithm!r}; expected one of {ALGORITHMS}")
        q_start = np.asarray(q_start, float)
        goals = [np.asarray(g, float) for g in goals]
        for q in (q_start, *goals):
            if q.shape != (self.dof,):
                raise PlanningError(f"configurations must have shape ({self.dof},), got {q.shape}")
        if not goals:
            raise PlanningError("at least one goal configuration is needed")
        if budget_checks is not None and budget_checks < 1:
            raise PlanningError(f"budget_checks must be >= 1, got {budget_checks}")
        self.queries += 1
        return PlanningJob(self, q_start, goals, algorithm,
                           self.config.check_budget if budget_checks is None else int(budget_checks),
                           seed=(self.seed * 1_000_003 + self.queries) % (2**31 - 1) + 1)

    def plan(self, q_start: np.ndarray, goals: Sequence[np.ndarray], algorithm: str | None = None,
             budget_checks: int | None = None) -> PlanResult:
        """Blocking query (scripts, benchmarks): runs the job's slices back to back."""
        job = self.start(q_start, goals, algorithm, budget_checks)
        while job.step() is PlanStatus.RUNNING:
            pass
        return job.result


class PlanningJob:
    """One query, advanced slice by slice; read :attr:`result` once ``step()`` is not RUNNING."""

    def __init__(self, planner: JointPlanner, q_start: np.ndarray, goals: list[np.ndarray],
                 algorithm: str, budget_checks: int, seed: int = 1):
        self._p = planner
        self.q_start = q_start
        self.goals = goals
        self.algorithm = algorithm
        self.budget_checks = budget_checks
        self.seed = seed
        self.checks = 0  # validity checks spent inside solve()
        self.planning_s = 0.0
        self.slices = 0
        self.fallback = False
        self.result: PlanResult | None = None
        self._pdef = None
        self._planner = None
        self._started = False

    @property
    def status(self) -> PlanStatus:
        return PlanStatus.RUNNING if self.result is None else self.result.status

    def _finish(self, status: PlanStatus, path, reason: Reason | Literal[""], message: str,
                simplify_s: float = 0.0,
                waypoints: np.ndarray | None = None):
        if waypoints is None and path is not None:
            waypoints = np.array([path[0], path[-1]])
        self.result = PlanResult(status, path, reason, message, self.algorithm, self.planning_s,
                                 simplify_s, self.slices, self.fallback, self.checks, waypoints)
        return status

    def _begin(self, algorithm: str) -> None:
        p = self._p
        self._pdef = p._pdef(self.q_start, self.goals)
        self._planner_kind = algorithm
        if algorithm == "prm":
            self._planner = p._prm_planner(self._pdef)
        else:
            # every RNG OMPL creates from here on (the planner's, its sampler's) is seeded
            # from this query's seed: the same query gives the same path
            ou.setLogLevel(ou.LOG_NONE)  # "changing the seed now..." is what we mean to do
            ou.RNG.setSeed(self.seed)
            ou.setLogLevel(ou.LOG_ERROR)
            pl = og.RRTConnect(p._si)
            if p.config.range > 0:
                pl.setRange(p.config.range)
            pl.setProblemDefinition(self._pdef)
            pl.setup()
            self._planner = pl

    def step(self) -> PlanStatus:
        """Spend at most one slice of planner time; returns the job's status afterwards."""
        if self.result is not None:
            return self.result.status
        p = self._p
        if not self._started:
            self._started = True
            t0 = time.perf_counter()
            try:
                status = self._initial_checks()
            finally:
                self.planning_s += time.perf_counter() - t0
            if status is not None:
                self.result = dataclasses.replace(self.result, planning_s=self.planning_s)
                return status
        return self._solve_slice()

    def _initial_checks(self) -> PlanStatus | None:
        """Start and goal validity, then the straight joint-space line (often free)."""
        p = self._p
        if not p.is_valid(self.q_start):
            return self._finish(PlanStatus.FAILED, None, Reason.COLLISION, "start configuration is in collision")
        self.goals = [g for g in self.goals if p.is_valid(g)]
        if not self.goals:
            return self._finish(PlanStatus.FAILED, None, Reason.COLLISION, "every goal configuration is in collision")
        if p.path_is_valid(np.array([self.q_start, self.goals[0]])):  # straight line is free
            return self._finish(PlanStatus.SOLVED, densify(np.array([self.q_start, self.goals[0]]),
                                                           p.config.densify_step), "",
                                "straight line in joint space")
        self._begin(self.algorithm)
        return None

    def _solve_slice(self) -> PlanStatus:
        p = self._p
        remaining = self.budget_checks - self.checks
        if remaining <= 0:
            return self._finish(PlanStatus.FAILED, None, Reason.NO_PLAN,
                                f"no path within {self.budget_checks} validity checks "
                                f"({self.planning_s:.3f} s) of planning ({self.algorithm})")
        quota = min(p.config.slice_checks, remaining)
        if self._planner_kind == "prm":
            # OMPL's PRM evaluates the termination condition in a second thread while solve()
            # holds the GIL: a Python condition deadlocks, so PRM slices are timed (nominal cost
            # of a check) and PRM is not reproducible (module docstring)
            ptc = quota * NOMINAL_CHECK_S
        else:
            limit = p.checks + quota
            ptc = ob.PlannerTerminationCondition(lambda: p.checks >= limit)
        before = p.checks
        t0 = time.perf_counter()
        self._planner.solve(ptc)
        self.planning_s += time.perf_counter() - t0
        self.checks += max(1, p.checks - before)  # a slice always spends something
        self.slices += 1
        if not self._pdef.hasExactSolution():
            return PlanStatus.RUNNING
        return self._postprocess()

    def _postprocess(self) -> PlanStatus:
        p = self._p
        t0 = time.perf_counter()
        path = self._pdef.getSolutionPath()
        W = np.array([s[0:p.dof] for s in path.getStates()])
        W = shortcut(W, lambda Q: p.first_invalid(Q) < 0, p.config.edge_resolution,
                     p.config.simplify_segments, np.random.default_rng(self.seed))
        Q = densify(W, p.config.densify_step)
        ok = p.path_is_valid(Q)
        simplify_s = time.perf_counter() - t0
        if ok:
            return self._finish(PlanStatus.SOLVED, Q, "", f"{len(W)} corners, {len(Q)} waypoints",
                                simplify_s, W)
        if self.algorithm == "prm" and not self.fallback:
            log.info("PRM path failed the dense re-check (stale roadmap edge); RRTConnect takes over")
            self.fallback = True
            self.planning_s += simplify_s
            self._begin("rrtconnect")
            return PlanStatus.RUNNING
        return self._finish(PlanStatus.FAILED, None, Reason.NO_PLAN,
                            "the path failed the dense collision re-check", simplify_s)


__all__ = ["JointPlanner", "PlanningJob", "PlannerConfig", "PlanResult", "PlanStatus",
           "PlanningError", "densify", "ALGORITHMS"]
