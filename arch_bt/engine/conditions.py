"""Condition leaves: instantaneous checks on the world, named in tree files (``check: inserted``).

A condition returns ``(holds, message)``; the leaf turns that into SUCCESS or FAILURE with the
message as its ``feedback_message``. Conditions read the world model (estimated poses, the
assembly bookkeeping) and the backend's contact queries; ``inserted`` compares the part's pose
with its goal *relative to where its receptacle actually is*, within the task's tolerances.
``robot_in_collision`` is an FCL query: the motion library's collision world (``ctx.motion``, a
:class:`skills.motion.MotionServices`, duck-typed here so the core imports no FCL) is synced
to the world model and asked about the robot at its current joints and finger opening.
``in_collision`` between two bodies asks the backend for penetrating contacts (or
``ctx.collision.in_collision(a, b)`` when the context carries such an object).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from arch_bt.errors import ArchError
from arch_bt.tasks.joints import insertion_error

#: argument kinds a condition declares
ARG_KINDS = ("part", "body", "number")

CheckFn = Callable[[Any, Mapping[str, Any]], tuple[bool, str]]


class ConditionRegistryError(ArchError):
    """Unknown or duplicate condition name."""


@dataclass(frozen=True)
class ConditionArg:
    name: str
    kind: str  # "part": a movable part of the task; "body": any body name; "number"
    required: bool = True
    default: Any = None


@dataclass(frozen=True)
class ConditionType:
    name: str
    doc: str
    args: tuple[ConditionArg, ...]
    check: CheckFn


class ConditionRegistry:
    def __init__(self) -> None:
        self._items: dict[str, ConditionType] = {}

    def register(self, c: ConditionType) -> ConditionType:
        if c.name in self._items:
            raise ConditionRegistryError(f"condition {c.name!r} is already registered")
        self._items[c.name] = c
        return c

    def get(self, name: str) -> ConditionType:
        try:
            return self._items[name]
        except KeyError:
            raise ConditionRegistryError(
                f"unknown condition {name!r}; expected one of: {', '.join(self.names())}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def names(self) -> list[str]:
        return sorted(self._items)

    def __iter__(self) -> Iterator[ConditionType]:
        return iter(self._items.values())


# --- built-in conditions -----------------------------------------------------------------------
def _holding(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    held = ctx.world.state.held
    part = a.get("part")
    if part is None:
        return held is not None, f"holding {held}" if held else "gripper empty"
    if held != part:
        return False, f"not holding {part} (holding {held or 'nothing'})"
    touching = [c for c in ctx.backend.contacts(part, "robot")]
    if not touching:
        return False, f"{part} is booked as held but does not touch the hand"
    return True, f"holding {part}"


def _gripper_empty(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    held = ctx.world.state.held
    return held is None, "gripper empty" if held is None else f"holding {held}"


def _done(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    part = a["part"]
    ok = part in ctx.world.state.done
    return ok, f"{part} {'is' if ok else 'is not'} assembled"


def _all_done(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    missing = [p for p in ctx.task.movable_parts if p not in ctx.world.state.done]
    return not missing, "all parts assembled" if not missing else f"pending: {', '.join(missing)}"


def _ready(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    part = a["part"]
    missing = [p for p in ctx.task.prerequisites(part) if p not in ctx.world.state.done]
    return not missing, (f"{part} is ready" if not missing
                         else f"{part} waits for {', '.join(missing)}")


def _inserted(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    part = a["part"]
    err = insertion_error(ctx.task, ctx.world, part)
    ok = err.within(ctx.task.part(part).tolerances)
    return ok, (f"{part} {'inserted' if ok else 'not inserted'}: depth residual "
                f"{err.depth * 1000:.1f} mm, lateral {err.lateral * 1000:.1f} mm, "
                f"tilt {math.degrees(err.tilt):.1f} deg")


def _all_inserted(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    missing = []
    for p in ctx.task.movable_parts:
        if not insertion_error(ctx.task, ctx.world, p).within(ctx.task.part(p).tolerances):
            missing.append(p)
    return not missing, ("all parts inserted" if not missing
                         else f"not inserted: {', '.join(missing)}")


def _in_collision(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    body, other = a["body"], a.get("other")
    collision = getattr(ctx, "collision", None)
    if collision is not None:
        hit = bool(collision.in_collision(body, other))
        return hit, f"{body} {'collides' if hit else 'is free'}" + (f" with {other}" if other else "")
    depth = float(a.get("depth", 0.001))
    worst = min((c.distance for c in ctx.backend.contacts(body, other)), default=float("inf"))
    hit = worst < -depth
    return hit, (f"{body} penetrates {other or 'something'} by {-worst * 1000:.1f} mm" if hit
                 else f"{body}: no penetration beyond {depth * 1000:.1f} mm")


def _robot_in_collision(ctx: Any, a: Mapping[str, Any]) -> tuple[bool, str]:
    motion = getattr(ctx, "motion", None)
    if motion is None:
        return False, "no collision world: the context has no motion services (ctx.motion)"
    be = ctx.backend
    motion.sync(ctx.world, be)
    pairs = motion.collision.collisions(be.joint_positions(), be.gripper_width())
    return bool(pairs), ("robot collides: " + ", ".join(map(str, pairs)) if pairs
                         else "robot is collision-free (FCL)")


def default_conditions() -> ConditionRegistry:
    """The built-in condition leaves, registered explicitly."""
    reg = ConditionRegistry()
    part = ConditionArg("part", "part")
    for c in (
        ConditionType("holding", "the gripper holds `part` (booked and touching the hand), or "
                      "anything when no part is given",
                      (ConditionArg("part", "part", required=False),), _holding),
        ConditionType("gripper_empty", "nothing is booked as held", (), _gripper_empty),
        ConditionType("done", "`part` is booked as assembled", (part,), _done),
        ConditionType("all_done", "every movable part is booked as assembled", (), _all_done),
        ConditionType("ready", "every prerequisite of `part` is booked as assembled",
                      (part,), _ready),
        ConditionType("inserted", "`part` is at its goal (relative to its receptacle's pose) "
                      "within the task's depth, lateral and tilt tolerances", (part,), _inserted),
        ConditionType("all_inserted", "every movable part is inserted", (), _all_inserted),
        ConditionType("in_collision", "`body` collides with `other` (or anything)",
                      (ConditionArg("body", "body"), ConditionArg("other", "body", required=False),
                       ConditionArg("depth", "number", required=False, default=0.001)),
                      _in_collision),
        ConditionType("robot_in_collision", "FCL: the robot at its current joints (and the "
                      "part it holds) collides with the environment or itself", (),
                      _robot_in_collision),
    ):
        reg.register(c)
    return reg
