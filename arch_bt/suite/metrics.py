"""The paper's metrics, computed from per-trial records.

* **SR** — fraction of trials whose task completed.
* **SPL** — success weighted by path length in primitives:
  ``SPL = (1/N) * sum_i S_i * l_i / max(p_i, l_i)``, where ``l_i`` is the shortest path (number of
  primitives) for trial i's initial state and ``p_i`` the number of primitives it executed on
  parts (the task's shortest paths count those; moving home at the end is not part of a path).
* **% Grasped** / **% Inserted** — single-stage success rates: successful GRASP (INSERT) attempts
  over all GRASP (INSERT) attempts, optionally restricted to one part.

Records are plain frozen dataclasses so metrics can be unit-tested on hand-built trials.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field


#: keys of records and traces that hold measurements of the machine (wall and CPU times),
#: never what a trial decided: two runs of a trial agree on everything else
MEASURED_KEYS = frozenset({"wall_s", "planning_s", "simplify_s", "started", "cpu_s",
                           "step_cpu_s"})

@dataclass(frozen=True)
class Attempt:
    """One primitive execution."""

    primitive: str  # GRASP, INSERT, ...
    part: str | None
    ok: bool
    reason: str = ""  # failure reason code ("" on success)


@dataclass(frozen=True)
class TrialRecord:
    trial: int
    seed: int
    success: bool
    shortest_path: int  # l_i, primitives
    attempts: tuple[Attempt, ...] = ()
    failure_reasons: tuple[str, ...] = ()
    wall_s: float = 0.0
    sim_s: float = 0.0
    error: str | None = None  # a crash: the traceback; such a trial counts as a failure
    trace: str | None = None  # its trace file, relative to the suite's output folder
    extra: dict = field(default_factory=dict)
    fingerprint: str | None = None  # of the suite, files and code that made it (resume checks)

    @property
    def path_length(self) -> int:
        """p_i: primitives executed on parts."""
        return sum(a.part is not None for a in self.attempts)


def success_rate(trials: Sequence[TrialRecord]) -> float:
    if not trials:
        raise ValueError("no trials")
    return sum(t.success for t in trials) / len(trials)


def spl(trials: Sequence[TrialRecord]) -> float:
    if not trials:
        raise ValueError("no trials")
    total = 0.0
    for t in trials:
        if t.success:
            if t.shortest_path <= 0:
                raise ValueError(f"trial {t.trial}: shortest path must be positive")
            total += t.shortest_path / max(t.path_length, t.shortest_path)
    return total / len(trials)


def stage_rate(trials: Iterable[TrialRecord], primitive: str,
               part: str | None = None) -> tuple[float | None, int]:
    """(success rate, number of attempts) of one primitive; rate is None with no attempts."""
    ok = n = 0
    for t in trials:
        for a in t.attempts:
            if a.primitive == primitive and (part is None or a.part == part):
                n += 1
                ok += a.ok
    return (ok / n if n else None), n


def grasp_rate(trials: Iterable[TrialRecord], part: str | None = None):
    return stage_rate(trials, "GRASP", part)


def insert_rate(trials: Iterable[TrialRecord], part: str | None = None):
    return stage_rate(trials, "INSERT", part)


def failure_counts(trials: Iterable[TrialRecord]) -> dict[str, int]:
    """How often each failure reason occurred (primitive failures and episode failures)."""
    out: dict[str, int] = {}
    for t in trials:
        for a in t.attempts:
            if not a.ok and a.reason:
                key = f"{a.primitive}:{a.reason}"
                out[key] = out.get(key, 0) + 1
        if t.error is not None:
            out["episode:error"] = out.get("episode:error", 0) + 1
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


@dataclass(frozen=True)
class Summary:
    trials: int
    sr: float
    spl: float
    grasped: float | None
    grasp_attempts: int
    inserted: float | None
    insert_attempts: int
    errors: int
    mean_wall_s: float
    mean_sim_s: float

    @property
    def real_time_factor(self) -> float:
        return self.mean_sim_s / self.mean_wall_s if self.mean_wall_s > 0 else float("nan")


def summarize(trials: Sequence[TrialRecord]) -> Summary:
    g, gn = grasp_rate(trials)
    i, n_i = insert_rate(trials)
    n = len(trials)
    return Summary(n, success_rate(trials), spl(trials), g, gn, i, n_i,
                   sum(t.error is not None for t in trials),
                   sum(t.wall_s for t in trials) / n, sum(t.sim_s for t in trials) / n)
