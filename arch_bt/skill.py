"""The primitive-skill contract shared by the skill library, the tree engine and the policies.

A skill (GRASP, PLACE, MOVE, INSERT, REORIENT, ...) is

* a frozen, typed parameter dataclass (``Skill.Params``),
* pure ``preconditions(ctx, params)`` / ``postconditions(ctx, params)`` that return a list of
  :class:`Violation` (empty = satisfied), each with a reason code and a human-readable message,
* ``execute(ctx, params)``: a generator that yields once per control step (the caller steps the
  backend in between, or lets the skill do it: see :class:`SkillContext.step`) and finally
  *returns* a :class:`SkillResult`. Failure is a value, never an exception: an expected failure
  (no IK, planning timeout, grasp slip, jam) is ``SkillResult.failure(reason, message)``, the
  reason a member of :class:`arch_bt.reasons.Reason`.

Halting is ``generator.close()``: skills put their clean-up (stop the arm) in ``finally``.

Nothing here imports a simulator; a context carries the backend through its interface.
"""

from __future__ import annotations

import enum
from collections.abc import Generator, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

from arch_bt.backend import Backend
from arch_bt.errors import ArchError
from arch_bt.reasons import Reason, as_reason


class Outcome(enum.Enum):
    SUCCESS = "success"
    FAILURE = "failure"


@dataclass(frozen=True)
class Violation:
    """A pre- or postcondition that does not hold. ``reason`` is a :class:`Reason` (a string
    that is a code's value is converted; any other string is refused with
    :class:`~arch_bt.reasons.UnknownReasonError`)."""

    reason: Reason  # machine-readable code, e.g. Reason.GRIPPER_NOT_EMPTY, Reason.COLLISION
    message: str  # what is wrong, for a person reading the trace

    def __post_init__(self) -> None:
        object.__setattr__(self, "reason", as_reason(self.reason))


@dataclass(frozen=True)
class SkillResult:
    outcome: Outcome
    reason: Reason | Literal[""] = ""  # "" on success; a Reason on failure
    message: str = ""
    details: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        if self.outcome is Outcome.FAILURE:
            if not self.reason:
                raise ValueError("a failure needs a reason code (a member of "
                                 "arch_bt.reasons.Reason)")
            object.__setattr__(self, "reason", as_reason(self.reason))
        elif self.reason:
            raise ValueError(f"a success has no reason code, got {self.reason!r}")

    @property
    def ok(self) -> bool:
        return self.outcome is Outcome.SUCCESS

    @staticmethod
    def success(message: str = "", **details: Any) -> "SkillResult":
        return SkillResult(Outcome.SUCCESS, "", message, MappingProxyType(details))

    @staticmethod
    def failure(reason: Reason | str, message: str, **details: Any) -> "SkillResult":
        """A failure with reason code ``reason`` (a :class:`Reason`, or the value of one: an
        unknown code raises :class:`~arch_bt.reasons.UnknownReasonError`, a ValueError)."""
        code: Reason | Literal[""] = as_reason(reason) if reason else ""  # "": refused below
        return SkillResult(Outcome.FAILURE, code, message, MappingProxyType(details))

    @staticmethod
    def from_violations(violations: list[Violation]) -> "SkillResult":
        first = violations[0]
        return SkillResult.failure(first.reason, "; ".join(v.message for v in violations),
                                   violations=tuple(v.reason for v in violations))


#: what ``Skill.execute`` returns: yields None once per control step, returns a SkillResult
SkillRun = Generator[None, None, SkillResult]


class SkillContext(Protocol):
    """What a skill may use while it runs. Implementations live with the runner."""

    @property
    def backend(self) -> Backend: ...

    @property
    def world(self) -> Any: ...  # arch_bt.world.WorldModel (estimated poses, assembly state)

    @property
    def task(self) -> Any: ...  # arch_bt.tasks.TaskSpec


@runtime_checkable
class Skill(Protocol):
    """A primitive. ``name`` is its registered name (upper case by convention)."""

    name: ClassVar[str]
    Params: ClassVar[type]

    def preconditions(self, ctx: SkillContext, params: Any) -> list[Violation]: ...

    def execute(self, ctx: SkillContext, params: Any) -> SkillRun: ...

    def postconditions(self, ctx: SkillContext, params: Any) -> list[Violation]: ...


class SkillRegistryError(ArchError):
    """Unknown or duplicate skill name."""


class SkillRegistry:
    """Explicit name -> skill registry. Duplicates fail loudly; unknown names list the known."""

    def __init__(self) -> None:
        self._skills: dict[str, Skill] = {}

    def register(self, skill: Skill) -> Skill:
        name = getattr(skill, "name", None)
        if not isinstance(name, str) or not name:
            raise SkillRegistryError(f"{skill!r} has no name")
        if name in self._skills:
            raise SkillRegistryError(f"skill {name!r} is already registered")
        missing = [m for m in ("preconditions", "execute", "postconditions")
                   if not callable(getattr(skill, m, None))]
        if not isinstance(getattr(skill, "Params", None), type):
            missing.append("Params")
        if missing:
            raise SkillRegistryError(f"skill {name!r} lacks {', '.join(missing)}: a skill "
                                     "implements arch_bt.skill.Skill")
        self._skills[name] = skill
        return skill

    def get(self, name: str) -> Skill:
        try:
            return self._skills[name]
        except KeyError:
            known = ", ".join(sorted(self._skills)) or "(none)"
            raise SkillRegistryError(f"unknown skill {name!r}; registered: {known}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._skills

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._skills))

    def names(self) -> list[str]:
        return sorted(self._skills)


def run_to_completion(run: SkillRun, backend: Backend, max_steps: int | None = None) -> SkillResult:
    """Drive a skill generator, stepping the backend after every yield. For scripts and tests;
    the tree engine ticks skills itself. A skill that exceeds ``max_steps`` is halted and
    reported as a ``timeout`` failure."""
    steps = 0
    try:
        while True:
            next(run)
            backend.step()
            steps += 1
            if max_steps is not None and steps >= max_steps:
                run.close()
                return SkillResult.failure(Reason.TIMEOUT, f"exceeded {max_steps} control steps")
    except StopIteration as stop:
        result = stop.value
        if not isinstance(result, SkillResult):
            raise ArchError(f"skill returned {result!r} instead of a SkillResult") from None
        return result
