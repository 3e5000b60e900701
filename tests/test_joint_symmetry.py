"""Symmetry-equivalent goals turn about the joint's axis, which is not always the frame origin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arch_bt.cad.fmb import peg_section
from arch_bt.tasks import load_task
from arch_bt.tasks.joints import joint_axis_in_part, joint_symmetry_order
from arch_bt.tasks.joints import CONTINUOUS_YAWS, symmetric_goals

TASKS = Path(__file__).resolve().parents[1] / "tasks"


@pytest.fixture(scope="module")
def fmb():
    return load_task(TASKS / "fmb.yaml")


def _outline(task, part, pose):
    """World xy of the peg's profile outline (the CAD section) at its insertion end."""
    section = peg_section(dict(task.part(part).cad.params)["shape"])
    xy = np.concatenate(section.profile) / 1000.0
    tip_z = task.geometry(part).sites["tip"].p[2]
    return pose.transform_points(np.column_stack([xy, np.full(len(xy), tip_z)]))[:, :2]


def _footprint_mismatch(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from a point of ``a`` to the nearest point of ``b`` (m)."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return float(d.min(axis=1).max())


@pytest.mark.parametrize("part", ["star", "hexagon", "3prong"])
def test_every_symmetric_goal_puts_the_peg_footprint_where_the_hole_is(fmb, part):
    goal = fmb.goal_pose(part)
    order = joint_symmetry_order(fmb, part)
    goals = symmetric_goals(goal, joint_axis_in_part(fmb, part), order)
    assert len(goals) == order
    ref = _outline(fmb, part, goal)
    for g in goals[1:]:
        assert _footprint_mismatch(_outline(fmb, part, g), ref) < 1e-4


def test_the_star_turns_about_its_centre_not_its_bounding_box_centre(fmb):
    axis = joint_axis_in_part(fmb, "star")
    assert np.linalg.norm(axis.p[:2]) > 1e-3  # the frame origin is ~2 mm off the centre
    goal = fmb.goal_pose("star")
    about_origin = symmetric_goals(goal, fmb.geometry("star").sites["tip"], 5)[1]
    assert _footprint_mismatch(_outline(fmb, "star", about_origin), _outline(fmb, "star", goal)) > 1e-3


def test_nearest_symmetric_goal_comes_first_and_any_yaw_fits_a_round_peg(fmb):
    goal = fmb.goal_pose("hexagon")
    axis = joint_axis_in_part(fmb, "hexagon")
    first = symmetric_goals(goal, axis, 6, part_yaw_in_goal=np.radians(55.0))[0]
    rel = goal.inverse() @ first
    assert np.degrees(np.arctan2(rel.rotation[1, 0], rel.rotation[0, 0])) == pytest.approx(60.0)
    round_goals = symmetric_goals(fmb.goal_pose("circle"), joint_axis_in_part(fmb, "circle"), 0,
                                  part_yaw_in_goal=0.3)
    assert len(round_goals) == CONTINUOUS_YAWS
    rel = fmb.goal_pose("circle").inverse() @ round_goals[0]
    assert np.arctan2(rel.rotation[1, 0], rel.rotation[0, 0]) == pytest.approx(0.3)
