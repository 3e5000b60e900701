"""INSERT(o, g) as one primitive of the paper: a planned free-space transfer of the held part to
the pre-insert pose above g (motion planning), then the contact-rich insertion (the learned or
scripted strategy of :class:`skills.insert.skill.InsertSkill`).

The transfer uses the motion library (``ctx.motion``): collision-free IK and an OMPL plan with
the held part attached, timed by TOPP-RA. The pre-insert TCP is computed from the grasp the
world model has for the held part (its estimate relative to the hand), so an off-centre grasp
still brings the part's tip onto g's axis; if the part swung in the fingers during the transfer,
up to ``ALIGN_TRIES`` straight-line corrections bring it back before the insertion starts.

The planned transfer ends ``TRANSFER_ABOVE`` higher up g's axis and a straight descent along
the axis follows. A plan straight to the pre-insert pose, only ``APPROACH_HEIGHT`` above the
opening, swept the held part sideways over the neighbouring parts at that height: the plan was
collision-free, the tracked motion was not (Beam trial 9: the last foot, 8 mm above its leg's
top on a plan arriving at 0.6 m/s, caught the leg, turned 35 deg in the fingers and was lost).

Which goal: a joint with rotational symmetry has several equally good goal yaws (six for the
hexagon, any for a round leg). The one taken is the nearest to the part's yaw in the hand whose
pre-insert and inserted arm configurations both stay ``CLEAR_OF_LIMITS`` from every joint
limit, else the one farthest from the limits: the nearest alone left the wrist at its limit
during the insertion on some FMB and Stool grasps (``no_ik`` mid-insertion).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, ClassVar

import numpy as np

from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, SkillRun, Violation
from arch_bt.tasks.joints import joint_axis_in_part, joint_symmetry_order, symmetric_goals, yaw_in_goal
from skills.cartesian import linear
from skills.insert.skill import InsertParams, InsertSkill, estimated_goal, pre_insert_tcp
from arch_bt.kinematics import CLEAR_OF_LIMITS
from skills.grasp import lost_grip
from skills.motion import missing_services, plan_and_execute, services_of

#: tip height above the opening at the pre-insert pose, where the insertion starts (m)
APPROACH_HEIGHT = 0.008
#: the planned transfer ends this much higher up g's axis; a straight descent follows (m)
TRANSFER_ABOVE = 0.03
DESCENT_SPEED = 0.05  # m/s
#: after a failed insertion, back out to this far above the pre-insert pose (m)
RETREAT_CLEARANCE = 0.02
RETREAT_SPEED = 0.03  # m/s
NEAR_AXIS = 0.01  # m: a TCP this close to the pre-insert axis, below it, is still at the hole
ALIGN_TRIES = 2  # straight-line corrections onto the pre-insert pose after the transfer
#: (deg) the most the hand's approach axis may be off the insertion direction: a part held from
#: the side hardly goes in (the palm meets the receptacle before the part is home: on the FMB,
#: 10 of the learned arbiter's 154 side-grasp attempts went home, the others timed out 16-29 mm
#: short or jammed; results/arbiter/suite_arch_fmb180.json at 9b053dc); REORIENT, or PLACE and
#: a grasp from above, come first
MAX_GRASP_TILT_DEG = 45.0


class ApproachAndInsert:
    """Registered as INSERT. Same parameters as :class:`InsertSkill`."""

    name: ClassVar[str] = "INSERT"
    Params: ClassVar[type] = InsertParams

    def __init__(self, insert: InsertSkill):
        self.insert = insert

    def choose_goal(self, ctx: Any, params: InsertParams) -> Pose:
        """The goal this attempt inserts at (see the module docstring): the estimated goal, or
        one of its symmetry-equivalent yaws."""
        goal = params.goal if params.goal is not None else estimated_goal(ctx, params.part)
        task = ctx.task
        axis = joint_axis_in_part(task, params.part)
        order = joint_symmetry_order(task, params.part)
        if order == 1 or ctx.world.state.held != params.part:
            return goal
        yaw = yaw_in_goal(task, params.part, goal, ctx.world.part_pose(params.part))
        mo = services_of(ctx)
        if mo is None:
            return goal
        be = ctx.backend
        tcp_from_part = be.ee_pose().inverse() @ ctx.world.part_pose(params.part)
        best, best_margin = goal, -np.inf
        for g in symmetric_goals(goal, axis, order, yaw):
            pre = self._pre_insert_for(ctx, params, g, tcp_from_part)
            ans = mo.ik(be, pre, max_solutions=1)
            if not ans.ok:
                continue
            q_in = be.solve_ik(g @ tcp_from_part.inverse(), seed=ans.solutions[0])
            if q_in is None:
                continue
            margin = float(min(np.min(mo.robot.limit_margin(q)) for q in (ans.solutions[0], q_in)))
            if margin >= CLEAR_OF_LIMITS:
                return g
            if margin > best_margin:
                best, best_margin = g, margin
        return best

    @staticmethod
    def _pre_insert_for(ctx: Any, params: InsertParams, goal: Pose, tcp_from_part: Pose,
                        height: float = APPROACH_HEIGHT) -> Pose:
        depth = ctx.task.part(params.part).goal.depth
        return goal @ Pose((0.0, 0.0, depth + height)) @ tcp_from_part.inverse()

    def pre_insert_tcp(self, ctx: Any, params: InsertParams, height: float = APPROACH_HEIGHT) -> Pose:
        """TCP pose that puts the held part's tip ``height`` above the estimated goal's
        opening, for the grasp the world model currently has (the part may have turned in the
        hand during the transfer); the nominal grasp if the part is not booked as held."""
        goal = params.goal if params.goal is not None else estimated_goal(ctx, params.part)
        if ctx.world.state.held != params.part:
            return pre_insert_tcp(ctx.task, params.part, goal, height)
        tcp_from_part = ctx.backend.ee_pose().inverse() @ ctx.world.part_pose(params.part)
        return self._pre_insert_for(ctx, params, goal, tcp_from_part, height)

    def preconditions(self, ctx: Any, params: InsertParams) -> list[Violation]:
        """The insertion's own conditions, except being at the pre-insert pose (the transfer
        gets there), plus a collision-free, reachable pre-insert pose. A lost grip is not a
        precondition: ``execute`` notices it and books the hand empty, so that the arbiter can
        choose a regrasp."""
        return self._prepare(ctx, params)[1]

    def _prepare(self, ctx: Any, params: InsertParams) -> tuple[InsertParams, list[Violation]]:
        """The preconditions, and ``params`` with the goal this attempt takes."""
        if lost_grip(ctx, params.part):
            return params, []
        out = [v for v in self.insert.preconditions(ctx, params)
               if v.reason != Reason.NOT_AT_PRE_INSERT]
        if out:
            return params, out
        mo = services_of(ctx)
        if mo is None:
            return params, missing_services()
        mo.sync(ctx.world, ctx.backend)
        params = replace(params, goal=self.choose_goal(ctx, params))
        target = self.pre_insert_tcp(ctx, params)
        tilt = self._grasp_tilt_deg(target, params.goal)
        if tilt > MAX_GRASP_TILT_DEG:
            return params, [Violation(Reason.SIDE_GRASP, (
                f"INSERT {params.part}: the hand holds it {tilt:.0f} deg off the insertion axis "
                f"(at most {MAX_GRASP_TILT_DEG:.0f}): reorient it, or put it down and grasp it "
                "from above"))]
        ans = mo.ik(ctx.backend, target)
        return params, [] if ans.ok else [Violation(ans.reason, f"pre-insert pose: {ans.message}")]

    @staticmethod
    def _grasp_tilt_deg(tcp: Pose, goal: Pose) -> float:
        """Angle between the hand's approach axis (TCP z) at the pre-insert pose and the
        insertion direction (the goal frame's -z)."""
        down = -goal.rotation[:, 2]
        c = float(np.clip(tcp.rotation[:, 2] @ down, -1.0, 1.0))
        return float(np.degrees(np.arccos(c)))

    def execute(self, ctx: Any, params: InsertParams) -> SkillRun:
        be = ctx.backend
        if lost_grip(ctx, params.part):
            return self._slipped(ctx, params)
        if [v for v in self.insert.preconditions(ctx, params)
                if v.reason == Reason.NOT_AT_PRE_INSERT]:
            params, violations = self._prepare(ctx, params)
            if violations:
                return SkillResult.from_violations(violations)
            target = self.pre_insert_tcp(ctx, params)
            if self._near_axis(be.ee_pose(), target):
                # Still at the hole (a previous attempt failed there): back out along the axis;
                # a planner would start in contact.
                yield from linear(be, target, speed=RETREAT_SPEED)
            else:
                moved = yield from self._transfer(ctx, params, target)
                if not moved.ok:
                    return moved
            if lost_grip(ctx, params.part):  # it can also fall out during the transfer
                return self._slipped(ctx, params)
            for _ in range(ALIGN_TRIES):  # the part can swing in the fingers while moving
                if not self._off_pre_insert(ctx, params):
                    break
                yield from linear(be, self.pre_insert_tcp(ctx, params), speed=RETREAT_SPEED)
        result = yield from self.insert.execute(ctx, params)
        if not result.ok and ctx.world.state.held == params.part:
            # Leave the hole so that a recovery (retry, regrasp) starts free of contact.
            target = self.pre_insert_tcp(ctx, params)
            up = Pose((target.p + [0.0, 0.0, RETREAT_CLEARANCE]).tolist(), be.ee_pose().orientation)
            yield from linear(be, up, speed=RETREAT_SPEED)
        return result

    def _transfer(self, ctx: Any, params: InsertParams, target: Pose):
        """Planned motion to ``TRANSFER_ABOVE`` over the pre-insert pose ``target``, then
        straight down g's axis to it; straight to ``target`` where the pose above has no
        collision-free IK (the arm's reach)."""
        mo, be = services_of(ctx), ctx.backend
        above = mo.ik(be, self.pre_insert_tcp(ctx, params, APPROACH_HEIGHT + TRANSFER_ABOVE))
        if not above.ok:
            return (yield from plan_and_execute(ctx, mo.ik(be, target).solutions))
        moved = yield from plan_and_execute(ctx, above.solutions)
        if moved.ok:
            # the pre-insert pose again, for the grasp as it is now (it can shift in transfer)
            yield from linear(be, self.pre_insert_tcp(ctx, params), speed=DESCENT_SPEED)
        return moved

    @staticmethod
    def _slipped(ctx: Any, params: InsertParams) -> SkillResult:
        """The robot notices the slip: the hand is empty, and the part must be found again."""
        ctx.world.state.held = None
        ctx.world.refresh([params.part])
        return SkillResult.failure(Reason.GRASP_SLIP, f"{params.part} slipped out of the hand "
                                   f"(fingers at {ctx.backend.gripper_width() * 1000:.1f} mm)")

    def _off_pre_insert(self, ctx: Any, params: InsertParams) -> bool:
        return any(v.reason == Reason.NOT_AT_PRE_INSERT
                   for v in self.insert.preconditions(ctx, params))

    @staticmethod
    def _near_axis(tcp: Pose, target: Pose) -> bool:
        d = tcp.p - target.p
        return bool(np.linalg.norm(d[:2]) < NEAR_AXIS and -0.08 < d[2] < 0.0)

    def postconditions(self, ctx: Any, params: InsertParams) -> list[Violation]:
        return self.insert.postconditions(ctx, params)
