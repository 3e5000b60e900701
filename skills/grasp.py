"""GRASP(o, p_g): pick a part by friction with a parallel gripper.

**Grasp frame, chosen from the estimated part pose** (``world.part_pose(o)`` at the ``grasp``
site, :mod:`arch_bt.grasp` convention: TCP z out of the fingers, fingers close along TCP y):

* *upright* (part z within 30 deg of vertical): top-down; the fingers close along the site's
  x axis projected on the table plane; finger span = ``PartGeometry.grasp_width``.
* *lying on its side* (part z within 30 deg of horizontal; FMB pegs spawned ``side``): still
  approached from above (TCP z down), but the fingers close along the horizontal direction
  perpendicular to the part's axis, across the lying peg at the grasp site; the TCP goes to the
  site's centre (the peg axis). The finger span is measured from the collision vertices near the
  site along that direction. The part x/y axes therefore play no role for a side grasp.
* anything else (tilted part): precondition failure ``grasp_pose``.

A parallel gripper is symmetric, so the TCP yaw and yaw + pi are both tried (IK and collision).

Sequence: open, planned MOVE to the pre-grasp (``approach`` above, per part kind), straight-line
approach under a force guard, close with ``force``, lift straight up. Checks: the finger opening
is within ``width_tol`` of the expected span (else ``grasp_missed``) and the part rose with the
hand, staying put in the hand (else ``grasp_slip``). On success ``world.state.held = o`` and the
part is attached to the hand in the collision world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from arch_bt.geometry import Pose, matrix_to_quat
from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, SkillRun, Violation
from skills.cartesian import ForceGuard, MoveOutcome
from arch_bt.kinematics import CLEAR_OF_LIMITS
from skills.look import look_again
from skills.motion import hold_position, linear, missing_services, plan_and_execute, services_of, wait

#: m: fingers closer than this (or than half the part's grasp width) hold nothing
LOST_GRIP_WIDTH = 0.003


def lost_grip(ctx, part: str) -> bool:
    """``part`` is booked as held but the fingers have closed past it: it slipped out. The
    gripper's own width is the sensor a real robot has for this (a perceived held part follows
    the hand by kinematics, so its estimate cannot tell)."""
    if ctx.world.state.held != part:
        return False
    width = ctx.task.geometry(part).grasp_width or 0.0
    return ctx.backend.gripper_width() < max(LOST_GRIP_WIDTH, 0.5 * width)


#: pre-grasp height above the grasp pose, per CAD kind (m): clears the part's top and neighbours
APPROACH_BY_KIND = {
    "fmb_peg": 0.08, "beam_leg": 0.08, "stool_leg": 0.08, "beam_foot": 0.06, "stool_foot": 0.06,
}
DEFAULT_APPROACH = 0.08
#: Panda fingertips end 7.4 mm below the TCP (finger joint origin 58.4 mm + finger mesh 54 mm
#: - TCP 105 mm, from the URDF)
FINGERTIP_BELOW_TCP = 0.0074
#: finger opening beyond the expected span while approaching (m, total)
OPEN_MARGIN = 0.016
GRASP_PLANS_COMPARED = 4  # feasible candidates compared for their distance to joint limits
JOINT_MARGIN = CLEAR_OF_LIMITS  # rad from every joint limit at pre-grasp and grasp: a candidate that is clear
#: side grasps: offsets along the part's axis from its grasp site (m), tried in this order
#: (those that would put the finger pads off the part's end are skipped)
SIDE_SHIFTS = (0.0, 0.02, -0.02, 0.04, -0.04, 0.06, -0.06, 0.08, -0.08)
SIDE_PAD = 0.012  # m of finger pad either side of the grasp point that must be on the part
UPRIGHT_COS = math.cos(math.radians(30))
SIDE_COS = math.cos(math.radians(60))


@dataclass(frozen=True)
class GraspPlan:
    tcp: Pose  # grasp pose of the TCP
    pre: Pose  # pre-grasp pose
    q_pre: np.ndarray
    q_grasp: np.ndarray
    width: float  # expected finger span on the part (m)
    mode: str  # "top" | "side" | "tilted"


def _tcp_frame(position: np.ndarray, closing: np.ndarray,
               approach: np.ndarray | None = None) -> Pose:
    """TCP pointing down (z = -world z, or ``approach``, which must be orthogonal to the
    closing direction), fingers closing along the horizontal ``closing``."""
    y = np.array([closing[0], closing[1], 0.0])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, -1.0]) if approach is None else approach / np.linalg.norm(approach)
    x = np.cross(y, z)
    R = np.column_stack([x, y, z])
    return Pose(tuple(position.tolist()), tuple(matrix_to_quat(R).tolist()))


def _span_at(geom, z: float, closing_part: np.ndarray, pad: float = SIDE_PAD) -> float | None:
    """Span (m) of the part along ``closing_part`` (part frame) at height ``z`` of its own axis;
    None where the finger pads (``pad`` either side of ``z``) would not be on the part."""
    pieces = [pc for pc in geom.collision if pc[:, 2].min() <= z <= pc[:, 2].max()]
    if not pieces:
        return None
    allz = np.concatenate(geom.collision)[:, 2]
    if z - pad < allz.min() or z + pad > allz.max():
        return None
    return float(np.ptp(np.concatenate(pieces) @ closing_part))  # prisms along z


def grasp_candidates(ctx, part: str, site: str = "grasp") -> tuple[list[tuple[Pose, float, str, float]], str]:
    """(TCP pose, finger span, mode, shift along the part's axis) candidates for the part's
    estimated pose, or ([], why)."""
    geom = ctx.task.geometry(part)
    if site not in geom.sites:
        return [], f"part {part!r} has no site {site!r}; sites: {', '.join(geom.sites)}"
    P = ctx.world.part_pose(part)
    S = P @ geom.sites[site]
    Rs = S.rotation
    zc = abs(Rs[2, 2])
    if zc >= UPRIGHT_COS:
        closing, width, mode = Rs[:, 0], geom.grasp_width, "top"
        if np.linalg.norm(closing[:2]) < 1e-6:
            closing = Rs[:, 1]
    else:
        # Lying (within 30 deg of level): the fingers come straight down across the axis.
        # Tilted (leaning on a neighbour, 30-60 deg from upright): they come square to the axis,
        # the approach tilted with it, so that both pads sit on the part.
        axis = Rs[:, 2]
        closing = np.cross([0.0, 0.0, 1.0], axis)
        closing /= np.linalg.norm(closing)
        approach = None
        if zc > SIDE_COS:
            down = np.array([0.0, 0.0, -1.0])
            approach = down - axis * float(down @ axis)
        site_z = geom.sites[site].p[2]
        c_part = P.rotation.T @ closing
        out = []
        # At the site first; then further along the part's axis, for a part that lies where
        # the site itself cannot be reached (a leg that fell against another part).
        for dz in SIDE_SHIFTS:
            width = _span_at(geom, site_z + dz, c_part, pad=SIDE_PAD if dz else 0.0)
            if width is None:
                continue
            position = S.p + axis * dz
            position[2] = max(position[2], FINGERTIP_BELOW_TCP + 0.006)  # fingertips off the table
            for sign in (1.0, -1.0):
                out.append((_tcp_frame(position, sign * closing, approach), width,
                            "side" if approach is None else "tilted", dz))
        if not out:
            return [], f"no collision piece of {part!r} spans its {site!r} site"
        return out, ""
    if width is None:
        return [], f"part {part!r} is not graspable (no grasp width)"
    # closing directions: the part's z symmetry (upright only) and the gripper's own pi symmetry
    order = geom.z_symmetry_order
    n_axes = 8 if order == 0 else max(1, order)
    step = (2 * math.pi / n_axes) if order != 0 else math.pi / 8
    if order in (2,):
        n_axes = 1  # pi symmetry of the part = the gripper's own
    position = S.p.copy()
    out = []
    for k in range(n_axes):
        a = k * step
        c = np.array([math.cos(a) * closing[0] - math.sin(a) * closing[1],
                      math.sin(a) * closing[0] + math.cos(a) * closing[1], 0.0])
        for sign in (1.0, -1.0):
            out.append((_tcp_frame(position, sign * c), float(width), mode, 0.0))
    return out, ""


class Grasp:
    name: ClassVar[str] = "GRASP"

    @dataclass(frozen=True)
    class Params:
        part: str
        site: str = "grasp"
        force: float | None = None  # N; None = the workcell's grasp_force
        approach: float | None = None  # m above the grasp pose; None = per part kind
        lift: float = 0.08  # m
        approach_speed: float = 0.05  # m/s
        width_tol: float = 0.006  # m: |measured - expected span| allowed after closing
        slip_tol: float = 0.005  # m: the part may move this much in the hand while lifting

    Params: ClassVar[type]

    # ------------------------------------------------------------------ planning the grasp
    def _plan(self, ctx, params, accept=None) -> tuple[GraspPlan | None, list[Violation]]:
        """The grasp to execute. ``accept(tcp) -> str``, when given, is what the caller will do
        next with the part in the hand: a reachable grasp it refuses (the reason) is skipped."""
        mo = services_of(ctx)
        if mo is None:
            return None, missing_services()
        task = ctx.task
        if params.part not in task.movable_parts:
            return None, [Violation(Reason.PRECONDITION, f"{params.part!r} is not a movable part of {task.name!r}")]
        held = ctx.world.state.held
        if held is not None:
            return None, [Violation(Reason.GRIPPER_NOT_EMPTY,
                                    f"the gripper already holds {held!r}")]
        missing = [d for d in task.prerequisites(params.part) if d not in ctx.world.state.done]
        if missing:
            return None, [Violation(Reason.DEPENDENCIES, f"{params.part!r} needs {', '.join(missing)} first")]
        if params.part in ctx.world.state.done:
            return None, [Violation(Reason.PRECONDITION, f"{params.part!r} is already assembled")]
        mo.sync(ctx.world, ctx.backend)
        cands, why = grasp_candidates(ctx, params.part, params.site)
        if not cands:
            return None, [Violation(Reason.GRASP_POSE, why)]
        kind = task.part(params.part).cad.kind
        approach = params.approach if params.approach is not None else APPROACH_BY_KIND.get(kind, DEFAULT_APPROACH)
        fingers = [(f, params.part) for f in mo.collision.finger_links]
        last = [Violation(Reason.NO_IK, "no grasp candidate")]
        plans: list[tuple[GraspPlan, float]] = []
        for tcp, width, mode, shift in cands:
            if plans and shift != plans[-1][1]:
                break  # a grasp at the site itself, if any is feasible, beats a shifted one
            if width > ctx.task.workcell.gripper.max_width - 0.01:
                last = [Violation(Reason.GRASP_POSE,
                                  f"span {width * 1000:.0f} mm exceeds the gripper")]
                continue
            pre_z = max(tcp.p[2] + approach, self._clear_height(ctx, params.part, tcp.p) + 0.03)
            pre = Pose((float(tcp.p[0]), float(tcp.p[1]), float(pre_z)), tcp.orientation)
            a = mo.ik(ctx.backend, pre)
            if not a.ok:
                last = [Violation(a.reason, f"pre-grasp: {a.message}")]
                continue
            g = mo.ik(ctx.backend, tcp, seed=a.solutions[0], width=self._open_width(ctx, width),
                      allow=tuple(fingers))
            if not g.ok:
                last = [Violation(g.reason, f"grasp pose: {g.message}")]
                continue
            if accept is not None:
                refused = accept(tcp)
                if refused:
                    last = [Violation(Reason.GRASP_POSE, f"refused by the next step: {refused}")]
                    continue
            plan = GraspPlan(tcp, pre, a.solutions[0], g.solutions[0], width, mode)
            if self._limit_margin(mo, plan) >= JOINT_MARGIN:
                return plan, []
            plans.append((plan, shift))
            if len(plans) >= GRASP_PLANS_COMPARED:
                break
        if not plans:
            return None, last
        # The straight descent from pre-grasp to grasp is servoed: a plan that starts near a
        # joint limit (the wrist's, usually) can run into it on the way down. The first
        # candidate clear of every limit is taken (the candidate order is the part's own
        # frame, which later primitives were tuned with); if none of the first few is, the
        # one farthest from the limits.
        return max((pl for pl, _ in plans), key=lambda pl: self._limit_margin(mo, pl)), []

    @staticmethod
    def _limit_margin(mo, plan: GraspPlan) -> float:
        return float(min(np.min(mo.robot.limit_margin(q)) for q in (plan.q_pre, plan.q_grasp)))

    @staticmethod
    def _open_width(ctx, width: float) -> float:
        return min(ctx.task.workcell.gripper.max_width, width + OPEN_MARGIN)

    @staticmethod
    def _clear_height(ctx, part: str, xy: np.ndarray, radius: float = 0.12) -> float:
        """TCP height at which the fingertips clear every other movable part near ``xy``."""
        top = 0.0
        for other in ctx.task.movable_parts:
            if other == part or other == ctx.world.state.held:
                continue
            P = ctx.world.part_pose(other)
            if np.linalg.norm(P.p[:2] - xy[:2]) > radius:
                continue
            V = P.transform_points(np.concatenate(ctx.task.geometry(other).collision))
            top = max(top, float(V[:, 2].max()))
        return top + FINGERTIP_BELOW_TCP

    def preconditions(self, ctx, params) -> list[Violation]:
        return self._plan(ctx, params)[1]

    # ------------------------------------------------------------------ execution
    def execute(self, ctx, params, accept=None) -> SkillRun:
        """``accept``: see :meth:`_plan` (REORIENT passes whether the fixture pose is reachable
        from the grasp)."""
        # a pose the arm hid, or only where the hand left the part: look again first
        looked = yield from look_again(ctx, [params.part])
        source = ctx.world.pose_source(params.part)
        plan, violations = self._plan(ctx, params, accept)
        if violations:
            return SkillResult.from_violations(violations)
        be, mo = ctx.backend, ctx.motion
        g = ctx.task.workcell.gripper
        force = g.grasp_force if params.force is None else params.force
        try:
            be.gripper_command(self._open_width(ctx, plan.width), force)
            r = yield from plan_and_execute(ctx, (plan.q_pre,))
            if not r.ok:
                return r
            yield from wait(10)
            be.tare_wrench()
            m = yield from linear(be, plan.tcp, speed=params.approach_speed,
                                  guard=ForceGuard(threshold=10.0))
            if m.outcome is MoveOutcome.FORCE_GUARD:
                return SkillResult.failure(Reason.COLLISION, f"unexpected contact on approach ({m.peak_force:.1f} N)")
            if m.outcome is not MoveOutcome.REACHED:
                return SkillResult.failure(Reason.NO_IK if m.outcome is MoveOutcome.NO_IK else Reason.TRACKING_ERROR,
                                           f"approach ended {m.outcome.value}")
            be.gripper_command(0.0, force)
            prev = be.gripper_width()
            for k in range(80):  # close until the fingers stop (at most 0.64 s)
                yield
                w = be.gripper_width()
                if k > 15 and abs(w - prev) < 2e-5:
                    break
                prev = w
            width = be.gripper_width()
            if abs(width - plan.width) > params.width_tol:
                be.gripper_command(self._open_width(ctx, plan.width), force)
                yield from wait(20)
                return SkillResult.failure(Reason.GRASP_MISSED, f"fingers closed to {width * 1000:.1f} mm, "
                                           f"expected {plan.width * 1000:.1f} mm", width=width)
            # The grasp is booked from the pose the approach was planned on (a frame taken
            # now, with the fingers around the part, is biased: a leg estimated 10 mm low,
            # not flagged poor); the force-guarded approach did not move the part, and the
            # fingers centre it along their closing axis, where the plan already put it.
            tcp0 = be.ee_pose()
            in_hand0 = tcp0.inverse() @ ctx.world.part_pose(params.part)
            z0 = ctx.world.part_pose(params.part).p[2]
            up = Pose(tuple((tcp0.p + [0, 0, params.lift]).tolist()), tcp0.orientation)
            m = yield from linear(be, up, speed=0.1)
            yield from wait(10)
            ctx.world.refresh([params.part])
            tcp1 = be.ee_pose()
            if ctx.world.seen(params.part) and ctx.world.source == "ground_truth":
                pose1 = ctx.world.part_pose(params.part)
                rose = pose1.p[2] - z0
                drift = (tcp1.inverse() @ pose1).distance_to(in_hand0)[0]
                if rose < (tcp1.p[2] - tcp0.p[2]) - params.slip_tol or drift > params.slip_tol:
                    yield from self._let_go(ctx, tcp0, params)
                    return SkillResult.failure(Reason.GRASP_SLIP, f"part rose {rose * 1000:.1f} mm with the hand "
                                               f"({(tcp1.p[2] - tcp0.p[2]) * 1000:.1f} mm), moved "
                                               f"{drift * 1000:.1f} mm in the hand", rose=rose, drift=drift)
                tcp_from_part = tcp1.inverse() @ pose1
            else:
                # Perceived poses of a part in the hand are poor (the fingers hide it; measured
                # 5-12 mm off for Beam legs, unflagged) or missing: the fingers are the sensor,
                # vision only says whether the part stayed behind, and the grasp is the one
                # seen before the hand covered the part.
                width = be.gripper_width()
                stayed = ctx.world.seen(params.part) and \
                    ctx.world.part_pose(params.part).p[2] - z0 < 0.5 * (tcp1.p[2] - tcp0.p[2])
                if stayed or abs(width - plan.width) > params.width_tol:
                    yield from self._let_go(ctx, tcp0, params)
                    return SkillResult.failure(Reason.GRASP_SLIP, f"{params.part} seen where it was, or the "
                                               f"fingers at {width * 1000:.1f} mm (span "
                                               f"{plan.width * 1000:.1f} mm)", width=width)
                tcp_from_part = in_hand0
            ctx.world.grasped(params.part, tcp_from_part)
            mo.attach(params.part, tcp_from_part)
            post = self.postconditions(ctx, params)
            if post:
                return SkillResult.from_violations(post)
            return SkillResult.success(f"{plan.mode} grasp of {params.part}", width=be.gripper_width(),
                                       mode=plan.mode, looked=bool(looked),
                                       pose_source=source)
        finally:
            hold_position(be)

    @staticmethod
    def _let_go(ctx, tcp0: Pose, params):
        """A grasp judged failed after the lift: whatever the fingers may still hold goes back
        down where it was picked, the hand opens and rises, and the part is looked at again
        before the next grasp (nothing is dropped from the lift height)."""
        be, g = ctx.backend, ctx.task.workcell.gripper
        yield from linear(be, Pose(tuple((tcp0.p + [0.0, 0.0, 0.003]).tolist()), tcp0.orientation),
                          speed=0.05, guard=ForceGuard(threshold=10.0))
        be.gripper_command(g.max_width, g.grasp_force)
        yield from wait(40)
        yield from linear(be, Pose(tuple((tcp0.p + [0.0, 0.0, params.lift]).tolist()),
                                   tcp0.orientation), speed=0.1)
        ctx.world.invalidate([params.part])

    def postconditions(self, ctx, params) -> list[Violation]:
        """The part is between the fingers (opening ~ its span) and held above where it was."""
        if ctx.world.state.held != params.part:
            return [Violation(Reason.GRASP_MISSED, f"{params.part!r} is not held")]
        mo = services_of(ctx)
        if mo is None:
            return missing_services()
        be = ctx.backend
        in_hand = be.ee_pose().inverse() @ ctx.world.part_pose(params.part)
        if mo.tcp_from_held is not None and in_hand.distance_to(mo.tcp_from_held)[0] > params.slip_tol:
            return [Violation(Reason.GRASP_SLIP, "the part moved in the hand")]
        if be.gripper_width() < 0.002:
            return [Violation(Reason.GRASP_MISSED, "the fingers are closed on nothing")]
        return []
