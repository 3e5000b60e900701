"""What a running tree works with: the backend, the world model, the task, the services skills
need, a clock and an event bus. Passed explicitly (no globals); implements
:class:`arch_bt.skill.SkillContext`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from arch_bt.errors import ArchError


@dataclass
class Clock:
    """Engine time: one tick per control period (the runner steps the backend once per tick)."""

    dt: float
    tick: int = 0

    @property
    def time(self) -> float:
        return self.tick * self.dt


@dataclass(frozen=True)
class Event:
    kind: str  # "primitive_start", "primitive_end", "decision", "option_end"
    node: Any  # the behaviour that published it
    tick: int
    data: Mapping[str, Any]


class EventBus:
    """Nodes publish structured events here; the tracer drains them after each tick. Nodes never
    write files or logs for the trace themselves."""

    def __init__(self, clock: Clock):
        self.clock = clock
        self.pending: list[Event] = []

    def emit(self, kind: str, node: Any, **data: Any) -> None:
        self.pending.append(Event(kind, node, self.clock.tick, data))

    def drain(self) -> list[Event]:
        out, self.pending = self.pending, []
        return out


@dataclass
class EngineContext:
    """The skill context the engine hands to every primitive, condition and policy.

    ``motion``: the motion library's services (planner, collision world), built once per scene;
    ``collision``: an object with ``in_collision(a, b)`` for condition leaves (may be the motion
    library's FCL world); ``services``: further named services a skill asks for by attribute
    (``ctx.<name>``), so a new skill needs no change here."""

    backend: Any  # arch_bt.backend.Backend
    world: Any  # arch_bt.world.WorldModel
    task: Any  # arch_bt.tasks.TaskSpec
    motion: Any = None
    collision: Any = None
    services: dict[str, Any] = field(default_factory=dict)
    clock: Clock = None  # type: ignore[assignment]
    events: EventBus = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.clock is None:
            self.clock = Clock(float(self.backend.control_dt))
        if self.events is None:
            self.events = EventBus(self.clock)

    def __getattr__(self, name: str) -> Any:  # only called for attributes not found normally
        services = self.__dict__.get("services") or {}
        if name in services:
            return services[name]
        raise AttributeError(f"the engine context has no {name!r}; services: "
                             f"{', '.join(services) or '(none)'}")


class EngineError(ArchError):
    """The engine was used incorrectly (a tree run without a context, a policy missing)."""
