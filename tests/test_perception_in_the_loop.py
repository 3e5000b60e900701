"""Perception in the loop (issue 17): beliefs with their source, the arm's own occlusion,
looking again before acting, assembled parts known from the assembly's geometry, the oracle
acting on what the robot believes, re-estimation after a failure, and the report's table of
estimation errors when acting."""

from __future__ import annotations

import io
import json
import textwrap
from dataclasses import replace

import numpy as np
import pytest

from arch_bt.engine import OraclePolicy, TraceWriter, read_trace, run_episode
from arch_bt.engine.arbiter import Observation, Option
from arch_bt.geometry import Pose
from arch_bt.skill import Violation
from arch_bt.suite.pose_errors import error_table, trace_samples
from tests.conftest import REPO
from tests.test_engine_fakes import fake_context, fake_engine, write_tree


def _opt(skill, part="leg_1", ok=True, why="collision"):
    return Option(f"{skill}({part})", skill.lower(), 0, skill, {"part": part}, {"part": part}, ok,
                  () if ok else (Violation(why, "infeasible"),))


def _obs(held, trigger="after_success"):
    return Observation(0, 0.0, Pose(), 0.03, np.zeros(6), held, frozenset(), {}, trigger)


def test_oracle_puts_the_part_down_when_its_insertion_cannot_start():
    ctx = fake_context()
    ctx.backend.held = "leg_1"
    ctx.world.state.held = "leg_1"
    d = OraclePolicy(ctx).decide(_obs("leg_1"), [_opt("INSERT", ok=False), _opt("PLACE")], [])
    assert d.choice == "PLACE(leg_1)" and "infeasible" in d.reason
    d = OraclePolicy(ctx).decide(_obs("leg_1"), [_opt("INSERT"), _opt("PLACE")], [])
    assert d.choice == "INSERT(leg_1)"  # feasible: insert first


def test_oracle_grasps_again_a_part_the_robot_believes_it_lost():
    """The fingers truly hold leg_1, but GRASP judged the grasp slipped: the robot believes its
    hand is empty, so the oracle (which knows better) still acts on that belief."""
    ctx = fake_context()
    ctx.backend.held = "leg_1"  # the truth
    ctx.world.state.held = None  # the booking
    options = [_opt("GRASP"), _opt("INSERT", ok=False, why="not_holding"),
               _opt("PLACE", ok=False, why="not_holding")]
    d = OraclePolicy(ctx).decide(_obs(None, "after_failure"), options, [])
    assert d.choice == "GRASP(leg_1)" and "does not believe" in d.reason


ARBITER = textwrap.dedent(f"""\
    schema: arch-bt/tree/1
    task: {REPO}/tasks/beam.yaml
    root:
      arbiter:
        name: assemble
        args: {{part: pending_parts}}
        until: {{condition: {{check: all_done}}}}
        max_decisions: 40
        max_failures: 3
        options:
          - primitive: {{skill: GRASP, params: {{part: "{{part}}"}}}}
          - primitive: {{skill: INSERT, params: {{part: "{{part}}"}}}}
    """)


def test_the_arbiter_re_estimates_after_every_failed_primitive(tmp_path):
    eng, _ = fake_engine(jams={"leg_2": 2})
    tree = eng.build(eng.load(write_tree(tmp_path, ARBITER)))
    ctx = fake_context()
    calls = []
    ctx.world.refresh = lambda names=None: calls.append(names)
    res = run_episode(tree, ctx, OraclePolicy(ctx), trace=TraceWriter(io.StringIO()), seed=1)
    assert res.ok
    assert calls == [None, None]  # two jams, two full re-estimations, nothing else


def _snapshot(at, part, est, truth, sources, held=None):
    return {"type": "snapshot", "at": at, "part": part, "t": 1.0, "held": held,
            "estimated": est, "parts": truth, "sources": sources}


def test_the_error_table_groups_by_moment_role_and_source(tmp_path):
    q = [0.0, 0.0, 0.0, 1.0]
    truth = {"leg_1": [0.5, 0.1, 0.06, *q], "foot_1": [0.4, 0.0, 0.02, *q]}
    est = {"leg_1": [0.503, 0.1, 0.058, *q], "foot_1": [0.4, 0.0, 0.02, *q]}
    recs = [_snapshot("GRASP start", "foot_1", est, truth, {"foot_1": "camera", "leg_1": "assembled"}),
            _snapshot("INSERT start", "foot_1", est, truth, {"foot_1": "hand", "leg_1": "assembled"},
                      held="foot_1")]
    p = tmp_path / "trace.jsonl"
    p.write_text("\n".join(json.dumps(r) for r in recs))
    samples = trace_samples(p, {"foot_1": "leg_1", "leg_1": "base"})
    rows = {(r["at"], r["role"], r["source"]): r for r in error_table(samples)}
    assert set(rows) == {("GRASP start", "part", "camera"), ("INSERT start", "part", "hand"),
                         ("INSERT start", "receptacle", "assembled")}
    r = rows[("INSERT start", "receptacle", "assembled")]
    assert r["median_mm"] == pytest.approx(np.hypot(3.0, 2.0), abs=1e-6)
    assert r["median_xy_mm"] == pytest.approx(3.0, abs=1e-6)
    assert r["median_z_mm"] == pytest.approx(-2.0, abs=1e-6)  # believed lower than true
    assert rows[("GRASP start", "part", "camera")]["median_mm"] == pytest.approx(0.0)


# ---------------------------------------------------------------- with the simulator

def _beam():
    from arch_bt.backends.scene import build_scene
    from arch_bt.tasks import load_task

    task = load_task(REPO / "tasks" / "beam.yaml")
    return task, build_scene(task, seed=0)


def _hover_over(be, pose: Pose, height: float):
    from skills.cartesian import move_linear

    ee = be.ee_pose()
    move_linear(be, Pose((float(pose.p[0]), float(pose.p[1]), float(pose.p[2] + height)),
                         ee.orientation), speed=0.3)


@pytest.mark.sim
def test_an_estimate_of_a_part_the_arm_hides_does_not_replace_the_belief():
    from perception.world import PerceptionWorld, PoseSource

    task, scene = _beam()
    try:
        be = scene.backend
        world = PerceptionWorld(be, task)
        before = world.belief("leg_1")
        assert before.source is PoseSource.CAMERA and not world.needs_look("leg_1")
        _hover_over(be, be.body_pose("leg_1"), 0.12)  # the hand between camera and leg
        world.refresh(["leg_1"])
        after = world.belief("leg_1")
        assert not world.seen("leg_1") and after.occlusion > world.max_occlusion
        assert after.pose.distance_to(before.pose)[0] < 1e-12  # kept
        assert after.stale and world.needs_look("leg_1")
        be.command_joint_positions(np.array(task.workcell.robot.home))
        be.step(250)  # the arm back out of the view
        world.refresh(["leg_1"])
        assert world.seen("leg_1") and not world.needs_look("leg_1")
        assert world.belief("leg_1").occlusion <= world.max_occlusion
    finally:
        scene.close()


@pytest.mark.sim
def test_an_assembled_part_is_where_its_goal_is_until_the_camera_contradicts_it():
    """Booked home, a part's belief is its goal; each camera check records whether the view
    contradicts that, and only ``unbook_after`` contradicting checks in a row withdraw it."""
    from perception.world import PerceptionWorld, PoseSource

    task, scene = _beam()
    try:
        be = scene.backend
        world = PerceptionWorld(be, task)
        truth = be.body_pose("leg_1")
        booked = Pose(tuple((truth.p + [0.0, 0.0, 0.004]).tolist()), truth.orientation)
        world.state.mark_done("leg_1")
        world.assembled("leg_1", booked)
        world.refresh()
        b = world.belief("leg_1")
        assert b.source is PoseSource.ASSEMBLED and b.pose.distance_to(booked)[0] < 1e-12
        assert world.contradicted("leg_1") is None and "leg_1" in world.state.done
        # the part is elsewhere (moved here as test set-up): the check records it; by default
        # the booking stands (false contradictions measured on the Stool), and with
        # unbook_after = N the camera withdraws it after N contradicting checks in a row
        be.reset_body_pose("leg_1", Pose(tuple((truth.p + [0.05, 0.0, 0.0]).tolist()),
                                         truth.orientation))
        world.refresh(["leg_1"])
        assert world.contradicted("leg_1")["lateral_m"] > 0.04 and "leg_1" in world.state.done
        # every booked part's last check is there for the trace, contradicting or not
        checks = world.camera_checks()
        assert checks["leg_1"]["contradicts"] and checks["leg_1"]["seen"]
        assert checks["leg_1"]["in_a_row"] == 1
        checks["leg_1"]["contradicts"] = False  # a copy: the trace cannot change the world
        assert world.contradicted("leg_1") is not None
        be.reset_body_pose("leg_1", truth)  # back home: a check that agrees ends the run
        world.refresh(["leg_1"])
        assert world.camera_checks()["leg_1"]["in_a_row"] == 0
        be.reset_body_pose("leg_1", Pose(tuple((truth.p + [0.05, 0.0, 0.0]).tolist()),
                                         truth.orientation))
        world.refresh(["leg_1"])
        assert world.camera_checks()["leg_1"]["in_a_row"] == 1
        world.unbook_after = 3
        world.refresh(["leg_1"])  # the second in a row: not yet
        assert world.camera_checks()["leg_1"]["in_a_row"] == 2 and "leg_1" in world.state.done
        world.refresh(["leg_1"])  # the third: withdrawn
        assert "leg_1" not in world.state.done
        assert world.belief("leg_1").source is PoseSource.CAMERA
    finally:
        scene.close()


@pytest.mark.sim
def test_grasp_looks_again_at_a_part_it_last_saw_under_the_arm(tmp_path):
    """A belief marked stale (the arm hid the part when it was asked for) makes GRASP move the
    arm out of the view and estimate again before planning: the trace's GRASP result says it
    looked, and the grasp is planned on a camera pose."""
    from arch_bt.engine import Clock, Engine, EngineContext, EventBus
    from perception.world import PerceptionWorld
    from skills.library import default_skills
    from skills.motion import MotionServices

    task, scene = _beam()
    try:
        be = scene.backend
        world = PerceptionWorld(be, task)
        _hover_over(be, be.body_pose("leg_1"), 0.12)
        world.refresh(["leg_1"])
        assert world.needs_look("leg_1")
        tree_file = write_tree(tmp_path, textwrap.dedent(f"""\
            schema: arch-bt/tree/1
            task: {REPO}/tasks/beam.yaml
            root:
              primitive: {{skill: GRASP, params: {{part: leg_1}}}}
            """))
        engine = Engine(default_skills())
        tree = engine.build(engine.load(tree_file, task=task), task=task)
        clock = Clock(float(be.control_dt))
        ctx = EngineContext(be, world, task, motion=MotionServices.build(task, seed=0),
                            clock=clock, events=EventBus(clock))
        out = tmp_path / "t.jsonl"
        with open(out, "w") as f:
            res = run_episode(tree, ctx, None, trace=TraceWriter(f), seed=0, horizon=4000)
        assert res.ok, res.reason
        end = read_trace(out).of_type("primitive_end")[-1]
        assert end["details"]["looked"] is True and end["details"]["pose_source"] == "camera"
        assert world.state.held == "leg_1"
    finally:
        scene.close()


# ---------------------------------------------------------------- symmetric parts' frames

def test_a_symmetric_part_s_frame_is_a_label_not_an_error():
    import math

    from arch_bt.cad.fmb import fmb_peg
    from arch_bt.geometry import symmetric_rotation_angle

    star, hexagon = fmb_peg("star"), fmb_peg("hexagon")
    turned = Pose.from_xyz_rpy((0, 0, 0), (0, 0, math.radians(144))).rotation
    assert symmetric_rotation_angle(np.eye(3), turned, star.z_symmetry_order) == pytest.approx(0, abs=1e-9)
    assert symmetric_rotation_angle(np.eye(3), turned, 1) == pytest.approx(math.radians(144))
    upside_down = hexagon.flip.rotation
    assert symmetric_rotation_angle(np.eye(3), upside_down, 6, hexagon.flip.rotation) == pytest.approx(0, abs=1e-9)
    assert symmetric_rotation_angle(np.eye(3), upside_down, 6) == pytest.approx(math.pi)
    tilted = Pose.from_xyz_rpy((0, 0, 0), (math.radians(10), 0, 0)).rotation
    assert symmetric_rotation_angle(np.eye(3), tilted, 0, hexagon.flip.rotation) == pytest.approx(math.radians(10))


def test_a_flip_symmetric_peg_seated_upside_down_is_inserted():
    from arch_bt.tasks.joints import insertion_error
    from arch_bt.tasks import load_task

    task = load_task(REPO / "tasks" / "fmb.yaml")
    ctx = fake_context(task)
    goal = task.goal_pose("hexagon")
    ctx.backend.poses["hexagon"] = goal @ task.geometry("hexagon").flip
    assert insertion_error(task, ctx.world, "hexagon").within(task.part("hexagon").tolerances)
    ctx.backend.poses["3prong"] = task.goal_pose("3prong") @ Pose((0, 0, 0), (1.0, 0, 0, 0))
    assert not insertion_error(task, ctx.world, "3prong").within(task.part("3prong").tolerances)


@pytest.mark.parametrize("shape", ["hexagon", "star", "3prong"])
def test_every_stand_pose_in_the_fixture_stands_the_same_object_against_the_wall(shape):
    """The alternatives REORIENT tries (each symmetric turn, and end for end where the shape
    allows) are the same object, tip down on the plate, ``wall_gap`` from the wall."""
    from scipy.spatial import cKDTree

    from arch_bt.tasks import load_task
    from skills.reorient import Reorient, fixture_pose, slot_site

    task = load_task(REPO / "tasks" / "fmb.yaml")
    ctx = fake_context(task)
    geom = task.geometry(shape)
    params = Reorient.Params(shape)
    poses = Reorient().stand_poses(ctx, params, Pose())
    n = geom.z_symmetry_order or 4
    assert len(poses) == n * (2 if geom.flip_symmetric else 1)
    from perception.models import model_from_geometry

    surface = model_from_geometry(geom, spacing_m=0.0006, detect_symmetry=False).points
    away = (fixture_pose(ctx) @ slot_site()).rotation[:, 0]  # from the wall into the fixture
    clouds = [P.transform_points(surface) for P in poses]
    ref = cKDTree(clouds[0] - clouds[0].mean(axis=0))
    for c in clouds:
        d, _ = ref.query(c - c.mean(axis=0))
        assert float(np.percentile(d, 99)) < 1.0e-3, f"{shape}: another shape ({np.max(d) * 1e3:.1f} mm)"
        assert float(c[:, 2].min()) == pytest.approx(float(clouds[0][:, 2].min()), abs=1e-4)
        assert float((c @ away).min()) == pytest.approx(float((clouds[0] @ away).min()), abs=1e-3)


def test_oracle_regrasps_when_the_robot_s_idea_of_its_grasp_is_wrong():
    """The part turned in the fingers (or was grasped from a poor estimate): the oracle reads
    the true grasp, sees the robot's belief is off, and has it put the part down and regrasp
    rather than insert from a grasp that cannot work."""
    ctx = fake_context()
    be = ctx.backend
    be.held = "leg_1"
    ctx.world.state.held = "leg_1"
    truth = be.body_pose("leg_1")
    options = [_opt("INSERT"), _opt("PLACE")]

    def obs(believed):
        return Observation(0, 0.0, be.ee_pose(), 0.03, np.zeros(6), "leg_1", frozenset(),
                           {"leg_1": believed}, "after_success")

    d = OraclePolicy(ctx).decide(obs(truth), options, [])
    assert d.choice == "INSERT(leg_1)"
    slid = Pose(tuple((truth.p + [0.0, 0.0, 0.006]).tolist()), truth.orientation)
    d = OraclePolicy(ctx).decide(obs(slid), options, [])
    assert d.choice == "PLACE(leg_1)" and "believes" in d.reason


@pytest.mark.sim
def test_a_clear_but_poor_estimate_replaces_a_guess_not_a_good_estimate():
    """Where the hand let go is a guess (the part may have tipped over since): a clear view's
    estimate, even a poor one, replaces it. A good camera belief is not replaced by a poor
    estimate."""
    from perception.estimator import PoseEstimate
    from perception.support import onto_table
    from perception.world import PerceptionWorld, PoseSource

    task, scene = _beam()
    try:
        world = PerceptionWorld(scene.backend, task)
        good = world.part_pose("leg_1")
        fallen = Pose(tuple((good.p + [0.03, 0.0, -0.03]).tolist()), (0.7071068, 0.0, 0.0, 0.7071068))
        # lying on the table (an estimate sunk into it or floating would be moved onto it)
        fallen = onto_table(fallen, world.estimator.models["leg_1"].points, [])[0]
        real = world.estimator.estimate
        world.estimator.estimate = lambda obs, n: (PoseEstimate(
            n, fallen, 0.7, 0.002, 0.25, 300, True, ("inconsistent_view",), 0.01)
            if n == "leg_1" else real(obs, n))
        world.refresh(["leg_1"])  # a good camera belief: kept
        assert world.belief("leg_1").pose.distance_to(good)[0] < 1e-12
        world.state.held = "leg_1"  # booked held, then released where the hand is: a guess
        world.state.held = None
        assert world.belief("leg_1").source is PoseSource.RELEASED
        world.refresh(["leg_1"])  # the arm is out of the view: the camera's pose wins
        b = world.belief("leg_1")
        assert b.source is PoseSource.CAMERA and b.pose.distance_to(fallen)[0] < 1e-12
        assert b.confidence < 0.6 and not world.needs_look("leg_1")
    finally:
        scene.close()


def test_insert_does_not_walk_away_with_a_part_its_fingers_did_not_release():
    """The fingers stay closed on the part when opened (measured: an FMB arch rose with the
    hand and fell off on the way home while booked home; pinned fingers came free once the arm
    rose): the release raises the open hand by a few millimetres and stops as soon as the
    fingers open; fingers truly stuck stay so, and the release reports it, keeps the part
    booked as held and does not retreat."""
    from types import SimpleNamespace

    from skills.insert.skill import FREE_RISE, InsertParams, InsertSkill

    class Stuck:
        control_dt = 0.008
        workcell = SimpleNamespace(gripper=SimpleNamespace(max_width=0.08, grasp_force=30.0))

        def __init__(self, opens: str):  # "at once", "risen 1 mm", "never"
            self.opens, self.width, self.cmd = opens, 0.043, 0.043
            self.z, self.highest = 0.2, 0.2

        def gripper_command(self, width, force):
            self.cmd = width
            if self.opens == "at once":
                self.width = width

        def gripper_width(self):
            if self.opens == "risen 1 mm" and self.z > 0.201 - 1e-9:
                self.width = self.cmd
            return self.width

        def ee_pose(self):
            return Pose((0.5, 0.0, self.z))

        def joint_positions(self):
            return np.zeros(7)

        def solve_ik(self, target, *a, **k):
            self._target = target.position[2]
            return np.zeros(7)

        def command_joint_positions(self, q):
            self.z = self._target
            self.highest = max(self.highest, self.z)

    def release(be):
        ctx = SimpleNamespace(backend=be, world=fake_context().world)
        ctx.world.state.held = "leg_1"
        gen = InsertSkill(strategy=SimpleNamespace(act=lambda o: np.zeros(6), residual=False)
                          )._release(ctx, InsertParams("leg_1"))
        try:
            while True:
                next(gen)
        except StopIteration as stop:
            return stop.value, ctx.world.state.held

    stuck = Stuck("never")
    assert release(stuck) == (False, "leg_1")
    assert stuck.highest == pytest.approx(0.2 + FREE_RISE)  # a few mm, no retreat
    free = Stuck("at once")
    assert release(free) == (True, None) and free.highest == pytest.approx(0.25)  # the retreat
    pinned = Stuck("risen 1 mm")
    # rose until free (1 mm), then the usual retreat from there
    assert release(pinned) == (True, None) and pinned.highest == pytest.approx(0.251, abs=2e-4)


def test_a_seated_part_is_booked_at_its_goal_unless_the_joint_corrected_the_goal():
    """Home within the clearance of its goal: booked at the goal (the receptacle's belief is
    the better one); far from it (the receptacle's estimate was wrong and the joint's walls
    put the part right): booked where the hand put it, seated down the joint's axis."""
    from types import SimpleNamespace

    from skills.insert.skill import InsertSkill

    ctx = fake_context()
    goal = ctx.task.goal_pose("leg_1")
    err = SimpleNamespace(depth=0.002)

    def booked(offset):
        here = Pose(tuple((goal.p + offset).tolist()), goal.orientation)
        ctx.backend.poses["leg_1"] = here
        return InsertSkill._seated_pose(ctx, "leg_1", goal, err)

    assert booked(np.array([0.001, 0.0, 0.002])) == goal
    far = booked(np.array([0.004, 0.0, 0.002]))
    assert np.allclose(far.p, goal.p + [0.004, 0.0, 0.0])  # the hand's x-y, seated in depth


@pytest.mark.sim
def test_the_world_sets_a_floating_estimate_of_a_free_part_onto_the_table():
    """A leg estimated 20 mm above the table with nothing under it rests on the table
    (perception.support); the fixed parts, the other parts' beliefs and the hand are what it
    could rest on, or hang from."""
    from perception.support import lowest_point_z
    from perception.world import PerceptionWorld

    task, scene = _beam()
    try:
        world = PerceptionWorld(scene.backend, task)
        real = world.estimator.estimate

        def floating(obs, n):
            e = real(obs, n)
            if n != "leg_1" or e.pose is None:
                return e
            return replace(e, pose=Pose(tuple((e.pose.p + [0.0, 0.0, 0.02]).tolist()),
                                        e.pose.orientation))

        world.estimator.estimate = floating
        world.refresh(["leg_1"])
        pts = world.estimator.models["leg_1"].points
        rest = world.part_pose("leg_1")
        assert lowest_point_z(rest, pts) == pytest.approx(0.0, abs=1e-9)

        # the hand over it: the part may hang in the fingers (GRASP looks at a part it has
        # lifted before booking it held), so the camera's pose stands
        over = Pose((float(rest.p[0]), float(rest.p[1]), float(rest.p[2]) + 0.12), (1, 0, 0, 0))
        world._backend = _HandAt(scene.backend, over)
        world.refresh(["leg_1"])
        assert lowest_point_z(world.part_pose("leg_1"), pts) == pytest.approx(0.02, abs=3e-3)
    finally:
        scene.close()


class _HandAt:
    """A backend whose TCP reads ``pose`` (everything else as ``inner``)."""

    def __init__(self, inner, pose):
        self._inner, self._pose = inner, pose

    def ee_pose(self):
        return self._pose

    def __getattr__(self, name):
        return getattr(self._inner, name)


@pytest.mark.sim
def test_inspect_withdraws_a_booking_the_camera_contradicts_look_after_look():
    """INSPECT looks from home: a booked part where its booking says is kept; one moved off it
    (as test set-up) is seen so in both looks, withdrawn, and INSPECT fails ``contradicted``."""
    from perception.world import PerceptionWorld, PoseSource
    from skills.inspect import Inspect
    from skills.motion import MotionContext, MotionServices

    task, scene = _beam()
    try:
        be = scene.backend
        world = PerceptionWorld(be, task)
        ctx = MotionContext(be, world, task, MotionServices.build(task, seed=0))
        truth = be.body_pose("leg_1")
        world.state.mark_done("leg_1")
        world.assembled("leg_1", truth)

        def run(gen):
            try:
                while True:
                    next(gen)
                    be.step(1)
            except StopIteration as stop:
                return stop.value

        r = run(Inspect().execute(ctx, Inspect.Params()))
        assert r.ok, r.message
        assert "leg_1" in world.state.done and r.details["withdrawn"] == []
        be.reset_body_pose("leg_1", Pose(tuple((truth.p + [0.05, 0.0, 0.0]).tolist()),
                                         truth.orientation))
        r = run(Inspect().execute(ctx, Inspect.Params(looks=2)))
        assert not r.ok and r.reason == "contradicted" and r.details["withdrawn"] == ["leg_1"]
        assert "leg_1" not in world.state.done
        assert world.belief("leg_1").source is PoseSource.CAMERA
        assert world.part_pose("leg_1").distance_to(be.body_pose("leg_1"))[0] < 0.01
    finally:
        scene.close()
