"""Saving and loading the DiT arbiter. A checkpoint is one ``torch.save`` of plain containers
and tensors (loaded with ``weights_only=True``): the format tag, the model config, the weights
(normalisers included), the vocabulary it was trained on (parts and skills) and the task name.
A missing, corrupt or mismatched checkpoint is refused with the file and the mismatch."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from arch_bt.demo.schema import Vocabulary
from arch_bt.errors import InputError
from arch_dit.model import ArbiterDiT, DiTConfig

CHECKPOINT_FORMAT = "arch-bt/dit/1"


class CheckpointError(InputError):
    """A DiT checkpoint that cannot be used."""


@dataclass(frozen=True)
class LoadedArbiter:
    model: ArbiterDiT
    vocab: Vocabulary
    task: str
    path: str
    train: dict[str, Any]


def save_checkpoint(path: str | Path, model: ArbiterDiT, vocab: Vocabulary, task: str,
                    train: dict[str, Any]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": CHECKPOINT_FORMAT, "config": model.cfg.to_dict(),
                "state_dict": model.state_dict(), "parts": list(vocab.parts),
                "skills": list(vocab.skills), "task": task, "train": train}, path)


def load_checkpoint(path: str | Path) -> LoadedArbiter:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: DiT checkpoint not found")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unreadable file is the same answer
        raise CheckpointError(f"{path}: not a readable DiT checkpoint ({type(e).__name__}: "
                              f"{str(e).splitlines()[0] if str(e) else ''})") from None
    if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"{path}: format {got!r}; expected {CHECKPOINT_FORMAT!r}")
    missing = [k for k in ("config", "state_dict", "parts", "skills", "task") if k not in blob]
    if missing:
        raise CheckpointError(f"{path}: missing {', '.join(missing)}")
    try:
        cfg = DiTConfig(**blob["config"])
        model = ArbiterDiT(cfg)
        model.load_state_dict(blob["state_dict"])
    except (TypeError, RuntimeError) as e:
        raise CheckpointError(f"{path}: weights do not fit the recorded config: "
                              f"{str(e).splitlines()[0]}") from None
    model.eval()
    return LoadedArbiter(model, Vocabulary(tuple(blob["parts"]), tuple(blob["skills"])),
                         str(blob["task"]), str(path), dict(blob.get("train") or {}))
