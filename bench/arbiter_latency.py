"""Decision latency of the DiT arbiter on one CPU core (torch.set_num_threads(1)): the policy's
whole ``decide`` (features, forward pass, parameters) on recorded decisions, for the
classifier head and for the diffusion head with DDIM sampling of the PLACE parameters at
several step counts; and, given suite output folders, the latencies the traces recorded.

    python bench/arbiter_latency.py --checkpoint checkpoints/arbiter/beam.pt \
        --data data/demos_beam_10.hdf5 --runs runs/arch_beam --out results/arbiter_latency.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arch_bt.demo.hdf5 import read_demos
from arch_bt.demo.schema import OBS_KEYS
from arch_bt.suite.runner import machine_info
from arch_bt.tasks import load_task
from arch_dit.checkpoint import load_checkpoint, save_checkpoint
from arch_dit.features import HistoryItem, TaskGraph, build_sample
from arch_dit.model import ArbiterDiT
from arch_dit.policy import DiTPolicy


def _pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs), q)) if xs else float("nan")


def time_model(model: ArbiterDiT, samples: list[dict], with_params: bool, policy: DiTPolicy,
               repeats: int) -> list[float]:
    out = []
    b = {k: torch.as_tensor(v).unsqueeze(0) for k, v in samples[0].items()}
    with torch.no_grad():  # warm-up (imports, first allocations): not timed
        _, o = model.logits(b["part"], b["glob"], b["hist"], b["hist_pad"], b["offered"],
                            b["feasible"], True)
        if with_params:
            policy._params(b, o, 2, 0)
    for _ in range(repeats):
        for s in samples:
            t0 = time.perf_counter()
            b = {k: torch.as_tensor(v).unsqueeze(0) for k, v in s.items()}
            with torch.no_grad():
                z, o = model.logits(b["part"], b["glob"], b["hist"], b["hist_pad"],
                                    b["offered"], b["feasible"], True)
                if with_params:
                    policy._params(b, o, 2, 0)
            out.append((time.perf_counter() - t0) * 1000.0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--task", type=Path, default=None)
    ap.add_argument("--runs", type=Path, nargs="*", default=[])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    loaded = load_checkpoint(args.checkpoint)
    task = load_task(args.task or Path("tasks") / f"{loaded.task}.yaml")
    ds = read_demos(args.data, lowdim=False)
    graph = TaskGraph.from_task(task, ds.vocab.parts)
    samples = []
    for ep in ds.episodes[:3]:
        for i in range(len(ep)):
            obs = {k: ep.obs[k][i] for k in OBS_KEYS}
            past = [HistoryItem(int(ep.actions[j, 0]), int(ep.actions[j, 1]),
                                int(ep.outcome[j]), ep.outcome_reason[j],
                                np.zeros(loaded.model.cfg.f_glob)) for j in range(i)]
            samples.append(build_sample(obs, past, graph, len(ds.vocab.skills),
                                        loaded.model.cfg.history))
    rows = {}
    pol = DiTPolicy(loaded, task)
    lat = time_model(loaded.model, samples, False, pol, args.repeats)
    rows["classifier: choice"] = lat
    lat = time_model(loaded.model, samples, True, pol, args.repeats)
    rows["classifier: choice + regressed PLACE parameters"] = lat
    cfg = {**loaded.model.cfg.to_dict(), "head": "diffusion"}
    for steps in (4, 10, 16, 128):
        from arch_dit.model import DiTConfig

        m = ArbiterDiT(DiTConfig(**{**cfg, "sample_steps": steps})).eval()
        tmp = Path("/tmp") / f"arbiter_latency_diffusion_{steps}.pt"
        save_checkpoint(tmp, m, loaded.vocab, loaded.task, {"param_samples": {"PLACE": 99}})
        dpol = DiTPolicy(load_checkpoint(tmp), task)
        rows[f"diffusion: choice + DDIM {steps} steps"] = time_model(
            dpol.model, samples, True, dpol, 1 if steps == 128 else args.repeats)
    table = {k: {"median_ms": round(statistics.median(v), 2), "p95_ms": round(_pct(v, 95), 2),
                 "n": len(v)} for k, v in rows.items()}
    traced = []
    for run in args.runs:
        for tr in sorted((run / "traces").glob("*.jsonl")):
            for line in tr.read_text().splitlines():
                if '"type":"decision"' in line:
                    d = json.loads(line)
                    ms = (d.get("policy_info") or {}).get("latency_ms")
                    if ms is not None:
                        traced.append(float(ms))
    if traced:
        table["suite traces (whole decide, 1 thread per worker)"] = {
            "median_ms": round(statistics.median(traced), 2), "p95_ms": round(_pct(traced, 95), 2),
            "n": len(traced), "runs": [str(r) for r in args.runs]}
    for k, v in table.items():
        print(f"{k:>55}: median {v['median_ms']:7.2f} ms  p95 {v['p95_ms']:7.2f} ms  (n={v['n']})")
    out = {"command": "python " + " ".join(sys.argv), "checkpoint": str(args.checkpoint),
           "threads": 1, "latency": table, "machine": machine_info()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
