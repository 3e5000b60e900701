"""The default primitive library: MOVE, GRASP, PLACE, REORIENT (model-based) and INSERT (learned).

Registration is explicit: ``default_skills()`` builds a fresh registry each call. INSERT loads
its shipped policy checkpoint once, here.
"""

from __future__ import annotations

from pathlib import Path

from arch_bt.skill import SkillRegistry
from skills.motion_library import register_motion_skills


def default_skills(insert_checkpoint: str | Path | None = None) -> SkillRegistry:
    from skills.insert.skill import DEFAULT_CHECKPOINT, InsertSkill

    registry = SkillRegistry()
    register_motion_skills(registry)
    registry.register(InsertSkill(checkpoint=insert_checkpoint or DEFAULT_CHECKPOINT))
    return registry
