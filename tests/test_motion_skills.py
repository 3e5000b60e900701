"""The motion primitives in the simulator: each failure reason from a scenario built to cause
it, halting stops the arm, and GRASP / PLACE / REORIENT succeed by friction and gravity alone."""

from __future__ import annotations

import time
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from arch_bt.backends.scene import build_scene, spawn_items
from arch_bt.geometry import Pose
from arch_bt.skill import Outcome, SkillRegistry, SkillRegistryError, run_to_completion
from arch_bt.spawn import Placement, resting_pose, sample_placements
from arch_bt.tasks import load_task
from arch_bt.world import GroundTruthWorld
from skills.grasp import Grasp
from skills.motion import MotionContext, MotionServices
from skills.motion_library import register_motion_skills
from skills.move import Move
from skills.place import Place
from skills.reorient import Reorient
from tests.conftest import REPO

pytestmark = pytest.mark.sim

DOWN = (np.pi, 0.0, 0.0)  # TCP pointing at the table


@lru_cache(maxsize=None)
def task(name: str = "fmb"):
    return load_task(REPO / "tasks" / f"{name}.yaml")


@lru_cache(maxsize=None)
def services(name: str = "fmb") -> MotionServices:
    return MotionServices.build(task(name))


def isolated(t, part: str, orientation: str, seed: int) -> dict[str, Placement]:
    """``part`` alone in the grasp region; the others parked upright in a row at y = -0.62."""
    items = {i.name: i for i in spawn_items(t)}
    rng = np.random.default_rng(seed)
    pl = sample_placements([replace(items[part], orientations=(orientation,))],
                           t.workcell.grasp_region, rng)[0]
    out, k = {part: pl}, 0
    for n in t.movable_parts:
        if n != part:
            out[n] = Placement(n, resting_pose(items[n].vertices, "upright", (0.05 + 0.07 * k, -0.62), 0.0),
                               "upright")
            k += 1
    return out


@pytest.fixture
def scene_ctx(request):
    """(scene, ctx) for FMB with the given (part, orientation, seed) alone in the region."""
    part, orientation, seed = getattr(request, "param", ("hexagon", "upright", 0))
    t = task("fmb")
    scene = build_scene(t, placements=isolated(t, part, orientation, seed), settle_s=0.3)
    mo = services("fmb")
    mo.detach()
    world = GroundTruthWorld(scene.backend)
    mo.sync(world, scene.backend)
    yield scene, MotionContext(scene.backend, world, t, mo)
    mo.detach()
    scene.close()


def test_registry_holds_the_model_based_primitives_and_refuses_duplicates():
    reg = register_motion_skills(SkillRegistry())
    assert reg.names() == ["GRASP", "INSPECT", "MOVE", "PLACE", "REORIENT"]
    with pytest.raises(SkillRegistryError, match="already registered"):
        register_motion_skills(reg)


def test_move_reaches_its_goal(scene_ctx):
    scene, ctx = scene_ctx
    goal = Pose.from_xyz_rpy((0.5, 0.15, 0.25), DOWN)
    r = run_to_completion(Move().execute(ctx, Move.Params(goal)), scene.backend, 2000)
    assert r.ok, r.message
    assert scene.backend.ee_pose().distance_to(goal)[0] < 0.005


def test_unreachable_goal_is_no_ik_within_50_ms(scene_ctx):
    scene, ctx = scene_ctx
    for goal in (Pose.from_xyz_rpy((1.4, 0.0, 0.2), DOWN),  # beyond reach
                 Pose.from_xyz_rpy((0.0, 0.0, 1.15), DOWN)):  # at the edge, no IK
        steps = scene.backend.step_count
        # CPU time of this thread: the budget is the skill's work, not how busy the machine is
        # (wall time flaked when the 2 cores ran other jobs) nor what idle worker threads of
        # libraries loaded by earlier tests spend (process time read 57-71 ms after a PPO load)
        t0 = time.thread_time()
        run = Move().execute(ctx, Move.Params(goal))
        r = run_to_completion(run, scene.backend, 10)
        assert time.thread_time() - t0 < 0.05
        assert r.outcome is Outcome.FAILURE and r.reason == "no_ik", r.message
        assert scene.backend.step_count == steps  # refused before any motion


def test_goal_inside_an_obstacle_is_collision_before_any_motion(scene_ctx):
    scene, ctx = scene_ctx
    be = scene.backend
    q0, steps = be.joint_positions(), be.step_count
    goal = Pose.from_xyz_rpy((0.55, 0.16, 0.02), DOWN)  # inside the board
    assert [v.reason for v in Move().preconditions(ctx, Move.Params(goal))] == ["collision"]
    r = run_to_completion(Move().execute(ctx, Move.Params(goal)), be, 10)
    assert r.reason == "collision"
    assert be.step_count == steps and np.allclose(be.joint_positions(), q0)


def test_an_unmodelled_obstacle_is_a_tracking_error(scene_ctx):
    """A box exists in physics but not in the collision world: the arm runs into it."""
    scene, ctx = scene_ctx
    be = scene.backend
    from tests.conftest import box_part

    goal = Pose.from_xyz_rpy((0.5, 0.15, 0.25), DOWN)
    via = ctx.motion.robot.tcp(be.joint_positions()).p * 0.5 + goal.p * 0.5
    be.add_part("wall", box_part((0.12, 0.12, 0.12)), Pose(tuple(via.tolist())), fixed=True)
    r = run_to_completion(Move().execute(ctx, Move.Params(goal)), be, 2000)
    assert r.reason == "tracking_error", r.message


def test_halting_a_primitive_stops_the_arm(scene_ctx):
    scene, ctx = scene_ctx
    be = scene.backend
    run = Move().execute(ctx, Move.Params(Pose.from_xyz_rpy((0.5, 0.15, 0.25), DOWN)))
    moved = False
    for _ in range(200):
        next(run)
        be.step()
        if np.max(np.abs(be.joint_velocities())) > 0.3:
            moved = True
            break
    assert moved
    run.close()
    be.step(40)
    q = be.joint_positions()
    be.step(40)
    assert np.max(np.abs(be.joint_positions() - q)) < 1e-3
    assert np.max(np.abs(be.joint_velocities())) < 0.02


def test_grasp_then_place_an_upright_peg(scene_ctx):
    scene, ctx = scene_ctx
    be = scene.backend
    r = run_to_completion(Grasp().execute(ctx, Grasp.Params("hexagon")), be, 3000)
    assert r.ok, r.message
    assert ctx.world.state.held == "hexagon" and ctx.motion.held == "hexagon"
    assert be.body_pose("hexagon").p[2] > 0.06  # lifted
    start = scene.placements["hexagon"].pose
    target = Pose((0.42, -0.22, start.p[2]), start.orientation)
    r = run_to_completion(Place().execute(ctx, Place.Params("hexagon", target)), be, 3000)
    assert r.ok, r.message
    assert ctx.world.state.held is None
    assert be.body_pose("hexagon").distance_to(target)[0] < 0.005


def test_place_that_lands_early_keeps_the_part_and_fails_with_collision(scene_ctx):
    """The booked grasp has the peg 25 mm higher in the hand than it truly is (a bad in-hand
    estimate): the descent meets the table that far above the place pose. PLACE must not let go
    there; it backs up with the part still held, ``collision``."""
    scene, ctx = scene_ctx
    be = scene.backend
    r = run_to_completion(Grasp().execute(ctx, Grasp.Params("hexagon")), be, 3000)
    assert r.ok, r.message
    closed = be.gripper_width()
    world = _ShiftedWorld(be, "hexagon", (0.0, 0.0, 0.025))  # believed higher in the hand
    world.state.held = "hexagon"
    ctx = replace(ctx, world=world)
    start = scene.placements["hexagon"].pose
    target = Pose((0.42, -0.22, start.p[2]), start.orientation)
    r = run_to_completion(Place().execute(ctx, Place.Params("hexagon", target)), be, 3000)
    assert not r.ok and r.reason == "collision", r.message
    assert "above the place pose" in r.message and "still held" in r.message
    assert ctx.world.state.held == "hexagon"
    assert abs(be.gripper_width() - closed) < 0.003  # the fingers stayed closed on it
    assert be.body_pose("hexagon").p[2] > start.p[2] + 0.03  # lifted clear, in the hand


def test_a_put_down_spot_whose_descent_failed_is_not_chosen_again_for_that_part(scene_ctx):
    """The state that chose a spot is often unchanged after the failure (the part still held,
    the arm back above it): without a memory PLACE would choose, and fail at, the same spot."""
    scene, ctx = scene_ctx
    be = scene.backend
    r = run_to_completion(Grasp().execute(ctx, Grasp.Params("hexagon")), be, 3000)
    assert r.ok, r.message
    place, params = Place(), Place.Params("hexagon")
    first, v = place._targets(ctx, params)
    assert not v
    assert place._targets(ctx, params)[0][0] == first[0]  # the same state, the same spot
    place._spot["hexagon"] = first[0]  # as execute books it
    place._spot_failed(params)  # and its descent then failed
    second, v = place._targets(ctx, params)
    assert not v
    from skills.place import FAILED_SPOT_RADIUS
    assert np.linalg.norm(second[0].p[:2] - first[0].p[:2]) >= FAILED_SPOT_RADIUS
    r = run_to_completion(place.execute(ctx, params), be, 3000)  # a success forgets the failures
    assert r.ok, r.message
    assert "hexagon" not in place._failed


def test_reorient_approaches_the_fixture_away_from_its_wall_by_the_held_pose_uncertainty():
    """With an estimated in-hand pose (4 mm, 5 deg), PLACE's approach pose sits in front of the
    fixture's wall by the lateral bound plus the tilt over the peg's reach; with true poses it
    is straight above the stand pose."""
    import math
    from types import SimpleNamespace

    from skills.reorient import fixture_pose, slot_site

    t, reo = task("fmb"), Reorient()
    params = Reorient.Params("squarecircle")
    stand = Pose((0.3, 0.38, 0.06))
    away = (fixture_pose(SimpleNamespace(task=t)) @ slot_site()).rotation[:, 0]
    for unc, expected in (((0.0, 0.0), 0.0), ((0.004, math.radians(5.0)), None)):
        ctx = SimpleNamespace(task=t, world=SimpleNamespace(held_pose_uncertainty=unc))
        off = np.asarray(reo.place_params(ctx, params, stand).approach_offset)
        if expected == 0.0:
            assert np.allclose(off, 0.0)
        else:
            reach = np.max(np.linalg.norm(np.concatenate(t.geometry("squarecircle").collision), axis=1))
            assert np.allclose(off, away * (0.004 + reach * math.sin(math.radians(5.0))))
            assert off @ away > 0.008  # more than the 4 mm wall gap: clear of the wall's top edge


def test_grasp_of_an_assembled_or_held_part_violates_preconditions(scene_ctx):
    _, ctx = scene_ctx
    ctx.world.state.done.add("hexagon")
    assert [v.reason for v in Grasp().preconditions(ctx, Grasp.Params("hexagon"))] == ["precondition"]
    ctx.world.state.done.clear()
    ctx.world.state.held = "star"
    assert [v.reason for v in Grasp().preconditions(ctx, Grasp.Params("hexagon"))] == ["gripper_not_empty"]
    ctx.world.state.held = None


class _ShiftedWorld(GroundTruthWorld):
    """A world model whose estimate of one part is off by ``shift`` (a bad pose estimate)."""

    def __init__(self, backend, part, shift):
        super().__init__(backend)
        self._part, self._shift = part, np.asarray(shift, float)

    def part_pose(self, name):
        p = super().part_pose(name)
        if name != self._part:
            return p
        return Pose(tuple((p.p + self._shift).tolist()), p.orientation)


def test_a_wrong_pose_estimate_is_grasp_missed(scene_ctx):
    scene, ctx = scene_ctx
    world = _ShiftedWorld(scene.backend, "hexagon", (0.0, 0.06, 0.0))
    ctx = MotionContext(scene.backend, world, ctx.task, ctx.motion)
    r = run_to_completion(Grasp().execute(ctx, Grasp.Params("hexagon")), scene.backend, 3000)
    assert r.reason == "grasp_missed", r.message
    assert world.state.held is None


def test_a_feeble_grip_is_grasp_slip(scene_ctx):
    scene, ctx = scene_ctx
    r = run_to_completion(Grasp().execute(ctx, Grasp.Params("hexagon", force=0.3)), scene.backend, 3000)
    assert r.reason == "grasp_slip", r.message
    assert ctx.world.state.held is None


def test_foot_before_its_leg_violates_dependencies():
    t = task("beam")
    scene = build_scene(t, seed=0, settle_s=0.1)
    try:
        ctx = MotionContext(scene.backend, GroundTruthWorld(scene.backend), t, services("beam"))
        assert [v.reason for v in Grasp().preconditions(ctx, Grasp.Params("foot_1"))] == ["dependencies"]
    finally:
        scene.close()


@pytest.mark.parametrize("scene_ctx", [("hexagon", "side", 0)], indirect=True)
def test_reorient_stands_a_lying_peg_up_in_the_fixture_and_regrasps_it(scene_ctx):
    """(Known weakness, measured: over 20 lying placements of four pegs about 15 % of the
    releases in the fixture leave the peg wedged in the fingers, ``place_error``; which seeds fail
    shifts with any change in the solver's order of work, so this case is one that succeeds with
    and without resting-part freezing.)"""
    scene, ctx = scene_ctx
    r = run_to_completion(Reorient().execute(ctx, Reorient.Params("circle")), scene.backend, 8000)
    assert r.ok, r.message
    assert ctx.world.state.held == "circle"
    assert scene.backend.body_pose("circle").rotation[2, 2] > np.cos(np.radians(10))


@pytest.mark.parametrize("scene_ctx", [("hexagon", "side", 0)], indirect=True)
def test_reorient_of_a_part_held_by_a_grasp_that_cannot_stand_it_puts_it_down_and_regrasps(
        scene_ctx, monkeypatch):
    """A lying peg GRASPed first (a side grasp chosen for reach alone, as the learned FMB
    arbiter did) and then handed to REORIENT: when that grasp cannot stand it in the fixture,
    REORIENT puts it down and takes it again (here the first check is made to fail)."""
    scene, ctx = scene_ctx
    r = run_to_completion(Grasp().execute(ctx, Grasp.Params("hexagon")), scene.backend, 3000)
    assert r.ok and ctx.world.state.held == "hexagon", r.message
    reo, calls = Reorient(), []
    real = reo._reachable_stand

    def first_refused(*args):
        calls.append(1)
        return (None, "refused for the test") if len(calls) == 1 else real(*args)

    reo._reachable_stand = first_refused
    placed, real_place = [], Place.execute

    def spy(self, ctx_, params):
        placed.append(params.pose)
        return (yield from real_place(self, ctx_, params))

    monkeypatch.setattr(Place, "execute", spy)
    r = run_to_completion(reo.execute(ctx, Reorient.Params("hexagon")), scene.backend, 12000)
    assert r.ok, r.message
    assert placed[0] is None  # first a put-down (PLACE with no pose), then on as usual
    assert ctx.world.state.held == "hexagon"
    assert scene.backend.body_pose("hexagon").rotation[2, 2] > np.cos(np.radians(10))
