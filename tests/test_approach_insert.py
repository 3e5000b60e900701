"""INSERT's transfer: a planned motion to above the pre-insert pose, then straight down g's axis.

Set-up puts the part in the closed fingers (set-up only); everything after is physics.
"""

from __future__ import annotations

import numpy as np
import pytest

from arch_bt.geometry import Pose
from arch_bt.grasp import part_in_tcp
from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, run_to_completion
from arch_bt.tasks import load_task
from arch_bt.tasks.restrict import restrict_task
from arch_bt.world import GroundTruthWorld
from skills.approach_insert import TRANSFER_ABOVE, ApproachAndInsert
from arch_bt.kinematics import CLEAR_OF_LIMITS
from skills.insert.scripted import ScriptedInsert
from skills.insert.skill import InsertSkill
from skills.motion import MotionContext, MotionServices
from tests.conftest import REPO

pytestmark = pytest.mark.sim


class StopAtInsertion(InsertSkill):
    """The contact-rich half, replaced by a recorder: where the hand is when it would start."""

    def __init__(self, tcp_log: list):
        super().__init__(strategy=ScriptedInsert())
        self.tcp_log = tcp_log
        self.started_at: int | None = None

    def execute(self, ctx, params):
        self.started_at = len(self.tcp_log)
        return SkillResult.failure(Reason.HALTED, "test: stop where the insertion would start")
        yield  # a generator, like every skill run


def test_the_transfer_ends_above_the_hole_and_descends_along_g_axis(backend):
    task = restrict_task(load_task(REPO / "tasks" / "beam.yaml"), ["leg_1"])
    for name in task.fixed_parts:
        backend.add_part(name, task.geometry(name), task.fixed_pose(name), fixed=True)
    geom = task.geometry("leg_1")
    backend.add_part("leg_1", geom, Pose((0.45, -0.3, 0.3)))  # moved into the hand below
    backend.reset_robot(np.array(task.workcell.robot.home))
    backend.spawn_in_hand("leg_1", part_in_tcp(geom.sites["grasp"]))
    world = GroundTruthWorld(backend)
    world.state.held = "leg_1"
    ctx = MotionContext(backend, world, task, MotionServices.build(task))
    tcps: list = []
    inner = StopAtInsertion(tcps)
    skill = ApproachAndInsert(inner)
    params = skill.Params(part="leg_1")
    assert skill.preconditions(ctx, params) == []

    run = skill.execute(ctx, params)
    try:
        for _ in range(4000):
            next(run)
            backend.step()
            tcps.append(backend.ee_pose().p.copy())
    except StopIteration as stop:
        assert stop.value.reason == Reason.HALTED
    assert inner.started_at is not None, "the insertion never started"

    pre = skill.pre_insert_tcp(ctx, skill.Params(part="leg_1", goal=skill.choose_goal(ctx, params)))
    up = pre.rotation @ np.array([0.0, 0.0, -1.0])  # the TCP's z points down g's axis
    path = np.array(tcps[:inner.started_at]) - pre.p
    height = path @ up  # above the pre-insert pose, along g's axis
    lateral = np.linalg.norm(path - np.outer(height, up), axis=1)
    top = np.nonzero(height > TRANSFER_ABOVE - 0.002)[0]
    assert top.size, f"the hand never got {TRANSFER_ABOVE * 1e3:.0f} mm above the pre-insert pose"
    descent = slice(top[-1], None)
    assert lateral[descent].max() < 0.002  # straight down the axis from there
    assert abs(height[-1]) < 0.002 and height[descent].min() > -0.002  # to the pre-insert pose



def test_the_arm_arrives_at_the_insertion_with_the_wrist_clear_of_its_limits(backend):
    """The goal yaw must be chosen on the configurations the attempt goes through: from this
    start (Stool trial 1's, foot_3 turned 1 rad in the hand) the arm must arrive at the
    insertion with every joint CLEAR_OF_LIMITS from its limits.

    History: a strict xfail until the free-motion physics step (arch_bt/backends/stepping.py):
    choose_goal checks an IK answer of its own for the pre-insert pose, which may lie on another
    branch of the redundant arm than the one the transfer and descent take, and from this start
    joint 7 arrived 0.10 rad from its limit. With the transfer at the coarse step the arm
    arrives on another branch (joint 7: 0.30 rad from its limit, joint 4: 0.64). The mismatch
    itself is untouched and still possible from other starts (checking the transfer's configurations instead made INSERT's precondition fail
    with no_ik in 4 of 20 Stool trials, so it was reverted)."""
    task = restrict_task(load_task(REPO / "tasks" / "stool.yaml"), ["leg_3", "foot_3"])
    for name in task.fixed_parts:
        backend.add_part(name, task.geometry(name), task.fixed_pose(name), fixed=True)
    backend.add_part("leg_3", task.geometry("leg_3"), task.world_pose("leg_3"), fixed=True)
    geom = task.geometry("foot_3")
    backend.add_part("foot_3", geom, Pose((0.45, -0.3, 0.3)))  # moved into the hand below
    backend.reset_robot(np.array([0.678, 1.041, -1.2, -1.969, 1.166, 2.076, 2.359]))
    backend.spawn_in_hand("foot_3", part_in_tcp(geom.sites["grasp"]) @ Pose.from_xyz_rpy((0, 0, 0), (0, 0, 1.0)))
    world = GroundTruthWorld(backend)
    world.state.held = "foot_3"
    world.state.mark_done("leg_3")
    ctx = MotionContext(backend, world, task, MotionServices.build(task))
    inner = StopAtInsertion([])
    skill = ApproachAndInsert(inner)
    params = skill.Params(part="foot_3")
    assert skill.preconditions(ctx, params) == []
    result = run_to_completion(skill.execute(ctx, params), backend, 4000)
    assert result.reason == Reason.HALTED and inner.started_at is not None
    margin = ctx.motion.robot.limit_margin(backend.joint_positions())
    assert margin.min() >= CLEAR_OF_LIMITS, np.round(margin, 3)


def test_a_part_held_from_the_side_cannot_be_inserted(backend):
    """INSERT's precondition: the hand's approach axis within MAX_GRASP_TILT_DEG of the
    insertion direction. From the side the palm meets the receptacle before the part is home;
    the arbiter is told so before anything moves (REORIENT, or PLACE and a grasp from above)."""
    from skills.approach_insert import MAX_GRASP_TILT_DEG

    task = restrict_task(load_task(REPO / "tasks" / "beam.yaml"), ["leg_1"])
    for name in task.fixed_parts:
        backend.add_part(name, task.geometry(name), task.fixed_pose(name), fixed=True)
    geom = task.geometry("leg_1")
    backend.add_part("leg_1", geom, Pose((0.45, -0.3, 0.3)))
    backend.reset_robot(np.array(task.workcell.robot.home))
    side = geom.sites["grasp"] @ Pose.from_xyz_rpy((0, 0, 0), (np.pi / 2, 0, 0))  # fingers on
    backend.spawn_in_hand("leg_1", part_in_tcp(side))                         # its side
    world = GroundTruthWorld(backend)
    world.state.held = "leg_1"
    ctx = MotionContext(backend, world, task, MotionServices.build(task))
    skill = ApproachAndInsert(InsertSkill(strategy=ScriptedInsert()))
    (v,) = skill.preconditions(ctx, skill.Params(part="leg_1"))
    assert v.reason == "side_grasp" and "90 deg off the insertion axis" in v.message
    goal = Pose((0.5, 0.0, 0.1))
    assert ApproachAndInsert._grasp_tilt_deg(goal @ Pose.from_xyz_rpy((0, 0, 0), (np.pi, 0, 0)),
                                             goal) == pytest.approx(0.0, abs=1e-6)
    tilted = goal @ Pose.from_xyz_rpy((0, 0, 0), (np.pi - np.radians(MAX_GRASP_TILT_DEG - 1), 0, 0))
    assert ApproachAndInsert._grasp_tilt_deg(tilted, goal) < MAX_GRASP_TILT_DEG
