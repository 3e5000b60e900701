"""Benchmark: GRASP success over random placements of each part, true poses.

    .venv/bin/python bench/grasp_success.py --trials 20 --side-trials 10 --out results/grasp_success.json
    .venv/bin/python bench/grasp_success.py --task my_parts/task.yaml --trials 20 --out my_grasps.json

Per trial: a fresh scene in which the part under test rests at a seeded random pose in the grasp
region (``upright``, or ``side`` for FMB pegs) and every other movable part is parked upright in a
row at y = -0.62 m, out of the region (set-up placement; with all nine pegs packed 12 mm apart in
the region the Panda hand, ~200 mm across its closing axis, often cannot reach between them, which
GRASP reports as ``collision`` before moving; see the report). The world model is ground truth.
A foot's prerequisite (its leg) is marked done in the assembly state (bookkeeping only; the leg
is parked) so that the dependency precondition does not veto the grasp.
Success = GRASP returns SUCCESS (the part is between the fingers at its span and rose with the
hand without moving in it).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from arch_bt.backends.scene import build_scene, spawn_items
from arch_bt.skill import run_to_completion
from arch_bt.spawn import Placement, resting_pose, sample_placements
from arch_bt.tasks import load_task
from arch_bt.world import GroundTruthWorld
from skills.grasp import Grasp
from skills.motion import MotionContext, MotionServices

REPO = Path(__file__).resolve().parent.parent
CASES = [("fmb", p, "upright") for p in ("hexagon", "star", "squarecircle", "3prong", "circle", "oval",
                                         "arch", "doublesquare", "rectangle")]
CASES += [("beam", "leg_1", "upright"), ("beam", "foot_1", "upright"),
          ("stool", "leg_1", "upright"), ("stool", "foot_1", "upright")]


def machine() -> dict:
    return {"platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}


def isolated(task, part: str, orientation: str, seed: int) -> dict[str, Placement]:
    items = {i.name: i for i in spawn_items(task)}
    rng = np.random.default_rng(seed)
    pl = sample_placements([replace(items[part], orientations=(orientation,))],
                           task.workcell.grasp_region, rng)[0]
    out, k = {part: pl}, 0
    for n in task.movable_parts:
        if n != part:
            out[n] = Placement(n, resting_pose(items[n].vertices, "upright", (0.05 + 0.07 * k, -0.62), 0.0),
                               "upright")
            k += 1
    return out


def run_case(task, services, part, orientation, trials, seed0):
    reasons = collections.Counter()
    wall = []
    for k in range(trials):
        seed = seed0 + k
        scene = build_scene(task, placements=isolated(task, part, orientation, seed), settle_s=0.3)
        try:
            be = scene.backend
            world = GroundTruthWorld(be)
            world.state.done.update(task.prerequisites(part))
            services.detach()
            ctx = MotionContext(be, world, task, services)
            t0 = time.perf_counter()
            r = run_to_completion(Grasp().execute(ctx, Grasp.Params(part)), be, 5000)
            wall.append(time.perf_counter() - t0)
            reasons["success" if r.ok else r.reason] += 1
        finally:
            services.detach()
            scene.close()
    return {"task": task.name, "part": part, "orientation": orientation, "trials": trials,
            "successes": reasons["success"], "rate": reasons["success"] / max(1, trials),
            "outcomes": dict(reasons), "wall_s_median": float(np.median(wall)) if wall else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--side-trials", type=int, default=20)
    ap.add_argument("--only", default="", help="comma-separated part names")
    ap.add_argument("--task", type=Path, default=None,
                    help="a task file: its movable parts (upright, and side where its spawn "
                         "allows it) instead of the built-in cases")
    ap.add_argument("--out", type=Path, default=REPO / "results" / "grasp_success.json")
    args = ap.parse_args()
    tasks, services = {}, {}
    cases = list(CASES) + [("fmb", p, "side") for _, p, _ in CASES[:9]] * (args.side_trials > 0)
    if args.task is not None:
        user = load_task(args.task)
        tasks[user.name] = user
        services[user.name] = MotionServices.build(user)
        cases = [(user.name, n, o) for n in user.movable_parts
                 for o in user.part(n).orientations if o == "upright" or args.side_trials > 0]
    if args.only:
        keep = set(args.only.split(","))
        cases = [c for c in cases if c[1] in keep]
    rows = []
    for tname, part, orient in cases:
        if tname not in tasks:
            tasks[tname] = load_task(REPO / "tasks" / f"{tname}.yaml")
            services[tname] = MotionServices.build(tasks[tname])
        n = args.trials if orient == "upright" else args.side_trials
        row = run_case(tasks[tname], services[tname], part, orient, n, seed0=1000)
        rows.append(row)
        print(json.dumps(row), flush=True)
        report = {"benchmark": "grasp_success", "machine": machine(), "world": "ground_truth",
                  "trials_per_upright_part": args.trials, "trials_per_side_part": args.side_trials,
                  "results": rows}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2))  # partial results survive a kill
    up = [r for r in rows if r["orientation"] == "upright"]
    print("upright/beam/stool overall:", sum(r["successes"] for r in up), "/", sum(r["trials"] for r in up))


if __name__ == "__main__":
    main()
