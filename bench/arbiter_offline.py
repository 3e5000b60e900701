"""Offline imitation quality of the DiT arbiter: decision accuracy on held-out demonstrations
against the number of training demonstrations, and the ablations at 10 demonstrations
(no recovery demonstrations, diffusion head, mask off, history 1).

The held-out episodes are the same for every variant (the last successful episodes, half with
a failure and its recovery, half without) and never trained on. Accuracy
is reported over all held-out decisions, over the decisions taken after a failure (the
recoveries), and with the mask on and off at test time. This measures imitation, not task
success: the suites (`arch run scenarios/arch_*.yaml`) measure that.

    python bench/arbiter_offline.py --task tasks/beam.yaml \
        --data data/demos_beam_10.hdf5 data/demos_beam_recovery_20.hdf5 \
        --out results/arbiter_offline_beam.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arch_bt.demo.hdf5 import read_demos
from arch_bt.suite.runner import machine_info
from arch_bt.tasks import load_task
from arch_dit.dataset import episode_samples, to_batch
from arch_dit.features import TaskGraph
from arch_dit.train import TrainConfig, evaluate, fit, select_episodes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", type=Path, required=True)
    ap.add_argument("--data", type=Path, nargs="+", required=True)
    ap.add_argument("--holdout", type=int, default=4)
    ap.add_argument("--demos", type=int, nargs="+", default=[1, 2, 5, 10, 0])
    ap.add_argument("--epochs", type=int, default=150)
    ap.add_argument("--no-ablations", action="store_true")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    sets = [read_demos(p, lowdim=False) for p in args.data]
    vocab = sets[0].vocab
    task = load_task(args.task)
    graph = TaskGraph.from_task(task, vocab.parts)
    everything = select_episodes(sets, 0, True)
    # held out: the last successful episodes with a recovery and the last without, half each
    # (so that the recovery decisions are tested too)
    rec_all = [p for p in everything if int(sets[p[0]].episodes[p[1]].attrs["recoveries"]) > 0]
    clean_all = [p for p in everything if p not in rec_all]
    half = args.holdout // 2
    test_pairs = rec_all[len(rec_all) - half:] + clean_all[len(clean_all) - (args.holdout - half):]
    pool = [p for p in everything if p not in test_pairs]

    def samples(pairs, history):
        out = []
        for f, k in pairs:
            out += episode_samples(sets[f].episodes[k], graph, len(vocab.skills), history)
        return out

    def pick(n: int, recovery: bool) -> list[tuple[int, int]]:
        rec = [p for p in pool if int(sets[p[0]].episodes[p[1]].attrs["recoveries"]) > 0]
        clean = [p for p in pool if p not in rec]
        if not recovery:
            rec = []
        out = []
        while rec or clean:
            for q in (rec, clean):
                if q:
                    out.append(q.pop(0))
        return out[:n] if n else out

    def run(name: str, cfg: TrainConfig, pairs) -> dict:
        t0 = time.perf_counter()
        train = to_batch(samples(pairs, cfg.history))
        test_s = samples(test_pairs, cfg.history)
        test = to_batch(test_s)
        model, _ = fit(cfg, train, len(vocab.skills))
        # decisions taken after a failure: the trigger one-hot sits after position 16 of glob
        trig = test.glob[:, 16:19].argmax(1)
        after = (trig == 2).nonzero().squeeze(1)
        row = {"variant": name, "demos": len(pairs), "train_decisions": len(train),
               "config": dataclasses.asdict(cfg),
               "test": evaluate(model, test, cfg.mask),
               "test_mask_off": evaluate(model, test, False),
               "test_after_failure": evaluate(model, test.subset(after), cfg.mask)
               if len(after) else {"n": 0},
               "wall_s": round(time.perf_counter() - t0, 1)}
        print(f"{name:>24}  demos {len(pairs):2d}  acc {row['test']['accuracy']:.3f}  "
              f"after-failure {row['test_after_failure'].get('accuracy', float('nan')):.3f} "
              f"({row['test_after_failure']['n']})  mask-off {row['test_mask_off']['accuracy']:.3f}"
              f"  {row['wall_s']} s", flush=True)
        return row

    base = TrainConfig(task=str(args.task), epochs=args.epochs, threads=1)
    rows = []
    for n in args.demos:
        rows.append(run(f"demos={n or 'all'}", base, pick(n, True)))
    if not args.no_ablations:
        ten = pick(10, True)
        rows.append(run("no recovery demos", base, pick(10, False)))
        rows.append(run("diffusion head", dataclasses.replace(base, head="diffusion"), ten))
        rows.append(run("mask off", dataclasses.replace(base, mask=False), ten))
        rows.append(run("history 1", dataclasses.replace(base, history=1), ten))
    out = {"command": "python " + " ".join(sys.argv), "task": task.name,
           "data": [str(p) for p in args.data],
           "test_episodes": [f"{args.data[f].name}:{sets[f].episodes[k].name}"
                             for f, k in test_pairs],
           "test_decisions": len(samples(test_pairs, 4)), "rows": rows,
           "machine": machine_info()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
