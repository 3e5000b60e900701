"""Demonstrations as training samples: every decision of every episode that chose an option
(give-ups are not imitated: the tree's budgets end an episode), with its history of earlier
decisions, turned into the model's inputs by :func:`arch_dit.features.build_sample`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from arch_bt.demo.hdf5 import DemoEpisode, DemoSet
from arch_bt.demo.schema import OBS_KEYS
from arch_dit.features import HistoryItem, TaskGraph, build_sample, global_features


@dataclass(frozen=True)
class Batch:
    part: torch.Tensor  # (B, N, F_PART)
    glob: torch.Tensor  # (B, F_GLOB)
    hist: torch.Tensor  # (B, H, F_HIST)
    hist_pad: torch.Tensor  # (B, H) bool
    offered: torch.Tensor  # (B, S, N + 1) bool
    feasible: torch.Tensor  # (B, S, N + 1) bool
    skill: torch.Tensor  # (B,) long
    part_idx: torch.Tensor  # (B,) long
    params: torch.Tensor  # (B, P)
    params_mask: torch.Tensor  # (B, P)

    def __len__(self) -> int:
        return int(self.skill.shape[0])

    def subset(self, idx: torch.Tensor) -> Batch:
        return Batch(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))


def episode_samples(ep: DemoEpisode, graph: TaskGraph, n_skills: int, history: int
                    ) -> list[dict[str, np.ndarray]]:
    out = []
    past: list[HistoryItem] = []
    for i in range(len(ep)):
        obs = {k: ep.obs[k][i] for k in OBS_KEYS}
        skill, part = int(ep.actions[i, 0]), int(ep.actions[i, 1])
        if skill >= 0:
            s = build_sample(obs, past, graph, n_skills, history)
            s.update(skill=np.int64(skill), part_idx=np.int64(part),
                     params=ep.params[i].astype(np.float32),
                     params_mask=ep.params_mask[i].astype(np.float32))
            out.append(s)
            past.append(HistoryItem(skill, part, int(ep.outcome[i]), ep.outcome_reason[i],
                                    global_features(obs)))
    return out


def to_batch(samples: Sequence[dict[str, np.ndarray]]) -> Batch:
    def stack(k: str, dtype=None) -> torch.Tensor:
        return torch.as_tensor(np.stack([s[k] for s in samples]), dtype=dtype)

    return Batch(stack("part", torch.float32), stack("glob", torch.float32),
                 stack("hist", torch.float32), stack("hist_pad", torch.bool),
                 stack("offered", torch.bool), stack("feasible", torch.bool),
                 stack("skill", torch.long), stack("part_idx", torch.long),
                 stack("params", torch.float32), stack("params_mask", torch.float32))


def dataset_batch(ds: DemoSet, episodes: Sequence[int], graph: TaskGraph, history: int) -> Batch:
    samples = []
    for k in episodes:
        samples += episode_samples(ds.episodes[k], graph, len(ds.vocab.skills), history)
    return to_batch(samples)
