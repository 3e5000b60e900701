"""Engine overhead per tick for a ~100-node tree (target: <= 0.3 ms, 4 % of the 8 ms period).

The backend is a no-op fake and the skills yield immediately, so what is timed is the engine
alone: py_trees ticking, the primitive leaves advancing generators, the tracer's status scan,
event draining and JSONL writing (to a real file), periodic snapshots. Two trees: a plain one
(sequences, selectors, retries, timeouts, conditions) and one where arbiters decide between
options (decisions include feasibility checks of every option).

    .venv/bin/python bench/engine_overhead.py [--out results/engine_overhead.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from arch_bt.engine import TREE_SCHEMA, TraceWriter, make_policy  # noqa: E402
from arch_bt.engine.runner import Tracer  # noqa: E402
from py_trees.common import Status  # noqa: E402
from tests.test_engine_fakes import fake_context, fake_engine  # noqa: E402


def plain_tree(blocks: int = 9) -> str:
    items = []
    for i in range(blocks):
        items.append(f"""
      - selector:
          name: block {i}
          memory: true
          children:
            - condition: {{check: done, params: {{part: leg_1}}}}
            - sequence:
                memory: true
                children:
                  - retry: {{attempts: 2, child: {{primitive: {{skill: COUNT, params: {{n: 40}}}}}}}}
                  - timeout: {{seconds: 5, child: {{primitive: {{skill: COUNT, params: {{n: 40}}}}}}}}
                  - inverter: {{child: {{condition: {{check: holding}}}}}}
                  - parallel:
                      policy: all
                      children:
                        - primitive: {{skill: COUNT, params: {{n: 30}}}}
                        - primitive: {{skill: COUNT, params: {{n: 20}}}}
                        - condition: {{check: gripper_empty}}""")
    return f"schema: {TREE_SCHEMA}\ntask: {REPO}/tasks/beam.yaml\nroot:\n  sequence:\n" \
           f"    memory: true\n    children:{''.join(items)}\n"


def arbiter_tree(blocks: int = 12) -> str:
    items = []
    for i in range(blocks):
        items.append(f"""
      - arbiter:
          name: arbiter {i}
          max_decisions: 3
          options:
            - primitive: {{skill: COUNT, params: {{n: 60}}}}
            - primitive: {{skill: COUNT, params: {{n: 50}}}}
            - sequence:
                memory: true
                children:
                  - primitive: {{skill: COUNT, params: {{n: 30}}}}
                  - condition: {{check: gripper_empty}}
                  - primitive: {{skill: COUNT, params: {{n: 30}}}}
            - retry: {{attempts: 2, child: {{primitive: {{skill: COUNT, params: {{n: 40}}}}}}}}""")
    return f"schema: {TREE_SCHEMA}\ntask: {REPO}/tasks/beam.yaml\nroot:\n  sequence:\n" \
           f"    memory: true\n    children:{''.join(items)}\n"


def measure(text: str, label: str, policy: str | None) -> dict:
    eng, _ = fake_engine()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "tree.yaml"
        p.write_text(text)
        tree = eng.build(eng.load(p))
        ctx = fake_context()
        pol = make_policy(policy, ctx, seed=0) if policy else None
        tree.bind(ctx, pol)
        w = TraceWriter.open(Path(d) / "trace.jsonl")
        tracer = Tracer(w, tree, ctx, snapshot_every=125)
        tracer.header(policy=policy)
        times = []
        root = tree.root
        while root.status not in (Status.SUCCESS, Status.FAILURE) and ctx.clock.tick < 100000:
            t0 = time.perf_counter()
            for _ in root.tick():
                pass
            tracer.after_tick()
            times.append(time.perf_counter() - t0)
            ctx.backend.step()
            ctx.clock.tick += 1
        w.close()
        lines = w.lines
        tree.shutdown()
    times_ms = sorted(t * 1000 for t in times)
    return {
        "tree": label, "nodes": len(tree), "policy": policy, "ticks": len(times),
        "root_status": root.status.name, "trace_lines": lines,
        "mean_ms": round(statistics.fmean(times_ms), 4),
        "median_ms": round(statistics.median(times_ms), 4),
        "p99_ms": round(times_ms[int(0.99 * (len(times_ms) - 1))], 4),
        "max_ms": round(times_ms[-1], 4),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=REPO / "results" / "engine_overhead.json")
    args = ap.parse_args()
    rows = [measure(plain_tree(), "plain", None), measure(arbiter_tree(), "arbiters", "random")]
    out = {"bench": "engine_overhead", "target_ms_per_tick": 0.3,
           "machine": {"python": platform.python_version(), "cpu": platform.processor() or
                       platform.machine(), "cores": os.cpu_count(), "node": platform.node()},
           "results": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    for r in rows:
        print(f"{r['tree']:9s} {r['nodes']:4d} nodes  {r['ticks']:5d} ticks  mean "
              f"{r['mean_ms']:.3f} ms  median {r['median_ms']:.3f}  p99 {r['p99_ms']:.3f}  "
              f"max {r['max_ms']:.3f}  ({r['root_status']})")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
