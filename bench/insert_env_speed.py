"""Benchmark: the INSERT training environment's speed alone (no learning): environment steps per
second and resets per second over a fixed number of seeded episodes, with the base controller
acting (the residual zero, as at the start of training), and where the time goes.

    .venv/bin/python bench/insert_env_speed.py --episodes 20 --out results/insert_env_speed.json

The split times one environment step's phases by wrapping the environment's own calls (the
physics step, the controller's IK servo, the observation and the reward's pose reads); the
wrapping adds a few microseconds a call; the phase totals include the resets' own physics.
``substep_ms``: one physics substep with the part in the air and with it in the hole.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from arch_bt.suite.runner import machine_info
from skills.insert.env import InsertEnv, InsertEnvConfig

log = logging.getLogger("bench.insert_env_speed")


class _Timed:
    """Accumulates the wall time of calls to ``obj.name`` under ``key``."""

    def __init__(self, totals: dict, obj, name: str, key: str):
        self.fn, self.totals, self.key = getattr(obj, name), totals, key
        setattr(obj, name, self)

    def __call__(self, *a, **k):
        t = time.perf_counter()
        try:
            return self.fn(*a, **k)
        finally:
            self.totals[self.key] += time.perf_counter() - t


def run(episodes: int, seed: int, part: str, task: str) -> dict:
    env = InsertEnv(InsertEnvConfig(task=task, part=part))
    totals: dict[str, float] = defaultdict(float)
    be = env.backend
    _Timed(totals, be, "step", "physics")
    _Timed(totals, be, "solve_ik", "ik")
    _Timed(totals, env, "_observe", "observation")
    steps = resets = 0
    t_reset = t_step = 0.0
    outcomes: dict[str, int] = defaultdict(int)
    zero = np.zeros(env.action_space.shape)
    try:
        for k in range(episodes):
            t = time.perf_counter()
            env.reset(seed=seed + k)
            t_reset += time.perf_counter() - t
            resets += 1
            done = False
            t = time.perf_counter()
            while not done:
                _, _, term, trunc, info = env.step(zero)
                steps += 1
                done = term or trunc
            t_step += time.perf_counter() - t
            outcomes["success" if info["success"] else (info["reason"] or "other")] += 1
    finally:
        env.close()
    return {"part": part, "task": task, "episodes": episodes, "seed": seed, "env_steps": steps,
            "control_steps_per_env_step": env.config.action_repeat,
            "env_steps_per_s": steps / t_step, "resets_per_s": resets / t_reset,
            "seconds": {"steps": t_step, "resets": t_reset, **dict(totals)},
            "outcomes": dict(outcomes)}


def substep_cost(seed: int, part: str, task: str, n: int = 400) -> dict:
    """Milliseconds of one physics substep (``stepSimulation``) with the part held in the air
    above the hole and with it inside the hole (the base controller pushes it in), timed on
    snapshots of the same episode (the state is restored after each timing)."""
    import pybullet as p

    env = InsertEnv(InsertEnvConfig(task=task, part=part))
    be = env.backend
    depth = env.task.part(part).goal.depth

    def timed() -> float:
        s = be.save_state()
        t = time.perf_counter()
        for _ in range(n):
            p.stepSimulation(physicsClientId=be.client_id)
        dt = (time.perf_counter() - t) / n * 1e3
        be.restore_state(s)
        return dt

    try:
        env.reset(seed=seed)
        free = timed()
        zero = np.zeros(env.action_space.shape)
        inside = None
        for _ in range(env.max_policy_steps):
            _, _, term, trunc, info = env.step(zero)
            if info["remaining"] < depth - 0.005:  # 5 mm into the hole
                inside = timed()
                break
            if term or trunc:
                break
    finally:
        env.close()
    return {"free_ms": free, "in_hole_ms": inside}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--part", default="hexagon")
    ap.add_argument("--task", default="tasks/fmb.yaml")
    ap.add_argument("--out", type=Path, default=Path("results/insert_env_speed.json"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    row = run(args.episodes, args.seed, args.part, args.task)
    row["substep_ms"] = substep_cost(args.seed, args.part, args.task)
    log.info("%d episodes, %d env steps: %.0f env steps/s, %.1f resets/s", row["episodes"],
             row["env_steps"], row["env_steps_per_s"], row["resets_per_s"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"benchmark": "insert_env_speed", "machine": machine_info(),
                                    "results": [row]}, indent=2))
    log.info("wrote %s", args.out)


if __name__ == "__main__":
    main()
