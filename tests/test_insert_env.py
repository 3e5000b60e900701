"""The INSERT training environment: a gymnasium env with honest physics and seeded resets."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from skills.insert.env import InsertEnv, InsertEnvConfig

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def env():
    e = InsertEnv(InsertEnvConfig(clearances_mm=(1.5, 2.0)))
    yield e
    e.close()


def test_it_passes_the_gymnasium_env_checker(env):
    check_env(env, skip_render_check=True)


def test_a_seeded_reset_reproduces_the_episode(env):
    env.reset(seed=7)
    a = (env.frames.goal, env.clearance_mm, env.backend.body_pose("hexagon"))
    env.reset(seed=8)
    env.reset(seed=7)
    b = (env.frames.goal, env.clearance_mm, env.backend.body_pose("hexagon"))
    assert a[0] == b[0] and a[1] == b[1]
    assert a[2].distance_to(b[2])[0] < 1e-4


def test_the_goal_error_stays_within_the_configured_bounds(env):
    for s in range(10):
        env.reset(seed=s)
        rel = env.true_goal.inverse() @ env.frames.goal
        assert np.abs(rel.p).max() < np.sqrt(3) * 0.003 + 0.0031  # about the tip, 75 mm lever
        assert env.true_goal.distance_to(env.frames.goal)[1] < np.radians(3.0) * np.sqrt(3) + 1e-6


def test_the_part_starts_held_by_friction_above_the_opening(env):
    obs, _ = env.reset(seed=3)
    h = obs[2] * 0.010
    cfg = env.config
    assert cfg.start_height[0] - 0.001 < h < cfg.start_height[1] + 0.001
    w0 = env.backend.gripper_width()
    env.step(np.zeros(6))
    assert abs(env.backend.gripper_width() - w0) < 5e-4  # fingers still on the part
    assert not env.last_info["success"]


def test_the_randomised_mass_stays_within_its_range_over_many_episodes(env):
    """The dynamics are re-drawn each episode relative to the part as built (a restored state
    keeps the last episode's): the scale never compounds."""
    lo, hi = env.config.mass_scale_range
    m0 = env._mass0
    for s in range(12):
        env.reset(seed=100 + s)
        m = env.backend.body_dynamics(env.part).mass
        assert lo * m0 - 1e-9 <= m <= hi * m0 + 1e-9
        assert env.config.friction_range[0] <= env.backend.body_dynamics(env.part).friction \
            <= env.config.friction_range[1]


def test_with_an_exact_goal_and_a_loose_hole_the_nominal_servo_alone_inserts():
    e = InsertEnv(replace(InsertEnvConfig().noise(0.0), clearances_mm=(2.0,), grasp_offset_m=0.0,
                          grasp_tilt_deg=0.0, base="servo"))
    try:
        e.reset(seed=0)
        for _ in range(e.max_policy_steps):
            _, r, term, trunc, info = e.step(np.zeros(6))
            if term or trunc:
                break
        assert info["success"], info
        assert r > 5.0  # the terminal bonus
    finally:
        e.close()


def test_a_goal_far_outside_the_clearance_is_blocked_without_ramming():
    e = InsertEnv(replace(InsertEnvConfig().noise(0.0), clearances_mm=(1.0,), max_seconds=2.0, base="servo"))
    try:
        e.reset(seed=0)
        e.retarget(e.frames.goal @ type(e.frames.goal)((0.006, 0.0, 0.0)))
        peak = 0.0
        for _ in range(e.max_policy_steps):
            _, _, term, trunc, info = e.step(np.zeros(6))
            peak = max(peak, info["peak_force"])
            if term or trunc:
                break
        assert not info["success"] and info["remaining"] > 0.04
        assert peak < e.config.jam_force  # the force-limited controller presses, never rams
    finally:
        e.close()


@pytest.mark.parametrize("bad,match", [
    (dict(goal_noise_m=-1.0), "goal noise"),
    (dict(clearances_mm=()), "clearances_mm"),
    (dict(friction_range=(1.0, 0.5)), "friction_range"),
    (dict(action_repeat=0), "action_repeat"),
])
def test_a_bad_config_names_what_was_expected(bad, match):
    with pytest.raises(ValueError, match=match):
        InsertEnvConfig(**bad)


def test_with_a_zero_residual_the_spiral_base_finds_a_hole_the_servo_misses():
    cfg = replace(InsertEnvConfig().noise(0.0), clearances_mm=(1.5,), max_seconds=8.0)
    outcomes = {}
    for base in ("servo", "spiral"):
        e = InsertEnv(replace(cfg, base=base))
        try:
            e.reset(seed=0)
            # the estimate is 3 mm off: twice the clearance
            e.retarget(e.frames.goal @ type(e.frames.goal)((0.003, 0.0, 0.0)))
            for _ in range(e.max_policy_steps):
                _, _, term, trunc, info = e.step(np.zeros(6))
                if term or trunc:
                    break
            outcomes[base] = info["success"]
        finally:
            e.close()
    assert outcomes == {"servo": False, "spiral": True}


def test_a_fixed_part_is_refused():
    with pytest.raises(ValueError, match="fixed"):
        InsertEnv(InsertEnvConfig(part="board"))


def test_a_leg_under_its_foot_stands_in_the_base_as_a_body_and_the_goal_follows_it():
    """As at run time: the foot's receptacle is a movable part, settled in its own socket."""
    e = InsertEnv(InsertEnvConfig(task="tasks/stool.yaml", part="foot_1"))
    try:
        assert "base" in e.backend.body_names()  # the leg's own receptacle, fixed
        e.reset(seed=0)
        leg = e.backend.body_pose("leg_1#0")
        nominal = e.task.world_pose("leg_1")
        assert leg.distance_to(nominal)[0] < 0.002  # standing in its socket, settled
        rel = leg.inverse() @ e.true_goal
        assert rel.distance_to(nominal.inverse() @ e.task.goal_pose("foot_1"))[0] < 1e-9
        e.backend.apply_force("leg_1#0", np.array([0.0, 0.0, 200.0]), duration_s=0.02)  # yank it
        e.backend.step(10)
        moved = e.backend.body_pose("leg_1#0")
        assert moved.p[2] > leg.p[2] + 0.001  # a body: the physics moves it
        assert (moved.inverse() @ e.true_goal).distance_to(rel)[0] < 1e-9  # the goal goes along
    finally:
        e.close()


def test_a_fixed_receptacle_on_request_is_where_the_task_assembles_it():
    e = InsertEnv(InsertEnvConfig(task="tasks/stool.yaml", part="foot_1", movable_receptacle=False))
    try:
        assert "base" not in e.backend.body_names()
        e.reset(seed=0)
        assert e.true_goal == e.task.goal_pose("foot_1")
        assert e.backend.body_pose("leg_1#0").distance_to(e.task.world_pose("leg_1"))[0] < 1e-9
    finally:
        e.close()
