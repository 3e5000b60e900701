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
