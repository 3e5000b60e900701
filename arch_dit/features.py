"""From one decision's arrays (:mod:`arch_bt.demo.schema`) to the DiT's three token streams, with
the decision history. numpy only: the dataset (training) and the policy (run time) both call
:func:`build_sample`, so what the model trains on is what it is fed.

Streams (shapes for one sample; a batch stacks them):

* ``part`` (N, F_PART): one token per movable part: its estimated pose (position, 6-D rotation),
  its pose in its goal frame (position, 6-D rotation, distance), seen / done / held / ready
  (prerequisites booked done) flags, its dependency level, and what the recent history did to
  it (per skill: attempts and failures in the last ``history`` decisions; was it the last one
  acted on). No part names: the same model runs a task with another number of parts.
* ``glob`` (F_GLOB,): proprioception (EE position and 6-D rotation, gripper width, wrench),
  the trigger, the triggering failure's code, the fraction of parts done, holding anything.
* ``hist`` (H, F_HIST) and ``hist_pad`` (H,): the previous ``history`` decisions, newest last:
  skill, outcome, failure code, the chosen part's level, whether that part is held / done now,
  and the global features of the observation it was taken in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arch_bt.demo.schema import FAILURE_CODES, TRIGGERS, failure_code
from arch_bt.geometry import quat_to_matrix

N_FAIL = len(FAILURE_CODES)


def rot6d(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions xyzw -> (..., 6) first two columns of the rotation matrix."""
    q = np.asarray(q, float)
    flat = q.reshape(-1, 4)
    out = np.zeros((flat.shape[0], 6))
    for i, qi in enumerate(flat):
        if not np.any(qi):
            continue
        R = quat_to_matrix(qi)
        out[i] = np.concatenate([R[:, 0], R[:, 1]])
    return out.reshape(*q.shape[:-1], 6)


@dataclass(frozen=True)
class TaskGraph:
    """What the features need of the task: per part its prerequisites and dependency level."""

    prerequisites: tuple[tuple[int, ...], ...]  # per part, indices of its prerequisites
    level: tuple[int, ...]

    @staticmethod
    def from_task(task: object, parts: Sequence[str]) -> TaskGraph:
        index = {p: i for i, p in enumerate(parts)}
        pre = tuple(tuple(index[q] for q in task.prerequisites(p) if q in index)  # type: ignore
                    for p in parts)
        level: list[int] = []
        for i in range(len(parts)):
            lv, frontier = 0, list(pre[i])
            seen: set[int] = set()
            while frontier:
                lv += 1
                frontier = [q for f in frontier if f not in seen for q in pre[f]]
                seen.update(frontier)
                if lv > len(parts):
                    break
            level.append(lv)
        return TaskGraph(pre, tuple(level))


@dataclass(frozen=True)
class HistoryItem:
    """One earlier decision of the episode, as the features use it."""

    skill: int
    part: int  # N = none
    outcome: int  # 1, 0, -1
    reason: str
    glob: np.ndarray  # the global features of the observation it was taken in


def f_part_dim(n_skills: int) -> int:
    return 3 + 6 + 3 + 6 + 1 + 4 + 1 + 2 * n_skills + 1


def f_glob_dim() -> int:
    return 3 + 6 + 1 + 6 + len(TRIGGERS) + N_FAIL + 2


def f_hist_dim(n_skills: int) -> int:
    return n_skills + 3 + N_FAIL + 3 + f_glob_dim()


def global_features(obs: dict[str, np.ndarray]) -> np.ndarray:
    ee = np.asarray(obs["ee_pose"], float)
    trig = np.zeros(len(TRIGGERS))
    trig[int(obs["trigger"])] = 1.0
    fail = np.zeros(N_FAIL)
    fail[int(obs["failure"])] = 1.0
    done = np.asarray(obs["part_done"], float)
    held = np.asarray(obs["part_held"], float)
    return np.concatenate([ee[:3], rot6d(ee[3:7]), np.asarray(obs["gripper_width"], float) * 10,
                           np.asarray(obs["wrench"], float) / 10.0, trig, fail,
                           [done.mean() if done.size else 0.0, float(held.any())]])


def build_sample(obs: dict[str, np.ndarray], history: Sequence[HistoryItem], graph: TaskGraph,
                 n_skills: int, history_len: int) -> dict[str, np.ndarray]:
    """The model's inputs for one decision (see the module doc)."""
    n = len(graph.level)
    pose = np.asarray(obs["part_pose"], float).reshape(n, 7)
    rel = np.asarray(obs["part_goal_rel"], float).reshape(n, 7)
    seen = np.asarray(obs["part_seen"], float).reshape(n)
    done = np.asarray(obs["part_done"], float).reshape(n)
    held = np.asarray(obs["part_held"], float).reshape(n)
    ready = np.array([float(all(done[q] > 0.5 for q in graph.prerequisites[i]))
                      for i in range(n)])
    recent = list(history)[-history_len:] if history_len > 0 else []
    acts = np.zeros((n, n_skills))
    fails = np.zeros((n, n_skills))
    for h in recent:
        if 0 <= h.part < n and 0 <= h.skill < n_skills:
            acts[h.part, h.skill] += 1.0
            fails[h.part, h.skill] += float(h.outcome == 0)
    last = np.zeros(n)
    if recent and 0 <= recent[-1].part < n:
        last[recent[-1].part] = 1.0
    dist = np.linalg.norm(rel[:, :3], axis=1, keepdims=True)
    part = np.concatenate([pose[:, :3], rot6d(pose[:, 3:7]), rel[:, :3] * 10.0, rot6d(rel[:, 3:7]),
                           np.log10(dist + 1e-3), np.stack([seen, done, held, ready], 1),
                           np.array(graph.level, float)[:, None], acts, fails, last[:, None]], 1)
    glob = global_features(obs)
    H = max(history_len, 1)
    hist = np.zeros((H, f_hist_dim(n_skills)))
    pad = np.ones(H, bool)
    for j, h in enumerate(recent[-H:]):
        row = np.zeros(f_hist_dim(n_skills))
        if 0 <= h.skill < n_skills:
            row[h.skill] = 1.0
        row[n_skills + {1: 0, 0: 1}.get(h.outcome, 2)] = 1.0
        row[n_skills + 3 + failure_code(h.reason)] = 1.0
        k = n_skills + 3 + N_FAIL
        if 0 <= h.part < n:
            row[k] = graph.level[h.part]
            row[k + 1] = held[h.part]
            row[k + 2] = done[h.part]
        row[k + 3:] = h.glob
        slot = H - len(recent[-H:]) + j
        hist[slot] = row
        pad[slot] = False
    return {"part": part.astype(np.float32), "glob": glob.astype(np.float32),
            "hist": hist.astype(np.float32), "hist_pad": pad,
            "offered": np.asarray(obs["option_offered"], bool),
            "feasible": np.asarray(obs["option_feasible"], bool)}
