"""Task success of the DiT arbiter in the loop against the number of demonstrations, and the
ablations at the shipped 10 demonstrations (no recovery demonstrations, diffusion head, mask
off, history 1): each variant is trained (``arch_dit.train``, the shipped config with one
change), then run as a suite on the evaluation seeds with perception on, and compared with the
shipped arbiter on the same seeds (Wilson 95 % intervals, exact McNemar).

    python bench/arbiter_sr.py --suite scenarios/arch_beam.yaml \\
        --config arch_dit/configs/beam.yaml \\
        --data data/demos_beam_10.hdf5 data/demos_beam_recovery_20.hdf5 \\
        --trials 20 --out results/arbiter/sr_beam.json

The variant ``demos=10`` *is* the shipped checkpoint (its config), so it is not retrained:
``--baseline-run`` may name a finished run of the shipped suite on the same seeds (a folder or
a committed results JSON) instead of running it again. Checkpoints and suite runs go under
``--work`` (default ``runs/arbiter_sr/<suite name>``); a finished variant is not re-run
(``arch run --resume``). Nothing here tunes anything: every variant's config is fixed above
and the seeds are the suite's own, never used to choose a variant.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from arch_bt.suite.metrics import summarize  # noqa: E402
from arch_bt.suite.runner import machine_info, record_from_json  # noqa: E402
from arch_bt.suite.stats import mcnemar_p, wilson  # noqa: E402


@dataclass(frozen=True)
class Variant:
    name: str
    overrides: tuple[str, ...]  # KEY=VALUE on the shipped training config
    demos: int | None = None  # for the SR-against-demonstrations curve
    policy: tuple[tuple[str, object], ...] = ()  # options of the DiT policy in the suite


VARIANTS = (
    Variant("demos=1", ("demos=1",), 1),
    Variant("demos=2", ("demos=2",), 2),
    Variant("demos=5", ("demos=5",), 5),
    Variant("demos=10", (), 10),  # the shipped checkpoint
    Variant("demos=20", ("demos=20",), 20),
    Variant("no recovery demos", ("recovery_demos=false",)),
    Variant("diffusion head", ("head=diffusion",)),
    Variant("mask off", ("mask=false",), policy=(("mask", False),)),  # trained and run
    Variant("history 1", ("history=1",)),
)
SHIPPED = "demos=10"


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _trials(run: Path) -> dict[int, dict]:
    res = run if run.is_file() else run / "results.json"
    if res.is_file():
        rows = json.loads(res.read_text())["trials"]
    else:
        rows = [json.loads(p.read_text()) for p in sorted((run / "trials").glob("*.json"))]
    return {int(t["seed"]): t for t in rows}


def _summary(trials: list[dict]) -> dict:
    recs = [record_from_json(t) for t in trials]
    k = sum(r.success for r in recs)
    lo, hi = wilson(k, len(recs))
    s = summarize(recs)
    return {"trials": len(recs), "successes": k, "sr": round(k / len(recs), 3),
            "sr_wilson95": [round(lo, 3), round(hi, 3)], "spl": round(s.spl, 3)}


def _suite_for(base: Path, checkpoint: Path, variant: Variant, out: Path) -> Path:
    """The base suite with another checkpoint and policy options (paths made absolute)."""
    doc = yaml.safe_load(base.read_text())
    name = variant.name
    for key in ("task", "tree"):
        doc[key] = str((base.parent / doc[key]).resolve())
    doc["policy"]["options"]["checkpoint"] = str(checkpoint.resolve())
    doc["policy"]["options"].update(dict(variant.policy))
    doc["name"] = f"{doc['name']}_{_slug(name)}"
    doc["description"] = f"{doc.get('description', '')} [variant: {name}]"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# written by bench/arbiter_sr.py\n" + yaml.safe_dump(doc, sort_keys=False))
    return out


def _train(variant: Variant, args: argparse.Namespace, ckpt: Path) -> dict:
    from arch_dit.train import load_config, train_arbiter

    if not ckpt.is_file():
        cfg = load_config(args.config, list(variant.overrides))
        train_arbiter(list(args.data), ckpt, cfg, None,
                      command=f"bench/arbiter_sr.py variant {variant.name!r}")
    side = json.loads(ckpt.with_suffix(".json").read_text())
    return {"checkpoint": str(ckpt), "episodes_used": len(side["episodes_used"]),
            "train_wall_s": side["wall_s"], "metrics": side["metrics"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", type=Path, required=True, help="the shipped DiT suite")
    ap.add_argument("--config", type=Path, required=True, help="the shipped training config")
    ap.add_argument("--data", type=Path, nargs="+", required=True)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variants", nargs="+", default=[v.name for v in VARIANTS])
    ap.add_argument("--baseline-run", type=Path, help="a finished run of the shipped suite")
    ap.add_argument("--work", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    known = {v.name: v for v in VARIANTS}
    unknown = [n for n in args.variants if n not in known]
    if unknown:
        ap.error(f"unknown variants {unknown}; expected some of {list(known)}")
    base = yaml.safe_load(args.suite.read_text())
    shipped_ckpt = (args.suite.parent / base["policy"]["options"]["checkpoint"]).resolve()
    work = args.work or ROOT / "runs" / "arbiter_sr" / base["name"]
    seeds = list(range(int(base["seed"]), int(base["seed"]) + args.trials))
    rows, by_variant = [], {}
    command = "python bench/arbiter_sr.py " + " ".join(sys.argv[1:] if argv is None else argv)

    def write() -> None:  # after every variant: a stopped run keeps what it measured
        ref = by_variant.get(SHIPPED)
        for row in rows:
            if ref is None or row["variant"] == SHIPPED:
                continue
            mine = by_variant[row["variant"]]
            a = sum(1 for s in seeds if mine[s]["success"] and not ref[s]["success"])
            b = sum(1 for s in seeds if ref[s]["success"] and not mine[s]["success"])
            row["vs_shipped"] = {"variant_only": a, "shipped_only": b,
                                 "mcnemar_p": round(mcnemar_p(a, b), 4)}
        out = {"suite": str(args.suite), "config": str(args.config),
               "data": [str(p) for p in args.data], "seeds": [seeds[0], seeds[-1]],
               "trials": args.trials, "command": command, "machine": machine_info(),
               "variants_requested": list(args.variants), "rows": rows}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))

    for name in args.variants:
        v = known[name]
        t0 = time.perf_counter()
        if v.name == SHIPPED:
            info = {"checkpoint": str(shipped_ckpt.relative_to(ROOT)), "shipped": True}
        else:
            info = _train(v, args, work / f"{_slug(v.name)}.pt")
        if v.name == SHIPPED and args.baseline_run is not None:
            trials = _trials(args.baseline_run)
            info["run"] = str(args.baseline_run)
        else:
            ckpt = shipped_ckpt if v.name == SHIPPED else Path(info["checkpoint"])
            run = work / _slug(v.name)
            suite = _suite_for(args.suite, ckpt, v, work / f"{_slug(v.name)}.yaml")
            subprocess.run([sys.executable, "-m", "arch_bt.cli", "run", str(suite), "--trials",
                            str(args.trials), "--workers", str(args.workers), "--out", str(run),
                            "--resume"], check=True, cwd=ROOT)
            trials = _trials(run)
            info["run"] = str(run)
        missing = [s for s in seeds if s not in trials]
        if missing:
            raise SystemExit(f"{info['run']}: no trials for seeds {missing[:5]}...")
        by_variant[v.name] = {s: trials[s] for s in seeds}
        rows.append({"variant": v.name, "overrides": list(v.overrides), "demos": v.demos,
                     "policy_options": dict(v.policy),
                     **info, **_summary([trials[s] for s in seeds]),
                     "wall_s": round(time.perf_counter() - t0, 1)})
        print(f"{v.name}: {rows[-1]['successes']}/{len(seeds)}", flush=True)
        write()
    write()
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
