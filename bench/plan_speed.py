"""Benchmark: MOVE planning time in the FMB workcell, RRTConnect and PRM.

    .venv/bin/python bench/plan_speed.py --queries 120 --out results/plan_speed.json

Queries: TCP goals pointing down at random positions (0.06-0.25 m above the table, random yaw)
cycling over the grasp region, the board and the fixture; each goal is solved by collision-free
IK (MotionServices.ik) and planned from the previous goal's configuration. The scene is an FMB
scene (seed 0) with its nine pegs in the grasp region. "planning" = wall time of the planner
(validity of start/goals, the straight-line shortcut, all solve() slices); "total" adds the
simplification, densification and dense re-check. The PRM roadmap is grown once (reported
separately) and reused by every PRM query.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from arch_bt.backends.scene import build_scene
from arch_bt.geometry import Pose
from arch_bt.tasks import load_task
from arch_bt.world import GroundTruthWorld
from skills.motion import MotionServices

REPO = Path(__file__).resolve().parent.parent
REGIONS = [((0.36, 0.60), (-0.38, -0.18)), ((0.45, 0.65), (0.06, 0.26)), ((0.27, 0.36), (0.30, 0.44))]


def machine() -> dict:
    return {"platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}


def stats(xs) -> dict:
    xs = np.asarray(xs, float) * 1000.0
    if len(xs) == 0:
        return {"n": 0}
    return {"n": int(len(xs)), "median_ms": float(np.median(xs)), "p95_ms": float(np.percentile(xs, 95)),
            "max_ms": float(xs.max()), "mean_ms": float(xs.mean())}


def goals(mo, be, n, rng):
    out = []
    k = 0
    while len(out) < n + 1:
        (x0, x1), (y0, y1) = REGIONS[k % 3]
        pose = Pose.from_xyz_rpy((rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(0.06, 0.25)),
                                 (np.pi, 0.0, rng.uniform(-np.pi, np.pi)))
        ans = mo.ik(be, pose, seed=np.array(be.workcell.robot.home))
        if ans.ok:
            out.append(ans.solutions[0])
            k += 1
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=120)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "plan_speed.json")
    args = ap.parse_args()
    task = load_task(REPO / "tasks" / "fmb.yaml")
    scene = build_scene(task, seed=args.seed, settle_s=0.3)
    be = scene.backend
    mo = MotionServices.build(task)
    mo.sync(GroundTruthWorld(be), be)
    qs = goals(mo, be, args.queries, np.random.default_rng(args.seed))
    t0 = time.perf_counter()
    mo.planner.warm_up(qs[0], qs[1])
    roadmap_s = time.perf_counter() - t0
    results = {}
    for alg in ("rrtconnect", "prm"):
        plan, total, blocked_plan, blocked_total, fails, fallbacks = [], [], [], [], 0, 0
        for a, b in zip(qs[:-1], qs[1:]):
            r = mo.planner.plan(a, [b], alg, budget_checks=12_000)
            if not r.ok:
                fails += 1
                continue
            plan.append(r.planning_s)
            total.append(r.total_s)
            fallbacks += r.fallback
            if not r.message.startswith("straight"):
                blocked_plan.append(r.planning_s)
                blocked_total.append(r.total_s)
        results[alg] = {"queries": len(qs) - 1, "failures": fails, "prm_fallbacks": fallbacks,
                        "planning": stats(plan), "total": stats(total),
                        "straight_line_blocked": {"planning": stats(blocked_plan), "total": stats(blocked_total)}}
    report = {"benchmark": "plan_speed", "machine": machine(), "task": "fmb", "scene_seed": args.seed,
              "prm_roadmap": {"grow_s": roadmap_s, "milestones": mo.planner.roadmap_size},
              "planner_config": {k: getattr(mo.planner.config, k) for k in mo.planner.config.__dataclass_fields__},
              "results": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(json.dumps(results, indent=2))
    scene.close()


if __name__ == "__main__":
    main()
