"""Benchmark: time to build each task's workcell and physics throughput of the loaded scene.

    .venv/bin/python bench/workcell_speed.py --out results/workcell_speed.json

Writes JSON with the machine's description. Throughput is measured with the arm holding its
home pose and the parts resting, in two windows: the first 2 s after a 0.5 s settle, when every
part is still awake, and the following 8 s, when resting parts have gone to sleep (Bullet puts a
body to sleep after 2 s below the threshold; a touch wakes it). "physics steps/s" counts 1 kHz
substeps, "control steps/s" 125 Hz control periods (8 substeps each).
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import time
from pathlib import Path

import pybullet as p

from arch_bt.backends.scene import build_scene
from arch_bt.cad.registry import clear_cache
from arch_bt.suite.runner import machine_info
from arch_bt.tasks import load_task

REPO = Path(__file__).resolve().parent.parent
log = logging.getLogger("bench.workcell_speed")


def machine() -> dict:
    return machine_info() | {"pybullet_api": p.getAPIVersion()}


def measure(task_name: str, repeats: int) -> dict:
    path = REPO / "tasks" / f"{task_name}.yaml"
    loads, builds, awake, resting = [], [], [], []
    for k in range(repeats):
        clear_cache()  # the cold path: CAD generation included
        t0 = time.perf_counter()
        task = load_task(path)
        loads.append(time.perf_counter() - t0)
        scene = build_scene(task, seed=k, settle_s=0.0)
        builds.append(scene.build_seconds)
        try:
            scene.backend.step(62)  # 0.5 s settle, not counted as build time
            awake.append(_rate(scene.backend, 250))
            resting.append(_rate(scene.backend, 1000))
        finally:
            scene.close()
    sub = task.workcell.physics.substeps
    hz = task.workcell.physics.control_hz
    cps_awake, cps = statistics.median(awake), statistics.median(resting)
    return {
        "task": task_name,
        "parts": len(task.parts),
        "load_task_s_median": statistics.median(loads),
        "build_scene_s_median": statistics.median(builds),
        "build_total_s_median": statistics.median(a + b for a, b in zip(loads, builds)),
        "awake": {"control_steps_per_s_median": cps_awake,
                  "physics_steps_per_s_median": cps_awake * sub,
                  "real_time_factor": cps_awake / hz},
        "resting": {"control_steps_per_s_median": cps,
                    "physics_steps_per_s_median": cps * sub,
                    "real_time_factor": cps / hz},
        "repeats": repeats,
    }


def _rate(backend, control_steps: int) -> float:
    t0 = time.perf_counter()
    backend.step(control_steps)
    return control_steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "results" / "workcell_speed.json")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    rows = [measure(t, args.repeats) for t in ("fmb", "beam", "stool")]
    report = {"benchmark": "workcell_speed", "machine": machine(), "results": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    for r in rows:
        log.info("%-6s load %.2f s  build %.2f s  awake %.0f physics steps/s (%.1fx real "
                 "time)  resting %.0f (%.1fx)", r["task"], r["load_task_s_median"],
                 r["build_scene_s_median"], r["awake"]["physics_steps_per_s_median"],
                 r["awake"]["real_time_factor"], r["resting"]["physics_steps_per_s_median"],
                 r["resting"]["real_time_factor"])
    log.info("wrote %s", args.out)


if __name__ == "__main__":
    main()
