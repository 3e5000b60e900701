"""Arbiter policies behind one interface (:class:`~arch_bt.engine.arbiter.ArbiterPolicy`).

* ``oracle``: **privileged**: a scripted expert that reads the simulator's true poses and
  contacts (and the task); it recovers from failures by looking at what really happened. The
  paper's Human Oracle upper bound, labelled privileged in the registry and every report; the
  only policy that is handed the simulator (:class:`PrivilegedAccess`).
* ``dit``: the learned DiT arbiter (:mod:`arch_dit`), from a checkpoint.
* ``scripted``: the fixed order of the task file (parts in dependency order, each part's
  shortest primitive path for its observed spawn orientation); repeats a failed step.
* ``random``: a seeded uniform choice among the feasible options (sanity baseline).
* ``keyboard``: a person picks primitive and part at the terminal (ARCH's demonstration
  interface); reads from any text stream, so it is testable with a fake stdin.

Make one with :func:`make_policy` (an explicit registry; an unknown name lists the known ones).
Every policy but a privileged one is built from :class:`PolicyInputs` (the task and the seed)
and sees the world only through each decision's observation (the world model's estimates and
proprioception).
"""

from __future__ import annotations

import logging
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from arch_bt.engine.arbiter import (Decision, DecisionRecord, Observation, Option,
                                    failures_in_a_row)
from arch_bt.tasks.joints import insertion_error
from arch_bt.errors import ArchError
from arch_bt.reasons import Reason

log = logging.getLogger(__name__)


class PolicyError(ArchError):
    """Unknown policy name or bad policy options."""


def _scores(options: Sequence[Option], chosen: str | None) -> dict[str, float]:
    feas = [o for o in options if o.feasible and o.key != chosen]
    rest = 0.0 if chosen is None else 0.1
    out = {o.key: (rest / len(feas) if feas else 0.0) if o.feasible else 0.0 for o in options}
    if chosen is not None:
        out[chosen] = 1.0 - rest if feas else 1.0
    return out


def _upright(pose: Any, cos_min: float = 0.9, flip_symmetric: bool = False) -> bool:
    """Part z within ~25 deg of up (either way for a part that is the same upside down)."""
    z = float(pose.rotation[2, 2])
    return (abs(z) if flip_symmetric else z) >= cos_min


def _pick(options: Sequence[Option], skill: str, part: str | None,
          feasible_only: bool = True) -> Option | None:
    for o in options:
        if o.skill == skill and (part is None or o.part == part) and (o.feasible or
                                                                      not feasible_only):
            return o
    return None


# --- oracle -------------------------------------------------------------------------------------
class _TruePoses:
    """A world view on the backend's true poses (the oracle's privilege)."""

    def __init__(self, backend: Any):
        self._be = backend

    def part_pose(self, name: str) -> Any:
        return self._be.body_pose(name)


GRASP_FAILS_BEFORE_SWITCHING = 2  # failed GRASPs of a part before another ready part goes first
#: (m, rad) how far the robot's belief of the part in its hand may be from the truth before the
#: oracle has it put the part down and regrasp instead of inserting (an FMB oval grasped from an
#: estimate 7 deg off in yaw jammed five times in a row, turning further in the fingers each time)
GRASP_BELIEF_TOL = (0.003, math.radians(4.0))


class OraclePolicy:
    """PRIVILEGED scripted expert (the paper's Human Oracle upper bound, not a method: it reads
    the simulator). Each decision it looks at the *true* state:

    1. a part that is truly in place but still booked as held, or held while inserted, is
       released (RELEASE if the tree offers it);
    2. the target is the part in the hand, else the first part in task order that is not truly
       inserted and whose prerequisites truly are (parts whose GRASP failed twice, or is not
       feasible now, go after the other ready parts);
    3. held and upright -> INSERT (after ``insert_retries`` failed inserts of it in a row, or
       when INSERT is infeasible from this grasp: PLACE it and regrasp); truly held but not
       booked (a grasp the robot judged slipped) -> GRASP it again (the robot acts on what it
       believes); held and not upright -> REORIENT, else INSERT from the side grasp
       if the tree has no REORIENT for it, else PLACE (at most ``put_downs`` times per part: a
       squat part comes back on its side every time); not held -> GRASP, first PLACE-ing
       whatever the bookkeeping says is held (another part, or this one, which then is not
       in the hand: PLACE opens it).

    It only chooses feasible options; when nothing it wants is feasible it gives up with the
    reasons, which ends the arbiter with a FAILURE instead of looping."""

    name = "oracle"

    privileged = True

    def __init__(self, access: "PrivilegedAccess", insert_retries: int = 2, put_downs: int = 2):
        self.ctx, self.insert_retries, self.put_downs = access, insert_retries, put_downs
        self._true = _TruePoses(access.backend)

    def _held_truly(self, part: str) -> bool:
        be = self.ctx.backend
        contacts = be.contacts(part, "robot")
        fingers = set(getattr(be, "finger_links", lambda: [])())
        links = {c.link_b for c in contacts}
        if fingers:
            return len(fingers & links) == len(fingers)
        return bool(contacts)

    def _inserted_truly(self, part: str) -> bool:
        task = self.ctx.task
        return insertion_error(task, self._true, part).within(task.part(part).tolerances)

    def _grasp_off(self, observation: Observation, part: str) -> str:
        """'' when the robot's belief of ``part`` in its hand matches the truth (within
        ``GRASP_BELIEF_TOL``, modulo the part's symmetry), else by how much it does not."""
        believed = observation.parts.get(part)
        if believed is None:
            return ""
        be, geom = self.ctx.backend, self.ctx.task.geometry(part)
        b = observation.ee_pose.inverse() @ believed
        t = be.ee_pose().inverse() @ be.body_pose(part)
        dt = float(np.linalg.norm(b.p - t.p))
        dr = geom.rotation_error(b.rotation, t.rotation)
        if dt > GRASP_BELIEF_TOL[0] or dr > GRASP_BELIEF_TOL[1]:
            return f"{dt * 1e3:.1f} mm / {math.degrees(dr):.1f} deg"
        return ""

    def decide(self, observation: Observation, options: Sequence[Option],
               history: Sequence[DecisionRecord]) -> Decision:
        task = self.ctx.task
        parts_here = [p for p in task.order if any(o.part == p for o in options)]
        inserted = {p for p in task.movable_parts if self._inserted_truly(p)}
        held = next((p for p in parts_here if self._held_truly(p)), None)
        booked = observation.held

        def choose(o: Option | None, why: str) -> Decision | None:
            if o is None:
                return None
            return Decision(o.key, {}, _scores(options, o.key), why)

        # 1. release what is already in place
        for p in [held, booked]:
            if p is not None and p in inserted:
                d = choose(_pick(options, "RELEASE", p) or _pick(options, "RELEASE", None),
                           f"{p} is in place: release it")
                if d:
                    return d
        # 2. the target
        ready = [p for p in parts_here if p not in inserted
                 and all(q in inserted or q in observation.done for q in task.prerequisites(p))]
        # a part that keeps failing to be grasped (crowded by its neighbours, at the edge of the
        # reach) waits while other ready parts go first; moving those often frees it
        grasp_fails = {p: sum(1 for r in history if r.skill == "GRASP" and r.part == p
                              and r.outcome == "failure") for p in ready}
        # and a part that cannot be grasped now (a neighbour is in the way of the hand) waits
        # for one that can
        ready.sort(key=lambda p: (grasp_fails[p] // GRASP_FAILS_BEFORE_SWITCHING,
                                  _pick(options, "GRASP", p) is None))
        target = held if held is not None and held not in inserted else (ready[0] if ready
                                                                         else None)
        if target is None:
            pending = [p for p in parts_here if p not in inserted]
            return Decision.give_up("nothing to do: " + (
                f"{Reason.BLOCKED}: {', '.join(pending)}" if pending else "all parts in place"),
                _scores(options, None))
        # 3. the next primitive for the target
        fails_in_row = failures_in_a_row(history, "INSERT", target)
        wants: list[tuple[str, str | None, str]] = []
        if held == target and booked != target:
            # The robot does not believe it holds the part (a grasp it judged slipped): the
            # oracle may know better, but acts only on what the robot believes. GRASP opens
            # the hand, looks again and picks the part up anew.
            if booked is not None:
                wants.append(("PLACE", booked, f"booked as holding {booked}"))
            wants.append(("GRASP", target, f"{target} is in the hand but the robot does not "
                                           "believe it: grasp it again"))
        elif held == target:
            if _upright(self._true.part_pose(target),
                        flip_symmetric=task.geometry(target).flip_symmetric):
                if fails_in_row >= self.insert_retries:
                    wants.append(("PLACE", target, f"{fails_in_row} inserts failed: put down, "
                                                   "regrasp"))
                off = self._grasp_off(observation, target)
                put_downs = sum(1 for r in history if r.skill == "PLACE" and r.part == target)
                if off and put_downs < self.put_downs:
                    # the robot's idea of its grasp is wrong (the part turned or slid in the
                    # fingers in a failed insertion, or the estimate it grasped from was off):
                    # an insertion from it cannot work; put the part down and grasp it anew
                    wants.append(("PLACE", target, f"{target} sits {off} from where the robot "
                                                   "believes it holds it: put down, regrasp"))
                wants.append(("INSERT", target, f"holding {target} upright"))
                # an insertion that cannot even start (no IK, the arm in collision at the
                # pre-insert pose of this grasp): put the part down and grasp it anew
                wants.append(("PLACE", target, f"INSERT {target} is infeasible from this grasp: "
                                               "put it down, regrasp"))
            else:
                last = next((r for r in reversed(history) if r.part == target
                             and r.outcome is not None), None)
                put_downs = sum(1 for r in history if r.skill == "PLACE" and r.part == target)
                if last is not None and last.skill == "REORIENT" and last.outcome == "failure" \
                        and put_downs < self.put_downs:
                    # the fixture pose was out of reach from this grasp (the same failure would
                    # repeat): put the part down; REORIENT then grasps it for the fixture
                    wants.append(("PLACE", target, f"REORIENT {target} failed from this grasp: "
                                                   "put it down, reorient from a new grasp"))
                wants.append(("REORIENT", target, f"holding {target} on its side"))
                # a tree without REORIENT (no fixture for this part): the insertion itself can
                # turn the part upright with the hand (its pre-insert pose follows the grasp)
                wants.append(("INSERT", target, f"holding {target} on its side: insert from "
                                                "the side grasp"))
                # else put it down, standing up if the hand can (PLACE without a pose); a part
                # that came back on its side from that many put-downs cannot be stood up so
                if put_downs < self.put_downs:
                    wants.append(("PLACE", target, f"cannot reorient {target}: put it down "
                                                   "(standing, if the hand can) and regrasp"))
        else:
            if booked is not None:
                why = (f"booked as holding {booked}" if booked != target else
                       f"booked as holding {target}, which is not in the hand: open it")
                wants.append(("PLACE", booked, why))
            if not _upright(self._true.part_pose(target),
                            flip_symmetric=task.geometry(target).flip_symmetric):
                # lying: REORIENT grasps it with a grasp from which the fixture is reachable
                wants.append(("REORIENT", target, f"{target} lies on its side: reorient it"))
            wants.append(("GRASP", target, f"{target} is the next part"))
        for skill, part, why in wants:
            d = choose(_pick(options, skill, part), why)
            if d:
                return d
        blocked = [f"{o.key}: {', '.join(v.reason for v in o.violations)}" for o in options
                   if o.part == target and not o.feasible]
        return Decision.give_up(f"no feasible option for {target} "
                                f"(wanted {', '.join(w[0] for w in wants)}); "
                                + "; ".join(blocked), _scores(options, None))


# --- scripted -----------------------------------------------------------------------------------
class ScriptedPolicy:
    """The task file's fixed order: parts in ``task.order``, each part's shortest path for the
    orientation it is observed in at the first decision. An arbiter takes the steps of the
    parts it offers (all of them for a flat arbiter, one for a per-part arbiter inside
    ``for_each``); step ``k`` is taken after ``k`` successes of that arbiter; a failed step is
    simply repeated (no recovery reasoning)."""

    name = "scripted"

    def __init__(self, task: Any):
        self.task = task
        self._plan: list[tuple[str, str]] | None = None

    def _make_plan(self, obs: Observation) -> list[tuple[str, str]]:
        plan = []
        for p in self.task.order:
            if p in obs.done:
                continue
            orients = self.task.part(p).orientations
            o = "upright" if _upright(obs.parts[p], 0.7) else "side"
            if o not in orients:
                o = orients[0]
            plan += [(s, p) for s in self.task.shortest_path(p, o)]
        return plan

    def decide(self, observation: Observation, options: Sequence[Option],
               history: Sequence[DecisionRecord]) -> Decision:
        if self._plan is None:
            self._plan = self._make_plan(observation)
        here = {o.part for o in options}
        plan = [step for step in self._plan if step[1] in here]  # this arbiter's share
        k = sum(1 for r in history if r.outcome == "success" and r.part in here)
        if k >= len(plan):
            return Decision.give_up("plan complete", _scores(options, None))
        skill, part = plan[k]
        o = _pick(options, skill, part) or _pick(options, skill, part, feasible_only=False)
        if o is None:
            return Decision.give_up(f"plan step {k} {skill}({part}) is not an option here",
                                    _scores(options, None))
        return Decision(o.key, {}, _scores(options, o.key), f"step {k + 1}/{len(plan)}")


# --- random -------------------------------------------------------------------------------------
class RandomPolicy:
    name = "random"

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def decide(self, observation: Observation, options: Sequence[Option],
               history: Sequence[DecisionRecord]) -> Decision:
        pool = [o for o in options if o.feasible] or list(options)
        if not pool:
            return Decision.give_up("no options")
        o = pool[int(self.rng.integers(len(pool)))]
        return Decision(o.key, {}, {x.key: (1.0 / len(pool) if x in pool else 0.0)
                                    for x in options}, "uniform")


# --- keyboard -----------------------------------------------------------------------------------
class KeyboardPolicy:
    """A person chooses: type the option's number, or ``SKILL part`` (e.g. ``grasp leg_1``), or
    ``q`` to stop. Infeasible options may be chosen (a demonstrator's mistake, then recovery,
    is exactly the data ARCH wants) but are flagged."""

    name = "keyboard"

    def __init__(self, stdin: IO[str] | None = None, stdout: IO[str] | None = None,
                 max_prompts: int = 20):
        self.stdin, self.stdout = stdin or sys.stdin, stdout or sys.stdout
        self.max_prompts = max_prompts

    def _say(self, text: str) -> None:
        self.stdout.write(text + "\n")
        self.stdout.flush()

    def decide(self, observation: Observation, options: Sequence[Option],
               history: Sequence[DecisionRecord]) -> Decision:
        s = observation.summary()
        self._say(f"t={observation.time:.2f}s  held={s['held']}  done={s['done']}  "
                  f"({observation.trigger}{': ' + observation.last_failure if observation.last_failure else ''})")
        for i, o in enumerate(options, 1):
            flag = "" if o.feasible else "  [infeasible: " + ", ".join(
                v.reason for v in o.violations) + "]"
            self._say(f"  {i:2d}) {o.key}{flag}")
        for _ in range(self.max_prompts):
            self.stdout.write("choose a number, 'SKILL part', or q: ")
            self.stdout.flush()
            line = self.stdin.readline()
            if not line:
                return Decision.give_up(f"{Reason.OPERATOR_QUIT}: end of input")
            text = line.strip()
            if text.lower() in ("q", "quit", "exit"):
                return Decision.give_up(Reason.OPERATOR_QUIT)
            o = self._parse(text, options)
            if o is None:
                self._say(f"  not an option: {text!r}")
                continue
            if not o.feasible:
                self._say(f"  note: {o.key} is infeasible; running it anyway")
            return Decision(o.key, {}, {x.key: float(x.key == o.key) for x in options},
                            "operator")
        return Decision.give_up(f"{Reason.OPERATOR_QUIT}: too many invalid inputs")

    @staticmethod
    def _parse(text: str, options: Sequence[Option]) -> Option | None:
        if text.isdigit():
            i = int(text)
            return options[i - 1] if 1 <= i <= len(options) else None
        words = text.split()
        if not words:
            return None
        skill = words[0].upper()
        part = words[1] if len(words) > 1 else None
        for o in options:
            if (o.skill == skill or o.child.upper() == skill) and (part is None or
                                                                  o.part == part):
                return o
        return None


# --- registry -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PolicyInputs:
    """What a policy is built with: the task (static: parts, goals, dependency graph) and the
    episode seed. Nothing here reaches the simulator; the backend, the world model and the
    skills' services are not part of it. A policy sees the world only through the
    :class:`Observation` of each decision."""

    task: Any
    seed: int = 0


class PrivilegedAccess:
    """The simulator's truth, for the privileged oracle only (the paper's Human Oracle upper
    bound): the backend's true poses and contacts, and the task. Handing this to a policy is
    a labelled act: its registry entry says ``privileged=True`` and every report says so."""

    def __init__(self, ctx: Any):
        self.backend, self.task = ctx.backend, ctx.task


@dataclass(frozen=True)
class PolicyFactory:
    doc: str
    make: Callable[..., Any]  # (PolicyInputs | PrivilegedAccess, **options) -> policy
    privileged: bool = False  # True: reads the simulator's truth (an upper bound, not a method)
    #: () -> the callable whose keyword parameters are the policy's options (after the
    #: positional inputs it is built from), for checking a suite's options before any trial
    options_of: Callable[[], Callable[..., Any]] | None = None
    positional: int = 1  # leading parameters that are not options (self/cls not counted)


POLICIES: dict[str, PolicyFactory] = {
    "oracle": PolicyFactory("PRIVILEGED scripted expert: reads the simulator's true poses and "
                            "contacts (the paper's Human Oracle upper bound)",
                            lambda access, **kw: OraclePolicy(access, **kw), privileged=True,
                            options_of=lambda: OraclePolicy.__init__),
    "scripted": PolicyFactory("fixed order from the task file",
                              lambda inputs, **kw: ScriptedPolicy(inputs.task, **kw),
                              options_of=lambda: ScriptedPolicy.__init__),
    "random": PolicyFactory("seeded uniform choice among feasible options",
                            lambda inputs, **kw: RandomPolicy(inputs.seed, **kw),
                            options_of=lambda: RandomPolicy.__init__),
    "keyboard": PolicyFactory("a person chooses at the terminal",
                              lambda inputs, **kw: KeyboardPolicy(**kw),
                              options_of=lambda: KeyboardPolicy.__init__, positional=0),
    "dit": PolicyFactory("the learned DiT arbiter (arch_dit; options: checkpoint, ...)",
                         lambda inputs, **kw: _make_dit(inputs, **kw),
                         options_of=lambda: _dit_options()),
}


def _dit_options() -> Callable[..., Any]:
    from arch_dit.policy import DiTPolicy

    return DiTPolicy.from_options


def policy_option_problems(name: str, options: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(option, what is wrong) for every option the policy does not take; [] when all are
    known. Checked from the signature of what builds the policy, before any trial runs."""
    import inspect

    factory = POLICIES.get(name)
    if factory is None or factory.options_of is None:
        return []
    params = list(inspect.signature(factory.options_of()).parameters.values())
    if params and params[0].name in ("self", "cls"):
        params = params[1:]
    params = params[factory.positional:]
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return []
    known = [p.name for p in params if p.kind in (inspect.Parameter.KEYWORD_ONLY,
                                                  inspect.Parameter.POSITIONAL_OR_KEYWORD)]
    return [(k, f"unknown option {k!r} of policy {name!r}; expected one of: "
                f"{', '.join(known) or '(none)'}") for k in options if k not in known]


def _make_dit(inputs: PolicyInputs, **options: Any) -> Any:
    from arch_dit.policy import DiTPolicy  # torch only when the learned arbiter is used

    return DiTPolicy.from_options(inputs, **options)


def is_privileged(name: str) -> bool:
    f = POLICIES.get(name)
    return bool(f and f.privileged)


def policy_label(name: str) -> str:
    """The policy's name as reports print it: privileged ones say so."""
    return f"{name} [privileged: reads simulator truth]" if is_privileged(name) else name


def make_policy(name: str, ctx: Any, seed: int = 0, **options: Any) -> Any:
    """Build a registered policy. Only a ``privileged`` entry is handed the simulator (through
    :class:`PrivilegedAccess`); every other policy gets :class:`PolicyInputs` and nothing
    else, so it cannot read the backend's truth."""
    try:
        factory = POLICIES[name]
    except KeyError:
        raise PolicyError(f"unknown policy {name!r}; expected one of: "
                          f"{', '.join(sorted(POLICIES))}") from None
    if factory.privileged:
        return factory.make(PrivilegedAccess(ctx), **options)
    try:
        return factory.make(PolicyInputs(ctx.task, seed), **options)
    except TypeError as e:
        raise PolicyError(f"policy {name!r}: bad options {sorted(options)}: {e}") from None
