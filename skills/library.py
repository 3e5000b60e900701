"""The default primitive library: MOVE, GRASP, PLACE, REORIENT (model-based) and INSERT (a
planned transfer, then the learned insertion policy).

Registration is explicit: ``default_skills()`` builds a fresh registry each call. The learned
INSERT loads its shipped policy checkpoint once, here; ``insert="scripted"`` uses the scripted
compliant baseline instead (straight down under a force guard, then a spiral search).
"""

from __future__ import annotations

from pathlib import Path

from arch_bt.errors import ArchError
from arch_bt.skill import SkillRegistry
from skills.motion_library import register_motion_skills

INSERT_STRATEGIES = ("learned", "scripted")


def default_skills(insert: str = "learned",
                   insert_checkpoint: str | Path | None = None) -> SkillRegistry:
    from skills.approach_insert import ApproachAndInsert
    from skills.insert.skill import DEFAULT_CHECKPOINT, InsertSkill

    if insert == "learned":
        skill = InsertSkill(checkpoint=insert_checkpoint or DEFAULT_CHECKPOINT)
    elif insert == "scripted":
        from skills.insert.scripted import ScriptedInsert

        skill = InsertSkill(strategy=ScriptedInsert())
    else:
        raise ArchError(f"unknown INSERT strategy {insert!r}; expected one of: "
                        f"{', '.join(INSERT_STRATEGIES)}")
    registry = SkillRegistry()
    register_motion_skills(registry)
    registry.register(ApproachAndInsert(skill))
    return registry
