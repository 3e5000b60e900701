"""Collision world, planning and timing: plans are collision-free when re-checked densely, timed
trajectories respect every limit, failures come back as reasons."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from arch_bt.geometry import Pose
from arch_bt.tasks import load_task
from skills.planning import PlannerConfig, PlanStatus, densify
from skills.timing import TrackingMonitor, Trajectory, time_optimal, trapezoidal
from tests.conftest import REPO

DENSE = 0.005  # rad: the re-check resolution, finer than anything the planner used


@lru_cache(maxsize=None)
def fmb():
    return load_task(REPO / "tasks" / "fmb.yaml")


@pytest.fixture(scope="module")
def services():
    from skills.motion import MotionServices

    return MotionServices.build(fmb())  # parts at their goals: the board is full of pegs


def _blocked_pairs(mo, n, seed=0):
    """Collision-free start/goal pairs whose straight joint-space line collides."""
    rng = np.random.default_rng(seed)
    lo, hi = mo.robot.lower, mo.robot.upper
    out = []
    while len(out) < n:
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if mo.collision.in_collision(a) or mo.collision.in_collision(b):
            continue
        if mo.collision.first_invalid(densify(np.array([a, b]), 0.02)) >= 0:
            out.append((a, b))
    return out


def test_numpy_kinematics_matches_the_backend(backend):
    from arch_bt.kinematics import RobotModel

    model = RobotModel(backend.workcell)
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(model.lower, model.upper)
        dt, dr = model.tcp(q).distance_to(backend.forward_kinematics(q))
        assert dt < 1e-6 and dr < 1e-5


def test_collision_world_sees_the_board_and_allows_the_base_on_the_table(services):
    home = np.array(fmb().workcell.robot.home)
    assert not services.collision.in_collision(home)
    # a finger through the board: the board's top is at z = 0.05 m
    cw = services.collision
    cw.add_box("probe", (0.02, 0.02, 0.02), Pose((0.0, 0.0, 1.5)))
    try:
        assert cw.min_distance(home) > 0.05
        tcp = services.robot.tcp(home)
        cw.set_body_pose("probe", Pose(tuple(tcp.p.tolist())))  # between the open fingers
        assert not cw.in_collision(home)
        palm = services.robot.link_pose(home, "panda_hand")[:3, 3]
        cw.set_body_pose("probe", Pose(tuple(palm.tolist())))
        assert any("probe" in (p.a, p.b) for p in cw.collisions(home))
    finally:
        cw.set_body_pose("probe", Pose((0.0, 0.0, 1.5)))


@pytest.mark.parametrize("algorithm", ["rrtconnect", "prm"])
def test_plans_are_collision_free_when_rechecked_densely(services, algorithm):
    pairs = _blocked_pairs(services, 4, seed=3)
    for a, b in pairs:
        res = services.planner.plan(a, [b], algorithm, budget_checks=60_000)
        assert res.ok, res.message
        assert np.allclose(res.path[0], a) and np.allclose(res.path[-1], b)
        dense = densify(res.path, DENSE)
        assert services.collision.first_invalid(dense) == -1
        assert np.all(dense >= services.robot.lower - 1e-9) and np.all(dense <= services.robot.upper + 1e-9)


def test_prm_roadmap_is_reused_across_queries(services):
    pairs = _blocked_pairs(services, 2, seed=5)
    services.planner.plan(*pairs[0][:1], [pairs[0][1]], "prm", budget_checks=60_000)
    size = services.planner.roadmap_size
    assert size > 0
    services.planner.plan(pairs[1][0], [pairs[1][1]], "prm", budget_checks=60_000)
    assert services.planner.roadmap_size >= size


def test_planning_runs_in_bounded_slices(services):
    a, b = _blocked_pairs(services, 1, seed=7)[0]
    job = services.planner.start(a, [b], "rrtconnect", budget_checks=60_000)
    slices = 0
    while job.step() is PlanStatus.RUNNING:
        slices += 1
    assert job.result.ok
    assert job.result.slices >= 1
    # the work is counted: a slice ends at the first OMPL iteration past its quota of checks
    assert job.result.checks >= job.result.slices
    assert job.result.checks <= services.planner.config.check_budget + 5_000


def test_the_same_query_and_seed_give_the_same_path(services):
    """Budgets count validity checks and OMPL is re-seeded per query, so a plan does not
    depend on the machine's load or on what ran before it in the process."""
    a, b = _blocked_pairs(services, 1, seed=7)[0]
    paths = []
    for _ in range(2):
        services.planner.reseed(42)
        services.planner.plan(a, [b], "rrtconnect")  # a first query, then the one compared
        paths.append(services.planner.plan(a, [b], "rrtconnect").path)
    assert paths[0] is not None and np.array_equal(paths[0], paths[1])
    services.planner.reseed(43)
    services.planner.plan(a, [b], "rrtconnect")
    other = services.planner.plan(a, [b], "rrtconnect").path
    assert other is not None  # another seed still plans (and usually differently)


def test_exhausted_budget_is_no_plan(services):
    a, b = _blocked_pairs(services, 1, seed=9)[0]
    res = services.planner.plan(a, [b], "rrtconnect", budget_checks=1)
    assert res.status is PlanStatus.FAILED and res.reason == "no_plan"


def test_start_in_collision_is_collision(services):
    rng = np.random.default_rng(0)
    while True:
        q = rng.uniform(services.robot.lower, services.robot.upper)
        if services.collision.in_collision(q):
            break
    res = services.planner.plan(q, [np.array(fmb().workcell.robot.home)])
    assert res.reason == "collision"


def test_bad_planner_input_is_a_clear_error(services):
    from skills.planning import PlanningError

    with pytest.raises(PlanningError, match="unknown planner"):
        services.planner.start(np.zeros(7), [np.zeros(7)], "lazyprm")
    with pytest.raises(PlanningError, match="shape"):
        services.planner.start(np.zeros(6), [np.zeros(7)])
    with pytest.raises(PlanningError, match="unknown planner"):
        PlannerConfig(algorithm="rrt*")


# ---------------------------------------------------------------------------------- timing
def _limits():
    r = fmb().workcell.robot
    return np.array(r.velocity_limits), np.array(r.acceleration_limits)


@pytest.mark.parametrize("seed", range(4))
def test_timed_trajectories_respect_every_limit_at_every_sample(seed):
    vmax, amax = _limits()
    r = fmb().workcell.robot
    rng = np.random.default_rng(seed)
    W = rng.uniform(np.array(r.joint_lower) * 0.6, np.array(r.joint_upper) * 0.6, (2 + seed, 7))
    path = densify(W, 0.05)
    traj = time_optimal(path, vmax, amax, dt=0.008)
    rv, ra = traj.limit_ratios(vmax, amax)  # analytic and finite differences, every sample
    assert rv <= 1.0 and ra <= 1.0
    assert np.allclose(traj.q[0], W[0]) and np.allclose(traj.q[-1], W[-1], atol=1e-9)
    assert np.allclose(traj.qd[0], 0, atol=1e-6) and np.allclose(traj.qd[-1], 0, atol=1e-6)
    total, tz = trapezoidal(W, vmax, amax, dt=0.008)
    assert max(tz.limit_ratios(vmax, amax)) <= 1.0 + 1e-9
    assert tz.duration == pytest.approx(total, abs=0.008 * len(W))


def test_a_sub_milliradian_path_that_toppra_cannot_parametrise_is_still_timed():
    # a planner answer from a regrasp (start and goal 0.9 mrad apart): TOPP-RA returned None
    vmax, amax = _limits()
    path = np.array([[1.39365049, -0.80524999, -2.10738905, -2.10988331, -0.9914146, 2.30773809,
                      -1.7336719],
                     [1.39322997, -0.80508267, -2.10698399, -2.10998637, -0.99122958, 2.30752253,
                      -1.73453765]])
    traj = time_optimal(path, vmax, amax, dt=0.008)
    assert max(traj.limit_ratios(vmax, amax)) <= 1.0 + 1e-9
    assert np.allclose(traj.q[0], path[0]) and np.allclose(traj.q[-1], path[-1])


def test_tracking_monitor_trips_only_on_a_sustained_deviation():
    q = np.linspace(np.zeros(7), np.ones(7) * 0.5, 50)
    traj = Trajectory(0.008, q, np.zeros_like(q), np.zeros_like(q))
    mon = TrackingMonitor(bound=0.05, lag=3, patience=3)
    assert not any(mon.update(traj, k, q[max(0, k - 2)]) for k in range(50))  # lagging is fine
    mon = TrackingMonitor(bound=0.05, lag=3, patience=3)
    stuck = q[10]
    assert any(mon.update(traj, k, stuck) for k in range(10, 50))


def test_a_trimesh_body_collides_as_its_mesh_and_its_hole_stays_open(services):
    """A fixed receptacle that collides as its triangle mesh (static_trimesh) is an FCL BVH
    model in the planner's world: fingertips down its hole are free, in its material not."""
    from arch_bt.cad.mesh import extrude_region
    from arch_bt.cad.polygon import rectangle

    home = np.array(fmb().workcell.robot.home)
    cw = services.collision
    # a plate with a 160 mm hole, its top 5 mm above the TCP: the fingertips are in the hole
    block = extrude_region(rectangle(0.28, 0.28), [rectangle(0.16, 0.16)], -0.05, 0.005)
    tcp = services.robot.tcp(home).p
    cw.add_mesh("block", block.vertices, block.faces, Pose((0.0, 0.0, 1.5)))
    try:
        cw.set_body_pose("block", Pose(tuple(tcp.tolist())))
        assert not any("block" in (p.a, p.b) for p in cw.collisions(home))
        cw.set_body_pose("block", Pose(tuple((tcp + [0.1, 0.0, 0.0]).tolist())))  # material
        assert any("block" in (p.a, p.b) for p in cw.collisions(home))
    finally:
        cw.set_body_pose("block", Pose((0.0, 0.0, 1.5)))
