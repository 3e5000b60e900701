"""PLACE(o, p_p): put the held part down at a pose and let go.

The TCP target is ``p_p @ tcp_from_part^-1`` with the in-hand transform measured when the part
was grasped (``MotionServices.tcp_from_held``). Sequence: planned MOVE to ``approach`` above the
target, straight-line descent under a force guard (it stops on contact, at most ``press`` below
the target), open, straight-line retreat (back along the approach axis, then up when the hand
was not pointing down). Preconditions: the gripper holds ``o``; the target is collision-free
(the held part ``clearance`` above it does not intersect anything) and reachable.
Postcondition: the part rests at ``p_p`` within ``tol_pos`` / ``tol_rot``.

Two contacts end PLACE as a failure with the part still in the hand (the arbiter can try
again; nothing is let go where it cannot stand): a load at the approach pose that was not there
before the planned move (the held part, off its booked grasp, struck something on the way), and
a descent stopped by its force guard more than ``EARLY_CONTACT`` above the place pose (the part
landed on something else: the FMB fixture's wall top, measured: a squarecircle let go there,
49 mm above the base plate, fell off the fixture). ``approach_offset`` moves the approach pose
sideways, so that the descent comes in at a slant: REORIENT comes down in front of the
fixture's wall and closes in on it only below its top edge.

Without a pose (``pose: None``, what a tree gives when it offers PLACE as a recovery) the part
is *put down*: :mod:`skills.put_down` picks a free, reachable resting spot in the grasp region,
standing the part upright when the hand can (a part picked up on its side is stood up, so that
it can be grasped again from above). The postcondition is then looser (``put_down_tol_*``: the
spot is not an assembly goal). A spot where the put-down failed (no IK on the descent, or one
of the two contacts above) is not chosen again for that part until one of its put-downs
succeeds: the state that chose it is often unchanged, and so would the spot be.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, SkillRun, Violation
from arch_bt.spawn import footprint
from skills.cartesian import ForceGuard, MoveOutcome
from skills.grasp import lost_grip
from skills.motion import hold_position, linear, missing_services, plan_and_execute, services_of, wait
from skills.put_down import PutDownConfig, candidates, choose_put_down


#: m beyond the part's own extent from the TCP: farther than this, a "held" part is not in the hand
NOT_IN_HAND_MARGIN = 0.03
#: m: a put-down spot this close (x-y) to one whose descent failed for the same part is not
#: chosen again
FAILED_SPOT_RADIUS = 0.03
RELEASE_TRIES = 3  # attempts to open the fingers, backing off between them
RELEASE_MIN_OPENING = 0.005  # m the fingers must open by to count as released
RELEASE_BACK_OFF = 0.002  # m along -approach between attempts
#: m: a descent stopped by its guard farther than this above the place pose met something else
EARLY_CONTACT = 0.015
#: N: a change of the wrist load between before the planned move and the approach pose beyond
#: this is a contact (the payload is the same, in world axes; the held squarecircle that struck
#: the FMB fixture on its way, 3041, pressed on it with 60 N)
APPROACH_CONTACT = 15.0
SETTLE_STEPS = 10  # control steps at the approach pose before the sensor is read and tared


log = logging.getLogger(__name__)


def _raised(pose: Pose, dz: float) -> Pose:
    return Pose(tuple((pose.p + [0, 0, dz]).tolist()), pose.orientation)


class Place:
    name: ClassVar[str] = "PLACE"

    @dataclass(frozen=True)
    class Params:
        part: str
        pose: Pose | None = None  # where the part should end (part frame, world); None: put down
        approach: float = 0.06  # m above the target for the planned move
        clearance: float = 0.003  # m: the target is checked this far above the support
        press: float = 0.01  # m: the descent may continue this far below the target
        approach_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, world: of the approach
        speed: float = 0.03  # m/s descent
        tol_pos: float = 0.005
        tol_rot_deg: float = 5.0
        put_down_tol_pos: float = 0.02  # a put-down part may settle this far from its spot
        put_down_tol_rot_deg: float = 15.0

    Params: ClassVar[type]
    put_down: ClassVar[PutDownConfig] = PutDownConfig()

    def __init__(self) -> None:
        self._memo: dict[tuple, tuple] = {}  # put-down search, per world state (see _put_down)
        self._spot: dict[str, Pose] = {}  # part -> where the last put-down of it aimed
        # part -> put-down spots (x, y) where the hand could not finish the descent: the next
        # put-down of that part goes elsewhere (the state is often the same, so would the spot)
        self._failed: dict[str, list[np.ndarray]] = {}

    def _targets(self, ctx, params):
        mo = services_of(ctx)
        if mo is None:
            return None, missing_services()
        if ctx.world.state.held != params.part:
            return None, [Violation(Reason.NOT_HOLDING,
                                    f"the gripper holds {ctx.world.state.held!r}, "
                                    f"not {params.part!r}")]
        if params.pose is not None and not isinstance(params.pose, Pose):
            return None, [Violation(Reason.PRECONDITION, "PLACE pose must be a Pose (or none: put down)")]
        mo.sync(ctx.world, ctx.backend)
        if params.pose is None:
            return self._put_down(ctx, mo, params)
        missing = [d for d in ctx.task.prerequisites(params.part) if d not in ctx.world.state.done]
        if missing and params.part in ctx.task.movable_parts and _is_goal(ctx, params):
            return None, [Violation(Reason.DEPENDENCIES, f"{params.part!r} needs {', '.join(missing)} first")]
        reached = self._reach(ctx, mo, params.pose, params)
        if isinstance(reached, Violation):
            return None, [reached]
        return (params.pose, *reached), []

    @staticmethod
    def approach_pose(tcp: Pose, params) -> Pose:
        """The TCP pose the planned move goes to: ``approach`` above the TCP target, moved by
        ``approach_offset``."""
        p = tcp.p + np.array([0.0, 0.0, params.approach]) + np.asarray(params.approach_offset, float)
        return Pose(tuple(p.tolist()), tcp.orientation)

    def _reach(self, ctx, mo, pose: Pose, params) -> "tuple[Pose, np.ndarray] | Violation":
        """(TCP target, arm configuration above it), or why the arm cannot put the part there."""
        tcp = pose @ mo.tcp_from_held.inverse()
        a = mo.ik(ctx.backend, self.approach_pose(tcp, params))
        if not a.ok:
            return Violation(a.reason, f"above the place pose: {a.message}")
        t = mo.ik(ctx.backend, _raised(tcp, params.clearance), seed=a.solutions[0])
        if not t.ok:
            return Violation(t.reason, f"place pose: {t.message}")
        return tcp, a.solutions[0]

    def _put_down(self, ctx, mo, params):
        """A free, reachable resting spot (see :mod:`skills.put_down`). Preconditions run at
        every decision while the part is held, so the search is remembered for the world state
        it was made in (part poses, in-hand transform and arm configuration, to 1 mm / 0.01)."""
        world, task, be = ctx.world, ctx.task, ctx.backend
        poses = {}
        for n in task.movable_parts:
            if n != params.part:
                try:
                    poses[n] = world.part_pose(n)
                except LookupError:  # a part perception has never seen is nowhere to avoid
                    continue
        others = list(poses)
        failed = self._failed.get(params.part, [])
        key = (params.part, _key(mo.tcp_from_held), tuple(_key(poses[n]) for n in others),
               tuple(np.round(be.joint_positions(), 2).tolist()), params.approach,
               params.clearance, len(failed))
        if key not in self._memo:
            obstacles = [footprint(_vertices(task, n), poses[n]) for n in others]
            obstacles += [footprint(_vertices(task, n), task.fixed_pose(n))
                          for n in task.fixed_parts]
            region = task.workcell.grasp_region
            reached: list[tuple] = []  # the accepted candidate's (TCP, arm above): the last one

            def reachable(pose: Pose) -> str:
                if any(np.linalg.norm(pose.p[:2] - f) < FAILED_SPOT_RADIUS for f in failed):
                    return "failed_before"
                r = self._reach(ctx, mo, pose, params)
                if isinstance(r, Violation):  # the colliding pair says what is in the way
                    pair = r.message.rsplit(": ", 1)[-1] if r.reason == Reason.COLLISION else ""
                    return f"{r.reason} ({pair})" if pair else r.reason
                reached.append(r)
                return ""

            grow = self.put_down.region_margin
            cands = candidates(_vertices(task, params.part), world.part_pose(params.part),
                               be.ee_pose(), mo.tcp_from_held, region.lo - grow, region.hi + grow,
                               obstacles, self.put_down)
            found, why = choose_put_down(cands, reachable, self.put_down)
            if found is None:
                self._memo[key] = (None, [Violation(Reason.NO_PUT_DOWN, f"put down {params.part}: {why}")])
            else:
                self._memo[key] = ((found.pose, *reached[-1]), [])
            if len(self._memo) > 16:
                self._memo.pop(next(iter(self._memo)))
        return self._memo[key]

    def preconditions(self, ctx, params) -> list[Violation]:
        if self._not_in_hand(ctx, params):
            return []  # opening the hand is always possible
        return self._targets(ctx, params)[1]

    @staticmethod
    def _open(be, width: float, force: float):
        """Open to ``width``; fingers held shut (a fingertip pinned against a fixture wall by
        the part) are freed by backing the hand off 2 mm along its approach and trying again.
        Returns whether they opened by at least ``RELEASE_MIN_OPENING``."""
        start = be.gripper_width()
        for k in range(RELEASE_TRIES):
            be.gripper_command(width, force)
            yield from wait(40)
            if be.gripper_width() >= start + RELEASE_MIN_OPENING:
                return True
            if k + 1 < RELEASE_TRIES:
                ee = be.ee_pose()
                back = Pose(tuple((ee.p - ee.rotation[:, 2] * RELEASE_BACK_OFF).tolist()),
                            ee.orientation)
                yield from linear(be, back, speed=0.01)
        return False

    @staticmethod
    def _not_in_hand(ctx, params) -> bool:
        """Booked as held, but the fingers have closed past the part (:func:`lost_grip`: what
        the robot senses; seed 2019 of the Stool fault suite tried to put a slipped foot down
        again and again, the hand empty, each descent stopped by the foot below it), or the world
        model has the part away from the fingers (it fell where the hand did not notice; a
        perceived held part follows the hand by kinematics, so only true poses tell this): the
        booking is wrong, and only opening the hand fixes it."""
        if lost_grip(ctx, params.part):
            return True
        if ctx.world.state.held != params.part or services_of(ctx) is None:
            return False
        lo, hi = ctx.task.geometry(params.part).bounds()
        reach = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi)))) + NOT_IN_HAND_MARGIN
        return float(np.linalg.norm(ctx.world.part_pose(params.part).p - ctx.backend.ee_pose().p)) > reach

    def execute(self, ctx, params) -> SkillRun:
        if self._not_in_hand(ctx, params):
            be, g = ctx.backend, ctx.task.workcell.gripper
            be.gripper_command(g.max_width, g.grasp_force)
            yield from wait(40)
            ctx.world.state.held = None
            ctx.world.refresh([params.part])
            ctx.motion.detach(ctx.world.part_pose(params.part))
            return SkillResult.failure(Reason.NOT_IN_HAND,
                                       f"{params.part} was booked as held but is "
                                       "not in the hand: opened it")
        targets, violations = self._targets(ctx, params)
        if violations:
            return SkillResult.from_violations(violations)
        pose, tcp, q_above = targets
        if params.pose is None:  # put down: the spot chosen now, checked loosely afterwards
            self._spot[params.part] = pose
        be, mo = ctx.backend, ctx.motion
        g = ctx.task.workcell.gripper
        try:
            before = be.wrench()[:3].copy()
            r = yield from plan_and_execute(ctx, (q_above,))
            if not r.ok:
                return r
            yield from wait(SETTLE_STEPS)
            load = float(np.linalg.norm(be.wrench()[:3] - before))
            if load > APPROACH_CONTACT:
                self._spot_failed(params)
                return (yield from self._abort(ctx, params, f"unexpected contact at the approach "
                                                            f"pose: {load:.0f} N"))
            be.tare_wrench()
            guard, m = ForceGuard(threshold=6.0), None
            if any(params.approach_offset):  # slant in to just above the target, then down
                m = yield from linear(be, _raised(tcp, params.clearance), speed=params.speed,
                                      guard=guard)
            if m is None or m.outcome is MoveOutcome.REACHED:
                m = yield from linear(be, _raised(tcp, -params.press), speed=params.speed,
                                      guard=guard)
            if m.outcome is MoveOutcome.NO_IK:
                self._spot_failed(params)
                return SkillResult.failure(Reason.NO_IK, "descent left the reachable space")
            high = float(be.ee_pose().p[2] - tcp.p[2])
            if m.outcome is MoveOutcome.FORCE_GUARD and high > EARLY_CONTACT:
                self._spot_failed(params)
                return (yield from self._abort(ctx, params, f"the descent met something "
                                                            f"{high * 1000:.0f} mm above the "
                                                            f"place pose ({m.peak_force:.0f} N)"))
            width = be.gripper_width()
            opened = yield from self._open(be, min(g.max_width, width + 0.02), g.grasp_force)
            if not opened:
                log.info("PLACE %s: the fingers stayed at %.1f mm after %d tries to open",
                         params.part, be.gripper_width() * 1000, RELEASE_TRIES)
            ctx.world.state.held = None
            ctx.world.refresh([params.part])
            mo.detach(ctx.world.part_pose(params.part))
            ee = be.ee_pose()
            back = Pose(tuple((ee.p - ee.rotation[:, 2] * params.approach).tolist()), ee.orientation)
            yield from linear(be, back, speed=0.08)
            if ee.rotation[2, 2] > -0.9:  # the hand was not pointing down: also clear upwards
                yield from linear(be, _raised(be.ee_pose(), params.approach), speed=0.08)
            yield from wait(20)
            post = self.postconditions(ctx, params)
            if post:
                return SkillResult.from_violations(post)
            self._failed.pop(params.part, None)
            return SkillResult.success(f"placed {params.part}", contact=m.outcome.value,
                                       target=pose)
        finally:
            hold_position(be)

    def _spot_failed(self, params) -> None:
        """A put-down's descent could not finish at its spot: remember the spot for this part
        (an explicit pose is the caller's to change)."""
        if params.pose is None and params.part in self._spot:
            self._failed.setdefault(params.part, []).append(self._spot[params.part].p[:2].copy())

    @staticmethod
    def _abort(ctx, params, why: str) -> SkillRun:
        """Back up to the approach height, the part still in the hand: COLLISION."""
        be = ctx.backend
        log.info("PLACE %s: %s; not letting go", params.part, why)
        yield from linear(be, _raised(be.ee_pose(), params.approach), speed=0.05)
        return SkillResult.failure(Reason.COLLISION, f"{why}; {params.part} still held")

    def postconditions(self, ctx, params) -> list[Violation]:
        target, tol_pos, tol_rot = params.pose, params.tol_pos, params.tol_rot_deg
        if target is None:
            target = self._spot.get(params.part)
            if target is None:
                return [Violation(Reason.PLACE_ERROR, f"{params.part!r} was never put down")]
            tol_pos, tol_rot = params.put_down_tol_pos, params.put_down_tol_rot_deg
        ctx.world.refresh([params.part])
        pose = ctx.world.part_pose(params.part)
        geom = ctx.task.geometry(params.part)
        dt = float(np.linalg.norm(pose.p - target.p))
        # modulo the part's symmetry: an estimate names a symmetric part's frame as it likes (a
        # star standing in the fixture came back 144 deg "off", a fifth turn twice)
        dr = geom.rotation_error(pose.rotation, target.rotation)
        if dt > tol_pos or dr > math.radians(tol_rot):
            return [Violation(Reason.PLACE_ERROR, f"part rests {dt * 1000:.1f} mm / {math.degrees(dr):.1f} deg "
                              "from the place pose")]
        if ctx.world.state.held == params.part:
            return [Violation(Reason.NOT_RELEASED, f"{params.part!r} is still held")]
        return []


def _key(pose: Pose) -> tuple:
    return tuple(np.round(pose.p, 3).tolist()) + tuple(np.round(pose.q, 2).tolist())


def _vertices(task, name: str) -> np.ndarray:
    return np.asarray(task.geometry(name).visual_mesh().vertices)


def _is_goal(ctx, params) -> bool:
    """The place pose is the part's assembly goal (then its prerequisites matter)."""
    try:
        dt, _ = params.pose.distance_to(ctx.task.goal_pose(params.part))
    except Exception:  # noqa: BLE001 - fixed parts have no goal
        return False
    return dt < 0.02


__all__ = ["Place"]
