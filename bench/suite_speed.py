"""Benchmark: wall time of a suite with 1 and 2 workers, and simulated time over wall time.

    .venv/bin/python bench/suite_speed.py --suites scenarios/beam.yaml scenarios/stool.yaml \
        --workers 1 2 --out results/suite_speed.json [--trials N]

Each (suite, workers) pair runs in a fresh output folder; the JSON records the wall time of the
whole suite, the mean per-trial sim/wall ratio, SR and SPL, the share of control steps run at
the coarse free-motion physics step (arch_bt/backends/stepping.py), whether the runs with more
workers decided every trial as the first did (record by record, wall times aside), the
machine, and where the CPU time went (``_phases``: the physics at the contact and the
free-motion step, the backend's own overhead, the rest) with the physics floor: the sim/CPU a
worker would reach if nothing but the physics cost anything.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import tempfile
import time
from pathlib import Path

from arch_bt.suite.episode import check_suite, run_trial, suite_parts
from arch_bt.suite.metrics import MEASURED_KEYS
from arch_bt.suite.report import build_report
from arch_bt.suite.runner import machine_info, record_to_json, run_suite
from arch_bt.suite.spec import load_suite
from arch_bt.tasks import load_task

log = logging.getLogger("bench.suite_speed")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", type=Path, nargs="+",
                    default=[Path("scenarios/beam.yaml"), Path("scenarios/stool.yaml")])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--trials", type=int, default=None, help="override the suites' trial count")
    ap.add_argument("--out", type=Path, default=Path("results/suite_speed.json"))
    ap.add_argument("--keep", type=Path, default=None,
                    help="keep each run's traces and results under KEEP/<suite>_w<workers> "
                         "(default: a temporary folder, deleted)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    log.setLevel(logging.INFO)
    rows = []
    for path in args.suites:
        suite = load_suite(path)
        check_suite(suite)
        if args.trials is not None:
            suite = dataclasses.replace(suite, trials=args.trials)
        first = None  # the records of this suite's first worker count, to compare the others to
        for w in args.workers:
            with tempfile.TemporaryDirectory(prefix="suite_speed_") as tmp:
                folder = Path(tmp) if args.keep is None else args.keep / f"{suite.name}_w{w}"
                if folder.exists() and any(folder.iterdir()):
                    raise SystemExit(f"{folder}: not empty (a timing run needs a fresh folder)")
                folder.mkdir(parents=True, exist_ok=True)
                t0 = time.perf_counter()
                recs = run_suite(suite, folder, run_trial, workers=w, progress=False)
                wall = time.perf_counter() - t0
            s = build_report(suite, recs, suite_parts(suite))["summary"]
            row = {"suite": suite.name, "workers": w, "trials": len(recs), "wall_s": wall,
                   "sim_s_total": sum(r.sim_s for r in recs),
                   "sim_over_wall_per_worker": s["real_time_factor"],
                   "sim_over_wall_suite": sum(r.sim_s for r in recs) / wall,
                   "sr": s["sr"], "spl": s["spl"], "errors": s["errors"],
                   "coarse_step_share": _coarse_share(recs), **_phases(recs, suite)}
            if first is None:
                first = (w, recs)
            else:
                row[f"records_identical_to_{first[0]}_workers"] = _same_records(first[1], recs)
            rows.append(row)
            log.info("%s x%d workers: %d trials in %.0f s, sim/wall %.1f per worker, SR %.0f %%",
                     suite.name, w, len(recs), wall, row["sim_over_wall_per_worker"],
                     100 * row["sr"])
            write(args.out, rows)  # after every run: a partial benchmark still leaves numbers
    log.info("wrote %s", args.out)


def _decided(rec) -> dict:
    """A record without what is measured rather than decided (wall time) and the run's own
    metadata (trace path, fingerprint)."""
    d = record_to_json(rec)
    for k in ("trace", "fingerprint", *MEASURED_KEYS):
        d.pop(k, None)
    for k in MEASURED_KEYS:
        (d.get("extra") or {}).pop(k, None)
    return d


def _same_records(a, b) -> bool:
    """Whether two runs of a suite decided every trial identically, record by record."""
    return [_decided(r) for r in a] == [_decided(r) for r in b]


def _coarse_share(recs) -> float | None:
    """Share of all control steps run at the coarse (free-motion) physics step."""
    steps = [(r.extra or {}).get("physics_steps") or {} for r in recs]
    coarse = sum(s.get("coarse", 0) for s in steps)
    total = coarse + sum(s.get("fine", 0) for s in steps)
    return coarse / total if total else None


def _phases(recs, suite) -> dict:
    """Where the CPU time went, summed over the trials (CPU seconds of each worker process, so
    that a machine whose cores are shared still gives the costs): the physics at the fine
    (contact) and the coarse (free-motion) step, the rest of the backend's step (resting parts,
    the step choice, commands), and everything else (planning, IK, perception, the policy, the
    tree, set-up). Each physics kind's sim/CPU is its simulated time over its CPU time;
    ``physics_floor_sim_over_cpu`` is what a worker would reach if everything but the physics
    cost nothing: the ceiling of any change that keeps the physics as it is. On an idle machine
    with a core per worker, CPU seconds are a worker's wall seconds."""
    cpu = [(r.extra or {}).get("cpu_s") for r in recs]
    split = [(r.extra or {}).get("step_cpu_s") for r in recs]
    if not recs or any(c is None for c in cpu) or any(w is None for w in split):
        return {}
    dt = load_task(suite.task).workcell.physics.control_dt
    steps = [(r.extra or {}).get("physics_steps") or {} for r in recs]
    sim_fine = dt * sum(s.get("fine", 0) for s in steps)
    sim_coarse = dt * sum(s.get("coarse", 0) for s in steps)
    fine = sum(w["physics_fine_s"] for w in split)
    coarse = sum(w["physics_coarse_s"] for w in split)
    over = sum(w["step_overhead_s"] for w in split)
    total = sum(cpu)
    phys = fine + coarse
    rest = total - phys - over
    return {"cpu_s_total": total,
            "sim_over_cpu": sum(r.sim_s for r in recs) / total if total else None,
            "cpu_split_s": {"physics_fine": fine, "physics_coarse": coarse,
                            "step_overhead": over, "rest": rest},
            "cpu_share": {k: v / total for k, v in (("physics_fine", fine),
                                                    ("physics_coarse", coarse),
                                                    ("step_overhead", over), ("rest", rest))},
            "sim_over_physics_cpu": {"fine": sim_fine / fine if fine else None,
                                     "coarse": sim_coarse / coarse if coarse else None},
            "physics_floor_sim_over_cpu": (sim_fine + sim_coarse) / phys if phys else None}


def write(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"benchmark": "suite_speed", "machine": machine_info(),
                                "results": rows}, indent=2))


if __name__ == "__main__":
    main()
