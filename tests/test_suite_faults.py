"""Faults act through the physics or the robot's beliefs, and are seeded."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from arch_bt.geometry import Pose
from arch_bt.suite.faults import FaultyBackend, NoisyWorld
from arch_bt.suite.spec import Fault, PoseNoise
from arch_bt.tasks import load_task
from arch_bt.world import AssemblyState, GroundTruthWorld
from skills.cartesian import move_linear
from tests.conftest import REPO, box_part


@dataclass
class StaticWorld:
    poses: dict
    source: str = "ground_truth"
    state: AssemblyState = field(default_factory=AssemblyState)
    refreshed: list = field(default_factory=list)

    def part_pose(self, name):
        return self.poses[name]

    def refresh(self, names=None):
        self.refreshed.append(names)


def test_pose_noise_is_bounded_seeded_and_redrawn_on_refresh():
    task = load_task(REPO / "tasks" / "beam.yaml")
    inner = StaticWorld({"leg_1": Pose((0.5, -0.3, 0.06))})
    noise = PoseNoise(translation_mm=3.0, rotation_deg=3.0)
    a = NoisyWorld(inner, noise, np.random.default_rng(1), task)
    b = NoisyWorld(inner, noise, np.random.default_rng(1), task)
    pa = a.part_pose("leg_1")
    assert pa == b.part_pose("leg_1") == a.part_pose("leg_1")  # seeded, stable until refresh
    dt, dr = pa.distance_to(inner.poses["leg_1"])
    assert 0 < dt <= 0.003 + 1e-12 and 0 < dr <= math.radians(3.0) + 1e-9
    a.refresh(["leg_1"])
    assert a.part_pose("leg_1") != pa and inner.refreshed == [["leg_1"]]


def test_insert_fail_shifts_the_receptacle_estimate_for_the_first_attempts_only():
    task = load_task(REPO / "tasks" / "beam.yaml")
    base = task.fixed_pose("base")
    w = NoisyWorld(StaticWorld({"base": base}), PoseNoise(), np.random.default_rng(0), task,
                   (Fault("insert_fail", part="leg_1", attempts=1),))
    start = {"skill": "INSERT", "params": {"part": "leg_1"}}
    w.notify("primitive_start", start)
    assert w.part_pose("base").p[0] == pytest.approx(base.p[0] + 0.004)  # 4 x 1 mm clearance
    w.notify("primitive_end", start | {"outcome": "failure"})
    w.notify("primitive_start", start)
    assert w.part_pose("base") == base  # the retry sees the true estimate


def test_insert_fail_entries_shift_by_their_own_shift_mm_one_after_the_other():
    task = load_task(REPO / "tasks" / "beam.yaml")
    base = task.fixed_pose("base")
    w = NoisyWorld(StaticWorld({"base": base}), PoseNoise(), np.random.default_rng(0), task,
                   (Fault("insert_fail", part="leg_1", attempts=2, shift_mm=12.0),
                    Fault("insert_fail", part="leg_1", attempts=1)))
    start = {"skill": "INSERT", "params": {"part": "leg_1"}}
    for expected in (0.012, 0.012, 0.004, 0.0):  # two at 12 mm, one at 4 x clearance, none
        w.notify("primitive_start", start)
        assert w.part_pose("base").p[0] == pytest.approx(base.p[0] + expected)
        w.notify("primitive_end", start | {"outcome": "failure"})


@pytest.mark.sim
def test_grasp_slip_drops_the_part_through_the_physics(backend):
    task = load_task(REPO / "tasks" / "beam.yaml")
    backend.add_part("leg_1", box_part([0.015, 0.015, 0.05]), Pose((0.3, 0.3, 0.05)))
    move_linear(backend, Pose((0.5, -0.1, 0.3), (1, 0, 0, 0)), speed=0.2)
    backend.spawn_in_hand("leg_1", Pose((0, 0, 0.02)))
    world = GroundTruthWorld(backend)
    fb = FaultyBackend(backend, (Fault("grasp_slip", probability=1.0),),
                       np.random.default_rng(0), world, task)
    z0 = backend.body_pose("leg_1").p[2]
    fb.notify("primitive_end", {"skill": "GRASP", "outcome": "success",
                                "params": {"part": "leg_1"}})
    fb.gripper_command(0.0, 30.0)  # a skill re-commanding its force cannot hold during the slip
    fb.step(100)
    assert backend.body_pose("leg_1").p[2] < z0 - 0.1  # fell out of the hand
    assert backend.gripper_width() < 0.003  # and the fingers closed on nothing (detectable)
    assert [e["kind"] for e in fb.log.events] == ["grasp_slip"]


@pytest.mark.sim
def test_a_timed_push_moves_a_resting_part(backend):
    task = load_task(REPO / "tasks" / "beam.yaml")
    backend.add_part("leg_1", box_part([0.015, 0.015, 0.06]), Pose((0.5, -0.3, 0.0601)))
    fb = FaultyBackend(backend, (Fault("push", part="leg_1", at_s=0.2, force_n=40.0,
                                       duration_s=0.05),), np.random.default_rng(0),
                       GroundTruthWorld(backend), task)
    before = backend.body_pose("leg_1").p
    fb.step(100)
    assert np.linalg.norm(backend.body_pose("leg_1").p[:2] - before[:2]) > 0.005
    assert fb.log.events[0]["kind"] == "push"


def test_insert_fail_without_a_part_applies_to_every_part_once():
    task = load_task(REPO / "tasks" / "stool.yaml")
    base = task.fixed_pose("base")
    w = NoisyWorld(StaticWorld({"base": base}), PoseNoise(), np.random.default_rng(0), task,
                   (Fault("insert_fail", attempts=1),))
    for part in ("leg_1", "leg_2"):
        ev = {"skill": "INSERT", "params": {"part": part}}
        w.notify("primitive_start", ev)
        assert w.part_pose("base") != base
        w.notify("primitive_end", ev | {"outcome": "failure"})
        w.notify("primitive_start", ev)
        assert w.part_pose("base") == base
        w.notify("primitive_end", ev | {"outcome": "success"})


def test_primitive_ends_reach_fault_listeners_with_the_params_of_their_start():
    from arch_bt.engine import Clock, EventBus
    from arch_bt.suite.episode import ListeningEvents

    seen = []

    class Listener:
        def notify(self, kind, data):
            seen.append((kind, data["params"].get("part")))

    node = object()
    ev = ListeningEvents(EventBus(Clock(0.008)), [Listener()])
    ev.emit("primitive_start", node, skill="INSERT", params={"part": "leg_1"})
    ev.emit("primitive_end", node, skill="INSERT", outcome="failure")
    assert seen == [("primitive_start", "leg_1"), ("primitive_end", "leg_1")]
    assert len(ev.drain()) == 2  # the engine's own bus still gets everything


def _leg_booked_held_in_an_empty_hand(backend, world_type):
    """A Beam leg on the table, the fingers closed on nothing, the leg still booked as held."""
    from skills.motion import MotionContext, MotionServices

    task = load_task(REPO / "tasks" / "beam.yaml")
    for name in task.fixed_parts:
        backend.add_part(name, task.geometry(name), task.fixed_pose(name), fixed=True)
    backend.add_part("leg_1", task.geometry("leg_1"), Pose((0.45, -0.3, 0.0601)))
    backend.gripper_command(0.0, 30.0)  # the hand closes on nothing
    backend.step(60)
    world = world_type(backend)
    world.state.held = "leg_1"  # but the robot still books the leg as held
    return world, MotionContext(backend, world, task, MotionServices.build(task))


@pytest.mark.sim
def test_insert_notices_a_part_that_slipped_out_and_books_the_hand_empty(backend):
    from arch_bt.skill import run_to_completion
    from skills.approach_insert import ApproachAndInsert
    from skills.insert.scripted import ScriptedInsert
    from skills.insert.skill import InsertSkill

    world, ctx = _leg_booked_held_in_an_empty_hand(backend, GroundTruthWorld)
    skill = ApproachAndInsert(InsertSkill(strategy=ScriptedInsert()))
    assert skill.preconditions(ctx, skill.Params(part="leg_1")) == []  # feasible: it finds out
    res = run_to_completion(skill.execute(ctx, skill.Params(part="leg_1")), backend, 100)
    assert res.reason == "grasp_slip" and world.state.held is None


@pytest.mark.sim
def test_place_notices_a_part_that_slipped_out_by_the_fingers_and_books_the_hand_empty(backend):
    """With perception a held part's pose follows the hand (kinematics), so only the finger
    width can tell that it fell: PLACE opens the hand and books it empty instead of putting
    down nothing again and again."""
    from arch_bt.skill import run_to_completion
    from skills.place import Place

    class HandFollowingWorld(GroundTruthWorld):
        def part_pose(self, name):
            if name == self.state.held:  # where the hand believes it holds it
                return self.backend.ee_pose() @ Pose((0.0, 0.0, 0.03))
            return super().part_pose(name)

    world, ctx = _leg_booked_held_in_an_empty_hand(backend, HandFollowingWorld)
    skill = Place()
    assert skill.preconditions(ctx, skill.Params(part="leg_1")) == []  # feasible: it finds out
    res = run_to_completion(skill.execute(ctx, skill.Params(part="leg_1")), backend, 100)
    assert res.reason == "not_in_hand" and world.state.held is None
