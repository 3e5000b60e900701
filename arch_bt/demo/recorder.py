"""Record demonstrations while an episode runs: every arbiter decision (observation ``s``, action
``a`` = primitive and part, the parameters ``x`` the primitive ran with, the outcome) and, beside
it, the low-level stream at the control rate (proprioception, wrench, the commanded joint
targets and gripper command, the measured EE twist), so that end-to-end and low-level imitation
baselines can train on the very same episodes.

The recorder hooks in from outside, as the tracer does: it wraps the policy (to see the full
observation and options of each decision), listens to the engine's events (which decision
ran, with which parameters, how it ended) and samples the backend after every tick. It changes
nothing the policy or the skills see. numpy only; :mod:`arch_bt.demo.hdf5` writes the result.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arch_bt.demo.schema import (
    OBS_KEYS,
    PARAM_DIM,
    PARAM_SPACES,
    Vocabulary,
    encode_observation,
    encode_params,
    vec_pose,
)
from arch_bt.geometry import Pose
from arch_bt.reasons import Reason


@dataclass
class DecisionStep:
    """One recorded decision (the arrays of :func:`encode_observation`, then the action)."""

    obs: dict[str, np.ndarray]
    tick: int
    option_key: str  # "" when the policy gave up
    skill: int  # index in the vocabulary's skills, -1 for a give-up
    part: int  # index in the vocabulary's parts, N = none
    decision_reason: str
    params: np.ndarray = field(default_factory=lambda: np.zeros(PARAM_DIM))
    params_mask: np.ndarray = field(default_factory=lambda: np.zeros(PARAM_DIM))
    outcome: int = -1  # 1 success, 0 failure, -1 halted / not run
    outcome_reason: str = ""
    node: int | None = None  # the arbiter (its id in this process) and the decision's index
    index: int | None = None
    ran_primitive: bool = False  # the first primitive of the option has started


@dataclass
class EpisodeDemo:
    """Everything recorded for one episode; ``attrs`` are the episode's HDF5 attributes."""

    vocab: Vocabulary
    steps: list[DecisionStep]
    lowdim: dict[str, np.ndarray]
    attrs: dict[str, Any]

    def __len__(self) -> int:
        return len(self.steps)


class CommandTap:
    """Delegates to the backend and remembers the last joint-position and gripper commands
    (the low-level stream's actions). It changes no command."""

    def __init__(self, inner: Any, dof: int):
        self._inner = inner
        self.joint_cmd = np.full(dof, np.nan)
        self.gripper_cmd = np.array([np.nan, np.nan])

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def command_joint_positions(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        self.joint_cmd = np.asarray(q, float).copy()
        self._inner.command_joint_positions(q, qd)

    def gripper_command(self, width: float, force: float) -> None:
        self.gripper_cmd = np.array([float(width), float(force)])
        self._inner.gripper_command(width, force)


class RecordingPolicy:
    """The demonstrator's policy, unchanged, with every call recorded."""

    def __init__(self, inner: Any, recorder: DemoRecorder):
        self.inner, self.recorder = inner, recorder
        self.name = getattr(inner, "name", "?")

    def decide(self, observation: Any, options: Sequence[Any], history: Sequence[Any]) -> Any:
        d = self.inner.decide(observation, options, history)
        self.recorder.on_decision(observation, options, d)
        return d


class DemoRecorder:
    def __init__(self, vocab: Vocabulary, tap: CommandTap):
        self.vocab, self.tap = vocab, tap
        self.steps: list[DecisionStep] = []
        self._rows: dict[str, list[np.ndarray]] = {k: [] for k in LOWDIM_KEYS}
        self._open_primitive: DecisionStep | None = None

    def wrap(self, policy: Any) -> RecordingPolicy:
        return RecordingPolicy(policy, self)

    # --- decisions ----------------------------------------------------------------------------
    def on_decision(self, obs: Any, options: Sequence[Any], decision: Any) -> None:
        chosen = next((o for o in options if o.key == decision.choice), None)
        step = DecisionStep(encode_observation(self.vocab, obs, options), int(obs.tick),
                            decision.choice or "", self.vocab.skill_index(
                                chosen.skill if chosen else None),
                            self.vocab.part_index(
                                decision.params.get("part", chosen.part) if chosen else None),
                            decision.reason)
        sp = decision.skill_params.get("pose") if decision.skill_params else None
        if chosen is not None and isinstance(sp, Pose):
            step.params, step.params_mask = encode_params(chosen.skill, sp)
        self.steps.append(step)

    def notify(self, kind: str, data: dict[str, Any]) -> None:
        """Engine events (through the suite's event listeners)."""
        if kind == "decision":
            step = next((s for s in reversed(self.steps) if s.node is None), None)
            if step is not None:
                step.node, step.index = data.get("node_key"), data.get("index")
                if data.get("choice") is None:
                    step.outcome_reason = Reason.GAVE_UP
                self._open_primitive = step if data.get("choice") is not None else None
        elif kind == "primitive_start" and self._open_primitive is not None:
            step = self._open_primitive
            step.ran_primitive = True
            skill = self.vocab.skills[step.skill] if step.skill >= 0 else None
            pose = (data.get("params") or {}).get("pose")
            if skill in PARAM_SPACES and isinstance(pose, Pose):
                step.params, step.params_mask = encode_params(skill, pose)
        elif kind == "primitive_end" and self._open_primitive is not None:
            step = self._open_primitive
            self._open_primitive = None
            skill = self.vocab.skills[step.skill] if step.skill >= 0 else None
            target = (data.get("details") or {}).get("target")
            if skill in PARAM_SPACES and not step.params_mask.any() and target is not None:
                # a put-down the primitive chose itself: where it aimed is what it ran with
                step.params, step.params_mask = encode_params(skill, _as_pose(target))
        elif kind == "option_end":
            key = (data.get("node_key"), data.get("index"))
            for s in reversed(self.steps):
                if (s.node, s.index) == key:
                    outcome = data.get("outcome")
                    s.outcome = 1 if outcome == "success" else 0 if outcome == "failure" else -1
                    s.outcome_reason = str(data.get("reason") or "")
                    break

    # --- the low-level stream -----------------------------------------------------------------
    def after_tick(self, t: float) -> None:
        be = self.tap
        ee = be.ee_pose()
        row = {"t": np.array([t]), "joint_pos": np.asarray(be.joint_positions(), float),
               "ee_pose": np.array([*ee.position, *ee.orientation], float),
               "ee_twist": np.asarray(be.ee_velocity(), float),
               "wrench": np.asarray(be.wrench(), float),
               "gripper_width": np.array([float(be.gripper_width())]),
               "joint_cmd": self.tap.joint_cmd.copy(), "gripper_cmd": self.tap.gripper_cmd.copy()}
        for k, v in row.items():
            self._rows[k].append(v)

    def episode(self, attrs: dict[str, Any]) -> EpisodeDemo:
        low = {k: (np.stack(v) if v else np.zeros((0, 1))) for k, v in self._rows.items()}
        low["t"] = low["t"].reshape(-1)
        return EpisodeDemo(self.vocab, list(self.steps), low, dict(attrs))


#: the low-level stream's keys (one row per control tick)
LOWDIM_KEYS = ("t", "joint_pos", "ee_pose", "ee_twist", "wrench", "gripper_width", "joint_cmd",
               "gripper_cmd")


def _as_pose(v: Any) -> Pose:
    if isinstance(v, Pose):
        return v
    return vec_pose(v)


def tree_vocabulary(tree: Any, task: Any) -> Vocabulary:
    """The skills of every arbiter's options (first primitive of each child, tree order) and
    the task's movable parts."""
    skills: list[str] = []
    for a in tree.arbiters():
        for entry in a.first_primitives():
            if entry is not None and entry.skill_name not in skills:
                skills.append(entry.skill_name)
    return Vocabulary(tuple(task.order), tuple(skills))


def stack_steps(steps: Sequence[DecisionStep], vocab: Vocabulary) -> dict[str, np.ndarray]:
    """Per-key arrays over an episode's decisions (T first)."""
    n, s = vocab.n_parts, len(vocab.skills)
    shapes = {"ee_pose": (7,), "gripper_width": (1,), "wrench": (6,), "part_pose": (n, 7),
              "part_goal_rel": (n, 7), "part_seen": (n,), "part_done": (n,), "part_held": (n,),
              "trigger": (), "failure": (), "option_offered": (s, n + 1),
              "option_feasible": (s, n + 1)}
    out = {}
    for k in OBS_KEYS:
        out[k] = (np.stack([st.obs[k] for st in steps]) if steps
                  else np.zeros((0, *shapes[k])))
    return out
