"""A synthetic trace of any size, shaped like a real one, for the viewer's load test and
benchmark (``bench/viewer_render.py``): a root sequence of stages, each a selector over an
arbiter of primitives and a fallback primitive, run for ``ticks`` control steps with
decisions, failures and recoveries, 1 Hz snapshots and 12.5 Hz state lines. Deterministic for a
seed; written with :class:`~arch_bt.engine.trace.TraceWriter`, in schema ``arch-bt/trace/1``."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

from arch_bt.engine.trace import TRACE_SCHEMA, TraceWriter

SKILLS = ("MOVE", "GRASP", "PLACE", "REORIENT", "INSERT")
REASONS = ("jam", "slip", "no_ik", "timeout", "missed")


def synthetic_nodes(n_nodes: int) -> list[dict[str, Any]]:
    """``n_nodes`` nodes: root sequence -> stage selectors -> (arbiter -> 6 primitives,
    fallback primitive), stages added until the count is reached (the last may be cut short)."""
    nodes: list[dict[str, Any]] = []

    def add(name: str, kind: str, parent: int | None, detail: str = "") -> int:
        nodes.append({"id": len(nodes), "name": name, "type": kind, "parent": parent,
                      "detail": detail, "where": f"synthetic.yaml:{len(nodes) + 1}"})
        return len(nodes) - 1

    root = add("assembly", "sequence", None)
    stage = 0
    while len(nodes) < n_nodes:
        sel = add(f"stage {stage}", "selector", root)
        if len(nodes) >= n_nodes:
            break
        arb = add(f"arbiter {stage}", "arbiter", sel, "default")
        for k in range(6):
            if len(nodes) >= n_nodes:
                break
            skill = SKILLS[k % len(SKILLS)]
            add(f"{skill}(p{stage}_{k})", "primitive", arb, skill)
        if len(nodes) < n_nodes:
            add(f"recover {stage}", "primitive", sel, "MOVE")
        stage += 1
    return nodes[:n_nodes]


def write_synthetic_trace(path: str | Path, n_nodes: int = 120, ticks: int = 25_000,
                          seed: int = 0, parts: int = 6, complete: bool = True) -> Path:
    rng = random.Random(seed)
    dt = 0.008
    nodes = synthetic_nodes(n_nodes)
    kids: dict[int, list[int]] = {}
    for n in nodes:
        if n["parent"] is not None:
            kids.setdefault(n["parent"], []).append(n["id"])
    stages = [c for c in kids.get(0, [])]
    part_names = [f"part_{i}" for i in range(parts)]
    goals = {p: [0.4 + 0.05 * i, 0.1, 0.05, 0, 0, 0, 1] for i, p in enumerate(part_names)}
    w = TraceWriter.open(path)
    w.write({"type": "header", "schema": TRACE_SCHEMA, "tree": "synthetic.yaml",
             "tree_name": "synthetic", "task": "synthetic", "control_dt": dt,
             "world": "ground_truth", "code": {"package": "synthetic"}, "started": "",
             "horizon": ticks, "seed": seed, "policy": "dit", "goals": goals, "nodes": nodes})
    status = {n["id"]: "INVALID" for n in nodes}

    def set_status(tick: int, nid: int, to: str, msg: str = "") -> None:
        if status[nid] != to:
            w.write({"type": "status", "tick": tick, "t": round(tick * dt, 4), "node": nid,
                     "from": status[nid], "to": to, "msg": msg})
            status[nid] = to

    ee = [0.3, 0.0, 0.4]
    held: str | None = None
    tick, n_dec, n_prim = 0, 0, 0
    set_status(0, 0, "RUNNING")
    per_stage = ticks // max(1, len(stages))

    def periodic(upto: int) -> None:
        nonlocal tick
        while tick < upto:
            tick += 1
            t = tick * dt
            ee[2] = 0.2 + 0.15 * math.sin(t * 0.9)
            f = [rng.gauss(0, 1), rng.gauss(0, 1), -10 + 8 * math.sin(t * 3)]
            if tick % 10 == 0:
                rec: dict[str, Any] = {"type": "state", "tick": tick, "t": round(t, 4),
                                       "xyz": [round(x, 4) for x in ee], "g": 0.03 if held else 0.08,
                                       "f": [round(x, 2) for x in f]}
                if held:
                    rec.update(held=held, hp=[ee[0], ee[1], round(ee[2] - 0.03, 4)])
                w.write(rec)
            if tick % 125 == 0:
                snapshot(tick)

    def snapshot(at_tick: int, at: str | None = None) -> None:
        t = at_tick * dt
        rec: dict[str, Any] = {"type": "snapshot", "tick": at_tick, "t": round(t, 4)}
        if at:
            rec["at"] = at
        rec.update(parts={p: [goals[p][0], goals[p][1], 0.05 + 0.2 * math.exp(-t / (20 + 10 * i)),
                              0, 0, 0, 1] for i, p in enumerate(part_names)},
                   ee=[*ee, 1, 0, 0, 0], wrench=[0.1, 0.2, -10.0, 0, 0, 0],
                   gripper=0.03 if held else 0.08, held=held, done=[])
        w.write(rec)

    for si, sel in enumerate(stages):
        if tick >= ticks - 2:
            break
        end_stage = min(ticks - 1, (si + 1) * per_stage)
        set_status(tick, sel, "RUNNING")
        arb = next((c for c in kids.get(sel, []) if nodes[c]["type"] == "arbiter"), None)
        prims = [c for c in kids.get(arb, [])] if arb is not None else []
        trigger, last_failure, index = "start", "", 0
        if arb is not None:
            set_status(tick, arb, "RUNNING")
        while prims and tick < end_stage - 30:
            choice = rng.choice(prims)
            options = [{"key": nodes[p]["name"], "skill": nodes[p]["detail"],
                        "feasible": rng.random() < 0.6 or p == choice,
                        "violations": [] if p == choice else ["not_holding"]} for p in prims]
            options += [{"key": f"{nodes[p]['detail']}(alt{j})", "skill": nodes[p]["detail"],
                         "feasible": False, "violations": ["dependencies"]}
                        for j, p in enumerate(prims)]
            raw = [rng.random() ** 4 for _ in options]
            raw[prims.index(choice)] += 2.0
            total = sum(raw)
            w.write({"type": "decision", "tick": tick, "t": round(tick * dt, 4), "node": arb,
                     "index": index, "policy": "dit", "trigger": trigger,
                     "last_failure": last_failure,
                     "observation": {"trigger": trigger, "last_failure": last_failure,
                                     "held": held, "done": [], "gripper_width": 0.08,
                                     "ee": [round(x, 4) for x in ee], "fz": -9.9},
                     "options": options,
                     "scores": {o["key"]: round(r / total, 4) for o, r in zip(options, raw)},
                     "choice": nodes[choice]["name"], "params": {"part": f"p{si}"},
                     "skill_params": {}, "policy_info": {"p": round(raw[0] / total, 4)},
                     "reason": "dit"})
            n_dec += 1
            set_status(tick, choice, "RUNNING")
            skill = nodes[choice]["detail"]
            w.write({"type": "primitive_start", "tick": tick, "t": round(tick * dt, 4),
                     "node": choice, "skill": skill, "params": {"part": f"p{si}"}})
            n_prim += 1
            snapshot(tick, f"{skill} start")
            periodic(min(end_stage - 1, tick + rng.randint(15, 120)))
            ok = rng.random() > 0.15
            reason = "" if ok else rng.choice(REASONS)
            msg = f"{skill} done" if ok else f"{skill} failed: {reason}"
            set_status(tick, choice, "SUCCESS" if ok else "FAILURE", msg)
            w.write({"type": "primitive_end", "tick": tick, "t": round(tick * dt, 4),
                     "node": choice, "skill": skill, "outcome": "success" if ok else "failure",
                     "reason": reason, "message": msg, "stage": "execute", "steps": 50,
                     "details": {"peak_force": round(rng.uniform(5, 40), 2)}})
            snapshot(tick, f"{skill} end")
            w.write({"type": "option_end", "tick": tick, "t": round(tick * dt, 4), "node": arb,
                     "index": index, "choice": nodes[choice]["name"],
                     "outcome": "success" if ok else "failure", "reason": reason})
            held = f"part_{si % parts}" if skill == "GRASP" and ok else (
                None if skill in ("INSERT", "PLACE") else held)
            trigger, last_failure = ("after_success", "") if ok else ("after_failure", reason)
            index += 1
            periodic(tick + 1)
        if arb is not None:
            set_status(tick, arb, "SUCCESS", "done")
        set_status(tick, sel, "SUCCESS")
        periodic(end_stage)
    if complete:
        set_status(tick, 0, "SUCCESS")
        w.write({"type": "result", "status": "success", "reason": "", "ticks": tick + 1,
                 "t": round(tick * dt, 4), "wall_s": 1.0, "decisions": n_dec,
                 "primitives": n_prim, "done": []})
    w.close()
    return Path(path)
