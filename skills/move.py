"""MOVE(g_m): planned joint-space motion of the TCP to an SE(3) goal.

Preconditions: ``ctx.motion`` present; a collision-free IK solution of the goal exists (``no_ik``
when none exists at all, ``collision`` when every solution collides: a goal inside an obstacle
fails here, before any motion). Execution: collision-free IK (several seeds), sliced OMPL
planning (the tree keeps ticking), TOPP-RA timing, tracked execution. Postcondition: the TCP is at
the goal within ``MotionConfig.goal_tol_pos`` / ``goal_tol_rot``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, SkillRun, Violation
from skills.motion import missing_services, plan_and_execute, services_of


class Move:
    name: ClassVar[str] = "MOVE"

    @dataclass(frozen=True)
    class Params:
        goal: Pose  # TCP pose, world frame
        planner: str | None = None  # "rrtconnect" | "prm"; None = MotionConfig's
        check_budget: int | None = None  # validity checks for the planner; None = PlannerConfig's

    Params: ClassVar[type]

    def _check(self, ctx, params) -> tuple[list[Violation], tuple]:
        mo = services_of(ctx)
        if mo is None:
            return missing_services(), ()
        if not isinstance(params.goal, Pose):
            return [Violation(Reason.PRECONDITION, f"MOVE goal must be a Pose, got {type(params.goal).__name__}")], ()
        mo.sync(ctx.world, ctx.backend)
        ans = mo.ik(ctx.backend, params.goal)
        if not ans.ok:
            return [Violation(ans.reason, ans.message)], ()
        return [], ans.solutions

    def preconditions(self, ctx, params) -> list[Violation]:
        return self._check(ctx, params)[0]

    def execute(self, ctx, params) -> SkillRun:
        violations, goals = self._check(ctx, params)
        if violations:
            return SkillResult.from_violations(violations)
        result = yield from plan_and_execute(ctx, goals, params.planner, params.check_budget)
        if not result.ok:
            return result
        post = self.postconditions(ctx, params)
        if post:
            return SkillResult.from_violations(post)
        return result

    def postconditions(self, ctx, params) -> list[Violation]:
        mo = services_of(ctx)
        if mo is None:
            return missing_services()
        dt, dr = ctx.backend.ee_pose().distance_to(params.goal)
        if dt > mo.config.goal_tol_pos or dr > mo.config.goal_tol_rot:
            return [Violation(Reason.NOT_AT_GOAL, f"TCP {dt * 1000:.1f} mm / {dr:.3f} rad from the goal")]
        return []
