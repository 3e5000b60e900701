"""Paired comparison of suite runs on the same seeds: SR and SPL of each with Wilson 95 %
intervals, and for every pair the exact McNemar test on the seeds both ran.

    python bench/compare_suites.py runs/arch_beam runs/beam_perception50 \
        --names "DiT (learned)" "oracle (privileged)" --out results/arch_beam_vs_oracle.json

``--html PAGE`` also writes the comparison as a page (SR with Wilson whiskers and SPL, overall and
per part; the McNemar tests; links to each run's report.html).

Each argument is a suite output folder (``results.json`` or, for a run in progress, its
``trials/*.json``), or a suite's results JSON itself (those committed under ``results/``). ``--by-part`` adds the same comparison per spawned part (the FMB pegs of a
``per_part`` suite)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arch_bt.suite.metrics import summarize
from arch_bt.suite.runner import record_from_json
from arch_bt.suite.stats import mcnemar_p, wilson


def load(run: Path) -> dict:
    res = run if run.is_file() else run / "results.json"
    trials = []
    suite = {}
    if res.is_file():
        d = json.loads(res.read_text())
        trials, suite = d["trials"], d["suite"]
    else:
        trials = [json.loads(p.read_text()) for p in sorted((run / "trials").glob("*.json"))]
    return {"suite": suite, "by_seed": {int(t["seed"]): t for t in trials}}


def summary(by_seed: dict, seeds: list[int]) -> dict:
    recs = [record_from_json(by_seed[s]) for s in seeds]
    k = sum(1 for r in recs if r.success)
    lo, hi = wilson(k, len(seeds))
    s = summarize(recs) if recs else None
    return {"trials": len(seeds), "successes": k, "sr": k / len(seeds) if seeds else 0.0,
            "sr_wilson95": [round(lo, 3), round(hi, 3)],
            "spl": round(s.spl, 3) if s else 0.0,
            "grasped": round(s.grasped, 3) if s and s.grasped is not None else None,
            "inserted": round(s.inserted, 3) if s and s.inserted is not None else None}


def _parts(trial: dict) -> str:
    return "+".join((trial.get("extra") or {}).get("parts") or ["all"])


def by_part(names: list[str], runs: list[dict], common: list[int]) -> dict:
    """The paired comparison restricted to the seeds whose trial spawned each part."""
    first = runs[0]["by_seed"]
    groups: dict[str, list[int]] = {}
    for s in common:
        groups.setdefault(_parts(first[s]), []).append(s)
    out = {}
    for part, seeds in groups.items():
        entry = {"paired_seeds": len(seeds), "runs": {}, "pairs": []}
        for name, r in zip(names, runs):
            entry["runs"][name] = summary(r["by_seed"], seeds)
        for i in range(len(runs)):
            for j in range(i + 1, len(runs)):
                a, b = runs[i]["by_seed"], runs[j]["by_seed"]
                only_a = sum(1 for s in seeds if a[s]["success"] and not b[s]["success"])
                only_b = sum(1 for s in seeds if b[s]["success"] and not a[s]["success"])
                entry["pairs"].append({
                    "a": names[i], "b": names[j], "a_only": only_a, "b_only": only_b,
                    "mcnemar_p": round(mcnemar_p(only_a, only_b), 4),
                    "sr_difference_points": round(100 * (entry["runs"][names[i]]["sr"]
                                                         - entry["runs"][names[j]]["sr"]), 1)})
        out[part] = entry
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--names", nargs="+", default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--by-part", action="store_true",
                    help="also compare per spawned part (per_part suites: the FMB pegs)")
    ap.add_argument("--html", type=Path, default=None,
                    help="also a page: SR (Wilson 95 %%) and SPL bars, the McNemar tests, links "
                         "to each run's report.html")
    args = ap.parse_args(argv)
    names = args.names or [r.name for r in args.runs]
    runs = [load(r) for r in args.runs]
    common = sorted(set.intersection(*(set(r["by_seed"]) for r in runs)))
    out = {"command": "python " + " ".join(sys.argv), "paired_seeds": len(common),
           "seed_range": [common[0], common[-1]] if common else [], "runs": {}, "pairs": []}
    for name, path, r in zip(names, args.runs, runs):
        out["runs"][name] = {"folder": str(path), "all": summary(r["by_seed"], sorted(r["by_seed"])),
                             "paired": summary(r["by_seed"], common),
                             "policy": r["suite"].get("policy", {})}
    for i in range(len(runs)):
        for j in range(i + 1, len(runs)):
            a, b = runs[i]["by_seed"], runs[j]["by_seed"]
            only_a = sum(1 for s in common if a[s]["success"] and not b[s]["success"])
            only_b = sum(1 for s in common if b[s]["success"] and not a[s]["success"])
            out["pairs"].append({"a": names[i], "b": names[j], "a_only": only_a,
                                 "b_only": only_b, "mcnemar_p": round(mcnemar_p(only_a, only_b), 4),
                                 "sr_difference_points": round(100 * (
                                     out["runs"][names[i]]["paired"]["sr"]
                                     - out["runs"][names[j]]["paired"]["sr"]), 1)})
    if args.by_part:
        out["by_part"] = by_part(names, runs, common)
        for part, v in out["by_part"].items():
            cells = ", ".join(f"{n} {100 * r['sr']:.0f} % [{100 * r['sr_wilson95'][0]:.0f}, "
                              f"{100 * r['sr_wilson95'][1]:.0f}]" for n, r in v["runs"].items())
            gaps = "; ".join(f"{pr['a']} - {pr['b']} {pr['sr_difference_points']:+.0f} points "
                             f"(p = {pr['mcnemar_p']})" for pr in v["pairs"])
            print(f"{part:>14} ({v['paired_seeds']} seeds): {cells}; {gaps}")
    for name, v in out["runs"].items():
        p = v["paired"]
        print(f"{name:>28}: SR {100 * p['sr']:.0f} % [{100 * p['sr_wilson95'][0]:.0f}, "
              f"{100 * p['sr_wilson95'][1]:.0f}] on {p['trials']} paired seeds, SPL {p['spl']:.3f}")
    for pr in out["pairs"]:
        print(f"{pr['a']} vs {pr['b']}: {pr['sr_difference_points']:+.1f} points, only "
              f"{pr['a']} {pr['a_only']}, only {pr['b']} {pr['b_only']}, exact McNemar "
              f"p = {pr['mcnemar_p']}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))
    if args.html:
        import os

        from arch_bt.suite.compare_html import comparison_html

        reports = {n: os.path.relpath(p / "report.html", args.html.parent.resolve())
                   for n, p in zip(names, (r.resolve() for r in args.runs))
                   if (p / "report.html").is_file()}
        args.html.parent.mkdir(parents=True, exist_ok=True)
        args.html.write_text(comparison_html(out, reports))
    return 0


if __name__ == "__main__":
    sys.exit(main())
