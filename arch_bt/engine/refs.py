"""Blackboard references in tree files: ``"{part}"``, ``"{part.goal_pose}"``, ``"{robot.home_pose}"``.

A parameter value that is a whole string of the form ``{root}`` or ``{root.attr}`` is a reference;
anything else is a literal. ``root`` is a variable in scope (bound by an enclosing ``for_each`` or
``arbiter``) or one of the fixed roots (``robot``). Variables hold part names; attributes turn a
part name into something a skill wants (its goal pose, its current estimated pose...).

References are checked when the tree is loaded (unknown root, unknown attribute) and resolved when
a primitive starts, against the engine context. Nothing here touches a simulator.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from arch_bt.geometry import Pose

_REF = re.compile(r"^\{([A-Za-z_][A-Za-z0-9_]*)(?:\.([A-Za-z_][A-Za-z0-9_]*))?\}$")
_BRACES = re.compile(r"\{[^{}]*\}")


@dataclass(frozen=True)
class Ref:
    """A parsed reference: ``{root}`` (attr None) or ``{root.attr}``."""

    root: str
    attr: str | None = None

    def __str__(self) -> str:
        return "{" + self.root + ("." + self.attr if self.attr else "") + "}"


def parse_ref(value: Any) -> Ref | None:
    """The reference in ``value``, or None when ``value`` is a literal."""
    if not isinstance(value, str):
        return None
    m = _REF.match(value)
    return Ref(m.group(1), m.group(2)) if m else None


def looks_like_ref(value: Any) -> bool:
    """A string with braces that is not a well-formed reference: almost always a typo."""
    return isinstance(value, str) and "{" in value and parse_ref(value) is None


def interpolate(template: str, values: dict[str, str]) -> str:
    """Substitute ``{var}`` in a node *name* with static bindings (for_each instances)."""
    def sub(m: re.Match) -> str:
        key = m.group(0)[1:-1]
        return values.get(key, m.group(0))
    return _BRACES.sub(sub, template)


# --- attributes of a part name ------------------------------------------------------------------
#: attribute -> (type it yields, resolver(ctx, part_name))
PartAttr = Callable[[Any, str], Any]


def _goal_pose(ctx: Any, part: str) -> Pose:
    return ctx.task.goal_pose(part)


def _pose(ctx: Any, part: str) -> Pose:
    return ctx.world.part_pose(part)


def _receptacle(ctx: Any, part: str) -> str:
    goal = ctx.task.part(part).goal
    return goal.receptacle if goal is not None else ""


def _grasp_site(ctx: Any, part: str) -> Pose:
    return ctx.task.geometry(part).sites["grasp"]


PART_ATTRIBUTES: dict[str, tuple[type, PartAttr]] = {
    "name": (str, lambda ctx, part: part),
    "goal_pose": (Pose, _goal_pose),
    "pose": (Pose, _pose),
    "receptacle": (str, _receptacle),
    "grasp_site": (Pose, _grasp_site),
}


def _home_pose(ctx: Any) -> Pose:
    return ctx.backend.forward_kinematics(ctx.task.workcell.robot.home)


def _ee_pose(ctx: Any) -> Pose:
    return ctx.backend.ee_pose()


#: fixed roots: root -> attr -> (type, resolver(ctx))
FIXED_ROOTS: dict[str, dict[str, tuple[type, Callable[[Any], Any]]]] = {
    "robot": {"home_pose": (Pose, _home_pose), "ee_pose": (Pose, _ee_pose)},
}


def ref_type(ref: Ref, variables: set[str]) -> tuple[type | None, str | None]:
    """(type the reference yields, error message or None) for the load-time check."""
    if ref.root in variables:
        if ref.attr is None:
            return str, None
        if ref.attr not in PART_ATTRIBUTES:
            return None, (f"unknown attribute {ref.attr!r} of part variable {ref.root!r}; "
                          f"expected one of: {', '.join(PART_ATTRIBUTES)}")
        return PART_ATTRIBUTES[ref.attr][0], None
    if ref.root in FIXED_ROOTS:
        attrs = FIXED_ROOTS[ref.root]
        if ref.attr not in attrs:
            return None, (f"{ref} needs an attribute of {ref.root!r}: "
                          f"{', '.join('{' + ref.root + '.' + a + '}' for a in attrs)}")
        return attrs[ref.attr][0], None
    scope = sorted(variables) + sorted(FIXED_ROOTS)
    return None, (f"unknown reference root {ref.root!r} in {ref}; in scope here: "
                  f"{', '.join(scope) if scope else '(nothing)'}")


def resolve(ref: Ref, ctx: Any, lookup: Callable[[str], str]) -> Any:
    """Value of ``ref`` now. ``lookup(var)`` gives a variable's part name (static or from the
    blackboard). Raises KeyError/ArchError on a value that cannot be computed; the primitive leaf
    turns that into a ``bad_params`` failure."""
    if ref.root in FIXED_ROOTS:
        return FIXED_ROOTS[ref.root][ref.attr][1](ctx)  # type: ignore[index]
    part = lookup(ref.root)
    if ref.attr is None:
        return part
    return PART_ATTRIBUTES[ref.attr][1](ctx, part)
