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
import json
import logging
import multiprocessing as mp
import sys
import time
import traceback
from collections.abc import Callable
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


def _guarded(fn: TrialFn, suite: SuiteSpec, i: int, out: Path) -> TrialRecord:
    """Run one trial; any exception becomes an error record (the suite goes on)."""
    t0 = time.perf_counter()
    try:
        rec = fn(suite, i, out)
    except Exception:  # noqa: BLE001 - recorded with its traceback, by design
        rec = TrialRecord(trial=i, seed=suite.trial_seed(i), success=False, shortest_path=1,
                          error=traceback.format_exc(), wall_s=time.perf_counter() - t0)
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
              progress: bool = True) -> list[TrialRecord]:
    """Run every trial of ``suite`` (skipping finished ones with ``resume``); records in order."""
    out = Path(out)
    (out / "trials").mkdir(parents=True, exist_ok=True)
    done: dict[int, TrialRecord] = {}
    if resume:
        for i in range(suite.total_trials):
            p = trial_path(out, i)
            if p.is_file():
                try:
                    done[i] = record_from_json(json.loads(p.read_text()))
                except (ValueError, TypeError, KeyError) as e:
                    log.warning("re-running trial %d: unreadable record %s (%s)", i, p, e)
    todo = [i for i in range(suite.total_trials) if i not in done]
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
            _run_ray(suite, out, trial_fn, todo, ray_address, finished)
        elif workers <= 1:
            for i in todo:
                finished(_guarded(trial_fn, suite, i, out))
        else:
            ctx = mp.get_context("spawn")  # no simulator state is ever inherited by a worker
            with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                try:
                    futs = {pool.submit(_guarded, trial_fn, suite, i, out): i for i in todo}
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
    return [done[i] for i in range(suite.total_trials)]


def _terminate_workers(pool: cf.ProcessPoolExecutor) -> None:
    # The executor has no public way to stop running work; its worker processes are in
    # ``_processes`` (CPython 3.8-3.13).
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _crash_record(suite: SuiteSpec, i: int, why: str) -> TrialRecord:
    return TrialRecord(trial=i, seed=suite.trial_seed(i), success=False, shortest_path=1,
                       error=why)


def _run_ray(suite, out, trial_fn, todo, address, finished) -> None:
    try:
        import ray
    except ImportError:
        from arch_bt.errors import ArchError

        raise ArchError("--ray needs the optional extra: pip install 'arch-bt[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=None if address == "local" else address, log_to_driver=False)
    try:
        remote = ray.remote(_guarded)
        pending = {remote.remote(trial_fn, suite, i, out): i for i in todo}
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
