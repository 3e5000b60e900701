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
from skills.insert.skill import DEFAULT_CHECKPOINT
from skills.motion_library import register_motion_skills

INSERT_STRATEGIES = ("learned", "scripted")

# The learned INSERT's policy per joint kind (the held part's CAD kind); every other part uses
# the default checkpoint (the Hexagon's, skills.insert.skill.DEFAULT_CHECKPOINT). Beam feet
# (a socket pushed over a leg) get the policy trained on them: with the Hexagon's they jammed
# (86 % at 2 mm / 2 deg, 6 jams in 50 seeds; 96 % and none with their own). Stool feet keep the
# Hexagon's (98 % there; 92 % with the Beam foot's). results/insert3/README.md has the numbers.
LEARNED_BY_CAD_KIND: dict[str, Path] = {"beam_foot": DEFAULT_CHECKPOINT.parent / "insert_socket.zip"}


def default_skills(insert: str = "learned",
                   insert_checkpoint: str | Path | None = None) -> SkillRegistry:
    from skills.approach_insert import ApproachAndInsert
    from skills.insert.skill import InsertSkill

    if insert == "learned":
        # an explicit checkpoint inserts every part; the shipped set routes by joint kind
        skill = (InsertSkill(checkpoint=insert_checkpoint) if insert_checkpoint is not None
                 else InsertSkill(checkpoint=DEFAULT_CHECKPOINT, by_cad_kind=LEARNED_BY_CAD_KIND))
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
