"""Restricting a task to some parts (per-object suites)."""

import pytest

from arch_bt.tasks import TaskQueryError, load_task
from arch_bt.tasks.restrict import restrict_task
from tests.conftest import REPO


def test_fmb_restricted_to_one_peg_keeps_board_and_fixture():
    t = restrict_task(load_task(REPO / "tasks" / "fmb.yaml"), ["hexagon"])
    assert t.movable_parts == ("hexagon",)
    assert set(t.fixed_parts) == {"board", "fixture"}
    assert t.levels == (("hexagon",),) and t.order == ("hexagon",)
    assert t.goal_pose("hexagon") is not None


def test_stool_leg_and_its_foot_keep_their_dependency():
    t = restrict_task(load_task(REPO / "tasks" / "stool.yaml"), ["leg_2", "foot_2"])
    assert t.levels == (("leg_2",), ("foot_2",)) and t.edges == (("leg_2", "foot_2"),)


def test_dropping_a_prerequisite_is_an_error():
    with pytest.raises(TaskQueryError, match="drops their prerequisites: leg_1"):
        restrict_task(load_task(REPO / "tasks" / "stool.yaml"), ["foot_1"])


def test_joint_symmetry_is_that_of_the_male_feature():
    from arch_bt.tasks.joints import joint_clearance, joint_symmetry_order

    stool = load_task(REPO / "tasks" / "stool.yaml")
    beam = load_task(REPO / "tasks" / "beam.yaml")
    fmb = load_task(REPO / "tasks" / "fmb.yaml")
    assert joint_symmetry_order(stool, "foot_1") == 0  # square foot on a round leg: any yaw
    assert joint_symmetry_order(stool, "leg_1") == 0
    assert joint_symmetry_order(beam, "foot_1") == 4  # square socket on a square leg
    assert joint_symmetry_order(fmb, "hexagon") == 6
    assert joint_clearance(fmb, "hexagon") == 0.0015 and joint_clearance(stool, "foot_1") == 0.001
