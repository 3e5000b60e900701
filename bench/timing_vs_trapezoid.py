"""Benchmark: TOPP-RA motion durations against a synchronised trapezoidal profile, same paths.

    .venv/bin/python bench/timing_vs_trapezoid.py --paths 60 --out results/timing_vs_trapezoid.json

Paths are RRTConnect plans in the FMB workcell (as in bench/plan_speed.py). TOPP-RA times the
densified path that MOVE executes (a cubic spline through waypoints at most 0.05 rad apart);
the trapezoid runs along the simplified polyline's corners, all joints synchronised, stopping at
every corner (the same geometric path). Both under the Panda's velocity and acceleration limits;
the sampled TOPP-RA trajectory is checked against them at every 125 Hz sample.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from arch_bt.backends.scene import build_scene
from arch_bt.tasks import load_task
from arch_bt.world import GroundTruthWorld
from skills.motion import MotionServices
from skills.timing import time_optimal, trapezoidal

import plan_speed  # noqa: E402  (same folder: run as a script)

REPO = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=60)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "timing_vs_trapezoid.json")
    args = ap.parse_args()
    task = load_task(REPO / "tasks" / "fmb.yaml")
    scene = build_scene(task, seed=0, settle_s=0.3)
    be = scene.backend
    mo = MotionServices.build(task)
    mo.sync(GroundTruthWorld(be), be)
    qs = plan_speed.goals(mo, be, args.paths, np.random.default_rng(1))
    rows = []
    for a, b in zip(qs[:-1], qs[1:]):
        r = mo.planner.plan(a, [b], "rrtconnect", budget_checks=12_000)
        if not r.ok:
            continue
        t0 = time.perf_counter()
        traj = time_optimal(r.path, mo.vmax, mo.amax, be.control_dt)
        topp_s = time.perf_counter() - t0
        rv, ra = traj.limit_ratios(mo.vmax, mo.amax)
        trap, _ = trapezoidal(r.waypoints, mo.vmax, mo.amax)
        rows.append({"corners": int(len(r.waypoints)), "waypoints": int(len(r.path)),
                     "toppra_s": traj.duration, "trapezoid_s": trap, "ratio": traj.duration / trap,
                     "toppra_compute_ms": topp_s * 1000, "max_vel_ratio": rv, "max_acc_ratio": ra})
    ratio = np.array([x["ratio"] for x in rows])
    multi = [x for x in rows if x["corners"] > 2]
    summary = {"paths": len(rows), "ratio_median": float(np.median(ratio)),
               "ratio_min": float(ratio.min()), "ratio_max": float(ratio.max()),
               "toppra_total_s": float(sum(x["toppra_s"] for x in rows)),
               "trapezoid_total_s": float(sum(x["trapezoid_s"] for x in rows)),
               "straight_paths": len(rows) - len(multi),
               "multi_corner_ratio_median": float(np.median([x["ratio"] for x in multi])) if multi else None,
               "toppra_compute_ms_median": float(np.median([x["toppra_compute_ms"] for x in rows])),
               "worst_limit_ratio": float(max(max(x["max_vel_ratio"], x["max_acc_ratio"]) for x in rows))}
    report = {"benchmark": "timing_vs_trapezoid", "machine": plan_speed.machine(), "summary": summary,
              "paths": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(json.dumps(summary, indent=2))
    scene.close()


if __name__ == "__main__":
    main()
