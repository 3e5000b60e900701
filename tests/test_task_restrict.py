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
