"""Loader behaviour for valid files: overrides, explicit fixed poses, goal yaw."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arch_bt.geometry import Pose
from arch_bt.tasks import load_task

WORKCELL = Path(__file__).parents[1] / "tasks" / "workcells" / "panda_table.yaml"

TEXT = f"""schema: arch-bt/task/1
name: small
workcell: {WORKCELL}
defaults:
  density: 1200
  friction: 0.8
  tolerances: {{depth: 0.003, lateral: 0.002, angle_deg: 3.0}}
  approach_height: 0.10
parts:
  base:
    cad: {{kind: stool_base}}
    fixed: true
    pose: {{xyz: [0.5, 0.1, 0.0], rpy_deg: [0, 0, 30]}}
  leg_1:
    cad: {{kind: stool_leg}}
    spawn: {{orientations: [upright]}}
    goal: {{receptacle: base, site: socket_1, depth: 0.02}}
    density: 700
    friction: 0.5
    tolerances: {{lateral: 0.001}}
  leg_2:
    cad: {{kind: stool_leg}}
    spawn: {{orientations: [upright]}}
    goal: {{receptacle: base, site: socket_2, depth: 0.02, yaw_deg: 90}}
    requires: [leg_1]
shortest_path:
  upright: [GRASP, MOVE, INSERT]
"""


@pytest.fixture()
def small(tmp_path):
    f = tmp_path / "small.yaml"
    f.write_text(TEXT)
    return load_task(f)


def test_per_part_overrides_merge_with_defaults(small):
    leg1, leg2 = small.part("leg_1"), small.part("leg_2")
    assert (leg1.density, leg1.friction) == (700.0, 0.5)
    assert (leg1.tolerances.depth, leg1.tolerances.lateral, leg1.tolerances.angle_deg) == (
        0.003, 0.001, 3.0)
    assert (leg2.density, leg2.friction, leg2.tolerances.lateral) == (1200.0, 0.8, 0.002)


def test_explicit_fixed_pose(small):
    base = small.fixed_pose("base")
    assert base.position == pytest.approx((0.5, 0.1, 0.0))
    assert small.part("base").pose_anchor is None
    assert base.distance_to(Pose.from_xyz_rpy((0.5, 0.1, 0), (0, 0, np.radians(30))))[1] < 1e-9


def test_requires_orders_parts(small):
    assert small.prerequisites("leg_2") == ("leg_1",)
    assert [list(level) for level in small.levels] == [["leg_1"], ["leg_2"]]
    assert small.shortest_path_length("leg_2", "upright") == 3


def test_goal_yaw_turns_the_part_about_the_site_axis(small):
    base = small.fixed_pose("base")
    site = base @ small.geometry("base").sites["socket_2"]
    tip = small.goal_pose("leg_2") @ small.geometry("leg_2").sites["tip"]
    rel = site.inverse() @ tip
    assert rel.position == pytest.approx((0.0, 0.0, -0.02), abs=1e-9)
    expect = Pose.from_xyz_rpy((0, 0, 0), (0, 0, np.radians(90)))
    assert rel.distance_to(Pose(rel.position, expect.orientation))[1] < 1e-9
