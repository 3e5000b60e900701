"""REORIENT(o): stand an FMB peg (or any part the task spawns on its side) that lies on its side
up, through the re-orientation fixture.

Sequence (all by physics; the peg is only ever moved by the fingers and by gravity):

1. GRASP the lying peg (side grasp, see :mod:`skills.grasp`) with a grasp from which the arm can
   stand it in the fixture, unless it is already held. Held with a grasp that cannot (a plain
   GRASP chose it for reach alone: measured, the learned FMB arbiter's GRASP-then-REORIENT on
   lying pegs failed 11 of 180 trials at the fixture), it is first PLACEd down on a free spot
   (:mod:`skills.put_down`, standing if the arm can) and grasped again: from above if it now
   stands (done), else with such a grasp.
2. PLACE it upright, tip down, at the fixture's ``slot`` site (``fixture`` body, site ``slot`` of
   :func:`arch_bt.cad.fmb.fmb_fixture`): the target part pose stands the peg on the base plate
   ``wall_gap`` in front of the back wall, so that the wall catches it if it tips. The TCP then
   points sideways (the side grasp turned by 90 deg), which the planner and IK handle like any
   other pose. The planned move ends above the stand pose and away from the wall by how far
   the held part's pose may be off (the world model's ``held_pose_uncertainty``: zero with true
   poses), so that the descent slants in to the wall only below its top edge (measured: a
   squarecircle held 4 deg off its booked grasp, brought straight down 4 mm from the wall,
   caught its top edge). If PLACE stops on a contact with the part still in the hand, the
   part is put down and grasped again (a new grasp, a new in-hand pose) and the fixture is
   tried once more.
3. Regrasp it from above (GRASP, top-down).

Postcondition: the peg is held with its z axis within ``upright_tol_deg`` of vertical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from arch_bt.cad.registry import build_part
from arch_bt.geometry import Pose, matrix_to_quat
from arch_bt.reasons import Reason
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

    def stand_pose(self, ctx, params, tcp_from_part: Pose, turn: float = 0.0,
                   flip: bool = False) -> Pose:
        """Upright peg pose in the fixture: its lowest point ``drop`` above the base plate, its
        side ``wall_gap`` from the wall; part x along the wall (the fingers, TCP y, stay
        parallel to it), turned by ``turn`` about part z and, for a flip-symmetric peg,
        ``flip``-ped end for end: the same object in the same place under another name of its
        frame (a perceived symmetric peg's frame is only a label, see :meth:`stand_poses`)."""
        geom = ctx.task.geometry(params.part)
        F = fixture_pose(ctx) @ slot_site()
        R_fix = F.rotation
        x = R_fix[:, 1]
        z = np.array([0.0, 0.0, 1.0])
        y = np.cross(z, x)
        S = Pose.from_xyz_rpy((0.0, 0.0, 0.0), (0.0, 0.0, turn))
        if flip and geom.flip is not None:
            S = S @ geom.flip
        R = np.column_stack([x, y, z]) @ S.rotation
        V = np.concatenate(geom.collision) @ S.rotation.T  # vertices in the standing frame
        half = float(V[:, 1].max())  # part +y faces the wall: its nearest point to it
        wall_face_x = 0.007  # fixture frame: the wall's inner face (plate thickness)
        slot = F.p
        offset = (wall_face_x + params.wall_gap + half) - slot_site().p[0]
        centre = slot + R_fix[:, 0] * offset
        pos = np.array([centre[0], centre[1], slot[2] - float(V[:, 2].min()) + params.drop])
        return Pose(tuple(pos.tolist()), tuple(matrix_to_quat(R).tolist()))

    def stand_poses(self, ctx, params, tcp_from_part: Pose) -> list[Pose]:
        """The stand poses that put the same object in the fixture, nominal first: each turn
        of the peg's z symmetry (a quarter turn apart for a round one) and, when it is the same
        upside down, each of those flipped. Which of them the arm reaches depends on the grasp
        and on how the frame of the held part was named (by the camera, modulo symmetry)."""
        geom = ctx.task.geometry(params.part)
        order = geom.z_symmetry_order
        n = 4 if order == 0 else max(1, order)
        turns = [2.0 * math.pi * k / n for k in range(n)]
        flips = (False, True) if geom.flip_symmetric else (False,)
        return [self.stand_pose(ctx, params, tcp_from_part, t, f) for f in flips for t in turns]

    def place_params(self, ctx, params, stand: Pose | None) -> Place.Params:
        """PLACE's parameters for standing the part at ``stand``: the approach moved away from
        the wall by the held part's pose uncertainty (lateral, and its tilt over the part's
        reach from its frame)."""
        lat, ang = ctx.world.held_pose_uncertainty
        reach = float(np.max(np.linalg.norm(np.concatenate(ctx.task.geometry(params.part).collision),
                                            axis=1)))
        away = (fixture_pose(ctx) @ slot_site()).rotation[:, 0] * (lat + reach * math.sin(ang))
        return Place.Params(params.part, stand, approach=PLACE_APPROACH,
                            clearance=_place_clearance(params), tol_pos=0.02, tol_rot_deg=20.0,
                            approach_offset=tuple(float(v) for v in away))

    def _reachable_stand(self, ctx, params, tcp_from_part: Pose) -> tuple[Pose | None, str]:
        """The first stand pose whose approach and release poses the arm reaches holding the
        part with this grasp (the caller attaches the part in the collision world), or why
        none."""
        mo = ctx.motion
        why = "no stand pose"
        template = self.place_params(ctx, params, None)  # the same approach for every stand pose
        for stand in self.stand_poses(ctx, params, tcp_from_part):
            target = stand @ tcp_from_part.inverse()
            pp = replace(template, pose=stand)
            for up in (Place.approach_pose(target, pp),
                       Pose(tuple((target.p + [0.0, 0.0, pp.clearance]).tolist()), target.orientation)):
                ans = mo.ik(ctx.backend, up)
                if not ans.ok:
                    why = f"fixture pose {ans.reason}: {ans.message}"
                    break
            else:
                return stand, ""
        return None, why

    def preconditions(self, ctx, params) -> list[Violation]:
        if services_of(ctx) is None:
            return missing_services()
        spec = ctx.task.part(params.part)
        if spec.cad.kind != "fmb_peg" and "side" not in spec.orientations:
            # the fixture is sized for FMB-like pegs: the parametric ones, and parts a task lets
            # lie on their side (the task loader requires the fixture for those)
            return [Violation(Reason.PRECONDITION, f"REORIENT is for FMB pegs and parts the task "
                                              f"spawns on their side, not {spec.cad.kind} "
                                              f"{params.part!r}")]
        held = ctx.world.state.held
        if held not in (None, params.part):
            return [Violation(Reason.GRIPPER_NOT_EMPTY, f"the gripper holds {held!r}")]
        if FIXTURE not in ctx.motion.collision.body_names() and not any(
                ctx.task.part(n).pose_anchor == "fixture" for n in ctx.task.fixed_parts):
            return [Violation(Reason.PRECONDITION, "no re-orientation fixture in the workcell")]
        return []

    def execute(self, ctx, params) -> SkillRun:
        pre = self.preconditions(ctx, params)
        if pre:
            return SkillResult.from_violations(pre)
        mo = ctx.motion
        stand = None
        if ctx.world.state.held == params.part:
            stand, _ = self._reachable_stand(ctx, params, mo.tcp_from_held)
            if stand is None:
                # held with a grasp that cannot stand it in the fixture (a plain GRASP of the
                # lying part: its side grasp is chosen for reach, not for the fixture): put it
                # down and pick it up again, with a grasp that can, or from above if it now stands
                r = yield from self._put_down_and_regrasp(ctx, params)
                if r is not None:
                    return r
        else:
            r = yield from Grasp().execute(ctx, Grasp.Params(params.part),
                                           accept=lambda tcp: self._stands_from(ctx, params, tcp))
            if not r.ok:
                return r
        r = yield from self._into_fixture(ctx, params, stand)
        if not r.ok and r.reason == Reason.COLLISION and ctx.world.state.held == params.part:
            # stopped on a contact, still holding it: a new grasp gives a new in-hand pose
            r = yield from self._put_down_and_regrasp(ctx, params)
            if r is not None:
                return r
            r = yield from self._into_fixture(ctx, params, None)
        if not r.ok:
            return SkillResult.failure(r.reason, f"placing into the fixture: {r.message}", **dict(r.details))
        r = yield from Grasp().execute(ctx, Grasp.Params(params.part))
        if not r.ok:
            return SkillResult.failure(r.reason, f"regrasp from above: {r.message}", **dict(r.details))
        post = self.postconditions(ctx, params)
        if post:
            return SkillResult.from_violations(post)
        return SkillResult.success(f"{params.part} stood up and regrasped")

    def _into_fixture(self, ctx, params, stand: Pose | None) -> SkillRun:
        """PLACE the held part standing in the fixture (at ``stand``, or where this grasp
        reaches one)."""
        if stand is None:  # the grasp is new: where it stands the part
            stand, _ = self._reachable_stand(ctx, params, ctx.motion.tcp_from_held)
        if stand is None:  # none reachable: the nominal one, whose PLACE says why
            stand = self.stand_pose(ctx, params, ctx.motion.tcp_from_held)
        return (yield from Place().execute(ctx, self.place_params(ctx, params, stand)))

    def _stands_from(self, ctx, params, tcp: Pose) -> str:
        """"" if the arm can stand the part up in the fixture when grasped at ``tcp``, else why.
        (The side grasp at the site put the hand into the fixture's base for some pegs: 3 of
        180 FMB trials failed with the hand or a finger colliding with the fixture.)"""
        mo = ctx.motion
        part_pose = ctx.world.part_pose(params.part)
        tcp_from_part = tcp.inverse() @ part_pose
        mo.attach(params.part, tcp_from_part)
        try:
            return self._reachable_stand(ctx, params, tcp_from_part)[1]
        finally:
            mo.detach(part_pose)

    def _put_down_and_regrasp(self, ctx, params) -> SkillRun:
        """PLACE the held part down (a free spot, standing if the arm can: skills.put_down) and
        GRASP it again: from above if it stands (REORIENT is then done), else with a grasp
        that can stand it in the fixture. Returns None to go on to the fixture, else the
        result."""
        r = yield from Place().execute(ctx, Place.Params(params.part))
        if not r.ok:
            return SkillResult.failure(r.reason, f"putting it down to regrasp: {r.message}",
                                       **dict(r.details))
        if self._tilt_violation(ctx, params) is None:  # it stands: take it from above
            r = yield from Grasp().execute(ctx, Grasp.Params(params.part))
            if not r.ok:
                return SkillResult.failure(r.reason, f"regrasp from above: {r.message}",
                                           **dict(r.details))
            post = self.postconditions(ctx, params)
            return SkillResult.from_violations(post) if post else SkillResult.success(
                f"{params.part} stood up on the table and regrasped")
        r = yield from Grasp().execute(ctx, Grasp.Params(params.part),
                                       accept=lambda tcp: self._stands_from(ctx, params, tcp))
        if not r.ok:
            return SkillResult.failure(r.reason, f"regrasp for the fixture: {r.message}",
                                       **dict(r.details))
        return None

    def _tilt_violation(self, ctx, params) -> Violation | None:
        """Why the part (as the world model has it) is not upright, or None."""
        z = ctx.world.part_pose(params.part).rotation[2, 2]
        if ctx.task.geometry(params.part).flip_symmetric:
            z = abs(z)  # the same object upside down
        tilt = math.degrees(math.acos(float(np.clip(z, -1, 1))))
        if tilt > params.upright_tol_deg:
            return Violation(Reason.NOT_UPRIGHT, f"{params.part!r} is {tilt:.0f} deg from upright")
        return None

    def postconditions(self, ctx, params) -> list[Violation]:
        if ctx.world.state.held != params.part:
            return [Violation(Reason.GRASP_MISSED, f"{params.part!r} is not held after REORIENT")]
        tilt = self._tilt_violation(ctx, params)
        return [tilt] if tilt else []


__all__ = ["Reorient", "fixture_pose", "slot_site"]
