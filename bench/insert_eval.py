"""INSERT evaluation: % inserted per joint and goal-noise level, learned policy vs scripted.

    python bench/insert_eval.py --methods learned scripted --trials 50 --noise 0 2 4

Each trial is one seeded :class:`skills.insert.env.InsertEnv` set-up (part held by friction above
its receptacle, goal error of ``noise`` mm per axis and ``noise`` degrees per axis), then the
INSERT skill runs with the learned policy or the scripted spiral baseline on the *same* seeds.
Cases: the nine FMB pegs (only the hexagon is seen in training), the Beam and Stool legs and
feet, and the FMB board rebuilt with 0.5 mm per-side clearance; or, with ``--task FILE
[--parts ...]``, the parts of any task file (a mesh joint keeps the clearance its mesh models). Writes JSON and a Markdown table
under ``results/``; ``--merge a.json b.json`` combines runs (e.g. methods run in parallel).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from arch_bt.suite.stats import mcnemar_p  # noqa: E402  (one definition, re-exported here)

log = logging.getLogger("bench.insert_eval")

FMB_PEGS = ("hexagon", "star", "squarecircle", "3prong", "circle", "oval", "arch", "doublesquare", "rectangle")
FURNITURE = (("beam", "leg_1"), ("beam", "foot_1"), ("stool", "leg_1"), ("stool", "foot_1"))


def task_cases(task_file: str, parts: list[str] | None) -> list[dict]:
    """Cases on a user's task file: each listed part (default: every movable part) at the
    clearance the task builds it with."""
    from arch_bt.tasks import load_task

    task = load_task(task_file)
    movable = [n for n, p in task.parts.items() if not p.fixed]
    unknown = [p for p in parts or [] if p not in movable]
    if unknown:
        raise SystemExit(f"--parts: {', '.join(unknown)} not movable parts of {task_file} "
                         f"(movable: {', '.join(movable)})")
    path = str(Path(task_file).resolve())
    return [dict(task=path, part=p, clearance=None, label=f"{task.name}/{p}")
            for p in parts or movable]


def _task_path(case: dict) -> str:
    t = case["task"]
    return t if t.endswith(".yaml") else f"tasks/{t}.yaml"


def _above_clearance(row: dict) -> bool:
    """The goal error exceeds the clearance (unknown for a mesh joint: any error counts)."""
    c = row["clearance_mm"]
    return row["noise_mm"] > (0.0 if c is None else c)


def cases(selected: list[str] | None) -> list[dict]:
    out = [dict(task="fmb", part=p, clearance=None, label=f"fmb/{p}") for p in FMB_PEGS]
    out += [dict(task=t, part=p, clearance=None, label=f"{t}/{p}") for t, p in FURNITURE]
    out += [dict(task="fmb", part=p, clearance=0.5, label=f"fmb0.5/{p}") for p in FMB_PEGS]
    if selected:
        out = [c for c in out if c["label"] in selected or c["label"].split("/")[0] in selected]
    return out


def run_case(case: dict, methods: list[str], noise_mm: float, seeds: list[int], timeout_s: float,
             checkpoint: str, by_kind: dict[str, str] | None = None) -> dict:
    from arch_bt.skill import run_to_completion
    from skills.insert.env import EnvWorld, InsertEnv, InsertEnvConfig, default_clearance_mm
    from skills.insert.scripted import ScriptedInsert
    from skills.insert.skill import InsertParams, InsertSkill

    cfg = InsertEnvConfig(task=_task_path(case), part=case["part"], max_seconds=timeout_s,
                          clearances_mm=None if case["clearance"] is None else (case["clearance"],))
    cfg = cfg.noise(noise_mm)
    env = InsertEnv(cfg)
    skills = {}
    for m in methods:
        skills[m] = (InsertSkill(strategy=ScriptedInsert()) if m == "scripted"
                     else InsertSkill(checkpoint=checkpoint, by_cad_kind=by_kind))
    res = {m: {"ok": 0, "n": 0, "failures": {}, "seconds": [], "outcomes": []} for m in methods}
    try:
        for s in seeds:
            for m in methods:
                env.reset(seed=s)
                ctx = _Ctx(env.backend, EnvWorld(env), env.task)
                params = InsertParams(case["part"], goal=env.frames.goal, timeout_s=timeout_s, release=False)
                r = run_to_completion(skills[m].execute(ctx, params), env.backend,
                                      max_steps=int(timeout_s * 125) + 50)
                d = res[m]
                d["n"] += 1
                d["outcomes"].append(int(r.ok))  # per seed, in seed order: paired comparisons
                if r.ok:
                    d["ok"] += 1
                    d["seconds"].append(round(float(r.details["seconds"]), 3))
                else:
                    d["failures"][r.reason] = d["failures"].get(r.reason, 0) + 1
        clearance = env.clearance_mm
    finally:
        env.close()
    for d in res.values():
        d["rate"] = d["ok"] / max(1, d["n"])
        d["mean_seconds"] = round(sum(d["seconds"]) / len(d["seconds"]), 2) if d["seconds"] else None
        del d["seconds"]
    return {"case": case["label"], "noise_mm": noise_mm, "noise_deg": noise_mm,
            "clearance_mm": clearance, "results": res}


def parse_by_kind(items: list[str] | None) -> dict[str, str]:
    """``--by-kind``: absent -> the library's routes; given empty -> none; ``KIND=ZIP`` pairs."""
    if items is None:
        from skills.library import LEARNED_BY_CAD_KIND

        return {k: str(v) for k, v in LEARNED_BY_CAD_KIND.items()}
    out = {}
    for it in items:
        kind, sep, path = it.partition("=")
        if not sep or not kind or not path:
            raise SystemExit(f"--by-kind: expected CAD_KIND=ZIP, got {it!r}")
        out[kind] = path
    return out


def _rel(path: str | Path) -> str:
    p = Path(path).resolve()
    return str(p.relative_to(REPO)) if p.is_relative_to(REPO) else str(path)


class _Ctx:
    def __init__(self, backend, world, task):
        self.backend, self.world, self.task = backend, world, task


def paired_lines(rows: list[dict]) -> list[str]:
    """Learned against scripted on the same seeds, where the goal error exceeds the clearance."""
    out = []
    for r in rows:
        res = r["results"]
        if not {"learned", "scripted"} <= set(res) or not _above_clearance(r):
            continue
        lo, so = res["learned"].get("outcomes"), res["scripted"].get("outcomes")
        if not lo or not so or len(lo) != len(so):
            continue
        b = sum(1 for x, y in zip(lo, so) if x and not y)
        c = sum(1 for x, y in zip(lo, so) if y and not x)
        p = mcnemar_p(b, c)
        verdict = "no significant difference" if p >= 0.05 else ("learned better" if b > c else "scripted better")
        out.append(f"| {r['case']} | {r['noise_mm']:g} | {100 * res['learned']['rate']:.0f} | "
                   f"{100 * res['scripted']['rate']:.0f} | {b} | {c} | {p:.3f} | {verdict} |")
    if not out:
        return []
    return ["", "## Learned against scripted, paired by seed (goal error above the clearance)", "",
            "b: seeds only the learned policy inserted; c: only the scripted baseline; p: two-sided "
            "exact McNemar test on (b, c).", "",
            "| joint | noise (mm, deg) | learned % | scripted % | b | c | p | at 5 % |",
            "|---|---|---|---|---|---|---|---|", *out]


def markdown(rows: list[dict], meta: dict) -> str:
    noises = sorted({r["noise_mm"] for r in rows})
    methods = sorted({m for r in rows for m in r["results"]}, key=lambda m: (m != "learned", m))
    labels = list(dict.fromkeys(r["case"] for r in rows))
    head = "| joint | clearance (mm) | " + " | ".join(f"{m} @ {n:g} mm/{n:g}°" for n in noises for m in methods) + " |"
    counts = sorted({d["n"] for r in rows for d in r["results"].values()})
    lines = [f"# INSERT: % inserted ({'/'.join(map(str, counts))} seeded trials per cell, "
             f"the same seeds for every method)", "",
             f"Command: `{meta.get('command')}`", "", head,
             "|" + "---|" * (2 + len(noises) * len(methods))]
    for lab in labels:
        cells, clr = [], ""
        for n in noises:
            row = next((r for r in rows if r["case"] == lab and r["noise_mm"] == n), None)
            if row:
                clr = "mesh" if row["clearance_mm"] is None else f"{row['clearance_mm']:g}"
            for m in methods:
                d = row["results"].get(m) if row else None
                if d is None:
                    cells.append("–")
                else:
                    txt = f"{100 * d['rate']:.0f}"
                    if _above_clearance(row) and len(methods) > 1 and m == "learned":
                        other = [row["results"][o]["rate"] for o in methods if o != m and o in row["results"]]
                        if other and d["rate"] > max(other):
                            txt = f"**{txt}**"
                    cells.append(txt)
        lines.append(f"| {lab} | {clr} | " + " | ".join(cells) + " |")
    lines += ["", "Bold: learned beats scripted where the goal error exceeds the clearance. "
              "Failure reasons per cell are in the JSON."]
    lines += paired_lines(rows)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["learned", "scripted"], choices=["learned", "scripted"])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed0", type=int, default=20_000)
    ap.add_argument("--noise", nargs="+", type=float, default=[0.0, 2.0, 4.0])
    ap.add_argument("--cases", nargs="*", default=None, help="labels (fmb/hexagon) or groups (fmb, beam, fmb0.5)")
    ap.add_argument("--task", default=None, help="a task file: its parts instead of the built-in "
                                                 "cases")
    ap.add_argument("--parts", nargs="+", default=None, help="with --task: these movable parts "
                                                            "(default: all)")
    ap.add_argument("--timeout", type=float, default=10.0, help="s per attempt")
    ap.add_argument("--checkpoint", default=str(REPO / "checkpoints" / "insert" / "insert_hexagon.zip"))
    ap.add_argument("--by-kind", nargs="*", default=None, metavar="CAD_KIND=ZIP",
                    help="learned: a policy per joint kind (default: the library's, "
                         "skills.library.LEARNED_BY_CAD_KIND); none given: --checkpoint for every part")
    ap.add_argument("--out", default=str(REPO / "results" / "insert_eval.json"))
    ap.add_argument("--merge", nargs="+", default=None, help="combine these JSONs into --out instead")
    ap.add_argument("--sidecar", default=None, help="also record the summary in this checkpoint sidecar JSON")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    command = "python bench/insert_eval.py " + " ".join(sys.argv[1:] if argv is None else argv)
    if args.merge:
        rows: dict = {}
        metas = []
        for f in args.merge:
            doc = json.loads(Path(f).read_text())
            metas.append(doc["meta"])
            for r in doc["rows"]:
                key = (r["case"], r["noise_mm"])
                rows.setdefault(key, {**r, "results": {}})["results"].update(r["results"])
        meta = {"command": command, "merged": metas, "trials": metas[0].get("trials")}
        doc = {"meta": meta, "rows": list(rows.values())}
    else:
        import torch

        torch.set_num_threads(1)
        seeds = list(range(args.seed0, args.seed0 + args.trials))
        meta = {"command": command, "trials": args.trials, "seeds": [seeds[0], seeds[-1]],
                "timeout_s": args.timeout, "checkpoint": _rel(args.checkpoint)}
        by_kind = parse_by_kind(args.by_kind)
        meta["by_cad_kind"] = {k: _rel(v) for k, v in by_kind.items()}
        doc = {"meta": meta, "rows": []}
        t0 = time.perf_counter()
        if args.parts and not args.task:
            raise SystemExit("--parts needs --task")
        for case in (task_cases(args.task, args.parts) if args.task else cases(args.cases)):
            for n in args.noise:
                row = run_case(case, args.methods, n, seeds, args.timeout, args.checkpoint, by_kind)
                doc["rows"].append(row)
                log.info("%-20s %g mm: %s  (%.0f s)", row["case"], n,
                         {m: f"{100 * d['rate']:.0f}% {d['failures']}" for m, d in row["results"].items()},
                         time.perf_counter() - t0)
                meta["wall_s"] = round(time.perf_counter() - t0, 1)
                out.write_text(json.dumps(doc, indent=1))
    out.write_text(json.dumps(doc, indent=1))
    out.with_suffix(".md").write_text(markdown(doc["rows"], doc["meta"]))
    if args.sidecar:
        side = Path(args.sidecar)
        data = json.loads(side.read_text())
        data["bench"] = {"meta": doc["meta"], "percent_inserted": [
            {"case": r["case"], "noise_mm": r["noise_mm"], "clearance_mm": r["clearance_mm"],
             **{m: round(100 * d["rate"], 1) for m, d in r["results"].items()}} for r in doc["rows"]]}
        side.write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
