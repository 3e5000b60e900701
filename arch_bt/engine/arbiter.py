"""The arbiter: a selector that asks a policy which child to run, with which parameters.

Each decision the arbiter

1. builds the *options*: one per child and per value of the child's arguments (an arbiter
   declares ``args: {part: pending_parts}``; a child that references ``{part}`` becomes one
   option per pending part), each with its feasibility from the preconditions of the child's
   first primitive;
2. asks its policy ``decide(observation, options, history) -> Decision(choice, params, scores)``;
3. writes the chosen arguments to the tree's blackboard and runs the chosen child.

When the child succeeds the arbiter succeeds, unless it has an ``until`` condition: then it
decides again until the condition holds. When the child fails, the arbiter decides again (a
recovery is a visible decision in the trace), within ``max_failures`` failures and
``max_decisions`` decisions in one activation. With ``retry_limit: {SKILL: k}`` an option of
that skill that has just failed k times in a row is offered as infeasible (violation
``retry_limit``), so that the next decision must try something else (put the part down and
grasp it anew, another part): the tree's explicit retry policy, the same for every policy. It
never leaves no feasible option: when nothing else is feasible the option stays offered
(retrying is then the only way on). Every decision goes to the event bus, hence the trace: the
observation summary, every option with its feasibility, the scores, the choice.

The trained DiT plugs in as one more :class:`ArbiterPolicy`; nothing here changes.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

import numpy as np
import py_trees
from py_trees import common

from arch_bt.engine.nodes import ConditionLeaf, PrimitiveLeaf, Runtime
from arch_bt.engine.refs import interpolate
from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import Violation
from arch_bt.tasks.joints import joint_goal

Status = common.Status
log = logging.getLogger(__name__)


# --- the policy interface -----------------------------------------------------------------------
@dataclass(frozen=True)
class Option:
    """One thing the arbiter could do: child ``child`` with arguments ``args``."""

    key: str  # unique within the decision, e.g. "insert[part=leg_1]"
    child: str  # the child's name
    index: int  # the child's position among the arbiter's children
    skill: str | None  # the child's first primitive (None for a child without one)
    args: Mapping[str, str]  # arbiter arguments this option binds
    params: Mapping[str, Any]  # resolved parameters of the first primitive (for policies)
    feasible: bool
    violations: tuple[Violation, ...] = ()

    @property
    def part(self) -> str | None:
        p = self.args.get("part", self.params.get("part"))
        return p if isinstance(p, str) else None


@dataclass(frozen=True)
class Decision:
    """A policy's answer. ``choice`` is an option key, or None to give up (``reason`` says why).
    ``params`` may override the chosen option's arguments (values from the argument's domain);
    ``skill_params`` sets continuous parameters of the chosen option's first primitive (fields
    of its ``Params``, e.g. PLACE's ``pose``), checked for type when the decision is taken and
    by the primitive's preconditions (reach, collision) before it runs; ``scores`` are per
    option key."""

    choice: str | None
    params: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    scores: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    reason: str = ""
    skill_params: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    info: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))  # for the trace

    @staticmethod
    def give_up(reason: str, scores: Mapping[str, float] | None = None) -> "Decision":
        return Decision(None, MappingProxyType({}), MappingProxyType(dict(scores or {})), reason)


@dataclass(frozen=True)
class DecisionRecord:
    """What the policy chose and how it went (``outcome`` is None while it runs)."""

    index: int
    tick: int
    arbiter: str
    choice: str | None
    skill: str | None
    args: Mapping[str, Any]
    outcome: str | None = None  # "success" | "failure" | "halted"
    reason: str = ""
    part: str | None = None  # the part the chosen option concerns, if any
    skill_params: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class Observation:
    """What a policy sees, and nothing more: proprioception (EE pose, gripper width, wrist
    wrench), the world model's part poses (estimates when perception is on) and each part's
    pose relative to its goal (the goal placed on the receptacle's estimate), the booked
    held/done state, and what triggered the decision. Built by :func:`observe` from the world
    model and the backend's proprioceptive sensors only; the decision history comes beside it."""

    tick: int
    time: float
    ee_pose: Pose
    gripper_width: float
    wrench: np.ndarray  # (6,)
    held: str | None
    done: frozenset[str]
    parts: Mapping[str, Pose]  # estimated poses of the task's movable parts
    trigger: str  # "start" | "after_success" | "after_failure"
    last_failure: str = ""  # reason of the failure that triggered this decision
    #: each part's pose in its goal frame (goal^-1 @ pose; identity = assembled); a part whose
    #: receptacle the world model has not seen is missing
    goal_relative: Mapping[str, Pose] = field(default_factory=lambda: MappingProxyType({}))

    def summary(self) -> dict[str, Any]:
        return {
            "trigger": self.trigger, "last_failure": self.last_failure,
            "held": self.held, "done": sorted(self.done),
            "gripper_width": round(self.gripper_width, 5),
            "ee": [round(x, 4) for x in self.ee_pose.position],
            "fz": round(float(self.wrench[2]), 2),
        }


@runtime_checkable
class ArbiterPolicy(Protocol):
    """Oracle, scripted, random, keyboard and the learned DiT all implement this."""

    name: str

    def decide(self, observation: Observation, options: Sequence[Option],
               history: Sequence[DecisionRecord]) -> Decision: ...


def failures_in_a_row(history: Sequence[DecisionRecord], skill: str | None,
                      part: str | None) -> int:
    """How many of the latest decisions chose ``skill`` on ``part`` and failed, counted back
    from the newest closed one to the first that did not (the arbiter's retry limit and the
    oracle's put-down rule both count so)."""
    n = 0
    for rec in reversed(history):
        if rec.outcome is None:  # still running
            continue
        if rec.skill != skill or rec.part != part or rec.outcome != "failure":
            break
        n += 1
    return n


#: violations that only restate the bookkeeping (the trace gives their reason, not the message)
_BOOKKEEPING = frozenset({Reason.NOT_HOLDING, Reason.GRIPPER_NOT_EMPTY, Reason.PREREQUISITES,
                          Reason.DEPENDENCIES})


def _why(option: Option) -> dict[str, str]:
    """The messages of an option's substantive violations (geometry, reach, planning)."""
    msgs = [f"{v.reason}: {v.message}" for v in option.violations
            if v.reason not in _BOOKKEEPING and v.message]
    return {"why": "; ".join(msgs)} if msgs else {}


def observe(ctx: Any, trigger: str, last_failure: str = "") -> Observation:
    """The observation of a decision: poses from the world model (never the backend's truth),
    proprioception from the backend's arm, gripper and wrist sensors."""
    be, world, task = ctx.backend, ctx.world, ctx.task
    parts, rel = {}, {}
    for p in task.movable_parts:
        try:
            parts[p] = world.part_pose(p)
        except LookupError:  # perception has not seen it yet
            continue
    for p in parts:
        try:
            rel[p] = joint_goal(task, world, p).inverse() @ parts[p]
        except LookupError:
            continue
    return Observation(ctx.clock.tick, ctx.clock.time, be.ee_pose(), float(be.gripper_width()),
                       np.asarray(be.wrench(), float), world.state.held,
                       frozenset(world.state.done), MappingProxyType(parts), trigger, last_failure,
                       MappingProxyType(rel))


def check_skill_params(entry: "PrimitiveLeaf", values: Mapping[str, Any]) -> str:
    """Type check of a decision's continuous parameters against the primitive's ``Params``
    annotations; '' when they are acceptable (reach and collision are the preconditions' job)."""
    params = entry.skill.Params
    fields = {f.name for f in dataclasses.fields(params)}
    try:
        hints = typing.get_type_hints(params)
    except (NameError, TypeError):  # unresolvable annotations: only the names are checked
        hints = {}
    for k, v in values.items():
        if k not in fields:
            return (f"{Reason.INVALID_PARAMS}: {entry.skill_name} has no parameter {k!r}; "
                    f"parameters: {', '.join(fields)}")
        if k == "part":
            return (f"{Reason.INVALID_PARAMS}: the part is an argument of the option, not a "
                    "parameter")
        allowed = (typing.get_args(hints[k]) or (hints[k],)) if k in hints else ()
        if v is None and type(None) in allowed:
            continue
        if Pose in allowed:
            if not isinstance(v, Pose):
                return (f"{Reason.INVALID_PARAMS}: {entry.skill_name}.{k} must be a Pose, got "
                        f"{type(v).__name__}")
        elif float in allowed or int in allowed:
            if isinstance(v, bool) or not isinstance(v, (int, float)) \
                    or not math.isfinite(float(v)):
                return (f"{Reason.INVALID_PARAMS}: {entry.skill_name}.{k} must be a finite number, "
                        f"got {v!r}")
    return ""


# --- the node -----------------------------------------------------------------------------------
class Arbiter(py_trees.composites.Composite):
    def __init__(self, name: str, children: list[py_trees.behaviour.Behaviour], runtime: Runtime,
                 args: Mapping[str, str], arg_keys: Mapping[str, str],
                 child_args: Sequence[tuple[str, ...]], until: ConditionLeaf | None = None,
                 max_decisions: int = 20, max_failures: int = 5, policy_slot: str = "default",
                 retry_limit: Mapping[str, int] | None = None):
        super().__init__(name=name, children=children)
        self.runtime, self.args, self.arg_keys = runtime, dict(args), dict(arg_keys)
        self.child_args = [tuple(a) for a in child_args]  # arbiter args each child references
        self.until, self.max_decisions, self.max_failures = until, max_decisions, max_failures
        self.policy_slot = policy_slot
        self.retry_limit: Mapping[str, int] = MappingProxyType(dict(retry_limit or {}))
        self.policy: ArbiterPolicy | None = None
        self.history: list[DecisionRecord] = []  # this arbiter, whole episode
        self._bb = None
        if arg_keys:
            self._bb = runtime.client(f"{runtime.namespace}/arbiter/{id(self)}")
            for k in arg_keys.values():
                self._bb.register_key(k, access=common.Access.WRITE)
        self._entry = [_first_primitive(c) for c in children]
        self._decisions = 0
        self._failures = 0
        self._trigger = ("start", "")

    def first_primitives(self) -> list[PrimitiveLeaf | None]:
        """Each child's first primitive (None for a child without one), in child order."""
        return list(self._entry)

    # --- options --------------------------------------------------------------------------------
    def _domain(self, domain: str) -> list[str]:
        ctx = self.runtime.require()
        done = set(ctx.world.state.done)
        parts = list(ctx.task.order)
        if domain == "movable_parts":
            return parts
        pending = [p for p in parts if p not in done]
        if domain == "pending_parts":
            return pending
        return [p for p in pending if all(q in done for q in ctx.task.prerequisites(p))]

    def options(self) -> list[Option]:
        out = []
        for i, child in enumerate(self.children):
            names = self.child_args[i]
            domains = [self._domain(self.args[a]) for a in names]
            for values in itertools.product(*domains):
                binding = dict(zip(names, values))
                key = interpolate(child.name, binding)
                if binding and key == child.name:
                    key += "[" + ",".join(f"{k}={v}" for k, v in binding.items()) + "]"
                entry = self._entry[i]
                params: dict[str, Any] = {}
                violations: list[Violation] = []
                if entry is not None:
                    violations = entry.feasibility(binding)
                    try:
                        params = entry.resolved(binding)
                    except Exception:  # noqa: BLE001 - feasibility already says why
                        params = {}
                out.append(Option(key, child.name, i, entry.skill_name if entry else None,
                                  MappingProxyType(binding), MappingProxyType(params),
                                  not violations, tuple(violations)))
        return self._limit_retries(out)

    def _limit_retries(self, options: list[Option]) -> list[Option]:
        """Options that failed ``retry_limit`` times in a row become infeasible, unless nothing
        else is feasible (see the module doc)."""
        if not self.retry_limit or not self.history:
            return options
        spent = {o.key: n for o in options if o.feasible and o.skill in self.retry_limit
                 and (n := failures_in_a_row(self.history, o.skill, o.part))
                 >= self.retry_limit[o.skill]}
        if not spent or not any(o.feasible and o.key not in spent for o in options):
            return options
        return [dataclasses.replace(o, feasible=False, violations=o.violations + (Violation(
            Reason.RETRY_LIMIT, f"failed {spent[o.key]} times in a row (retry_limit of {o.skill}: "
            f"{self.retry_limit[o.skill]}): try something else first"),)) if o.key in spent else o
            for o in options]

    # --- ticking --------------------------------------------------------------------------------
    def initialise(self) -> None:
        self.current_child = None
        self._decisions = 0
        self._failures = 0
        self._trigger = ("start", "")
        self.feedback_message = ""

    def _fail(self, reason: str):
        self.feedback_message = reason
        self.stop(Status.FAILURE)

    def _decide(self) -> bool:
        """Pick and bind the next child; False when the arbiter is finished (status set)."""
        ctx = self.runtime.require()
        trigger, last_failure = self._trigger
        if self.until is not None:
            ok, msg = self.until.evaluate()
            if ok:
                self.feedback_message = f"until: {msg}"
                self.stop(Status.SUCCESS)
                return False
        if self._decisions >= self.max_decisions:
            self._fail(f"{Reason.DECISION_BUDGET}: {self.max_decisions} decisions without success")
            return False
        if self.policy is None:
            self._fail(f"{Reason.NO_POLICY}: no policy bound to arbiter slot {self.policy_slot!r}")
            return False
        for entry in self._entry:  # a past decision's parameters do not carry over
            if entry is not None:
                entry.param_overrides = {}
        options = self.options()
        obs = observe(ctx, trigger, last_failure)
        try:
            decision = self.policy.decide(obs, options, tuple(self.history))
        except Exception as e:  # noqa: BLE001 - a policy bug ends this arbiter, not the suite
            log.exception("policy %s raised", getattr(self.policy, "name", "?"))
            decision = Decision.give_up(f"{Reason.POLICY_ERROR}: {type(e).__name__}: {e}")
        self._decisions += 1
        chosen = next((o for o in options if o.key == decision.choice), None)
        args = dict(chosen.args) if chosen else {}
        problem = ""
        if decision.choice is not None and chosen is None:
            problem = f"{Reason.INVALID_DECISION}: {decision.choice!r} is not an option"
        elif chosen is not None:
            for k, v in decision.params.items():
                if k not in chosen.args:
                    problem = f"{Reason.INVALID_DECISION}: {chosen.key} takes no argument {k!r}"
                elif v not in self._domain(self.args[k]):
                    problem = f"{Reason.INVALID_DECISION}: {v!r} is not in the domain of {k!r}"
                else:
                    args[k] = v
            if not problem and decision.skill_params:
                entry = self._entry[chosen.index]
                problem = (f"{Reason.INVALID_PARAMS}: the option has no primitive to take "
                           "parameters" if entry is None
                           else check_skill_params(entry, decision.skill_params))
        ctx.events.emit(
            "decision", self, index=len(self.history), policy=getattr(self.policy, "name", "?"),
            trigger=trigger, last_failure=last_failure, observation=obs.summary(),
            options=[{"key": o.key, "skill": o.skill, "feasible": o.feasible,
                      "violations": [v.reason for v in o.violations],
                      **_why(o)} for o in options],
            scores={k: round(float(s), 4) for k, s in decision.scores.items()},
            choice=decision.choice, params=dict(args),
            skill_params=dict(decision.skill_params), policy_info=dict(decision.info),
            reason=decision.reason or problem)
        if decision.choice is None:
            self._fail(f"{Reason.POLICY_GAVE_UP}: {decision.reason or 'no reason given'}")
            return False
        if problem:
            self._fail(problem)
            return False
        assert chosen is not None
        for k, v in args.items():
            self._bb.set(self.arg_keys[k], v)  # type: ignore[union-attr]
        part = args.get("part", chosen.part)
        self.history.append(DecisionRecord(len(self.history), ctx.clock.tick, self.name,
                                           chosen.key, chosen.skill, MappingProxyType(args),
                                           part=part if isinstance(part, str) else None,
                                           skill_params=MappingProxyType(
                                               dict(decision.skill_params))))
        entry = self._entry[chosen.index]
        if entry is not None:
            # the chosen child's first primitive runs with them (its preconditions check them)
            entry.param_overrides = dict(decision.skill_params)
        child = self.children[chosen.index]
        if child.status != Status.INVALID:
            child.stop(Status.INVALID)
        self.current_child = child
        return True

    def _close_record(self, outcome: str, reason: str) -> None:
        rec = self.history[-1]
        self.history[-1] = dataclasses.replace(rec, outcome=outcome, reason=reason)
        self.runtime.require().events.emit("option_end", self, index=rec.index, choice=rec.choice,
                                           outcome=outcome, reason=reason)

    def tick(self):  # type: ignore[override]
        if self.status != Status.RUNNING:
            self.initialise()
        while True:
            if self.current_child is None and not self._decide():
                yield self
                return
            child = self.current_child
            for node in child.tick():
                yield node
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                self.feedback_message = f"running {self.history[-1].choice}"
                yield self
                return
            reason = "" if child.status == Status.SUCCESS else (
                child.feedback_message or Reason.FAILED)
            self._close_record("success" if child.status == Status.SUCCESS else "failure", reason)
            self.current_child = None
            if child.status == Status.SUCCESS:
                if self.until is None:
                    self.feedback_message = f"{self.history[-1].choice} succeeded"
                    self.current_child = child
                    self.stop(Status.SUCCESS)
                    yield self
                    return
                self._trigger = ("after_success", "")
            else:
                self._failures += 1
                if self._failures > self.max_failures:
                    self._fail(f"{Reason.TOO_MANY_FAILURES}: {self._failures} (last: {reason})")
                    yield self
                    return
                self._trigger = ("after_failure", reason)
                self._reestimate()

    def _reestimate(self) -> None:
        """After a failed child, the world model looks again before the next decision (the
        paper's re-estimation: a failure may have moved parts; what the arm hides is marked to
        be looked at before it is acted on)."""
        ctx = self.runtime.ctx
        if ctx is None:
            return
        try:
            ctx.world.refresh()
        except LookupError as e:  # a part no camera model covers: the decision goes on
            log.info("re-estimation after a failure: %s", e)

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if new_status == Status.INVALID and self.current_child is not None and self.history \
                and self.history[-1].outcome is None and self.runtime.ctx is not None:
            self._close_record("halted", "halted by a parent")
        keep = self.current_child
        super().stop(new_status)
        if new_status != Status.INVALID:
            self.current_child = keep


def _first_primitive(node: py_trees.behaviour.Behaviour) -> PrimitiveLeaf | None:
    for n in node.iterate():
        if isinstance(n, PrimitiveLeaf):
            return n
    return None
