"""Run a suite's trials in parallel processes (or on a Ray cluster) and collect their records.

Every trial is independent: it builds its own scene in its own physics client from
``suite.trial_seed(i)``, so the same suite, seed and code give the same records whatever the
number of workers or the executor. Each finished trial is written at once to
``OUT/trials/trial_NNNN.json`` (``--resume`` skips those), its trace to ``OUT/traces/``. A trial
that raises is recorded as an error with its traceback and the suite goes on.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import json
import logging
import multiprocessing as mp
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from arch_bt.suite.metrics import Attempt, TrialRecord
from arch_bt.suite.spec import SuiteSpec

log = logging.getLogger(__name__)

#: (suite, trial index, output folder) -> record; must be a picklable module-level function
TrialFn = Callable[[SuiteSpec, int, Path], TrialRecord]


def machine_info() -> dict[str, Any]:
    """What the numbers were measured on (goes into every report and benchmark)."""
    import os
    import platform

    return {"platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}


def record_to_json(r: TrialRecord) -> dict[str, Any]:
    d = dataclasses.asdict(r)
    d["attempts"] = [dataclasses.asdict(a) for a in r.attempts]
    return d


def record_from_json(d: dict[str, Any]) -> TrialRecord:
    d = dict(d)
    d["attempts"] = tuple(Attempt(**a) for a in d.get("attempts", ()))
    d["failure_reasons"] = tuple(d.get("failure_reasons", ()))
    return TrialRecord(**d)


def trial_path(out: Path, i: int) -> Path:
    return out / "trials" / f"trial_{i:04d}.json"


def _file_sha(path: Any) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except (OSError, TypeError):
        return None


def suite_fingerprint(suite: SuiteSpec) -> dict[str, Any]:
    """What a trial's record depends on: the suite's settings (all but how many trials), the
    contents of its task, tree and checkpoint files, and the code version. ``fingerprint`` is
    its hash; ``--resume`` keeps only records that carry the same one."""
    settings = dataclasses.asdict(suite)
    for k in ("trials", "file", "description"):
        settings.pop(k, None)
    files = {"task": _file_sha(suite.task), "tree": _file_sha(suite.tree)}
    for k, v in sorted(suite.policy.options.items()):
        if isinstance(v, str) and Path(v).is_file():
            files[f"policy.{k}"] = _file_sha(v)
    from arch_bt.engine.trace import code_version

    parts = {"settings": settings, "files": files, "code": code_version()}
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return {"fingerprint": hashlib.sha256(blob).hexdigest()[:16], **parts}


def _relative_trace(rec: TrialRecord, out: Path) -> TrialRecord:
    """The record with its trace path relative to ``out`` (a copied run folder stays whole)."""
    if not rec.trace:
        return rec
    try:
        rel = Path(rec.trace).resolve().relative_to(out.resolve())
    except ValueError:
        return rec
    return dataclasses.replace(rec, trace=str(rel))


def resolve_trace(rec: TrialRecord, out: Path | None) -> Path | None:
    """A record's trace file: relative paths are under the suite's output folder ``out``."""
    if not rec.trace:
        return None
    p = Path(rec.trace)
    return p if p.is_absolute() or out is None else Path(out) / p


def _guarded(fn: TrialFn, suite: SuiteSpec, i: int, out: Path,
             fingerprint: str | None = None) -> TrialRecord:
    """Run one trial; any exception becomes an error record (the suite goes on)."""
    t0 = time.perf_counter()
    try:
        rec = fn(suite, i, out)
    except Exception:  # noqa: BLE001 - recorded with its traceback, by design
        rec = TrialRecord(trial=i, seed=suite.trial_seed(i), success=False, shortest_path=1,
                          error=traceback.format_exc(), wall_s=time.perf_counter() - t0)
    rec = dataclasses.replace(_relative_trace(rec, out), fingerprint=fingerprint)
    path = trial_path(out, i)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record_to_json(rec), indent=1))
    tmp.replace(path)  # atomic: a killed run never leaves a half-written record
    return rec


def _progress(total: int, initial: int):
    from tqdm import tqdm

    # disable=None: the bar shows on a terminal and stays silent in logs and CI
    return tqdm(total=total, initial=initial, unit="trial", dynamic_ncols=True, file=sys.stderr,
                disable=None)


def run_suite(suite: SuiteSpec, out: str | Path, trial_fn: TrialFn, workers: int = 1,
              resume: bool = False, ray_address: str | None = None,
              progress: bool = True, ray_temp_dir: str | Path | None = None,
              isolate: bool = False, only: Sequence[int] | None = None
              ) -> list[TrialRecord]:
    """Run every trial of ``suite`` (skipping finished ones with ``resume``); records in order.
    A Ray cluster started here (``ray_address='local'``) keeps its session files in
    ``ray_temp_dir`` (default: ``OUT/ray``).

    ``only``: just these trial indices (their records are returned, in that order).
    ``isolate``: every trial in a fresh process. A trial's record is otherwise not independent
    of the trials its worker ran before (measured: FMB with perception, trial 42 run after trial
    41 in one process first differs in the wrist wrench's fifth digit at t = 2 s and ends
    otherwise than in a fresh process, where it is the same to the last digit run after run), so
    replaying one trial of a suite reproduces its record only if the suite ran isolated; the
    cost is the imports, a few seconds a trial."""
    out = Path(out)
    if only is not None:
        bad = [i for i in only if not 0 <= i < suite.total_trials]
        if bad:
            raise ValueError(f"trial indices {bad} out of range 0..{suite.total_trials - 1}")
    if isolate and ray_address is not None:
        raise ValueError("isolate runs trials in fresh local processes; not with Ray")
    (out / "trials").mkdir(parents=True, exist_ok=True)
    fp = suite_fingerprint(suite)
    done: dict[int, TrialRecord] = {}
    if resume:
        done = _resumable(suite, out, fp["fingerprint"])
    (out / "suite.json").write_text(json.dumps(fp, indent=1, default=str))
    wanted = list(dict.fromkeys(only)) if only is not None else list(range(suite.total_trials))
    todo = [i for i in wanted if i not in done]
    log.info("suite %s: %d trials, %d to run (%d resumed), workers=%s", suite.name, suite.total_trials,
             len(todo), len(done), "ray" if ray_address else workers)
    bar = _progress(suite.total_trials, len(done)) if progress else None
    ok = sum(r.success for r in done.values())

    def finished(rec: TrialRecord) -> None:
        nonlocal ok
        done[rec.trial] = rec
        ok += rec.success
        if bar is not None:
            bar.set_postfix(SR=f"{ok / len(done):.0%}", refresh=False)
            bar.update(1)

    try:
        if not todo:
            pass
        elif ray_address is not None:
            _run_ray(suite, out, trial_fn, todo, ray_address, finished, fp["fingerprint"],
                     Path(ray_temp_dir) if ray_temp_dir is not None else out / "ray")
        elif workers <= 1 and not isolate:
            for i in todo:
                finished(_guarded(trial_fn, suite, i, out, fp["fingerprint"]))
        else:
            ctx = mp.get_context("spawn")  # no simulator state is ever inherited by a worker
            with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                        max_tasks_per_child=1 if isolate else None) as pool:
                try:
                    futs = {pool.submit(_guarded, trial_fn, suite, i, out, fp["fingerprint"]): i
                            for i in todo}
                    for fut in cf.as_completed(futs):
                        i = futs[fut]
                        try:
                            finished(fut.result())
                        except cf.process.BrokenProcessPool:
                            finished(_crash_record(suite, i, "the worker process died"))
                except BaseException:  # interrupted or terminated: no worker outlives the run
                    _terminate_workers(pool)
                    raise
    finally:
        if bar is not None:
            bar.close()
    return [done[i] for i in wanted]


def _resumable(suite: SuiteSpec, out: Path, fingerprint: str) -> dict[int, TrialRecord]:
    """The finished records in ``out`` that this suite may keep: readable, of this trial's seed,
    made by the same suite, files and code (the fingerprint), with their trace present. The
    others are re-run, and the log says how many and why."""
    keep: dict[int, TrialRecord] = {}
    why: dict[str, int] = {}
    for i in range(suite.total_trials):
        p = trial_path(out, i)
        if not p.is_file():
            continue
        try:
            rec = record_from_json(json.loads(p.read_text()))
        except (ValueError, TypeError, KeyError) as e:
            log.warning("re-running trial %d: unreadable record %s (%s)", i, p, e)
            why["unreadable"] = why.get("unreadable", 0) + 1
            continue
        trace = resolve_trace(rec, out)
        reason = ("another seed" if rec.seed != suite.trial_seed(i) or rec.trial != i else
                  "another suite, task, tree, checkpoint or code version"
                  if rec.fingerprint != fingerprint else
                  "its trace is missing" if trace is not None and not trace.is_file()
                  else "")
        if reason:
            why[reason] = why.get(reason, 0) + 1
            continue
        keep[i] = rec
    if why:
        log.warning("resume %s: re-running %d finished trial(s): %s", out, sum(why.values()),
                    ", ".join(f"{n} {r}" for r, n in why.items()))
    return keep


def _terminate_workers(pool: cf.ProcessPoolExecutor) -> None:
    # The executor has no public way to stop running work; its worker processes are in
    # ``_processes`` (CPython 3.8-3.13).
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _crash_record(suite: SuiteSpec, i: int, why: str) -> TrialRecord:
    return TrialRecord(trial=i, seed=suite.trial_seed(i), success=False, shortest_path=1,
                       error=why)


def _run_ray(suite, out, trial_fn, todo, address, finished, fingerprint=None,
             temp_dir: Path | None = None) -> None:
    try:
        import ray
    except ImportError:
        from arch_bt.errors import ArchError

        raise ArchError("--ray needs the optional extra: pip install 'arch-bt[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        kw: dict[str, Any] = {}
        if address == "local" and temp_dir is not None:
            # the session files of a cluster started here live with the run, not in /tmp
            temp_dir.mkdir(parents=True, exist_ok=True)
            kw["_temp_dir"] = str(temp_dir.resolve())
        ray.init(address=None if address == "local" else address, log_to_driver=False, **kw)
    try:
        remote = ray.remote(_guarded)
        pending = {remote.remote(trial_fn, suite, i, out, fingerprint): i for i in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                i = pending.pop(ref)
                try:
                    finished(ray.get(ref))
                except Exception as e:  # noqa: BLE001 - a lost worker is recorded, not fatal
                    finished(_crash_record(suite, i, f"ray task failed: {e}"))
    finally:
        if started_here:
            ray.shutdown()
