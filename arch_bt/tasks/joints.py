"""Facts about a part's joint with its receptacle that come from the CAD parameters."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from arch_bt.tasks.spec import TaskQueryError, TaskSpec


def cad_clearance_mm(kind: str, params: Mapping[str, Any]) -> float | None:
    """The per-side clearance (mm) a part of this CAD kind is built with; None if the kind
    has no ``clearance_mm`` parameter (a mesh, a plug-in's kind)."""
    from arch_bt.cad.registry import CAD_KINDS

    spec = CAD_KINDS.get(kind)
    if spec is None or "clearance_mm" not in spec.params:
        return None
    return float(dict(params).get("clearance_mm", spec.params["clearance_mm"].default))


def joint_clearance(task: TaskSpec, part: str) -> float:
    """Per-side clearance (m) of ``part``'s joint: stated in the task file (``goal:
    clearance_mm``), else a CAD parameter of whichever side has the hole (the board or base for
    pegs and legs, the foot itself for a foot sliding onto a leg). The loader refuses a joint
    that has neither."""
    spec = task.part(part)
    if spec.goal is None:
        raise TaskQueryError(f"part {part!r} is fixed; it has no joint")
    if spec.goal.clearance_mm is not None:
        return spec.goal.clearance_mm / 1000.0
    for side in (spec, task.part(spec.goal.receptacle)):
        mm = cad_clearance_mm(side.cad.kind, side.cad.params)
        if mm is not None:
            return mm / 1000.0
    raise TaskQueryError(f"neither {part!r} nor its receptacle has a clearance parameter, and "
                         "its goal states none")


def joint_symmetry_order(task: TaskSpec, part: str) -> int:
    """Rotational symmetry of ``part``'s joint about the insertion axis (0 = any rotation fits).

    It is the symmetry of the male feature: the part itself for a peg or a leg going into a
    hole, the receptacle for a part with a ``socket`` that slides onto it (a foot onto a leg:
    a square foot on a round leg may sit at any yaw)."""
    spec = task.part(part)
    if spec.goal is None:
        raise TaskQueryError(f"part {part!r} is fixed; it has no joint")
    geom = task.geometry(part)
    male = task.geometry(spec.goal.receptacle) if "socket" in geom.sites else geom
    return male.z_symmetry_order


def joint_axis_in_part(task: TaskSpec, part: str):
    """A frame in ``part``'s frame on the joint's symmetry axis (its z), at the tip's height:
    the axis that symmetry-equivalent goal yaws turn about.

    A part with a ``socket`` turns about the socket's axis (the leg it slides onto). A male
    part turns about its own axis of symmetry, which passes through its centroid; that is not
    always the frame origin (an FMB peg's origin is its profile's bounding-box centre, which
    for the star is 1.9 mm off its centre)."""
    import numpy as np

    from arch_bt.geometry import Pose

    geom = task.geometry(part)
    tip = geom.sites["tip"]
    if "socket" in geom.sites or joint_symmetry_order(task, part) == 1:
        return tip
    _, com, _, _ = geom.mass_properties(1.0)
    return Pose((float(com[0]), float(com[1]), float(tip.p[2])), tip.orientation)
