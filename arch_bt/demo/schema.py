"""What one arbiter decision looks like as numbers: one definition, used by the demonstration
recorder (what is written), the learned arbiter's dataset (what it trains on) and the learned
arbiter at run time (what it is fed). numpy only.

A decision step of a task with movable parts ``p_0 .. p_{N-1}`` (the task's order) and the
arbiter's skill vocabulary ``s_0 .. s_{S-1}`` (its children's first primitives, in the tree's
order) is

* ``ee_pose`` (7,) xyz + quaternion xyzw, ``gripper_width`` (1,), ``wrench`` (6,): proprioception;
* ``part_pose`` (N, 7): the world model's pose of each part (an estimate with perception on);
  ``part_goal_rel`` (N, 7): each part's pose in its goal frame (identity = assembled);
  ``part_seen`` (N,): 1 where the world model has a pose (zeros in the pose rows otherwise);
  ``part_done`` / ``part_held`` (N,): the booked state;
* ``trigger`` (): 0 start, 1 after a success, 2 after a failure; ``failure`` (): the index of the
  triggering failure's reason code in :data:`FAILURE_CODES`;
* ``option_offered`` / ``option_feasible`` (S, N + 1): which (skill, part) options the arbiter
  offered, and which of them passed their preconditions; column N is "no part";
* the action: ``skill`` and ``part`` indices (part N = none), and ``params`` (P,) with
  ``params_mask`` (P,): the continuous parameters the primitive ran with (see
  :data:`PARAM_SPACES`);
* the outcome of the chosen option: 1 success, 0 failure, -1 halted or not run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from arch_bt.geometry import Pose

TRIGGERS = ("start", "after_success", "after_failure")

#: reason codes a decision can be triggered by (the part of a failure reason before ':'); an
#: unlisted code maps to "other"
FAILURE_CODES = ("", "grasp_slip", "slip", "grasp_missed", "collision", "no_ik", "no_plan",
                 "tracking_error", "timeout", "jam", "not_in_hand", "not_holding",
                 "place_error", "preconditions", "bad_params", "skill_error", "other")


@dataclass(frozen=True)
class ParamSpace:
    """The continuous parameters the learned arbiter predicts for one skill, as a vector."""

    skill: str
    names: tuple[str, ...]

    @property
    def dim(self) -> int:
        return len(self.names)


#: PLACE: where the part is put down (x, y, z of the part frame; yaw as cos/sin). The other
#: primitives keep the paper's defaults (pre-grasp = estimated pose + fixed offset, insertion
#: goal from CAD), so they have no learned parameters.
PARAM_SPACES: dict[str, ParamSpace] = {
    "PLACE": ParamSpace("PLACE", ("x", "y", "z", "cos_yaw", "sin_yaw")),
}
PARAM_DIM = max(s.dim for s in PARAM_SPACES.values())


def failure_code(reason: str) -> int:
    code = (reason or "").split(":", 1)[0].strip()
    return FAILURE_CODES.index(code) if code in FAILURE_CODES else FAILURE_CODES.index("other")


def pose_vec(p: Pose | None) -> np.ndarray:
    if p is None:
        return np.zeros(7)
    return np.concatenate([np.asarray(p.position, float), np.asarray(p.orientation, float)])


def vec_pose(v: Sequence[float]) -> Pose:
    v = np.asarray(v, float)
    q = v[3:7] / max(float(np.linalg.norm(v[3:7])), 1e-12)
    return Pose(tuple(v[:3].tolist()), tuple(q.tolist()))


def yaw_of(p: Pose) -> float:
    R = p.rotation
    return math.atan2(float(R[1, 0]), float(R[0, 0]))


def encode_params(skill: str, pose: Pose | None) -> tuple[np.ndarray, np.ndarray]:
    """The continuous parameter vector (PARAM_DIM,) and its mask for a primitive's run."""
    x, m = np.zeros(PARAM_DIM), np.zeros(PARAM_DIM)
    if skill in PARAM_SPACES and pose is not None:
        y = yaw_of(pose)
        v = [*pose.position, math.cos(y), math.sin(y)]
        x[:len(v)], m[:len(v)] = v, 1.0
    return x, m


def decode_place_pose(x: Sequence[float], reference: Pose) -> Pose:
    """A PLACE pose from a predicted vector: position and yaw from ``x``; roll and pitch kept
    from ``reference`` (the part's current pose in the hand: a put-down does not turn it over)."""
    R = reference.rotation
    yaw_ref = math.atan2(float(R[1, 0]), float(R[0, 0]))
    yaw = math.atan2(float(x[4]), float(x[3]))
    c, s = math.cos(yaw - yaw_ref), math.sin(yaw - yaw_ref)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = Rz @ R
    T[:3, 3] = np.asarray(x[:3], float)
    return Pose.from_matrix(T)


@dataclass(frozen=True)
class Vocabulary:
    """The names behind the indices: the task's movable parts and the arbiter's skills."""

    parts: tuple[str, ...]
    skills: tuple[str, ...]

    @property
    def n_parts(self) -> int:
        return len(self.parts)

    def skill_index(self, skill: str | None) -> int:
        return self.skills.index(skill) if skill in self.skills else -1

    def part_index(self, part: str | None) -> int:
        return self.parts.index(part) if part in self.parts else len(self.parts)


def encode_observation(vocab: Vocabulary, obs: object, options: Sequence[object]
                       ) -> dict[str, np.ndarray]:
    """One decision's observation and offered options as arrays (shapes in the module doc).
    ``obs`` is an :class:`arch_bt.engine.arbiter.Observation`, ``options`` its options."""
    n, s = vocab.n_parts, len(vocab.skills)
    parts: Mapping[str, Pose] = obs.parts  # type: ignore[attr-defined]
    rel: Mapping[str, Pose] = obs.goal_relative  # type: ignore[attr-defined]
    out = {
        "ee_pose": pose_vec(obs.ee_pose),  # type: ignore[attr-defined]
        "gripper_width": np.array([obs.gripper_width], float),  # type: ignore[attr-defined]
        "wrench": np.asarray(obs.wrench, float).reshape(6),  # type: ignore[attr-defined]
        "part_pose": np.stack([pose_vec(parts.get(p)) for p in vocab.parts]) if n
        else np.zeros((0, 7)),
        "part_goal_rel": np.stack([pose_vec(rel.get(p)) for p in vocab.parts]) if n
        else np.zeros((0, 7)),
        "part_seen": np.array([p in parts for p in vocab.parts], float),
        "part_done": np.array([p in obs.done for p in vocab.parts], float),  # type: ignore
        "part_held": np.array([p == obs.held for p in vocab.parts], float),  # type: ignore
        "trigger": np.array(TRIGGERS.index(obs.trigger), np.int64),  # type: ignore
        "failure": np.array(failure_code(obs.last_failure), np.int64),  # type: ignore
    }
    offered = np.zeros((s, n + 1), bool)
    feasible = np.zeros((s, n + 1), bool)
    for o in options:
        si = vocab.skill_index(o.skill)  # type: ignore[attr-defined]
        if si < 0:
            continue
        pi = vocab.part_index(o.part)  # type: ignore[attr-defined]
        offered[si, pi] = True
        feasible[si, pi] = feasible[si, pi] or bool(o.feasible)  # type: ignore[attr-defined]
    out["option_offered"], out["option_feasible"] = offered, feasible
    return out


#: the per-step observation keys, in the order they are written
OBS_KEYS = ("ee_pose", "gripper_width", "wrench", "part_pose", "part_goal_rel", "part_seen",
            "part_done", "part_held", "trigger", "failure", "option_offered", "option_feasible")
