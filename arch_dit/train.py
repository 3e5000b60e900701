"""Train the DiT arbiter from demonstrations: a typed, frozen config (YAML, strict), a fixed seed
and deterministic kernels, a held-out split of whole episodes for the validation accuracy,
TensorBoard logs, and a checkpoint with a sidecar (command, seed, data hashes, epochs, losses,
accuracy).

``arch train arbiter data/demos_beam.hdf5 --out checkpoints/arbiter/beam.pt --config
arch_dit/configs/beam.yaml`` (see :class:`TrainConfig` for the keys).
"""

from __future__ import annotations

import json
import logging
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F

from arch_bt.demo.hdf5 import DemoSet, read_demos
from arch_bt.demo.schema import PARAM_SPACES
from arch_bt.errors import ArchError, ConfigError, ConfigIssue
from arch_dit.checkpoint import save_checkpoint
from arch_dit.dataset import Batch, episode_samples, to_batch
from arch_dit.features import TaskGraph, f_glob_dim, f_hist_dim, f_part_dim
from arch_dit.model import PRESETS, ArbiterDiT, DiTConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    task: str = ""  # task file the demonstrations are of (its dependency graph feeds features)
    seed: int = 0
    epochs: int = 300
    batch_size: int = 32
    lr: float = 3e-4
    weight_decay: float = 1e-4
    preset: str = "seed"  # model size (arch_dit.model.PRESETS)
    history: int = 4  # previous decisions in the token sequence
    head: str = "classifier"  # "classifier" | "diffusion"
    mask: bool = True  # infeasible options masked before the softmax (training and use)
    diffusion_steps: int = 128
    sample_steps: int = 10
    param_weight: float = 1.0
    demos: int = 0  # use this many demonstrations (0: all), half with a recovery where possible
    recovery_demos: bool = True  # False: only episodes without a failure (ablation)
    only_successful: bool = True  # imitate only episodes that truly assembled the task
    val_episodes: int = 2  # held out for the validation accuracy
    refit_all: bool = True  # after validating, train again on every selected episode and ship it
    threads: int = 2


#: training configs name their task relative to the repository root (whatever the working
#: directory of ``arch train``)
REPO_ROOT = Path(__file__).resolve().parents[1]


def task_path(task: str) -> Path:
    p = Path(task)
    return p if p.is_absolute() else REPO_ROOT / p


def load_config(path: str | Path | None, overrides: list[str]) -> TrainConfig:
    """Config from YAML (unknown keys and bad values are errors with file and key), then
    ``KEY=VALUE`` overrides."""
    from arch_bt.yamlio import Issues, Section, load_yaml

    fields = TrainConfig.__dataclass_fields__
    values: dict[str, Any] = {}
    issues: list[ConfigIssue] = []
    if path is not None:
        doc = load_yaml(path)
        iss = Issues()
        root = Section.root(doc, iss)
        root.check_keys(optional=list(fields))
        for k, _ in root.items():
            if k in fields:
                values[k] = root.raw(k)
        iss.raise_if_any()
    for o in overrides:
        k, sep, v = o.partition("=")
        if not sep or k not in fields:
            issues.append(ConfigIssue("--set", k, None, f"expected KEY=VALUE with KEY one of "
                                                        f"{', '.join(fields)}; got {o!r}"))
            continue
        values[k] = _parse(v)
    cfg_file = str(path) if path else "--set"
    out: dict[str, Any] = {}
    for k, v in values.items():
        want = type(getattr(TrainConfig(), k))
        if want is bool and not isinstance(v, bool):
            issues.append(ConfigIssue(cfg_file, k, None, f"expected true or false, got {v!r}"))
        elif want is int and (isinstance(v, bool) or not isinstance(v, int)):
            issues.append(ConfigIssue(cfg_file, k, None, f"expected an integer, got {v!r}"))
        elif want is float and (isinstance(v, bool) or not isinstance(v, (int, float))):
            issues.append(ConfigIssue(cfg_file, k, None, f"expected a number, got {v!r}"))
        elif want is str and not isinstance(v, str):
            issues.append(ConfigIssue(cfg_file, k, None, f"expected a string, got {v!r}"))
        else:
            out[k] = float(v) if want is float else v
    cfg = TrainConfig(**out)
    checks = [("head", cfg.head in ("classifier", "diffusion"), "classifier or diffusion"),
              ("preset", cfg.preset in PRESETS, f"one of {', '.join(PRESETS)}"),
              ("epochs", cfg.epochs >= 1, "at least 1"), ("batch_size", cfg.batch_size >= 1,
                                                          "at least 1"),
              ("history", 0 <= cfg.history <= 32, "0..32"), ("lr", cfg.lr > 0, "positive"),
              ("val_episodes", cfg.val_episodes >= 0, "0 or more"),
              ("demos", cfg.demos >= 0, "0 (all) or more"),
              ("sample_steps", 1 <= cfg.sample_steps <= cfg.diffusion_steps,
               "1..diffusion_steps")]
    issues += [ConfigIssue(cfg_file, k, None, f"expected {want}, got {getattr(cfg, k)!r}")
               for k, ok, want in checks if not ok]
    if issues:
        raise ConfigError(issues)
    return cfg


def _parse(v: str) -> Any:
    import yaml

    return yaml.safe_load(v)


class TrainError(ArchError):
    """Demonstrations that cannot be trained on (none, mismatched vocabularies)."""


def select_episodes(sets: list[DemoSet], n: int, recovery: bool, only_successful: bool = True
                    ) -> list[tuple[int, int]]:
    """(file, episode) pairs: ``n`` episodes (0 = all), alternating a recovery episode and a
    clean one while both last (the paper's half-and-half), in file order; with
    ``only_successful``, episodes that did not truly assemble the task are left out."""
    rec, clean = [], []
    for f, ds in enumerate(sets):
        for k, ep in enumerate(ds.episodes):
            if only_successful and not ep.attrs.get("success"):
                continue
            (rec if int(ep.attrs.get("recoveries", 0)) > 0 else clean).append((f, k))
    if not recovery:
        rec = []
    out: list[tuple[int, int]] = []
    while rec or clean:
        for pool in (rec, clean):
            if pool:
                out.append(pool.pop(0))
    return out[:n] if n else out


def _model_config(cfg: TrainConfig, n_skills: int) -> DiTConfig:
    return DiTConfig(n_skills=n_skills, f_part=f_part_dim(n_skills), f_glob=f_glob_dim(),
                     f_hist=f_hist_dim(n_skills), history=cfg.history, head=cfg.head,
                     diffusion_steps=cfg.diffusion_steps, sample_steps=cfg.sample_steps,
                     **PRESETS[cfg.preset])


def _targets(b: Batch) -> torch.Tensor:
    n1 = b.offered.shape[2]
    return b.skill * n1 + b.part_idx  # (B,)


def _losses(model: ArbiterDiT, b: Batch, cfg: TrainConfig, sched: Any,
            gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
    z, o = model.logits(b.part, b.glob, b.hist, b.hist_pad, b.offered, b.feasible, cfg.mask)
    flat = z.flatten(1)  # (B, S * (N + 1))
    ce = F.cross_entropy(flat, _targets(b))
    has = b.params_mask.any(1)  # (B,)
    pl = torch.zeros(())
    if has.any():
        x0 = model.norm_params(b.params)  # (B, P)
        m = b.params_mask
        if cfg.head == "classifier":
            pred = model.params_from(o, b.skill, b.part_idx)
            pl = (((pred - x0) ** 2) * m).sum() / m.sum()
        else:
            idx = has.nonzero().squeeze(1)
            t = torch.randint(0, cfg.diffusion_steps, (len(idx),), generator=gen)
            noise = torch.randn(x0[idx].shape, generator=gen) * m[idx]
            x_t = sched.add_noise(x0[idx] * m[idx], noise, t)
            eps = model.denoise(b.part[idx], b.glob[idx], b.hist[idx], b.hist_pad[idx],
                                b.skill[idx], b.part_idx[idx], x_t, t)
            pl = (((eps - noise) ** 2) * m[idx]).sum() / m[idx].sum()
    loss = ce + cfg.param_weight * pl
    return loss, {"ce": float(ce.detach()), "param": float(pl.detach())}


@torch.no_grad()
def evaluate(model: ArbiterDiT, b: Batch, mask: bool) -> dict[str, float]:
    model.eval()
    if len(b) == 0:
        return {"accuracy": float("nan"), "n": 0}
    z, o = model.logits(b.part, b.glob, b.hist, b.hist_pad, b.offered, b.feasible, mask)
    pred = z.flatten(1).argmax(1)
    acc = float((pred == _targets(b)).float().mean())
    out: dict[str, float] = {"accuracy": acc, "n": len(b)}
    has = b.params_mask.any(1)
    if has.any() and model.cfg.head == "classifier":
        p = model.params_from(o, b.skill, b.part_idx)
        x = p * model.norm_params.std + model.norm_params.mean
        err = (x[has, :3] - b.params[has, :3]).norm(dim=1)
        out["place_position_error_m"] = float(err.median())
        out["n_params"] = int(has.sum())
    return out


def fit(cfg: TrainConfig, train: Batch, n_skills: int, logdir: Path | None = None,
        val: Batch | None = None) -> tuple[ArbiterDiT, list[dict[str, float]]]:
    torch.manual_seed(cfg.seed)
    torch.use_deterministic_algorithms(True)
    gen = torch.Generator().manual_seed(cfg.seed)
    model = ArbiterDiT(_model_config(cfg, n_skills))
    flat = lambda x: x.reshape(-1, x.shape[-1])
    model.norm_part.fit(flat(train.part))
    model.norm_glob.fit(train.glob)
    real = ~train.hist_pad
    if real.any():
        model.norm_hist.fit(train.hist[real])
    has = train.params_mask.any(1)
    if has.sum() > 1:
        model.norm_params.fit(train.params[has])
    sched = None
    if cfg.head == "diffusion":
        from diffusers import DDPMScheduler

        sched = DDPMScheduler(num_train_timesteps=cfg.diffusion_steps,
                              beta_schedule="squaredcos_cap_v2", clip_sample=False)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    writer = None
    if logdir is not None:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(logdir))
    curve = []
    n = len(train)
    step = 0
    for epoch in range(cfg.epochs):
        model.train()
        perm = torch.randperm(n, generator=gen)
        tot = {"ce": 0.0, "param": 0.0}
        for i in range(0, n, cfg.batch_size):
            b = train.subset(perm[i:i + cfg.batch_size])
            loss, parts = _losses(model, b, cfg, sched, gen)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            for k in tot:
                tot[k] += parts[k] * len(b) / n
        if epoch % 25 == 0 or epoch == cfg.epochs - 1:
            row = {"epoch": epoch, **tot, "train_accuracy": evaluate(model, train, cfg.mask)
                   ["accuracy"]}
            if val is not None and len(val):
                row["val_accuracy"] = evaluate(model, val, cfg.mask)["accuracy"]
            curve.append(row)
            if writer is not None:
                for k, v in row.items():
                    if k != "epoch":
                        writer.add_scalar(k, v, epoch)
    if writer is not None:
        writer.close()
    model.eval()
    return model, curve


def train_arbiter(data: list[Path], out: Path, cfg: TrainConfig, logdir: Path | None = None,
                  command: str = "") -> dict[str, Any]:
    """Train, validate on held-out episodes, save the checkpoint and its sidecar."""
    if not cfg.task:
        raise ConfigError([ConfigIssue("config", "task", None,
                                       "expected the task file of the demonstrations")])
    from arch_bt.tasks import load_task

    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    sets = [read_demos(p, lowdim=False) for p in data]
    vocab = sets[0].vocab
    for p, ds in zip(data, sets):
        if ds.vocab != vocab:
            raise TrainError(f"{p}: parts {ds.vocab.parts} / skills {ds.vocab.skills} differ "
                             f"from {data[0]}'s {vocab.parts} / {vocab.skills}")
    task = load_task(task_path(cfg.task))
    missing = [p for p in vocab.parts if p not in task.order]
    if missing:  # a suite may spawn a subset of the task's parts (the FMB Hexagon alone)
        raise TrainError(f"{cfg.task}: has no parts {', '.join(missing)} of the "
                         f"demonstrations ({', '.join(vocab.parts)})")
    graph = TaskGraph.from_task(task, vocab.parts)
    chosen = select_episodes(sets, cfg.demos, cfg.recovery_demos, cfg.only_successful)
    if not chosen:
        raise TrainError(f"{', '.join(map(str, data))}: no episodes to train on")

    def batch(pairs: list[tuple[int, int]]) -> Batch:
        samples = []
        for f, k in pairs:
            samples += episode_samples(sets[f].episodes[k], graph, len(vocab.skills),
                                       cfg.history)
        return to_batch(samples)

    n_val = min(cfg.val_episodes, max(len(chosen) - 1, 0))
    # the held-out episodes: every k-th of the selection (both kinds end up in each split)
    val_pairs = chosen[len(chosen) - n_val:] if n_val else []
    train_pairs = [p for p in chosen if p not in val_pairs]
    train_b, val_b = batch(train_pairs), batch(val_pairs) if val_pairs else None
    model, curve = fit(cfg, train_b, len(vocab.skills), logdir, val_b)
    metrics = {"train": evaluate(model, train_b, cfg.mask),
               "val": evaluate(model, val_b, cfg.mask) if val_b is not None else {}}
    final_curve = curve
    if cfg.refit_all and val_pairs:
        all_b = batch(chosen)
        model, final_curve = fit(cfg, all_b, len(vocab.skills), None, None)
        metrics["refit_all_train"] = evaluate(model, all_b, cfg.mask)
    wall = time.perf_counter() - t0
    names = lambda pairs: [f"{data[f].name}:{sets[f].episodes[k].name}"
                           for f, k in pairs]
    shipped_b = batch(chosen) if cfg.refit_all and val_pairs else train_b
    has = shipped_b.params_mask.any(1)
    param_samples = {s: int((has & (shipped_b.skill == i)).sum())
                     for i, s in enumerate(vocab.skills) if s in PARAM_SPACES}
    train_info = {"config": asdict(cfg), "episodes": names(chosen),
                  "val_episodes": names(val_pairs), "metrics": metrics,
                  "param_samples": param_samples}
    save_checkpoint(out, model, vocab, task.name, train_info)
    sidecar = {
        "command": command, "seed": cfg.seed, "task": task.name,
        "data": [{"file": str(p), "sha256": ds.sha256, "episodes": len(ds.episodes)}
                 for p, ds in zip(data, sets)],
        "episodes_used": names(chosen), "validation_episodes": names(val_pairs),
        "samples": {"train": len(train_b), "val": len(val_b) if val_b is not None else 0},
        "epochs": cfg.epochs, "config": asdict(cfg), "model": model.cfg.to_dict(),
        "parameters": sum(p.numel() for p in model.parameters()),
        "param_samples": param_samples,
        "metrics": metrics, "curve": curve,
        "final_curve": final_curve if final_curve is not curve else [],
        "shipped": "refit on every selected episode" if cfg.refit_all and val_pairs
        else "the validated model", "wall_s": round(wall, 1),
        "vocab": {"parts": list(vocab.parts), "skills": list(vocab.skills)},
    }
    out.with_suffix(".json").write_text(json.dumps(sidecar, indent=1))
    return sidecar


def train_from_cli(args: Any) -> int:
    cfg = load_config(args.config, list(args.set))
    command = "arch train arbiter " + " ".join(shlex.quote(a) for a in sys.argv[3:]) \
        if len(sys.argv) > 3 else ""
    s = train_arbiter(list(args.data), args.out, cfg, args.logdir, command)
    m = s["metrics"]
    print(f"trained on {s['samples']['train']} decisions of {len(s['episodes_used'])} episodes "
          f"in {s['wall_s']} s: train accuracy {m['train']['accuracy']:.3f}, held-out "
          f"accuracy {m['val'].get('accuracy', float('nan')):.3f} "
          f"({m['val'].get('n', 0)} decisions)")
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}")
    return 0
