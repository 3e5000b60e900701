"""REORIENT(o): stand an FMB peg that lies on its side up, through the re-orientation fixture.

Sequence (all by physics; the peg is only ever moved by the fingers and by gravity):

1. GRASP the lying peg (side grasp, see :mod:`skills.grasp`), unless it is already held.
2. PLACE it upright, tip down, at the fixture's ``slot`` site (``fixture`` body, site ``slot`` of
   :func:`arch_bt.cad.fmb.fmb_fixture`): the target part pose stands the peg on the base plate
   ``wall_gap`` in front of the back wall, so that the wall catches it if it tips. The TCP then
   points sideways (the side grasp turned by 90 deg), which the planner and IK handle like any
   other pose.
3. Regrasp it from above (GRASP, top-down).

Postcondition: the peg is held with its z axis within ``upright_tol_deg`` of vertical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from arch_bt.cad.registry import build_part
from arch_bt.geometry import Pose, matrix_to_quat
from arch_bt.skill import SkillResult, SkillRun, Violation
from skills.grasp import Grasp
from skills.motion import FIXTURE, missing_services, services_of
from skills.place import Place


PLACE_APPROACH = 0.05  # m above the fixture pose that the planned move goes to


def _place_clearance(params) -> float:
    """How far above the fixture pose PLACE checks the held peg (its release height, plus 4 mm)."""
    return params.drop + 0.004


def fixture_pose(ctx) -> Pose:
    for n in ctx.task.fixed_parts:
        if ctx.task.part(n).pose_anchor == "fixture":
            return ctx.task.fixed_pose(n)
    return ctx.task.workcell.fixture


def slot_site() -> Pose:
    return build_part("fmb_fixture", {}, None).sites["slot"]


class Reorient:
    name: ClassVar[str] = "REORIENT"

    @dataclass(frozen=True)
    class Params:
        part: str
        wall_gap: float = 0.004  # m between the peg and the back wall's inner face
        drop: float = 0.002  # m above the base plate the peg is released
        upright_tol_deg: float = 10.0

    Params: ClassVar[type]

    def stand_pose(self, ctx, params, tcp_from_part: Pose) -> Pose:
        """Upright peg pose in the fixture: tip on the base plate, its side ``wall_gap`` from the
        wall; yaw such that the fingers (TCP y) stay parallel to the wall."""
        geom = ctx.task.geometry(params.part)
        F = fixture_pose(ctx) @ slot_site()
        lo, hi = geom.bounds()
        # the held peg's axis is TCP-horizontal; standing it up turns the TCP to horizontal too
        R_fix = F.rotation
        # part z up; part x along the fixture's y (parallel to the wall)
        x = R_fix[:, 1]
        z = np.array([0.0, 0.0, 1.0])
        y = np.cross(z, x)
        R = np.column_stack([x, y, z])
        half = float(max(abs(lo[1]), abs(hi[1])))  # part y extent faces the wall
        wall_face_x = 0.007  # fixture frame: the wall's inner face (plate thickness)
        slot = F.p
        offset = (wall_face_x + params.wall_gap + half) - slot_site().p[0]
        centre = slot + R_fix[:, 0] * offset
        tip_z = geom.sites["tip"].p[2]
        pos = np.array([centre[0], centre[1], slot[2] - tip_z + params.drop])
        return Pose(tuple(pos.tolist()), tuple(matrix_to_quat(R).tolist()))

    def preconditions(self, ctx, params) -> list[Violation]:
        if services_of(ctx) is None:
            return missing_services()
        if ctx.task.part(params.part).cad.kind != "fmb_peg":
            return [Violation("precondition", f"REORIENT is for FMB pegs, not {ctx.task.part(params.part).cad.kind}")]
        held = ctx.world.state.held
        if held not in (None, params.part):
            return [Violation("gripper_not_empty", f"the gripper holds {held!r}")]
        if FIXTURE not in ctx.motion.collision.body_names() and not any(
                ctx.task.part(n).pose_anchor == "fixture" for n in ctx.task.fixed_parts):
            return [Violation("precondition", "no re-orientation fixture in the workcell")]
        return []

    def execute(self, ctx, params) -> SkillRun:
        pre = self.preconditions(ctx, params)
        if pre:
            return SkillResult.from_violations(pre)
        if ctx.world.state.held != params.part:
            r = yield from Grasp().execute(ctx, Grasp.Params(params.part),
                                           accept=lambda tcp: self._stands_from(ctx, params, tcp))
            if not r.ok:
                return r
        mo = ctx.motion
        stand = self.stand_pose(ctx, params, mo.tcp_from_held)
        # the held peg's axis must point down: choose the in-hand flip that makes part z up
        r = yield from Place().execute(ctx, Place.Params(params.part, stand, approach=PLACE_APPROACH,
                                                         clearance=_place_clearance(params),
                                                         tol_pos=0.02, tol_rot_deg=20.0))
        if not r.ok:
            return SkillResult.failure(r.reason, f"placing into the fixture: {r.message}", **dict(r.details))
        r = yield from Grasp().execute(ctx, Grasp.Params(params.part))
        if not r.ok:
            return SkillResult.failure(r.reason, f"regrasp from above: {r.message}", **dict(r.details))
        post = self.postconditions(ctx, params)
        if post:
            return SkillResult.from_violations(post)
        return SkillResult.success(f"{params.part} stood up and regrasped")

    def _stands_from(self, ctx, params, tcp: Pose) -> str:
        """"" if the arm can stand the part up in the fixture when grasped at ``tcp``, else why.
        (The side grasp at the site put the hand into the fixture's base for some pegs: 3 of
        180 FMB trials failed with the hand or a finger colliding with the fixture.)"""
        mo = ctx.motion
        part_pose = ctx.world.part_pose(params.part)
        tcp_from_part = tcp.inverse() @ part_pose
        target = self.stand_pose(ctx, params, tcp_from_part) @ tcp_from_part.inverse()
        mo.attach(params.part, tcp_from_part)
        try:
            for dz in (PLACE_APPROACH, _place_clearance(params)):
                up = Pose(tuple((target.p + [0.0, 0.0, dz]).tolist()), target.orientation)
                ans = mo.ik(ctx.backend, up)
                if not ans.ok:
                    return f"fixture pose {ans.reason}: {ans.message}"
            return ""
        finally:
            mo.detach(part_pose)

    def postconditions(self, ctx, params) -> list[Violation]:
        if ctx.world.state.held != params.part:
            return [Violation("grasp_missed", f"{params.part!r} is not held after REORIENT")]
        z = ctx.world.part_pose(params.part).rotation[2, 2]
        tilt = math.degrees(math.acos(float(np.clip(z, -1, 1))))
        if tilt > params.upright_tol_deg:
            return [Violation("not_upright", f"{params.part!r} is {tilt:.0f} deg from upright")]
        return []


__all__ = ["Reorient", "fixture_pose", "slot_site"]
