"""Small fakes for the engine tests (no simulator): a backend, and skills that implement
arch_bt/skill.py exactly. Imported by the tests/test_engine_*.py modules; holds no tests."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from arch_bt.backend import Contact
from arch_bt.engine import Engine, EngineContext
from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import SkillRegistry, SkillResult, Violation
from arch_bt.world import GroundTruthWorld
from tests.conftest import REPO


class FakeBackend:
    """Just enough of the Backend protocol: poses are a dict, the arm a 7-vector."""

    control_dt = 0.008

    def __init__(self, task=None):
        self.steps = 0
        self.q = np.zeros(7)
        self.commands: list[np.ndarray] = []
        self.poses: dict[str, Pose] = {}
        self.held: str | None = None
        if task is not None:
            for i, name in enumerate(task.movable_parts):
                self.poses[name] = Pose((0.4 + 0.05 * i, -0.3, 0.02))
            for name in task.fixed_parts:
                self.poses[name] = task.fixed_pose(name)

    @property
    def sim_time(self):
        return self.steps * self.control_dt

    @property
    def step_count(self):
        return self.steps

    def step(self, n=1):
        self.steps += n

    def joint_positions(self):
        return self.q.copy()

    def command_joint_positions(self, q, qd=None):
        self.commands.append(np.asarray(q, float).copy())

    def ee_pose(self):
        return Pose((0.3, 0.0, 0.4), (1.0, 0.0, 0.0, 0.0))

    def forward_kinematics(self, q):
        return self.ee_pose()

    def gripper_width(self):
        return 0.03 if self.held else 0.08

    def wrench(self):
        return np.zeros(6)

    def body_pose(self, name):
        return self.poses[name]

    def contacts(self, a, b=None):
        if b == "robot" and self.held == a:
            return [Contact(a, "robot", -1, 9, np.zeros(3), np.zeros(3), 0.0, 20.0)]
        return []


@dataclass(frozen=True)
class CountParams:
    n: int = 3
    fail: bool = False


class Count:
    """Runs ``n`` steps, then succeeds (or fails with ``timeout``). Records halts."""

    name = "COUNT"
    Params = CountParams

    def __init__(self):
        self.started = 0
        self.closed = 0
        self.finished = 0

    def preconditions(self, ctx, params):
        return [] if params.n >= 0 else [Violation(Reason.PRECONDITION, "n must be >= 0")]

    def execute(self, ctx, params):
        self.started += 1
        done = False
        try:
            for _ in range(params.n):
                yield
            done = True
            if params.fail:
                return SkillResult.failure(Reason.TIMEOUT, "told to fail")
            return SkillResult.success()
        finally:
            if done:
                self.finished += 1
            else:
                self.closed += 1
                ctx.backend.command_joint_positions(ctx.backend.joint_positions())

    def postconditions(self, ctx, params):
        return []


@dataclass(frozen=True)
class PartParams:
    part: str


class FakeGrasp:
    """Closes on ``part`` after 3 steps (books it as held); fails the first ``misses[part]``
    times (reason ``no_ik``)."""

    name = "GRASP"
    Params = PartParams

    def __init__(self, misses: dict[str, int] | None = None):
        self.misses = dict(misses or {})

    def preconditions(self, ctx, params):
        held = ctx.world.state.held
        if held is not None and held != params.part:
            return [Violation("gripper_not_empty", f"holding {held}")]
        missing = [p for p in ctx.task.prerequisites(params.part) if p not in ctx.world.state.done]
        if missing:
            return [Violation("prerequisites", f"needs {', '.join(missing)}")]
        return []

    def execute(self, ctx, params):
        for _ in range(3):
            yield
        if self.misses.get(params.part, 0) > 0:
            self.misses[params.part] -= 1
            return SkillResult.failure("no_ik", f"cannot reach {params.part}")
        ctx.world.state.held = params.part
        ctx.backend.held = params.part
        return SkillResult.success()

    def postconditions(self, ctx, params):
        return []


class FakeInsert:
    """Jams the first ``jams[part]`` times, then puts the part at its goal and releases it."""

    name = "INSERT"
    Params = PartParams

    def __init__(self, jams: dict[str, int] | None = None):
        self.jams = dict(jams or {})

    def preconditions(self, ctx, params):
        if ctx.world.state.held != params.part:
            return [Violation("not_holding", f"not holding {params.part}")]
        return []

    def execute(self, ctx, params):
        for _ in range(5):
            yield
        if self.jams.get(params.part, 0) > 0:
            self.jams[params.part] -= 1
            return SkillResult.failure("jam", f"{params.part} jammed", force=42.0)
        ctx.backend.poses[params.part] = ctx.task.goal_pose(params.part)
        ctx.world.state.mark_done(params.part)
        ctx.world.state.held = None
        ctx.backend.held = None
        return SkillResult.success()

    def postconditions(self, ctx, params):
        return []


@dataclass(frozen=True)
class PlaceParams:
    part: str
    pose: Pose | None = None  # None: put down anywhere free (as the real PLACE)


class FakePlace:
    """Lets go of the held part where it is (two steps)."""

    name = "PLACE"
    Params = PlaceParams

    def preconditions(self, ctx, params):
        if ctx.world.state.held != params.part:
            return [Violation("not_holding", f"not holding {params.part}")]
        return []

    def execute(self, ctx, params):
        yield
        yield
        ctx.world.state.held = None
        ctx.backend.held = None
        return SkillResult.success()

    def postconditions(self, ctx, params):
        return []


class Wiggle:
    """A 'recovery' primitive: two steps, always succeeds."""

    name = "WIGGLE"
    Params = PartParams

    def preconditions(self, ctx, params):
        return []

    def execute(self, ctx, params):
        yield
        yield
        return SkillResult.success()

    def postconditions(self, ctx, params):
        return []


@lru_cache(maxsize=None)
def beam_task():
    from arch_bt.tasks import load_task

    return load_task(REPO / "tasks" / "beam.yaml")


def fake_engine(jams=None, misses=None):
    reg = SkillRegistry()
    count = Count()
    for s in (count, FakeGrasp(misses), FakeInsert(jams), Wiggle()):
        reg.register(s)
    return Engine(reg), count


def fake_context(task=None):
    task = task or beam_task()
    be = FakeBackend(task)
    return EngineContext(be, GroundTruthWorld(be), task)


def write_tree(tmp_path, text: str, name: str = "tree.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p
