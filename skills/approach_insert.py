"""INSERT(o, g) as one primitive of the paper: a planned free-space transfer of the held part to
the pre-insert pose above g (motion planning), then the contact-rich insertion (the learned or
scripted strategy of :class:`skills.insert.skill.InsertSkill`).

The transfer uses the motion library (``ctx.motion``): collision-free IK and an OMPL plan with
the held part attached, timed by TOPP-RA. The pre-insert TCP is computed from the grasp the
robot actually has (``MotionServices.tcp_from_held``, recorded by GRASP), so an off-centre grasp
still brings the part's tip onto g's axis.
"""

from __future__ import annotations

from typing import Any, ClassVar

from arch_bt.geometry import Pose
from arch_bt.skill import SkillResult, SkillRun, Violation
from skills.insert.skill import InsertParams, InsertSkill, estimated_goal, pre_insert_tcp
from skills.motion import missing_services, plan_and_execute, services_of

#: tip height above the opening at the end of the transfer (m)
APPROACH_HEIGHT = 0.008


class ApproachAndInsert:
    """Registered as INSERT. Same parameters as :class:`InsertSkill`."""

    name: ClassVar[str] = "INSERT"
    Params: ClassVar[type] = InsertParams

    def __init__(self, insert: InsertSkill):
        self.insert = insert

    def pre_insert_tcp(self, ctx: Any, params: InsertParams) -> Pose:
        """TCP pose that puts the held part's tip APPROACH_HEIGHT above the estimated goal."""
        goal = params.goal if params.goal is not None else estimated_goal(ctx, params.part)
        mo = services_of(ctx)
        tcp_from_part = getattr(mo, "tcp_from_held", None) if mo is not None else None
        if tcp_from_part is None or getattr(mo, "held", None) != params.part:
            return pre_insert_tcp(ctx.task, params.part, goal, APPROACH_HEIGHT)
        depth = ctx.task.part(params.part).goal.depth
        part_above = goal @ Pose((0.0, 0.0, depth + APPROACH_HEIGHT))
        return part_above @ tcp_from_part.inverse()

    def preconditions(self, ctx: Any, params: InsertParams) -> list[Violation]:
        """The insertion's own conditions, except being at the pre-insert pose (the transfer
        gets there), plus a collision-free, reachable pre-insert pose."""
        out = [v for v in self.insert.preconditions(ctx, params) if v.reason != "not_at_pre_insert"]
        if out:
            return out
        mo = services_of(ctx)
        if mo is None:
            return missing_services()
        mo.sync(ctx.world, ctx.backend)
        ans = mo.ik(ctx.backend, self.pre_insert_tcp(ctx, params))
        return [] if ans.ok else [Violation(ans.reason, f"pre-insert pose: {ans.message}")]

    def execute(self, ctx: Any, params: InsertParams) -> SkillRun:
        if not [v for v in self.insert.preconditions(ctx, params) if v.reason == "not_at_pre_insert"]:
            return (yield from self.insert.execute(ctx, params))  # already above the hole
        violations = self.preconditions(ctx, params)
        if violations:
            return SkillResult.from_violations(violations)
        mo = services_of(ctx)
        ans = mo.ik(ctx.backend, self.pre_insert_tcp(ctx, params))
        moved = yield from plan_and_execute(ctx, ans.solutions)
        if not moved.ok:
            return moved
        result = yield from self.insert.execute(ctx, params)
        return result

    def postconditions(self, ctx: Any, params: InsertParams) -> list[Violation]:
        return self.insert.postconditions(ctx, params)
