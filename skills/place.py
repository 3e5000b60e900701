"""PLACE(o, p_p): put the held part down at a pose and let go.

The TCP target is ``p_p @ tcp_from_part^-1`` with the in-hand transform measured when the part
was grasped (``MotionServices.tcp_from_held``). Sequence: planned MOVE to ``approach`` above the
target, straight-line descent under a force guard (it stops on contact, at most ``press`` below
the target), open, straight-line retreat. Preconditions: the gripper holds ``o``; the target is
collision-free (the held part ``clearance`` above it does not intersect anything) and reachable.
Postcondition: the part rests at ``p_p`` within ``tol_pos`` / ``tol_rot``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from arch_bt.geometry import Pose
from arch_bt.skill import SkillResult, SkillRun, Violation
from skills.cartesian import ForceGuard, MoveOutcome
from skills.motion import hold_position, linear, missing_services, plan_and_execute, services_of, wait


def _raised(pose: Pose, dz: float) -> Pose:
    return Pose(tuple((pose.p + [0, 0, dz]).tolist()), pose.orientation)


class Place:
    name: ClassVar[str] = "PLACE"

    @dataclass(frozen=True)
    class Params:
        part: str
        pose: Pose  # where the part should end (part frame, world)
        approach: float = 0.06  # m above the target for the planned move
        clearance: float = 0.003  # m: the target is checked this far above the support
        press: float = 0.01  # m: the descent may continue this far below the target
        speed: float = 0.03  # m/s descent
        tol_pos: float = 0.005
        tol_rot_deg: float = 5.0

    Params: ClassVar[type]

    def _targets(self, ctx, params):
        mo = services_of(ctx)
        if mo is None:
            return None, missing_services()
        if ctx.world.state.held != params.part:
            return None, [Violation("not_holding", f"the gripper holds {ctx.world.state.held!r}, "
                                    f"not {params.part!r}")]
        if not isinstance(params.pose, Pose):
            return None, [Violation("precondition", "PLACE pose must be a Pose")]
        mo.sync(ctx.world, ctx.backend)
        missing = [d for d in ctx.task.prerequisites(params.part) if d not in ctx.world.state.done]
        if missing and params.part in ctx.task.movable_parts and _is_goal(ctx, params):
            return None, [Violation("dependencies", f"{params.part!r} needs {', '.join(missing)} first")]
        tcp = params.pose @ mo.tcp_from_held.inverse()
        above = _raised(tcp, params.approach)
        a = mo.ik(ctx.backend, above)
        if not a.ok:
            return None, [Violation(a.reason, f"above the place pose: {a.message}")]
        t = mo.ik(ctx.backend, _raised(tcp, params.clearance), seed=a.solutions[0])
        if not t.ok:
            return None, [Violation(t.reason, f"place pose: {t.message}")]
        return (tcp, a.solutions[0]), []

    def preconditions(self, ctx, params) -> list[Violation]:
        return self._targets(ctx, params)[1]

    def execute(self, ctx, params) -> SkillRun:
        targets, violations = self._targets(ctx, params)
        if violations:
            return SkillResult.from_violations(violations)
        tcp, q_above = targets
        be, mo = ctx.backend, ctx.motion
        g = ctx.task.workcell.gripper
        try:
            r = yield from plan_and_execute(ctx, (q_above,))
            if not r.ok:
                return r
            yield from wait(10)
            be.tare_wrench()
            m = yield from linear(be, _raised(tcp, -params.press), speed=params.speed,
                                  guard=ForceGuard(threshold=6.0))
            if m.outcome is MoveOutcome.NO_IK:
                return SkillResult.failure("no_ik", "descent left the reachable space")
            width = be.gripper_width()
            be.gripper_command(min(g.max_width, width + 0.02), g.grasp_force)
            yield from wait(40)
            ctx.world.state.held = None
            ctx.world.refresh([params.part])
            mo.detach(ctx.world.part_pose(params.part))
            up = _raised(be.ee_pose(), params.approach)
            yield from linear(be, up, speed=0.08)
            yield from wait(20)
            post = self.postconditions(ctx, params)
            if post:
                return SkillResult.from_violations(post)
            return SkillResult.success(f"placed {params.part}", contact=m.outcome.value)
        finally:
            hold_position(be)

    def postconditions(self, ctx, params) -> list[Violation]:
        ctx.world.refresh([params.part])
        pose = ctx.world.part_pose(params.part)
        dt, dr = pose.distance_to(params.pose)
        if dt > params.tol_pos or dr > math.radians(params.tol_rot_deg):
            return [Violation("place_error", f"part rests {dt * 1000:.1f} mm / {math.degrees(dr):.1f} deg "
                              "from the place pose")]
        if ctx.world.state.held == params.part:
            return [Violation("not_released", f"{params.part!r} is still held")]
        return []


def _is_goal(ctx, params) -> bool:
    """The place pose is the part's assembly goal (then its prerequisites matter)."""
    try:
        dt, _ = params.pose.distance_to(ctx.task.goal_pose(params.part))
    except Exception:  # noqa: BLE001 - fixed parts have no goal
        return False
    return dt < 0.02


__all__ = ["Place"]
