"""One suite trial: build the seeded scene, wire world model, faults, skills, tree and policy,
run the episode with a streamed trace, and turn the trace into a :class:`TrialRecord`.

This is the only place where a suite meets the simulator; everything it imports beyond the core
is imported inside :func:`run_trial`, so loading suites and computing metrics stays light.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.suite.metrics import Attempt, TrialRecord
from arch_bt.suite.spec import SuiteSpec

log = logging.getLogger(__name__)


def part_of(params: Any) -> str | None:
    """The part a primitive acted on, from its resolved parameters (dict or dataclass)."""
    if params is None:
        return None
    if isinstance(params, dict):
        v = params.get("part")
    else:
        v = getattr(params, "part", None)
    return v if isinstance(v, str) else None


def attempts_from_trace(trace: Any) -> tuple[Attempt, ...]:
    """Pair primitive starts and ends by node; halted primitives are not attempts."""
    open_by_node: dict[Any, dict] = {}
    out = []
    for r in trace.records:
        kind = r.get("type")
        if kind == "primitive_start":
            open_by_node[r.get("node")] = r
        elif kind == "primitive_end":
            start = open_by_node.pop(r.get("node"), None)
            if r.get("outcome") == "halted":
                continue
            params = (start or {}).get("params") or r.get("params")
            out.append(Attempt(str(r.get("skill")), part_of(params), r.get("outcome") == "success",
                               "" if r.get("outcome") == "success" else str(r.get("reason", ""))))
    return tuple(out)


class ListeningEvents:
    """The engine's event bus, also forwarding primitive events to fault injectors."""

    def __init__(self, bus: Any, listeners: list[Any]):
        self._bus = bus
        self._listeners = listeners
        self._params: dict[int, dict[str, Any]] = {}  # node -> params of its running primitive

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)

    def emit(self, kind: str, node: Any, **data: Any) -> None:
        self._bus.emit(kind, node, **data)
        payload = dict(data)
        payload["node_key"] = id(node)  # which node (arbiter, leaf) in this process
        if kind == "primitive_start":
            self._params[id(node)] = _params_dict(data.get("params"))
            payload["params"] = self._params[id(node)]
        elif kind == "primitive_end":  # an end carries no params: take those of its start
            payload["params"] = self._params.pop(id(node), {})
        for listener in self._listeners:
            listener.notify(kind, payload)


def _params_dict(params: Any) -> dict[str, Any]:
    if params is None:
        return {}
    if isinstance(params, dict):
        return params
    if dataclasses.is_dataclass(params):
        return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    return {}


def default_skills(insert: str = "learned"):
    """MOVE, GRASP, PLACE, REORIENT and INSERT, registered explicitly."""
    from skills.library import default_skills as make

    return make(insert=insert)


def run_trial(suite: SuiteSpec, i: int, out: Path) -> TrialRecord:
    """Run trial ``i`` of ``suite``; its trace goes to ``out/traces/trial_NNNN.jsonl`` (with
    perception, the camera's first frame to ``trial_NNNN.png`` beside it)."""
    from arch_bt.backends.scene import build_scene
    from arch_bt.engine import Engine, EngineContext, EventBus, Clock, TraceWriter, make_policy
    from arch_bt.engine import read_trace, run_episode
    from arch_bt.suite.faults import FaultyBackend, NoisyWorld
    from arch_bt.tasks import load_task
    from arch_bt.tasks.restrict import restrict_task
    from arch_bt.world import GroundTruthWorld
    from skills.motion import MotionServices

    t0, cpu0 = time.perf_counter(), time.process_time()
    seed = suite.trial_seed(i)
    rng = np.random.default_rng(seed)
    task = load_task(suite.task)
    parts = suite.trial_parts(i)
    if parts:
        task = restrict_task(task, parts)
    rnd = suite.randomization
    scene = build_scene(task, seed=seed, orientations=rnd.orientations,
                        friction_scale=float(rng.uniform(*rnd.friction_scale)),
                        mass_scale=float(rng.uniform(*rnd.mass_scale)))
    trace_path = out / "traces" / f"trial_{i:04d}.jsonl"
    try:
        be = scene.backend
        if suite.perception:
            from perception.world import PerceptionWorld

            base_world: Any = PerceptionWorld(be, task, unbook_after=suite.unbook_after)
            write_start_image(base_world, trace_path.with_suffix(".png"))
        else:
            base_world = GroundTruthWorld(be)
        world = NoisyWorld(base_world, rnd.pose_noise, np.random.default_rng(seed + 7919), task,
                           suite.faults, clock=lambda: be.sim_time)
        backend = FaultyBackend(be, suite.faults, np.random.default_rng(seed + 104729), world,
                                task)
        skills = default_skills(suite.insert)
        engine = Engine(skills)
        tree = engine.build(engine.load(suite.tree, task=task), task=task)
        clock = Clock(float(be.control_dt))
        listeners: list[Any] = [backend, world]
        recorder = None
        robot: Any = backend
        if suite.record:
            from arch_bt.demo.recorder import CommandTap, DemoRecorder, tree_vocabulary

            robot = CommandTap(backend, len(be.joint_positions()))
            recorder = DemoRecorder(tree_vocabulary(tree, task), robot)
            listeners.append(recorder)
        events = ListeningEvents(EventBus(clock), listeners)
        ctx = EngineContext(robot, world, task, motion=MotionServices.build(task, seed=seed),
                            clock=clock, events=events)  # type: ignore[arg-type]
        policy = make_policy(suite.policy.name, ctx, seed=seed, **suite.policy.options)
        observers = []
        if recorder is not None:
            policy = recorder.wrap(policy)
            observers.append(lambda: recorder.after_tick(clock.time))
        writer = TraceWriter.open(trace_path)
        try:
            result = run_episode(tree, ctx, policy, horizon=suite.horizon, trace=writer,
                                 seed=seed, suite=suite.name, trial=i, observers=observers,
                                 placements={n: p.orientation for n, p in scene.placements.items()})
            writer.write({"type": "faults", "events": backend.log.events + world.log.events})
            # Scored against ground truth, whatever the robot believed: with perception a
            # booked insertion rests on an estimate, and physics may have moved a part after
            # its booking. The verdict goes into the trace, so that a trace read alone says it.
            truly = truly_assembled(task, be)
            short = [p for p in task.movable_parts if p not in truly]
            ok = result.ok and not short
            writer.write({"type": "verdict", "success": ok, "truly_assembled": sorted(truly),
                          "not_assembled": short, "scored_by": "ground truth (suite scorer)"})
        finally:
            writer.close()
        trace = read_trace(trace_path)
        verdict = () if ok or not result.ok else (
            f"{Reason.NOT_ASSEMBLED}: booked done but truly out of tolerance: " + ", ".join(short),)
        shortest = task.total_shortest_path_length(
            {n: scene.placements[n].orientation for n in task.movable_parts})
        attempts = attempts_from_trace(trace)
        extra_demo = {}
        if recorder is not None:
            from arch_bt.demo.hdf5 import write_demos
            from arch_bt.engine.trace import code_version

            demo_path = out / "demos" / f"trial_{i:04d}.hdf5"
            ep = recorder.episode({
                "seed": seed, "trial": i, "policy": suite.policy.name, "success": ok,
                "truly_assembled": sorted(truly), "result_reason": result.reason,
                "faults": backend.log.events + world.log.events, "suite": suite.name,
                "perception": suite.perception})
            write_demos(demo_path, [ep], {"task": task.name, "suite": suite.name,
                                          "tree": str(suite.tree), "code": code_version()})
            extra_demo = {"demo": str(demo_path)}
        return TrialRecord(
            trial=i, seed=seed, success=ok, shortest_path=shortest, attempts=attempts,
            failure_reasons=tuple(a.reason for a in attempts if not a.ok)
            + (() if result.ok else (result.reason,)) + verdict,
            wall_s=time.perf_counter() - t0, sim_s=float(result.sim_time),
            trace=str(trace_path),
            extra={"parts": list(task.movable_parts), "result_reason": result.reason,
                   "truly_assembled": sorted(truly),
                   "faults": backend.log.events + world.log.events,
                   "orientations": {n: p.orientation for n, p in scene.placements.items()},
                   # control steps at the coarse (free motion) and the fine physics step,
                   # the scene's settling at set-up included
                   "physics_steps": dict(getattr(be, "stepping_stats", {})),
                   # CPU seconds of the trial and of the backend's steps, by kind (measured,
                   # not decided: bench/suite_speed.py leaves them out when it compares records)
                   "cpu_s": time.process_time() - cpu0,
                   **({"step_cpu_s": dataclasses.asdict(be.step_cpu)}
                      if hasattr(be, "step_cpu") else {}),
                   # finger contacts Bullet held stale and the backend discarded
                   "stale_contacts_dropped": int(getattr(be, "stale_contacts_dropped", 0)),
                   **extra_demo},
        )
    finally:
        scene.close()


def write_start_image(world: Any, path: Path) -> None:
    """The camera's first frame and the first pose estimates drawn over it, beside the trace
    (``arch trace view`` shows it); about 0.1 s. A picture never fails a trial."""
    from arch_bt.imageio import write_png

    try:
        img = world.first_frame_image()
        if img is not None:
            write_png(path, img)
    except Exception:  # noqa: BLE001 - logged; the trial goes on without its picture
        log.warning("no start image for %s", path, exc_info=True)


class RecordedPoses:
    """The true poses of a trace's snapshot (``parts``: name -> [x, y, z, qx, qy, qz, qw]), read
    as a backend's (``body_pose``), so that a trace can be scored after the run. A snapshot
    records the movable parts; the task's fixed parts are where the task file puts them (fixed
    bodies do not move)."""

    def __init__(self, poses: dict[str, list[float]], task: Any):
        self._poses, self._task = poses, task

    def body_pose(self, name: str) -> Pose:
        if name not in self._poses and name in self._task.fixed_parts:
            return self._task.fixed_pose(name)
        p = self._poses[name]
        return Pose(tuple(p[:3]), tuple(p[3:7]))


def truly_assembled(task: Any, backend: Any) -> set[str]:
    """The movable parts that are within their tolerances in the simulator's true state."""
    from arch_bt.tasks.joints import insertion_error
    from arch_bt.world import GroundTruthWorld

    truth = GroundTruthWorld(backend)
    return {p for p in task.movable_parts
            if insertion_error(task, truth, p).within(task.part(p).tolerances)}


def suite_parts(suite: SuiteSpec) -> list[str]:
    """The movable parts the suite's report has rows for."""
    from arch_bt.tasks import load_task

    return list(suite.parts) if suite.parts else list(load_task(suite.task).movable_parts)


def check_suite(suite: SuiteSpec) -> None:
    """Everything that can be checked before the first trial, reported as ConfigError: part
    names against the task, the policy name, and the tree against the skills and the task."""
    from arch_bt.engine import POLICIES, Engine
    from arch_bt.errors import ConfigError, ConfigIssue
    from arch_bt.suite.spec import load_suite
    from arch_bt.tasks import load_task

    from arch_bt.engine.policies import PolicyError, make_policy, policy_option_problems

    task = load_task(suite.task)
    load_suite(suite.file, set(task.movable_parts))  # re-check part names with the real task
    if suite.policy.name not in POLICIES:
        raise ConfigError([ConfigIssue(suite.file, "policy", None,
                                       f"unknown policy {suite.policy.name!r}; expected one of: "
                                       f"{', '.join(sorted(POLICIES))}")])
    bad = policy_option_problems(suite.policy.name, suite.policy.options)
    if bad:
        raise ConfigError([ConfigIssue(suite.file, f"policy.options.{k}", None, why)
                           for k, why in bad])
    Engine(default_skills(suite.insert)).load(suite.tree, task=task)
    if not POLICIES[suite.policy.name].privileged and suite.policy.name != "keyboard":
        # built once here (a learned policy loads its checkpoint): a bad option value or file
        # is refused now, not inside every trial
        try:
            make_policy(suite.policy.name, _TaskOnly(task), seed=suite.seed,
                        **suite.policy.options)
        except PolicyError as e:
            raise ConfigError([ConfigIssue(suite.file, "policy", None, str(e))]) from None


class _TaskOnly:
    """What a non-privileged policy is built from, for checking a suite before its trials."""

    def __init__(self, task: Any):
        self.task = task
