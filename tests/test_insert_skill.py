"""The INSERT skill: preconditions, success with release, and failures as values (jam, timeout).

Set-up uses the INSERT environment (the part is put in the open fingers, which then close on it:
set-up only); from there on everything is physics.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arch_bt.geometry import Pose
from arch_bt.skill import run_to_completion
from skills.insert.env import EnvWorld, InsertEnv, InsertEnvConfig
from skills.insert.scripted import ScriptedInsert
from skills.insert.skill import DEFAULT_CHECKPOINT, InsertParams, InsertSkill

pytestmark = pytest.mark.sim


class Ctx:
    def __init__(self, env: InsertEnv):
        self.backend, self.world, self.task = env.backend, EnvWorld(env), env.task


def setup(task="tasks/fmb.yaml", part="hexagon", noise_mm=0.0, clearance=1.5, seed=0):
    env = InsertEnv(replace(InsertEnvConfig(task=task, part=part).noise(noise_mm),
                            clearances_mm=None if clearance is None else (clearance,)))
    env.reset(seed=seed)
    return env, Ctx(env)


@pytest.fixture
def scripted():
    return InsertSkill(strategy=ScriptedInsert())


def test_preconditions_need_the_part_in_hand(scripted):
    env, ctx = setup()
    try:
        ctx.world.state.held = None
        v = scripted.preconditions(ctx, InsertParams("hexagon", goal=env.frames.goal))
        assert [x.reason for x in v] == ["not_holding"]
        r = run_to_completion(scripted.execute(ctx, InsertParams("hexagon", goal=env.frames.goal)), env.backend, 10)
        assert not r.ok and r.reason == "not_holding"
    finally:
        env.close()


def test_preconditions_need_the_prerequisites_assembled(scripted):
    env, ctx = setup(task="tasks/beam.yaml", part="foot_1", clearance=None)
    try:
        ctx.world.state.done.clear()  # leg_1 not yet in
        v = scripted.preconditions(ctx, InsertParams("foot_1", goal=env.frames.goal))
        assert [x.reason for x in v] == ["prerequisites"] and "leg_1" in v[0].message
    finally:
        env.close()


def test_preconditions_need_the_tip_at_a_pre_insert_pose(scripted):
    env, ctx = setup()
    try:
        far = env.frames.goal @ Pose((0.02, 0.0, 0.0))
        v = scripted.preconditions(ctx, InsertParams("hexagon", goal=far))
        assert [x.reason for x in v] == ["not_at_pre_insert"]
    finally:
        env.close()


def test_scripted_baseline_inserts_then_releases_and_retreats(scripted):
    env, ctx = setup(noise_mm=1.0)
    try:
        params = InsertParams("hexagon", goal=env.frames.goal)
        r = run_to_completion(scripted.execute(ctx, params), env.backend, 2000)
        assert r.ok, r
        assert "hexagon" in ctx.world.state.done and ctx.world.state.held is None
        assert env.backend.gripper_width() > 0.06  # opened
        assert scripted.postconditions(ctx, params) == []  # still home after the retreat
        tcp_to_part = env.backend.ee_pose().p[2] - env.backend.body_pose("hexagon").p[2]
        assert tcp_to_part > 0.06  # the hand went up without the part
    finally:
        env.close()


def test_pressing_beyond_the_jam_limit_fails_with_reason_jam(scripted):
    env, ctx = setup(clearance=1.0)
    try:
        off = env.frames.goal @ Pose((0.004, 0.0, 0.0))  # lands on the board surface
        r = run_to_completion(scripted.execute(ctx, InsertParams("hexagon", goal=off, jam_force=4.0)),
                              env.backend, 2000)
        assert not r.ok and r.reason == "jam", r
        assert "hexagon" not in ctx.world.state.done and ctx.world.state.held == "hexagon"
    finally:
        env.close()


def test_running_out_of_time_fails_with_reason_timeout(scripted):
    env, ctx = setup()
    try:
        r = run_to_completion(scripted.execute(ctx, InsertParams("hexagon", goal=env.frames.goal, timeout_s=0.3)),
                              env.backend, 2000)
        assert not r.ok and r.reason == "timeout" and "mm short" in r.message
    finally:
        env.close()


def test_halting_stops_the_arm_where_it_is(scripted):
    env, ctx = setup()
    try:
        run = scripted.execute(ctx, InsertParams("hexagon", goal=env.frames.goal))
        for _ in range(40):
            next(run)
            env.backend.step()
        run.close()
        assert np.allclose(env.backend.commanded_joint_positions, env.backend.joint_positions(), atol=1e-9)
    finally:
        env.close()


@pytest.mark.parametrize("task,part,clearance", [
    ("tasks/fmb.yaml", "hexagon", 1.5),  # the training peg
    ("tasks/fmb.yaml", "circle", 1.5),  # unseen peg
    ("tasks/beam.yaml", "leg_1", None),  # leg into a socket
    ("tasks/stool.yaml", "foot_1", None),  # foot onto a leg
])
def test_the_learned_policy_inserts_seen_and_unseen_joints(task, part, clearance):
    skill = InsertSkill(checkpoint=DEFAULT_CHECKPOINT)
    env, ctx = setup(task=task, part=part, noise_mm=1.0, clearance=clearance, seed=1)
    try:
        r = run_to_completion(skill.execute(ctx, InsertParams(part, goal=env.frames.goal, release=False)),
                              env.backend, 2000)
        assert r.ok, r
        assert part in ctx.world.state.done and ctx.world.state.held == part  # release=False keeps it
    finally:
        env.close()
