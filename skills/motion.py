"""Shared machinery of the model-based primitives (MOVE, GRASP, PLACE, REORIENT).

**What a skill context must carry.** Besides ``backend``, ``world`` and ``task`` (see
:class:`arch_bt.skill.SkillContext`), the motion primitives read ``ctx.motion``: a
:class:`MotionServices` built once per scene::

    services = MotionServices.build(task)            # FCL world, planner, IK, timing
    ctx = MotionContext(backend, world, task, services)  # or the engine's own context with .motion

``MotionServices`` owns the :class:`skills.collision.CollisionWorld` (static bodies from the task;
movable parts are moved to the world model's estimates by :meth:`MotionServices.sync`, which every
primitive calls before it checks or plans anything; the part in ``world.state.held`` is attached to
the hand), the :class:`skills.planning.JointPlanner` (the PRM roadmap lives as long as the
services do) and the limits for timing.

Execution helpers here are generators that follow the skill contract: they command the robot,
``yield`` once per control step (the caller steps the backend), and return a value. Their
``finally`` blocks hold the arm where it is, so ``generator.close()`` stops the arm.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Generator
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from arch_bt.backend import Backend
from arch_bt.cad.registry import build_part
from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, Violation
from arch_bt.tasks import TaskSpec
from skills.cartesian import ForceGuard, MoveOutcome, MoveResult, hold_position, linear
from skills.collision import CollisionWorld
from arch_bt.kinematics import RobotModel
from skills.planning import JointPlanner, PlannerConfig, PlanStatus, densify
from skills.timing import TimingError, TrackingMonitor, Trajectory, time_optimal

log = logging.getLogger(__name__)

FIXTURE = "fixture"  # the scene's name for the workcell's re-orientation fixture


@dataclass(frozen=True)
class MotionConfig:
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    ik_seeds: int = 6  # random restarts after the current and home seeds
    ik_enough_after: int = 4  # seeds tried before any answer (free or colliding) is enough
    speed_scale: float = 1.0  # fraction of the velocity and acceleration limits used
    tracking_bound: float = 0.08  # rad, see TrackingMonitor
    settle_steps: int = 60  # control steps to settle at the end of a trajectory
    goal_tol_pos: float = 0.005  # m: MOVE postcondition
    goal_tol_rot: float = 0.05  # rad


@dataclass(frozen=True)
class IKAnswer:
    solutions: tuple[np.ndarray, ...]  # collision-free, best (closest to the seed) first
    reason: Reason | Literal[""]  # "" | Reason.NO_IK | Reason.COLLISION
    message: str

    @property
    def ok(self) -> bool:
        return bool(self.solutions)


#: the held part has moved this much in the hand: the collision model re-attaches it
REATTACH_M = 0.001
REATTACH_RAD = math.radians(1.0)


class MotionServices:
    """Collision world + planner + IK + timing for one scene (one workcell and task)."""

    def __init__(self, task: TaskSpec, robot: RobotModel, collision: CollisionWorld,
                 planner: JointPlanner, config: MotionConfig):
        self.task = task
        self.robot = robot
        self.collision = collision
        self.planner = planner
        self.config = config
        r = task.workcell.robot
        self.vmax = np.array(r.velocity_limits) * config.speed_scale
        self.amax = np.array(r.acceleration_limits) * config.speed_scale
        self.width = task.workcell.gripper.max_width  # opening assumed for collision checks
        self._held: str | None = None
        self.tcp_from_held: Pose | None = None

    @classmethod
    def build(cls, task: TaskSpec, config: MotionConfig | None = None,
              seed: int = 0) -> "MotionServices":
        """``seed``: the planner's (an episode's seed makes its plans reproducible)."""
        config = config or MotionConfig()
        robot = RobotModel(task.workcell)
        cw = CollisionWorld(robot, task.workcell.table)
        if not any(task.part(n).pose_anchor == "fixture" for n in task.fixed_parts):
            cw.add_body(FIXTURE, build_part("fmb_fixture", {}, None).collision,
                        task.workcell.fixture, movable=False)
        for name in task.fixed_parts:
            geom = task.geometry(name)
            if geom.static_trimesh:  # collides as its mesh (its holes stay open)
                mesh = geom.visual_mesh()
                cw.add_mesh(name, mesh.vertices, mesh.faces, task.fixed_pose(name))
            else:
                cw.add_body(name, geom.collision, task.fixed_pose(name), movable=False)
        for name in task.movable_parts:  # placed at their goals until the first sync
            cw.add_body(name, task.geometry(name).collision, task.goal_pose(name), movable=True)
        services = cls.__new__(cls)
        planner = JointPlanner(robot.lower, robot.upper, services._is_valid, config.planner,
                               first_invalid=services._first_invalid, seed=seed)
        cls.__init__(services, task, robot, cw, planner, config)
        return services

    # ------------------------------------------------------------------ validity
    def _is_valid(self, q: np.ndarray) -> bool:
        return not self.collision.in_collision(q, self.width)

    def _first_invalid(self, Q: np.ndarray) -> int:
        return self.collision.first_invalid(Q, self.width)

    # ------------------------------------------------------------------ world sync
    def sync(self, world, backend: Backend | None = None) -> None:
        """Move movable parts to the world model's estimates; attach / detach the held part."""
        held = world.state.held
        if self._held is not None and held != self._held:
            self.collision.detach(self._held)
            self._held, self.tcp_from_held = None, None
        for name in self.task.movable_parts:
            if name != held:
                self.collision.set_body_pose(name, world.part_pose(name))
        if held is not None and self._held is None:
            if backend is None:
                raise ValueError("sync(): the backend is needed to attach the held part")
            self.attach(held, backend.ee_pose().inverse() @ world.part_pose(held))
        elif held is not None and backend is not None:
            # The part can turn in the fingers (a jammed insertion tilts it): a stale in-hand
            # transform made every pre-insert pose "collide" after a failed attempt.
            now = backend.ee_pose().inverse() @ world.part_pose(held)
            dt, dr = now.distance_to(self.tcp_from_held)
            if dt > REATTACH_M or dr > REATTACH_RAD:
                self.attach(held, now)

    def attach(self, name: str, tcp_from_part: Pose) -> None:
        if self._held is not None:
            self.collision.detach(self._held)
        self.collision.attach(name, tcp_from_part)
        self._held, self.tcp_from_held = name, tcp_from_part

    def detach(self, pose: Pose | None = None) -> None:
        if self._held is not None:
            self.collision.detach(self._held, pose)
        self._held, self.tcp_from_held = None, None

    @property
    def held(self) -> str | None:
        return self._held

    # ------------------------------------------------------------------ IK
    def ik(self, backend: Backend, pose: Pose, seed: np.ndarray | None = None,
           width: float | None = None, allow: tuple[tuple[str, str], ...] = (),
           max_solutions: int = 3) -> IKAnswer:
        """Collision-free IK for a TCP pose: seeds = ``seed``, home, then ``config.ik_seeds``
        random restarts (drawn from the pose, so the answer is reproducible); after
        ``config.ik_enough_after`` seeds any solution found so far ends the search. ``no_ik``: no
        solution at all; ``collision``: every solution collides."""
        wc = self.task.workcell
        if not wc.robot.within_reach(pose.p, margin=-0.02):
            return IKAnswer((), Reason.NO_IK,
                            f"target {np.round(pose.p, 3).tolist()} is beyond reach")
        w = self.width if width is None else width
        rng = np.random.default_rng(abs(hash(pose.position)) % (2**32))
        seeds = [seed if seed is not None else backend.joint_positions(), np.array(wc.robot.home)]
        seeds += [rng.uniform(self.robot.lower, self.robot.upper) for _ in range(self.config.ik_seeds)]
        found, colliding, last_pairs = [], [], []
        with self.collision.allowing(allow):
            for k, s in enumerate(seeds):
                if k >= self.config.ik_enough_after and (found or colliding):
                    break
                q = backend.solve_ik(pose, seed=s)
                if q is None or any(np.max(np.abs(q - f)) < 1e-3 for f in found + colliding):
                    continue
                pairs = self.collision.collisions(q, w, first_only=True)
                (colliding if pairs else found).append(q)
                if len(found) >= max_solutions:
                    break
                if colliding and not found:
                    last_pairs = pairs
        if found:
            ref = seeds[0]

            def cost(q: np.ndarray) -> float:  # near the seed, away from the joint limits
                margin = self.robot.limit_margin(q)
                return float(np.sum(np.abs(q - ref)) + 10.0 * np.sum(np.clip(0.2 - margin, 0, None)))

            found.sort(key=cost)
            return IKAnswer(tuple(found), "", f"{len(found)} collision-free solutions")
        if colliding:
            return IKAnswer((), Reason.COLLISION, "every IK solution collides: "
                            + ", ".join(str(p) for p in last_pairs))
        return IKAnswer((), Reason.NO_IK, f"no IK solution for {np.round(pose.p, 3).tolist()}")

    # ------------------------------------------------------------------ timing
    def time_path(self, path: np.ndarray, dt: float) -> Trajectory:
        return time_optimal(path, self.vmax, self.amax, dt)

    def trajectory_is_valid(self, traj: Trajectory) -> int:
        """Index of the first sampled state in collision, -1 if none."""
        return self.collision.first_invalid(traj.q, self.width)


@dataclass
class MotionContext:
    """A minimal skill context for scripts and tests (the tree engine provides its own)."""

    backend: Backend
    world: object
    task: TaskSpec
    motion: MotionServices


def services_of(ctx) -> MotionServices | None:
    return getattr(ctx, "motion", None)


def missing_services() -> list[Violation]:
    return [Violation(Reason.PRECONDITION, "ctx.motion (MotionServices) is required by motion primitives")]


# ---------------------------------------------------------------------- execution generators
PLAN_ATTEMPTS = 2  # queries per motion: a second, differently seeded one if the first fails
ESCAPE_RISE = 0.04  # m: straight up out of a start configuration in collision
ESCAPE_SPEED = 0.03  # m/s


def plan_and_execute(ctx, goals: tuple[np.ndarray, ...], algorithm: str | None = None,
                     budget_checks: int | None = None) -> Generator[None, None, SkillResult]:
    """Plan (in slices, yielding between them with the arm held) from the current joints to the
    nearest of ``goals``, time it with TOPP-RA, execute with the tracking monitor.

    The timed spline can leave the checked polyline by a few milliradians, which matters next to
    standing parts: a trajectory whose samples collide is re-timed through the path densified to
    the re-check step (the spline then hugs the polyline), and if it still collides, or no path
    was found, a second query (the planner's next seed) is made before failing."""
    be, mo = ctx.backend, ctx.motion
    q0 = be.joint_positions()
    hold_position(be)
    if not mo.planner.is_valid(q0):
        # The arm starts in (model) contact, e.g. a grasp approach that stopped at the part:
        # back straight up out of it before planning, as a person would.
        tcp = be.ee_pose()
        yield from linear(be, Pose(tuple((tcp.p + [0.0, 0.0, ESCAPE_RISE]).tolist()), tcp.orientation),
                          speed=ESCAPE_SPEED)
        q0 = be.joint_positions()
    failure = None
    for attempt in range(PLAN_ATTEMPTS):
        job = mo.planner.start(q0, list(goals), algorithm, budget_checks)
        while job.step() is PlanStatus.RUNNING:
            yield  # the tree keeps ticking while the planner works
        res = job.result
        if not res.ok:
            failure = SkillResult.failure(res.reason or Reason.NO_PLAN, res.message,
                                          planning_s=res.planning_s, checks=res.checks,
                                          queries=attempt + 1)
            if res.reason == Reason.COLLISION:  # the start or every goal collides: no query helps
                return failure
            continue
        try:
            traj = mo.time_path(res.path, be.control_dt)
            bad = mo.trajectory_is_valid(traj)
            if bad >= 0:
                traj = mo.time_path(densify(res.path, mo.planner.config.check_step), be.control_dt)
                bad = mo.trajectory_is_valid(traj)
        except TimingError as e:  # an expected failure of this motion, not of the episode
            failure = SkillResult.failure(Reason.NO_PLAN, f"timing: {e}", queries=attempt + 1)
            continue
        if bad >= 0:
            failure = SkillResult.failure(Reason.NO_PLAN,
                                          f"timed trajectory collides at sample {bad} "
                                          f"(also re-timed densely)", queries=attempt + 1)
            continue
        out = yield from follow(be, traj, mo.config)
        if not out.ok:
            return out
        return SkillResult.success(res.message, planning_s=res.planning_s, simplify_s=res.simplify_s,
                                   duration_s=traj.duration, algorithm=res.algorithm,
                                   fallback=res.fallback, tracking_worst=out.details["tracking_worst"],
                                   queries=attempt + 1)
    return failure


def follow(backend: Backend, traj: Trajectory, config: MotionConfig) -> Generator[None, None, SkillResult]:
    """Command the samples of ``traj`` one per control step; fail on tracking error."""
    mon = TrackingMonitor(bound=config.tracking_bound)
    done = False
    try:
        for k in range(len(traj)):
            backend.command_joint_positions(traj.q[k])
            yield
            if mon.update(traj, k, backend.joint_positions()):
                return SkillResult.failure(Reason.TRACKING_ERROR,
                                           f"joints {mon.worst:.3f} rad off the reference at "
                                           f"sample {k}/{len(traj)}", tracking_worst=mon.worst)
        goal = traj.q[-1]
        for _ in range(config.settle_steps):
            if np.max(np.abs(backend.joint_positions() - goal)) < 2e-3:
                break
            yield
        done = True
        return SkillResult.success(tracking_worst=mon.worst)
    finally:
        if not done:
            hold_position(backend)


def wait(steps: int) -> Generator[None, None, None]:
    for _ in range(steps):
        yield


__all__ = ["MotionServices", "MotionConfig", "MotionContext", "IKAnswer", "plan_and_execute",
           "follow", "linear", "wait", "hold_position", "services_of", "FIXTURE"]
