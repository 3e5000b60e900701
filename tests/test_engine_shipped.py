"""The shipped trees (tasks/trees/*.yaml) load, build and run.

Without the simulator: against stand-in skills with the real skills' names and parameters, each
tree is validated and a Beam/Stool/FMB episode runs to success under the oracle. With the
simulator (``sim``): the real motion library and INSERT, in the PyBullet scene, oracle with true
poses, one seed per task."""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from functools import lru_cache

import pytest

from arch_bt.engine import Engine, EngineContext, TraceWriter, make_policy, read_trace, run_episode
from arch_bt.geometry import Pose
from arch_bt.skill import SkillResult, Violation
from arch_bt.tasks import load_task
from arch_bt.world import GroundTruthWorld
from tests.conftest import REPO
from tests.test_engine_fakes import FakeBackend, FakeGrasp, FakeInsert, FakePlace, PartParams

TREES = REPO / "tasks" / "trees"


@dataclass(frozen=True)
class GoalParams:
    goal: Pose


class FakeMove:
    name = "MOVE"
    Params = GoalParams

    def preconditions(self, ctx, p):
        return []

    def execute(self, ctx, p):
        for _ in range(4):
            yield
        return SkillResult.success()

    def postconditions(self, ctx, p):
        return []


class FakeReorient(FakeMove):
    """Stands the peg up (its pose turned upright) and keeps holding it."""

    name = "REORIENT"
    Params = PartParams

    def preconditions(self, ctx, p):
        return [] if ctx.world.state.held == p.part else [Violation("not_holding", "")]

    def execute(self, ctx, p):
        for _ in range(6):
            yield
        pos = ctx.backend.poses[p.part].position
        ctx.backend.poses[p.part] = Pose(pos)
        return SkillResult.success()


def stand_in_engine(jams=None) -> Engine:
    from arch_bt.skill import SkillRegistry

    reg = SkillRegistry()
    for s in (FakeGrasp(), FakeInsert(jams), FakePlace(), FakeMove(), FakeReorient()):
        reg.register(s)
    return Engine(reg)


@lru_cache(maxsize=None)
def task(name):
    return load_task(REPO / "tasks" / f"{name}.yaml")


@pytest.mark.parametrize("name", ["fmb", "beam", "stool"])
def test_shipped_tree_validates_and_builds(name):
    eng = stand_in_engine()
    tree = eng.load(TREES / f"{name}.yaml")
    assert tree.task.name == name and any(i.endswith("home.yaml") for i in tree.includes)
    built = eng.build(tree)
    assert any(n.type == "arbiter" for n in built.info.values())
    built.shutdown()


@pytest.mark.parametrize("name", ["fmb", "beam", "stool"])
def test_shipped_tree_runs_to_success_with_stand_in_skills(name, tmp_path):
    t = task(name)
    jams = {t.order[-1]: 1}  # one jam on the last part: the oracle must recover
    eng = stand_in_engine(jams)
    built = eng.build(eng.load(TREES / f"{name}.yaml"))
    be = FakeBackend(t)
    if name == "fmb":  # two pegs lying on their side: they need REORIENT
        for p in t.order[:2]:
            be.poses[p] = Pose(be.poses[p].position, (0.7071068, 0.0, 0.0, 0.7071068))
    ctx = EngineContext(be, GroundTruthWorld(be), t)
    out = io.StringIO()
    res = run_episode(built, ctx, make_policy("oracle", ctx), trace=TraceWriter(out))
    assert res.ok, res.reason
    assert ctx.world.state.done == set(t.movable_parts)
    (tmp_path / "t.jsonl").write_text(out.getvalue())
    trace = read_trace(tmp_path / "t.jsonl")
    skills = [d["choice"].split("(")[0] for d in trace.of_type("decision")]
    assert skills.count("INSERT") == len(t.movable_parts) + 1  # one retry after the jam
    if name == "fmb":
        assert skills.count("REORIENT") == 2
    assert trace.of_type("primitive_start")[-1]["skill"] == "MOVE"  # home at the end


# --- the real thing -----------------------------------------------------------------------------
def _real_skills():
    from arch_bt.cli import default_skill_registry

    reg = default_skill_registry()
    missing = [s for s in ("GRASP", "INSERT", "MOVE") if s not in reg]
    return reg, missing


def real_oracle_episode(name: str, seed: int, trace_path=None, horizon: int = 25_000,
                        parts: tuple[str, ...] | None = None):
    """Build the scene, the motion services and the context; run the shipped tree under the
    oracle with true poses (only ``parts`` spawned, when given). Returns (EpisodeResult, ctx)."""
    from arch_bt.backends.scene import build_scene
    from skills.motion import MotionServices

    reg, missing = _real_skills()
    if missing:
        raise RuntimeError(f"skills not available: {', '.join(missing)}")
    t = task(name)
    if parts:
        from arch_bt.tasks.restrict import restrict_task

        t = restrict_task(t, parts)
    eng = Engine(reg)
    built = eng.build(eng.load(TREES / f"{name}.yaml", task=t), task=t)
    scene = build_scene(t, seed=seed)
    try:
        services = MotionServices.build(t, seed=seed)
        ctx = EngineContext(scene.backend, GroundTruthWorld(scene.backend), t, motion=services)
        writer = TraceWriter.open(trace_path) if trace_path else None
        try:
            res = run_episode(built, ctx, make_policy("oracle", ctx), horizon=horizon,
                              trace=writer, seed=seed, world="ground_truth")
        finally:
            if writer:
                writer.close()
        return res, ctx
    finally:
        scene.close()


@pytest.mark.sim
@pytest.mark.parametrize("name,parts", [("beam", None), ("stool", ("leg_1", "foot_1")),
                                        ("fmb", ("hexagon",))],
                         ids=["beam", "stool-leg_1-foot_1", "fmb-hexagon"])
def test_oracle_episode_end_to_end_in_the_simulator(name, parts, tmp_path):
    """The shipped tree, real skills, oracle, true poses. FMB is evaluated per object, as in
    the paper; the Stool case assembles one leg and then its foot (the dependency). Episodes
    are reproducible, but the oracle's measured SR is below 100 % (see the suite reports), so
    the test asks for success within two seeds; every
    episode must end with a complete trace and a reason, never a crash."""
    _, missing = _real_skills()
    if missing:
        pytest.skip(f"real skills not available yet: {', '.join(missing)}")
    base = int(os.environ.get("ARCH_ENGINE_SEED", "0"))
    reasons = []
    for seed in (base, base + 1):
        path = tmp_path / f"{name}_{seed}.jsonl"
        res, ctx = real_oracle_episode(name, seed, path, parts=parts)
        trace = read_trace(path)
        assert trace.complete and trace.result["status"] == res.status
        if res.ok:
            assert ctx.world.state.done == set(parts or task(name).movable_parts)
            return
        assert res.reason, "a failed episode must say why"
        reasons.append(f"seed {seed}: {res.reason}")
    pytest.fail(f"{name}: no success in two seeds: {'; '.join(reasons)}")
