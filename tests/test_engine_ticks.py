"""Tick semantics: one control step per tick, retries and repeats count, timeouts use engine
time, halting a running primitive closes its generator and stops the arm, conditions fail fast
with a reason, for_each follows the dependency order."""

from __future__ import annotations

import io
import textwrap
from dataclasses import dataclass

import pytest
from arch_bt.engine import TREE_SCHEMA, TraceWriter, read_trace, run_episode
from arch_bt.geometry import Pose
from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, Violation
from tests.conftest import REPO
from tests.test_engine_fakes import fake_context, fake_engine, write_tree

HEAD = f"schema: {TREE_SCHEMA}\ntask: {REPO}/tasks/beam.yaml\n"


def episode(tmp_path, body, jams=None, horizon=2000, ctx=None, engine=None):
    eng, count = engine or fake_engine(jams)
    tree = eng.build(eng.load(write_tree(tmp_path, HEAD + textwrap.dedent(body))))
    ctx = ctx or fake_context()
    out = io.StringIO()
    res = run_episode(tree, ctx, None, horizon=horizon, trace=TraceWriter(out))
    path = tmp_path / "trace.jsonl"
    path.write_text(out.getvalue())
    return res, count, ctx, read_trace(path)


def test_one_backend_step_per_tick_and_primitives_advance_one_step_per_tick(tmp_path):
    res, count, ctx, _ = episode(tmp_path, """
        root:
          sequence:
            memory: true
            children:
              - primitive: {skill: COUNT, params: {n: 10}}
              - primitive: {skill: COUNT, params: {n: 5}}
        """)
    assert res.ok and count.finished == 2
    # 15 yields = 15 ticks that step; the tick on which the last skill returns does not step
    assert ctx.backend.steps == 15 and res.ticks == 16


@pytest.mark.parametrize("attempts,expect_runs,ok", [(1, 1, False), (3, 3, False)])
def test_retry_runs_the_child_at_most_attempts_times(tmp_path, attempts, expect_runs, ok):
    res, count, _, trace = episode(tmp_path, f"""
        root:
          retry:
            attempts: {attempts}
            child: {{primitive: {{skill: COUNT, params: {{n: 2, fail: true}}}}}}
        """)
    assert res.ok is ok and count.started == expect_runs
    ends = trace.of_type("primitive_end")
    assert [e["reason"] for e in ends] == ["timeout"] * expect_runs


def test_retry_stops_at_the_first_success(tmp_path):
    res, count, _, trace = episode(tmp_path, """
        root:
          retry:
            attempts: 5
            child:
              fallback:
                memory: true
                children:
                  - condition: {check: done, params: {part: leg_1}}
                  - primitive: {skill: COUNT, params: {n: 2}}
        """)
    assert res.ok and count.started == 1


def test_repeat_needs_that_many_successes(tmp_path):
    res, count, _, _ = episode(tmp_path, """
        root:
          repeat: {times: 4, child: {primitive: {skill: COUNT, params: {n: 1}}}}
        """)
    assert res.ok and count.finished == 4


def test_timeout_counts_engine_time_and_halts_the_child(tmp_path):
    res, count, ctx, trace = episode(tmp_path, """
        root:
          timeout:
            seconds: 0.08   # 10 ticks at 125 Hz
            child: {primitive: {skill: COUNT, params: {n: 1000}}}
        """)
    assert not res.ok and "timeout: still running after 0.08 s" in res.reason
    assert res.ticks == 10 and count.closed == 1  # the generator's finally ran
    end = trace.of_type("primitive_end")[-1]
    assert end["outcome"] == "halted" and end["reason"] == "halted"


def test_halting_a_running_primitive_closes_the_generator_and_holds_the_arm(tmp_path):
    # a parallel: when the short failing branch fails, the long one is halted mid-run
    res, count, ctx, trace = episode(tmp_path, """
        root:
          parallel:
            policy: all
            children:
              - primitive: {skill: COUNT, params: {n: 500}}
              - primitive: {skill: COUNT, params: {n: 3, fail: true}}
        """)
    assert not res.ok and count.closed == 1 and count.finished == 1
    assert len(ctx.backend.commands) >= 2  # the skill's own stop + the engine's hold
    assert (ctx.backend.commands[-1] == ctx.backend.q).all()
    outcomes = sorted(e["outcome"] for e in trace.of_type("primitive_end"))
    assert outcomes == ["failure", "halted"]


def test_the_horizon_ends_the_episode_and_halts_what_runs(tmp_path):
    res, count, _, trace = episode(tmp_path, """
        root:
          primitive: {skill: COUNT, params: {n: 100000}}
        """, horizon=50)
    assert not res.ok and res.reason.startswith("horizon") and res.ticks == 50
    assert count.closed == 1 and trace.result["status"] == "failure"


def test_preconditions_fail_fast_with_the_reason_in_the_feedback(tmp_path):
    res, count, ctx, trace = episode(tmp_path, """
        root:
          primitive: {skill: INSERT, params: {part: leg_1}}
        """)
    assert not res.ok and res.ticks == 1 and ctx.backend.steps == 0
    assert "not_holding" in res.reason
    end = trace.of_type("primitive_end")[0]
    assert end["stage"] == "preconditions" and end["reason"] == "not_holding"


@dataclass(frozen=True)
class _P:
    x: int = 0


class _Liar:
    """Claims success but its postcondition disagrees; or raises mid-run."""

    Params = _P

    def __init__(self, name, raise_at=None):
        self.name, self.raise_at = name, raise_at

    def preconditions(self, ctx, params):
        return []

    def execute(self, ctx, params):
        for i in range(3):
            if i == self.raise_at:
                raise RuntimeError("encoder exploded")
            yield
        return SkillResult.success()

    def postconditions(self, ctx, params):
        return [Violation(Reason.PLACE_ERROR, "the part is not where it should be")]


def test_postconditions_and_skill_exceptions_become_failures_with_reasons(tmp_path):
    eng, count = fake_engine()
    eng.skills.register(_Liar("LIAR"))
    eng.skills.register(_Liar("BROKEN", raise_at=1))
    res, _, _, trace = episode(tmp_path, """
        root:
          sequence:
            memory: true
            children:
              - force_success: {child: {primitive: {skill: LIAR}}}
              - primitive: {skill: BROKEN}
        """, engine=(eng, count))
    ends = trace.of_type("primitive_end")
    assert (ends[0]["reason"], ends[0]["stage"]) == ("place_error", "postconditions")
    assert ends[1]["reason"] == "skill_error" and "encoder exploded" in ends[1]["message"]
    assert not res.ok and "BROKEN(): skill_error" in res.reason


def test_selector_without_memory_preempts_a_running_lower_priority_child(tmp_path):
    # the condition becomes true after leg_1 is booked done: the running COUNT is pre-empted
    eng, count = fake_engine()
    ctx = fake_context()

    class Booker:
        name = "BOOK"
        Params = _P

        def preconditions(self, c, p):
            return []

        def execute(self, c, p):
            for _ in range(3):
                yield
            c.world.state.mark_done("leg_1")
            yield
            yield
            return SkillResult.success()

        def postconditions(self, c, p):
            return []

    eng.skills.register(Booker())
    res, _, _, trace = episode(tmp_path, """
        root:
          parallel:
            policy: one
            children:
              - primitive: {skill: BOOK}
              - selector:
                  memory: false
                  children:
                    - condition: {check: done, params: {part: leg_1}}
                    - primitive: {skill: COUNT, params: {n: 1000}}
        """, engine=(eng, count), ctx=ctx)
    assert res.ok and count.closed == 1 and res.ticks < 10


def test_inverter_and_conditions(tmp_path):
    res, *_ = episode(tmp_path, """
        root:
          sequence:
            memory: true
            children:
              - inverter: {child: {condition: {check: holding}}}
              - condition: {check: gripper_empty}
              - inverter: {child: {condition: {check: inserted, params: {part: leg_1}}}}
              - condition: {check: ready, params: {part: leg_2}}
              - inverter: {child: {condition: {check: ready, params: {part: foot_1}}}}
        """)
    assert res.ok, res.reason


def test_for_each_runs_parts_in_dependency_order(tmp_path):
    res, _, ctx, trace = episode(tmp_path, """
        root:
          for_each:
            name: assemble
            over: [foot_1, leg_1, leg_2, foot_2]
            child:
              sequence:
                name: "assemble {part}"
                memory: true
                children:
                  - primitive: {skill: GRASP, params: {part: "{part}"}}
                  - primitive: {skill: INSERT, params: {part: "{part}"}}
        """)
    assert res.ok, res.reason
    order = [s["params"]["part"] for s in trace.of_type("primitive_start")
             if s["skill"] == "INSERT"]
    assert order == ["leg_1", "leg_2", "foot_1", "foot_2"]  # task order, not the list's
    names = {n["name"] for n in trace.header["nodes"]}
    assert {"assemble leg_1", "assemble foot_2"} <= names


def test_for_each_fails_naming_the_failed_and_the_blocked_parts(tmp_path):
    res, *_ = episode(tmp_path, """
        root:
          for_each:
            on_failure: continue
            child:
              sequence:
                memory: true
                children:
                  - primitive: {skill: GRASP, params: {part: "{part}"}}
                  - primitive: {skill: INSERT, params: {part: "{part}"}}
        """, jams={"leg_1": 99})
    assert not res.ok
    assert "failed: leg_1" in res.reason and "foot_1 (needs leg_1)" in res.reason


@dataclass(frozen=True)
class _PoseP:
    target: Pose


class _Reach:
    name = "REACH"
    Params = _PoseP

    def preconditions(self, ctx, params):
        return []

    def execute(self, ctx, params):
        yield
        return SkillResult.success()

    def postconditions(self, ctx, params):
        return []


def test_a_reference_that_cannot_be_resolved_is_a_bad_params_failure(tmp_path):
    eng, count = fake_engine()
    eng.skills.register(_Reach())
    ctx = fake_context()
    del ctx.backend.poses["leg_2"]  # the world model cannot say where leg_2 is
    res, _, _, trace = episode(tmp_path, """
        root:
          for_each:
            over: [leg_2]
            child: {primitive: {skill: REACH, params: {target: "{part.pose}"}}}
        """, engine=(eng, count), ctx=ctx)
    assert not res.ok and "bad_params" in res.reason
    assert trace.of_type("primitive_end")[0]["stage"] == "params"


def test_robot_in_collision_asks_the_motion_services_collision_world(tmp_path):
    class World:  # stands in for skills.motion.MotionServices (FCL)
        def __init__(self):
            self.synced = 0
            self.collision = self

        def sync(self, world, backend):
            self.synced += 1

        def collisions(self, q, width):
            return ["panda_hand<->table"]

    ctx = fake_context()
    ctx.motion = World()
    res, *_ = episode(tmp_path, """
        root:
          condition: {check: robot_in_collision}
        """, ctx=ctx)
    assert res.ok and ctx.motion.synced == 1
    ctx2 = fake_context()
    res2, *_ = episode(tmp_path, "root:\n  condition: {check: robot_in_collision}\n", ctx=ctx2)
    assert not res2.ok and "no collision world" in res2.reason
