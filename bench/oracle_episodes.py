"""Oracle episodes with true poses in the simulator: success over seeds, per task (target: Beam
and Stool >= 19 of 20). Writes one trace per episode and a JSON summary.

    .venv/bin/python bench/oracle_episodes.py --tasks beam stool --seeds 20 \
        [--out results/oracle_episodes.json] [--traces results/oracle_traces]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tests.test_engine_shipped import real_oracle_episode  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", nargs="+", default=["beam", "stool"])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--horizon", type=int, default=25_000)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "oracle_episodes.json")
    ap.add_argument("--traces", type=Path, default=REPO / "results" / "oracle_traces")
    args = ap.parse_args()
    rows = []
    for name in args.tasks:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            t0 = time.perf_counter()
            trace = args.traces / f"{name}_seed{seed}.jsonl"
            res, ctx = real_oracle_episode(name, seed, trace, horizon=args.horizon)
            row = {"task": name, "seed": seed, "status": res.status, "reason": res.reason,
                   "ticks": res.ticks, "sim_s": res.sim_time, "wall_s": round(
                       time.perf_counter() - t0, 1), "decisions": res.decisions,
                   "done": sorted(ctx.world.state.done), "trace": str(trace)}
            rows.append(row)
            print(f"{name} seed {seed}: {res.status} {res.reason}  {res.sim_time:.1f} s sim, "
                  f"{row['wall_s']} s wall, {res.decisions} decisions", flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            summary = {n: {"success": sum(r["status"] == "success" for r in rows
                                          if r["task"] == n),
                           "episodes": sum(r["task"] == n for r in rows)} for n in args.tasks}
            args.out.write_text(json.dumps({
                "bench": "oracle_episodes", "world": "ground_truth", "summary": summary,
                "machine": {"python": platform.python_version(), "cores": os.cpu_count()},
                "command": " ".join(sys.argv), "episodes": rows}, indent=2) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
