"""Registration of the model-based primitives. Explicit: nothing registers on import.

    registry = SkillRegistry()
    register_motion_skills(registry)      # MOVE, GRASP, PLACE, REORIENT, INSPECT

Every skill expects ``ctx.motion`` (a :class:`skills.motion.MotionServices`); see
:mod:`skills.motion` for how to build it once per scene.
"""

from __future__ import annotations

from arch_bt.skill import SkillRegistry
from skills.grasp import Grasp
from skills.inspect import Inspect
from skills.move import Move
from skills.place import Place
from skills.reorient import Reorient

MOTION_SKILLS = (Move, Grasp, Place, Reorient, Inspect)


def register_motion_skills(registry: SkillRegistry) -> SkillRegistry:
    """Register MOVE, GRASP, PLACE, REORIENT and INSPECT; a name already taken fails loudly."""
    for cls in MOTION_SKILLS:
        registry.register(cls())
    return registry


__all__ = ["register_motion_skills", "MOTION_SKILLS"]
