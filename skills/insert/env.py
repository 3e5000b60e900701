"""Gymnasium environment for the learned INSERT primitive (PyBullet, 125 Hz control).

One episode: the part is already held by friction above its receptacle (set-up: the arm is put
at its start joints and :meth:`PyBulletBackend.spawn_in_hand` closes the fingers on the part;
nothing is placed after that), and the policy must push it home. The goal the policy is given,
``g``, is the true goal perturbed by a pose-estimation error; the start pose is taken above
``g``, as the MOVE primitive would have left it.

Domain randomization per episode: hole clearance (one of several receptacle builds, the others
parked far away at set-up), part and receptacle friction, part mass, goal error, F/T noise and
the grasp offset in the hand. The scene is built once per environment (one PyBullet client);
resets restore a saved state instead of rebuilding.

A receptacle that is itself a movable part (a Stool or Beam leg under its foot) stands in its
own fixed receptacle (the base) as a dynamic body, as it does at run time, settled there at
set-up; the goal follows it (``true_goal``), so that a foot pushing its leg over is scored
against where the leg went. ``movable_receptacle: false`` stands it fixed at its assembled pose.

The control loop is INSERT's own (:class:`skills.insert.stepper.InsertionStepper`: the same
settle and tare, jam and slip tests, observation and controller); the F/T noise is applied to
the wrench the policy observes, around that loop.

Reward (per policy step): minus the distance of the part (its tip) from the true goal, in units
of 5 cm, as in the paper, plus three shaping terms, each justified where it is computed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path

import gymnasium as gym
import numpy as np

from arch_bt.backends.pybullet import PyBulletBackend
from arch_bt.cad.registry import build_part
from arch_bt.geometry import Pose, rpy_to_quat
from arch_bt.reasons import Reason
from arch_bt.tasks import TaskSpec, load_task
from arch_bt.tasks.joints import InsertionError, cad_clearance_mm, joint_clearance, joint_error
from arch_bt.world import AssemblyState, GroundTruthWorld
from skills.insert.controller import (ACTION_DIM, ControllerConfig, TwistController, compose_action,
                                     make_base, rotvec_to_matrix)
from skills.insert.observation import OBS_DIM, InsertFrames
from skills.insert.stepper import InsertionStepper, StepLimits

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
PARK = np.array([3.0, 3.0, 0.0])  # where unused receptacle builds wait (set-up only)
#: control steps a movable receptacle is given at set-up to settle in its socket
RECEPTACLE_SETTLE_STEPS = 60


@dataclass(frozen=True)
class InsertEnvConfig:
    task: str = "tasks/fmb.yaml"  # relative to the repository root, or absolute
    part: str = "hexagon"
    goal_noise_m: float = 0.003  # per-axis uniform translation error of g
    goal_noise_deg: float = 3.0  # per-axis uniform rotation error of g (roll, pitch, yaw)
    clearances_mm: tuple[float, ...] | None = (0.5, 1.0, 1.5, 1.5)  # None: the task's build
    friction_range: tuple[float, float] = (0.5, 1.0)
    mass_scale_range: tuple[float, float] = (0.7, 1.5)
    ft_noise_force: float = 0.3  # N, white noise on the observed force
    ft_noise_torque: float = 0.01  # N m
    grasp_offset_m: float = 0.001  # along the finger pads (shifts the tip sideways, unseen)
    grasp_offset_z_m: float = 0.002  # along the part's z (gripped higher or lower)
    grasp_tilt_deg: float = 0.5  # about the finger-closing axis (0.5 deg = 0.65 mm at a peg tip)
    start_height: tuple[float, float] = (0.003, 0.012)  # m, tip above g's opening
    start_lateral_m: float = 0.001  # m, how far MOVE may leave the tip from above g
    max_seconds: float = 8.0
    action_repeat: int = 2  # control steps per policy step (policy at 62.5 Hz)
    jam_force: float = 35.0  # N, sustained force norm that ends the attempt (grasp slips ~32 N)
    jam_steps: int = 5  # control steps above jam_force
    residual: bool = True  # the action is a residual on the base controller's action
    base: str = "spiral"  # base controller (controller.make_base): "spiral" or "servo"
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    # a receptacle that is itself a movable part (a Stool leg under its foot) stands in its own
    # fixed receptacle as a dynamic body, as at run time, and the goal follows it; False: it
    # stands fixed at its assembled pose (how the shipped INSERT policies were trained)
    movable_receptacle: bool = True

    def __post_init__(self) -> None:
        def bad(msg: str) -> None:
            raise ValueError(f"InsertEnvConfig: {msg}")
        if self.goal_noise_m < 0 or self.goal_noise_deg < 0:
            bad("goal noise must be >= 0")
        if self.clearances_mm is not None and (not self.clearances_mm or
                                               any(not 0 <= c < 5 for c in self.clearances_mm)):
            bad(f"clearances_mm must be a non-empty list in [0, 5) mm, got {self.clearances_mm}")
        for name in ("friction_range", "mass_scale_range", "start_height"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                bad(f"{name} must be 0 <= lo <= hi, got {(lo, hi)}")
        if self.action_repeat < 1 or self.max_seconds <= 0 or self.jam_force <= 0:
            bad("action_repeat >= 1, max_seconds > 0 and jam_force > 0 are required")

    def noise(self, mm: float) -> "InsertEnvConfig":
        """The same configuration at goal noise ``mm`` mm and ``mm`` degrees."""
        return replace(self, goal_noise_m=mm / 1000.0, goal_noise_deg=float(mm))


def resolve_task(path: str) -> TaskSpec:
    pth = Path(path)
    return load_task(pth if pth.is_absolute() else REPO / pth)


def _has_clearance(task: TaskSpec, name: str) -> bool:
    spec = task.part(name)
    return cad_clearance_mm(spec.cad.kind, spec.cad.params) is not None


def clearance_side(task: TaskSpec, part: str) -> str | None:
    """The part whose CAD has the joint's ``clearance_mm`` (the receptacle, or the part itself
    for a foot sliding onto a leg); None when neither has one (a mesh: its clearance is what the
    mesh models, and it cannot be rebuilt at another)."""
    for name in (task.part(part).goal.receptacle, part):
        if _has_clearance(task, name):
            return name
    return None


def default_clearance_mm(task: TaskSpec, name: str) -> float | None:
    """The clearance (mm per side) the task builds ``name`` with; None if it has no such
    parameter."""
    spec = task.part(name)
    return cad_clearance_mm(spec.cad.kind, spec.cad.params)


class InsertEnv(gym.Env):
    """Hold ``part`` above its receptacle and insert it at an estimated goal."""

    metadata = {"render_modes": []}

    def __init__(self, config: InsertEnvConfig | None = None, task: TaskSpec | None = None):
        super().__init__()
        self.config = cfg = config or InsertEnvConfig()
        self.task = task if task is not None else resolve_task(cfg.task)
        t = self.task
        spec = t.part(cfg.part)
        if spec.fixed or spec.goal is None:
            raise ValueError(f"part {cfg.part!r} of task {t.name!r} is fixed; it is not inserted")
        self.part = cfg.part
        self.geometry = t.geometry(cfg.part)
        self._nominal_goal = t.goal_pose(cfg.part)
        self.tolerances = spec.tolerances
        self.observation_space = gym.spaces.Box(-50.0, 50.0, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.max_policy_steps = int(round(cfg.max_seconds / t.workcell.physics.control_dt / cfg.action_repeat))
        self._base = make_base(cfg.base, t.workcell.physics.control_dt * cfg.action_repeat)
        self.backend = PyBulletBackend(t.workcell)
        try:
            self._build_scene()
        except BaseException:
            self.backend.close()
            raise
        self.frames: InsertFrames | None = None
        self.stepper: InsertionStepper | None = None
        self._prev_action = np.zeros(ACTION_DIM)
        self._steps = 0
        self.last_info: dict = {}

    @property
    def true_goal(self) -> Pose:
        """The goal of the part where its receptacle is now (a movable receptacle settles in
        its socket and may be pushed during the episode; a fixed one stays where the task
        puts it)."""
        if not self._recep_movable:
            return self._nominal_goal
        return self.backend.body_pose(self._active) @ self._goal_in_recep

    # ------------------------------------------------------------------ scene (once)
    def _build_scene(self) -> None:
        t, cfg, be = self.task, self.config, self.backend
        recep = t.part(self.part).goal.receptacle
        rspec = t.part(recep)
        side = clearance_side(t, self.part)
        self._recep_pose = t.world_pose(recep)
        self._goal_in_recep = self._recep_pose.inverse() @ self._nominal_goal
        self._recep_movable = cfg.movable_receptacle and not rspec.fixed
        clearances = cfg.clearances_mm
        self._variants: list[str] = []
        self._active = f"{recep}#0"
        if side is None and clearances is not None:
            raise ValueError(f"the joint of {self.part!r} has no clearance parameter (its CAD "
                             "is a mesh or a plug-in's): leave clearances_mm unset")
        if self._recep_movable:
            support = rspec.goal.receptacle if rspec.goal is not None else None
            if support is None or not t.part(support).fixed:
                raise ValueError(f"the receptacle {recep!r} of {self.part!r} is movable and does "
                                 f"not stand in a fixed part ({support!r}): a chain of movable "
                                 "joints is not modelled (movable_receptacle: false)")
            if (side is None or side == recep) and clearances is not None and len(clearances) > 1:
                raise ValueError(f"the movable receptacle {recep!r} is built once: give "
                                 f"clearances_mm one value, got {list(clearances)}")
            be.add_part(support, t.geometry(support), t.world_pose(support), fixed=True,
                        friction=t.part(support).friction)
        if side is None or side == recep:
            builds = [None] if clearances is None else list(clearances)
            for k, c in enumerate(builds):
                geom = t.geometry(recep) if c is None else build_part(
                    rspec.cad.kind, {**dict(rspec.cad.params), "clearance_mm": float(c)}, None)
                name = f"{recep}#{k}"
                be.add_part(name, geom, self._recep_pose if k == 0 else Pose(tuple(PARK + [k, 0, 0])),
                            fixed=not self._recep_movable, density=rspec.density,
                            friction=rspec.friction)
                self._variants.append(name)
            # a mesh joint: the clearance its goal states (arch_bt.tasks.joints)
            self._clearances = [(default_clearance_mm(t, recep) if side is not None
                                 else 1000.0 * joint_clearance(t, self.part))
                                if c is None else float(c) for c in builds]
            part_geom = self.geometry
        else:  # the hole is in the part itself: one build, at the first listed clearance
            be.add_part(f"{recep}#0", t.geometry(recep), self._recep_pose,
                        fixed=not self._recep_movable, density=rspec.density,
                        friction=rspec.friction)
            self._variants.append(f"{recep}#0")
            c = default_clearance_mm(t, self.part) if clearances is None else float(clearances[0])
            pspec = t.part(self.part)
            part_geom = build_part(pspec.cad.kind, {**dict(pspec.cad.params), "clearance_mm": c}, None)
            self._clearances = [c]
            self.geometry = part_geom
        spec = t.part(self.part)
        self._park_part = Pose((0.2, -0.55, 0.6))
        be.add_part(self.part, part_geom, self._park_part, density=spec.density, friction=spec.friction)
        self._mass0 = be.body_dynamics(self.part).mass
        if self._recep_movable:  # set-up: let the receptacle settle in its socket
            be.step(RECEPTACLE_SETTLE_STEPS)
        # a start configuration near the receptacle to seed IK
        frames = InsertFrames.for_part(self.true_goal, self.geometry, spec.goal.depth)
        tcp = frames.tcp_for_part_pose(self.true_goal @ Pose((0, 0, spec.goal.depth + 0.01)))
        q = be.solve_ik(tcp, seed=np.array(t.workcell.robot.home), restarts=8)
        if q is None:
            raise ValueError(f"no IK above the goal of {self.part!r}")
        self._q_seed = q
        be.reset_robot(q)
        be.step(1)
        self._base_state = be.save_state()

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        cfg, be, t = self.config, self.backend, self.task
        spec = t.part(self.part)
        for _ in range(5):  # IK may (rarely) fail for a sampled start: resample
            be.restore_state(self._base_state)
            k = int(rng.integers(len(self._variants)))
            for i, name in enumerate(self._variants):
                be.reset_body_pose(name, self._recep_pose if i == k else Pose(tuple(PARK + [i, 0, 0])))
            self.clearance_mm = self._clearances[k]
            self._active = self._variants[k]
            self._randomize_dynamics(rng)
            goal = self._perturbed_goal(rng)
            self.frames = InsertFrames.for_part(goal, self.geometry, spec.goal.depth)
            h = rng.uniform(*cfg.start_height)
            lat = rng.uniform(-cfg.start_lateral_m, cfg.start_lateral_m, 2)
            start_part = goal @ Pose((lat[0], lat[1], spec.goal.depth + h))
            tcp = self.frames.tcp_for_part_pose(start_part)
            q = be.solve_ik(tcp, seed=self._q_seed, restarts=2, rng=np.random.default_rng(int(rng.integers(1 << 31))))
            if q is not None:
                break
        else:
            raise RuntimeError(f"no IK for any sampled start of {self.part!r}")
        be.reset_robot(q)
        be.spawn_in_hand(self.part, self.frames.tcp_from_part @ self._grasp_offset(rng), close_s=0.2)
        self.stepper = InsertionStepper(be, self.frames, cfg.controller,
                                        StepLimits(cfg.jam_force, cfg.jam_steps), cfg.action_repeat,
                                        observed=self._noisy)
        for _ in self.stepper.settle():  # INSERT's own start: hold still, tare
            be.step()
        self._base.reset()
        self._prev_action = np.zeros(ACTION_DIM)
        self._steps = 0
        obs = self._observe(rng)
        err = self._error()
        self.last_info = {"clearance_mm": self.clearance_mm, "remaining": err.depth,
                          "lateral": err.lateral}
        return obs, dict(self.last_info)

    def step(self, action):
        cfg, be = self.config, self.backend
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        cmd = compose_action(self._base.act(self._last_obs), a) if cfg.residual else a
        reason = ""
        peak = 0.0
        for _ in range(cfg.action_repeat):  # INSERT's control loop (skills/insert/stepper.py)
            reason = self.stepper.act(cmd)
            if reason:
                break
            be.step()
            reason = self.stepper.sense()
            peak = max(peak, self.stepper.force)
            if reason:
                break
        self._steps += 1
        err = self._error()
        success = err.within(self.tolerances) and not reason
        dist = float(np.linalg.norm((self.true_goal @ self.frames.tip).p -
                                    (be.body_pose(self.part) @ self.frames.tip).p))
        # The paper's objective: minus the distance to the goal (units of 5 cm, ~[-1.5, 0]).
        reward = -dist / 0.05
        # Shaping 1: the tilt is part of "pose" (the yaw is what the joint lets it take, as in
        # arch_bt.tasks.joints); weight 1 tolerance-angle ~ 0.02 (small).
        reward -= 0.02 * min(err.tilt / self.tolerances.angle, 5.0)
        # Shaping 2: pushing harder than the controller's limit risks slipping the grasp.
        reward -= 0.05 * max(0.0, peak - cfg.controller.force_limit_z) / cfg.controller.force_limit_z
        terminated = success or bool(reason)
        if success:
            reward += 10.0  # Shaping 3: a clear terminal bonus for a finished insertion
        elif reason:
            # A failed attempt counts as staying where it is until the time limit: ending an
            # episode early by jamming is never cheaper than trying, and never dearer than
            # timing out in the same place (a larger penalty made the policy shy of contact).
            reward += reward * max(0, self.max_policy_steps - self._steps)
        truncated = not terminated and self._steps >= self.max_policy_steps
        self._prev_action = cmd
        obs = self._observe(self.np_random)
        self.last_info = {"success": bool(success), "reason": reason or (Reason.TIMEOUT if truncated else ""),
                          "remaining": err.depth, "lateral": err.lateral, "tilt": err.tilt,
                          "clearance_mm": self.clearance_mm, "peak_force": peak,
                          "is_success": bool(success)}
        return obs, float(reward), bool(terminated), bool(truncated), dict(self.last_info)

    def close(self) -> None:
        if getattr(self, "backend", None) is not None:
            self.backend.close()

    # ------------------------------------------------------------------ helpers
    @property
    def controller(self) -> TwistController:
        return self.stepper.controller

    def retarget(self, goal: Pose) -> None:
        """Insert at ``goal`` instead (a test's or a probe's goal error), from now on."""
        self.frames = replace(self.frames, goal=goal)
        self.stepper.frames = self.frames
        self.controller.goal = goal
        self._last_obs = self._observe(self.np_random)

    def _noisy(self, wrench: np.ndarray) -> np.ndarray:
        """The wrench as the policy sees it: the F/T noise of the domain randomisation."""
        cfg, rng = self.config, self.np_random
        w = np.array(wrench, float)
        w[:3] += rng.normal(0.0, cfg.ft_noise_force, 3)
        w[3:] += rng.normal(0.0, cfg.ft_noise_torque, 3)
        return w

    def _observe(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """The policy's observation now (``rng``: unused, the environment's own draws the
        noise; kept for the timing probe of bench/insert_env_speed.py)."""
        self.stepper.read()
        self._last_obs = self.stepper.observation(self._prev_action)
        return self._last_obs

    def _error(self) -> InsertionError:
        """The task's one test of "inserted" (arch_bt.tasks.joints), on the true poses."""
        return joint_error(self.task, self.part, self.backend.body_pose(self.part), self.true_goal)

    def _perturbed_goal(self, rng: np.random.Generator) -> Pose:
        cfg = self.config
        dp = rng.uniform(-cfg.goal_noise_m, cfg.goal_noise_m, 3)
        dr = np.radians(rng.uniform(-cfg.goal_noise_deg, cfg.goal_noise_deg, 3))
        # error applied in the goal frame about the goal tip (a pose estimate that is off)
        tip = self.geometry.sites["tip"]
        err = Pose(tuple(dp.tolist()), tuple(rpy_to_quat(*dr).tolist()))
        return self.true_goal @ tip @ err @ tip.inverse()

    def _grasp_offset(self, rng: np.random.Generator) -> Pose:
        """Part frame offset inside the nominal grasp (expressed in the part frame): along the
        part's z (gripped higher or lower) and along the finger pads (site y), a small tilt about
        the closing axis (site x)."""
        cfg = self.config
        dy = rng.uniform(-cfg.grasp_offset_m, cfg.grasp_offset_m)
        dz = rng.uniform(-cfg.grasp_offset_z_m, cfg.grasp_offset_z_m)
        tilt = np.radians(rng.uniform(-cfg.grasp_tilt_deg, cfg.grasp_tilt_deg))
        return Pose((0.0, float(dy), float(dz)), tuple(rpy_to_quat(tilt, 0.0, 0.0).tolist()))

    def _randomize_dynamics(self, rng: np.random.Generator) -> None:
        """The part's friction and density (mass and inertia scaled together, relative to the
        part as built: a restored state keeps the last episode's dynamics, so the scale is taken
        from the current mass and does not compound), and the receptacle's friction."""
        cfg, be = self.config, self.backend
        mu = float(rng.uniform(*cfg.friction_range))  # the draws in their historical order
        scale = float(rng.uniform(*cfg.mass_scale_range))
        be.set_body_dynamics(self.part, friction=mu,
                             mass_scale=self._mass0 * scale / be.body_dynamics(self.part).mass)
        be.set_body_dynamics(self._active, friction=float(rng.uniform(*cfg.friction_range)))

class EnvWorld(GroundTruthWorld):
    """Ground-truth world model of an :class:`InsertEnv` episode (for running the INSERT skill
    inside it): the receptacle's name maps to whichever clearance build is active."""

    def __init__(self, env: InsertEnv):
        task = env.task
        super().__init__(env.backend, AssemblyState(done=set(task.prerequisites(env.part)),
                                                    held=env.part))
        self._env = env

    def part_pose(self, name: str) -> Pose:
        if name == self._env.task.part(self._env.part).goal.receptacle:
            name = self._env._active
        return self._env.backend.body_pose(name)


def make_env(config: InsertEnvConfig | None = None, seed: int | None = None):
    """Factory for vector envs (one PyBullet client each)."""
    def _init():
        env = InsertEnv(config)
        env.reset(seed=seed)
        return env
    return _init


__all__ = ["EnvWorld", "InsertEnv", "InsertEnvConfig", "make_env", "clearance_side", "default_clearance_mm",
           "resolve_task", "rotvec_to_matrix"]
