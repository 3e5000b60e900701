"""INSERT(o, g): push the held part ``o`` home at the estimated goal ``g`` (arch_bt/skill.py).

The strategy is a small object with ``act(obs) -> action`` and a ``residual`` flag: the learned
:class:`~skills.insert.policy.InsertPolicy` (loaded once, CPU, deterministic) or the scripted
:class:`~skills.insert.scripted.ScriptedInsert` baseline. Both see the observation of
:mod:`skills.insert.observation` and drive :class:`~skills.insert.controller.TwistController`,
exactly as in training.

Outcome per control step, checked in this order: a sustained force above ``jam_force``
-> failure ``jam``; no IK -> ``no_ik``; the fingers closing on nothing -> ``slip``; depth,
lateral offset and alignment within the part's task tolerances -> success; ``timeout_s``
elapsed -> ``timeout``.

Who releases: INSERT does. After a success it marks ``o`` done, opens the gripper and retreats
``retreat`` m straight up (as the paper's primitive ends with an empty hand); ``held`` is
cleared once the fingers are open. Fingers that do not open (they stay closed on the part) end
the primitive with ``not_released``, the part not done and still held, and no retreat. With ``release=False`` it stops holding the part in place
and ``held`` stays ``o``, for callers that want to inspect the joint first.

Precondition on the start: the tip must be at a pre-insert pose above g (within
``start_lateral`` of g's axis and at most ``start_height`` above the opening); the MOVE primitive
gets it there (:func:`pre_insert_tcp` gives that pose).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from arch_bt.cad.registry import CAD_KINDS
from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import SkillContext, SkillResult, SkillRun, Violation
from arch_bt.tasks.joints import (InsertionError, joint_axis_in_part, joint_clearance, joint_error,
                                  joint_goal, nearest_symmetric_goal)
from arch_bt.tasks.spec import Tolerances
from skills.insert.controller import ControllerConfig, compose_action, make_base
from skills.insert.observation import InsertFrames
from skills.insert.stepper import InsertionStepper, StepLimits

log = logging.getLogger(__name__)

#: m: the fingers count as open within this of the commanded opening
RELEASE_SLACK = 0.01
#: (m/s) the hand's retreat after a release
RETREAT_SPEED = 0.1
#: (m, m/s) how far and how fast the hand rises to free fingers that did not open (_release)
FREE_RISE = 0.004
FREE_SPEED = 0.005
#: m beyond the joint's clearance: a seated part this far from its goal was put there by the
#: joint's walls, not by the goal (the grasp's own error is about 0.5 mm median, 1.2 mm p90)
SEAT_DISAGREEMENT = 0.002
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "checkpoints" / "insert" / "insert_hexagon.zip"


@dataclass(frozen=True)
class InsertParams:
    part: str
    goal: Pose | None = None  # estimated goal pose of the part; None: from the world model
    timeout_s: float = 10.0
    jam_force: float = 35.0  # N, force norm sustained for jam_steps control steps
    jam_steps: int = 5
    release: bool = True
    retreat: float = 0.05  # m straight up after releasing
    start_lateral: float = 0.005  # m
    start_height: float = 0.030  # m

    def __post_init__(self) -> None:
        if not isinstance(self.part, str) or not self.part:
            raise ValueError(f"INSERT: part must be a part name, got {self.part!r}")
        if self.timeout_s <= 0 or self.jam_force <= 0 or self.jam_steps < 1:
            raise ValueError("INSERT: timeout_s > 0, jam_force > 0 and jam_steps >= 1 are required, got "
                             f"{self.timeout_s}, {self.jam_force}, {self.jam_steps}")


def success_tolerances(tol: Tolerances, world: Any) -> Tolerances:
    """When INSERT calls a part home: the task's tolerances, the lateral and angular ones
    widened by how far the world model's pose of the held part may be off.

    Depth is measured along the goal axis, which an in-hand error of a few millimetres and
    degrees barely changes; a lateral or tilt error of the estimate, though, cannot be told from
    a real one. A part at depth in its socket is held there laterally by the socket's walls
    (its clearance), so the widened check still says "in", and only then; with ground truth the
    uncertainty is zero and the check is the task's own. (A suite scores the result against
    ground truth, see arch_bt/suite/episode.py.)"""
    lat, ang = getattr(world, "held_pose_uncertainty", (0.0, 0.0))
    if lat <= 0.0 and ang <= 0.0:
        return tol
    return replace(tol, lateral=tol.lateral + lat, angle_deg=tol.angle_deg + math.degrees(ang))


def estimated_goal(ctx: SkillContext, part: str) -> Pose:
    """The goal of ``part`` carried by the world model's estimate of its receptacle."""
    return joint_goal(ctx.task, ctx.world, part)


def pre_insert_tcp(task, part: str, goal: Pose, height: float = 0.008) -> Pose:
    """TCP pose that holds ``part`` (nominal grasp) with its tip ``height`` above g's opening."""
    geom = task.geometry(part)
    frames = InsertFrames.for_part(goal, geom, task.part(part).goal.depth)
    return frames.tcp_for_part_pose(goal @ Pose((0.0, 0.0, frames.depth + height)))


def _load_policy(source):
    """A strategy object as given (it has ``act``), or the policy checkpoint at a path."""
    if hasattr(source, "act"):
        return source
    from skills.insert.policy import InsertPolicy  # torch only when a policy is used

    return InsertPolicy.load(source)


class InsertSkill:
    """The INSERT primitive. ``strategy``: an object with ``act``, ``residual`` and optionally
    ``reset``; default: the shipped learned policy (loaded here, once)."""

    name: ClassVar[str] = "INSERT"
    Params: ClassVar[type] = InsertParams

    def __init__(self, strategy=None, checkpoint: str | Path = DEFAULT_CHECKPOINT,
                 controller: ControllerConfig | None = None, action_repeat: int = 2,
                 by_cad_kind: Mapping[str, str | Path] | None = None):
        """``by_cad_kind``: a policy per joint kind, keyed by the held part's CAD kind
        (``beam_foot``: a socket pushed over a leg's top); any other part uses ``strategy`` /
        ``checkpoint``. Each checkpoint is loaded here, once."""
        self.strategy = _load_policy(checkpoint if strategy is None else strategy)
        self._controller_override = controller
        self.controller_config = self._controller_for(self.strategy)
        unknown = sorted(set(by_cad_kind or {}) - set(CAD_KINDS))
        if unknown:
            raise ValueError(f"INSERT by_cad_kind: unknown CAD kind(s) {', '.join(unknown)}; "
                             f"known: {', '.join(sorted(CAD_KINDS))}")
        self.by_cad_kind = {str(k): _load_policy(v) for k, v in (by_cad_kind or {}).items()}
        self.action_repeat = action_repeat

    def _controller_for(self, strategy) -> ControllerConfig:
        # a trained policy runs with the controller it was trained with (its speed limits scale
        # every action) unless the caller overrides it
        recorded = getattr(strategy, "controller_config", None)
        return self._controller_override or (recorded() if callable(recorded) else ControllerConfig())

    def strategy_for(self, task, part: str):
        """The strategy that inserts ``part``: its CAD kind's policy, else the default."""
        return self.by_cad_kind.get(task.part(part).cad.kind, self.strategy)

    # ------------------------------------------------------------------ conditions
    def preconditions(self, ctx: SkillContext, params: InsertParams) -> list[Violation]:
        task, state = ctx.task, ctx.world.state
        out: list[Violation] = []
        if params.part not in task.parts or task.part(params.part).fixed:
            return [Violation(Reason.UNKNOWN_PART, f"{params.part!r} is not a movable part of {task.name!r}")]
        if state.held != params.part:
            out.append(Violation(Reason.NOT_HOLDING, f"INSERT {params.part}: the gripper holds {state.held!r}"))
        missing = [p for p in task.prerequisites(params.part) if p not in state.done]
        if missing:
            out.append(Violation(Reason.PREREQUISITES, f"INSERT {params.part}: not yet assembled: {', '.join(missing)}"))
        if params.part in state.done:
            out.append(Violation(Reason.ALREADY_DONE, f"{params.part} is already inserted"))
        if not out:
            frames = self._frames(ctx, params)
            rel = frames.goal_tip.inverse() @ frames.estimated_tip(ctx.backend.ee_pose())
            h = rel.p[2] - frames.depth
            if np.linalg.norm(rel.p[:2]) > params.start_lateral or not -0.002 < h < params.start_height:
                out.append(Violation(Reason.NOT_AT_PRE_INSERT,
                                     f"INSERT {params.part}: tip {np.linalg.norm(rel.p[:2]) * 1e3:.1f} mm off "
                                     f"g's axis and {h * 1e3:.1f} mm above the opening; expected within "
                                     f"{params.start_lateral * 1e3:.0f} mm and (-2, {params.start_height * 1e3:.0f}) mm"))
        return out

    def postconditions(self, ctx: SkillContext, params: InsertParams) -> list[Violation]:
        err = self._believed_error(ctx, params.part)
        tol = success_tolerances(ctx.task.part(params.part).tolerances, ctx.world)
        if params.part not in ctx.world.state.done or not err.within(tol):
            return [Violation(Reason.NOT_INSERTED,
                              f"{params.part}: {err.depth * 1e3:.1f} mm short, "
                              f"{err.lateral * 1e3:.1f} mm off, tilted {np.degrees(err.tilt):.1f} deg")]
        return []

    # ------------------------------------------------------------------ execution
    def execute(self, ctx: SkillContext, params: InsertParams) -> SkillRun:
        violations = self.preconditions(ctx, params)
        if violations:
            return SkillResult.from_violations(violations)
        be, task = ctx.backend, ctx.task
        tol = success_tolerances(task.part(params.part).tolerances, ctx.world)
        frames = self._frames(ctx, params)
        strategy = self.strategy_for(task, params.part)
        if hasattr(strategy, "reset"):
            strategy.reset()
        base = None
        if strategy.residual:  # a residual policy runs on top of the base it was trained on
            base = make_base(strategy.base, be.control_dt * self.action_repeat,
                             getattr(strategy, "base_params", None))
            base.reset()
        loop = InsertionStepper(be, frames, self._controller_for(strategy),
                                StepLimits(params.jam_force, params.jam_steps), self.action_repeat)
        steps_max = int(round(params.timeout_s / be.control_dt))
        prev = np.zeros(6)
        cmd = np.zeros(6)
        try:
            yield from loop.settle()  # then the wrist sensor is tared with the part hanging free
            for k in range(steps_max):
                why = loop.sense()
                peak = loop.peak_force
                if why == Reason.JAM:
                    return SkillResult.failure(Reason.JAM, f"INSERT {params.part}: {loop.force:.0f} N for "
                                               f"{loop.jam_count} steps (limit {params.jam_force:.0f} N)",
                                               peak_force=peak, steps=k)
                if why == Reason.SLIP:
                    return SkillResult.failure(Reason.SLIP, f"INSERT {params.part}: the fingers closed from "
                                               f"{loop.grasp_width * 1e3:.1f} to {be.gripper_width() * 1e3:.1f} mm",
                                               steps=k)
                err = self._believed_error(ctx, params.part)
                if err.within(tol):
                    loop.hold()
                    ctx.world.state.mark_done(params.part)
                    # home: from now on the part is seated in its joint (see _seated_pose),
                    # not where a camera would put it
                    ctx.world.assembled(params.part, self._seated_pose(ctx, params.part,
                                                                       frames.goal, err))
                    details = dict(steps=k, seconds=k * be.control_dt, peak_force=peak,
                                   remaining=err.depth, lateral=err.lateral, tilt=err.tilt)
                    if params.release:
                        released = yield from self._release(ctx, params)
                        if not released:
                            # the fingers stayed closed on the part (measured: an FMB arch
                            # rose with the hand and fell off on the way home, booked home):
                            # the insertion is not done until the hand is free
                            ctx.world.state.mark_undone(params.part)
                            ctx.world.disassembled(params.part)
                            return SkillResult.failure(
                                Reason.NOT_RELEASED, f"INSERT {params.part}: home, but the fingers "
                                f"stay at {be.gripper_width() * 1e3:.1f} mm when opened",
                                **details)
                    if params.release and ctx.world.source == "ground_truth":
                        # Look again: a part can come out after the release (stool trials 9
                        # and 18: a foot sprang 25 mm off its leg, still booked). Only where the
                        # world model can tell: a camera cannot see how deep a prism sits in its
                        # socket (the visible part slides along the axis unobserved), and its
                        # re-estimates called seated legs "pulled out" (13 of 20 beam_perception
                        # trials); with perception the camera only checks that the part did
                        # not spring off (below).
                        ctx.world.refresh([params.part])
                        after = self._believed_error(ctx, params.part)
                        # judged as the task scores an assembled part (depth, lateral, tilt):
                        # seated, the part has the yaw its joint lets it take
                        if not after.within(tol):
                            ctx.world.state.mark_undone(params.part)
                            return SkillResult.failure(
                                Reason.PULLED_OUT,
                                f"INSERT {params.part}: home, but after the release "
                                f"{after.depth * 1e3:.1f} mm short, {after.lateral * 1e3:.1f} mm "
                                f"off, tilted {math.degrees(after.tilt):.1f} deg", **details)
                    if params.release and ctx.world.source != "ground_truth":
                        # a perception check after the release: the camera cannot say how deep
                        # the part sits, but it can see one that sprang off its joint, beside
                        # it or tilted (the world model then withdraws the booking)
                        ctx.world.refresh([params.part])
                        seen = ctx.world.contradicted(params.part)
                        if seen and params.part not in ctx.world.state.done:  # un-booked
                            return SkillResult.failure(
                                Reason.PULLED_OUT,
                                f"INSERT {params.part}: home by the arm, but seen "
                                f"{seen['lateral_m'] * 1e3:.1f} mm beside, "
                                f"{seen['along_m'] * 1e3:.1f} mm along and "
                                f"{math.degrees(seen['tilt_rad']):.1f} deg tilted from its goal "
                                "after the release", **details)
                    return SkillResult.success(f"{params.part} inserted in {k * be.control_dt:.2f} s", **details)
                if loop.policy_due():
                    obs = loop.observation(prev)
                    a = strategy.act(obs)
                    cmd = compose_action(base.act(obs), a) if base is not None else np.clip(a, -1, 1)
                    prev = cmd
                if loop.act(cmd):
                    return SkillResult.failure(Reason.NO_IK, f"INSERT {params.part}: no IK for the next step", steps=k)
                yield
            err = self._believed_error(ctx, params.part)
            return SkillResult.failure(Reason.TIMEOUT, f"INSERT {params.part}: not home after {params.timeout_s:.1f} s "
                                       f"({err.depth * 1e3:.1f} mm short, {err.lateral * 1e3:.1f} mm off)",
                                       peak_force=loop.peak_force, remaining=err.depth, lateral=err.lateral)
        finally:
            loop.hold()

    def _release(self, ctx: SkillContext, params: InsertParams):
        """Open the hand and retreat; returns False, without retreating, when the fingers do
        not open (the hand still holds the part: lifting away would pull it out)."""
        be = ctx.backend
        g = be.workcell.gripper if hasattr(be, "workcell") else None
        target = g.max_width if g else 0.08
        be.gripper_command(target, g.grasp_force if g else 30.0)
        if not (yield from self._wait_open(be, target, 1.0, min_s=0.4)):
            # Fingers pinned (measured on the FMB arch, 4 of 20 trials: pried from 39 to
            # 48-59 mm in the hole, they stayed there when opened, the hand pressing 36 N
            # sideways; letting the arm yield to the contact, or moving the hand 4 mm with the
            # side load, did not free them; they opened, and the arch dropped home, as the arm
            # rose): rise slowly, a few millimetres at most, with the hand open, and stop as
            # soon as the fingers are free (3 of those 4 trials then succeed). Fingers still
            # closed after that hold the part: it is not released. (On the real-mesh board the
            # pinning was a stale contact in Bullet's manifold, which the PyBullet backend now
            # discards: arch_bt/backends/contacts.py.)
            log.info("INSERT %s: the fingers stay at %.1f mm; rising to free them", params.part,
                     be.gripper_width() * 1e3)
            if not (yield from self._rise_until_open(be, target)):
                return False
        ctx.world.state.held = None
        # the part is in and released; a retreat cut short (no IK) is not a failure
        yield from self._straight_up(be, params.retreat, RETREAT_SPEED)
        return True

    @staticmethod
    def _wait_open(be, target: float, seconds: float, min_s: float = 0.0):
        """Wait up to ``seconds`` (at least ``min_s``) for the fingers to open to ``target``;
        returns whether they did."""
        for k in range(int(round(seconds / be.control_dt))):
            yield
            if k >= int(round(min_s / be.control_dt)) and be.gripper_width() > target - RELEASE_SLACK:
                return True
        return be.gripper_width() > target - RELEASE_SLACK

    @staticmethod
    def _rise_until_open(be, target: float):
        """Raise the hand straight up at FREE_SPEED by at most FREE_RISE while the fingers,
        commanded open, stay closed; returns whether they opened."""
        def opened() -> bool:
            return be.gripper_width() > target - RELEASE_SLACK

        return ((yield from InsertSkill._straight_up(be, FREE_RISE, FREE_SPEED, opened))
                or (yield from InsertSkill._wait_open(be, target, 0.2)))

    @staticmethod
    def _straight_up(be, height: float, speed: float, stop=None):
        """Raise the hand straight up by ``height`` (m) at ``speed`` (m/s), one IK servo step a
        control step (a step without IK ends it early); returns True as soon as ``stop()``
        holds after a step, else False."""
        start = be.ee_pose()
        q = be.joint_positions()
        n = max(1, int(round(height / speed / be.control_dt)))
        for i in range(1, n + 1):
            up = Pose(tuple((start.p + [0.0, 0.0, height * i / n]).tolist()), start.orientation)
            q_new = be.solve_ik(up, seed=q, tol_pos=2e-3, tol_rot=2e-2, iterations=1)
            if q_new is None:
                break
            q = q_new
            be.command_joint_positions(q)
            yield
            if stop is not None and stop():
                return True
        return False

    def _frames(self, ctx: SkillContext, params: InsertParams) -> InsertFrames:
        """The insertion's frames from what the robot knows: the estimated goal and, when the
        part is booked as held, the grasp the world model has for it (its estimate relative to
        the hand) instead of the nominal grasp, so a part held off-centre still goes in. The
        goal is turned to the symmetry-equivalent yaw nearest the part's, so the policy never
        twists a symmetric part by a whole symmetry period."""
        task = ctx.task
        goal = params.goal if params.goal is not None else estimated_goal(ctx, params.part)
        geom = task.geometry(params.part)
        frames = InsertFrames.for_part(goal, geom, task.part(params.part).goal.depth)
        if ctx.world.state.held != params.part:
            return frames
        part_pose = ctx.world.part_pose(params.part)
        tcp_from_part = ctx.backend.ee_pose().inverse() @ part_pose
        goal = nearest_symmetric_goal(task, params.part, goal, part_pose)
        return replace(frames, goal=goal, tcp_from_part=tcp_from_part)

    @staticmethod
    def _seated_pose(ctx: SkillContext, part: str, goal: Pose, err: InsertionError) -> Pose:
        """The pose to book a seated part at: its goal on the receptacle's belief (the joint's
        walls hold it within the clearance of it; measured 0.7 mm median on Beam), unless the
        hand put it further from that goal than the clearance and the grasp's own error
        allow (``SEAT_DISAGREEMENT`` beyond the clearance): then the receptacle's estimate was
        wrong and the walls corrected it (a leg home although its base estimate was 4 mm off
        was booked 4 mm off, and the foot put on it missed), and the part is booked where the
        hand put it, moved the remaining depth down the joint's axis."""
        here = ctx.world.part_pose(part)
        axis = (goal @ joint_axis_in_part(ctx.task, part)).rotation[:, 2]
        d = here.p - goal.p
        lateral = float(np.linalg.norm(d - float(d @ axis) * axis))
        if lateral <= joint_clearance(ctx.task, part) + SEAT_DISAGREEMENT:
            return goal
        p = here.p - max(0.0, float(err.depth)) * axis
        return Pose(tuple(p.tolist()), here.orientation)

    @staticmethod
    def _believed_error(ctx: SkillContext, part: str) -> InsertionError:
        """Error of the part from its goal, both as the world model has them (ground truth with
        GroundTruthWorld): the task's one test of "inserted" (arch_bt.tasks.joints)."""
        return joint_error(ctx.task, part, ctx.world.part_pose(part), estimated_goal(ctx, part))


__all__ = ["InsertSkill", "InsertParams", "estimated_goal", "pre_insert_tcp", "DEFAULT_CHECKPOINT"]
