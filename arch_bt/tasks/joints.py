"""Facts about a part's joint with its receptacle that come from the CAD parameters."""

from __future__ import annotations

from arch_bt.tasks.spec import TaskQueryError, TaskSpec


def joint_clearance(task: TaskSpec, part: str) -> float:
    """Per-side clearance (m) of ``part``'s joint: a CAD parameter of whichever side has the hole
    (the board or base for pegs and legs, the foot itself for a foot sliding onto a leg)."""
    from arch_bt.cad.registry import CAD_KINDS

    spec = task.part(part)
    if spec.goal is None:
        raise TaskQueryError(f"part {part!r} is fixed; it has no joint")
    for side in (spec, task.part(spec.goal.receptacle)):
        accepted = CAD_KINDS[side.cad.kind].params
        if "clearance_mm" in accepted:
            mm = dict(side.cad.params).get("clearance_mm", accepted["clearance_mm"].default)
            return float(mm) / 1000.0
    raise TaskQueryError(f"neither {part!r} nor its receptacle has a clearance parameter")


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
