"""The shipped tasks (FMB, Beam, Stool) load, schedule as expected and chain their goals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arch_bt.geometry import Pose
from arch_bt.tasks import TaskQueryError, TaskSpec, load_task

TASKS = Path(__file__).parents[1] / "tasks"
SHAPES = ["hexagon", "star", "squarecircle", "3prong", "circle", "oval", "arch",
          "doublesquare", "rectangle"]


@pytest.fixture(scope="module", params=["fmb", "beam", "stool"])
def task(request) -> TaskSpec:
    return load_task(TASKS / f"{request.param}.yaml")


@pytest.fixture(scope="module")
def fmb() -> TaskSpec:
    return load_task(TASKS / "fmb.yaml")


@pytest.fixture(scope="module")
def stool() -> TaskSpec:
    return load_task(TASKS / "stool.yaml")


def site_world(task: TaskSpec, part: str, site: str) -> Pose:
    return task.world_pose(part) @ task.geometry(part).sites[site]


def test_every_shipped_task_is_consistent(task):
    assert task.workcell.name == "panda_table"
    assert set(task.order) == set(task.movable_parts)
    assert [n for level in task.levels for n in level] == list(task.order)
    done: set[str] = set()
    for level in task.levels:  # a part's prerequisites are all in earlier levels
        for n in level:
            assert set(task.prerequisites(n)) <= done
        done |= set(level)
    for n in task.fixed_parts:
        assert n not in task.order  # fixed parts are in place from the start, never scheduled


def test_fixed_parts_sit_on_their_workcell_anchors(task):
    wc = task.workcell
    for n in task.fixed_parts:
        p = task.part(n)
        anchor = getattr(wc, p.pose_anchor) if p.pose_anchor else p.pose
        assert task.fixed_pose(n) == anchor


@pytest.mark.parametrize(("name", "fixed", "levels"), [
    ("fmb", ["board", "fixture"], [SHAPES]),
    ("beam", ["base"], [["leg_1", "leg_2"], ["foot_1", "foot_2"]]),
    ("stool", ["base"], [[f"leg_{i}" for i in range(1, 5)], [f"foot_{i}" for i in range(1, 5)]]),
])
def test_levels(name, fixed, levels):
    task = load_task(TASKS / f"{name}.yaml")
    assert list(task.fixed_parts) == fixed
    assert [list(level) for level in task.levels] == levels


def test_stool_dependencies(stool):
    for i in range(1, 5):
        assert stool.prerequisites(f"leg_{i}") == ()
        assert stool.prerequisites(f"foot_{i}") == (f"leg_{i}",)
        assert stool.dependents(f"leg_{i}") == (f"foot_{i}",)
    assert len(stool.edges) == 4


def test_goal_poses_chain_through_receptacles(task):
    """A part's tip sits ``depth`` below its receptacle site, whose pose is the receptacle's
    fixed or goal pose, so a foot's goal moves with its leg's goal."""
    for n in task.movable_parts:
        goal = task.part(n).goal
        site = site_world(task, goal.receptacle, goal.site)
        tip = site_world(task, n, "tip")
        expect = site @ Pose((0.0, 0.0, -goal.depth))
        dt, dr = tip.distance_to(expect)
        assert dt < 1e-9 and dr < 1e-6, n


def test_foot_sits_leg_length_minus_socket_depth_above_its_leg(stool):
    for i in range(1, 5):
        leg, foot = f"leg_{i}", f"foot_{i}"
        lo, hi = stool.geometry(leg).bounds()
        leg_tip = site_world(stool, leg, "tip").p
        foot_tip = site_world(stool, foot, "tip").p
        depth = stool.part(foot).goal.depth
        assert foot_tip[2] - leg_tip[2] == pytest.approx(hi[2] - lo[2] - depth, abs=1e-9)
        np.testing.assert_allclose(foot_tip[:2], leg_tip[:2], atol=1e-9)
        # the leg itself is its socket's depth deep in the base
        socket = site_world(stool, "base", f"socket_{i}").p
        assert socket[2] - leg_tip[2] == pytest.approx(stool.part(leg).goal.depth, abs=1e-9)


def test_fmb_pegs_go_through_the_board_to_the_table(fmb):
    board_lo, board_hi = fmb.geometry("board").bounds()
    thickness = board_hi[2] - board_lo[2]
    table_z = fmb.fixed_pose("board").p[2] + board_lo[2]  # the board stands on the table
    for shape in SHAPES:
        goal = fmb.part(shape).goal
        assert (goal.receptacle, goal.site) == ("board", f"hole_{shape}")
        assert goal.depth == pytest.approx(thickness, abs=1e-6)
        assert site_world(fmb, shape, "tip").p[2] == pytest.approx(table_z, abs=1e-6)
        assert fmb.prerequisites(shape) == ()


def test_every_goal_is_reachable_from_its_approach_pose(task):
    robot = task.workcell.robot
    for n in task.movable_parts:
        tcp = (task.goal_pose(n) @ task.geometry(n).sites["grasp"]).p
        assert robot.within_reach(tcp + [0.0, 0.0, task.approach_height])


def test_shortest_paths(fmb, stool):
    assert fmb.shortest_path("star", "upright") == ("GRASP", "INSERT")
    assert fmb.shortest_path("star", "side") == ("GRASP", "REORIENT", "INSERT")
    assert fmb.shortest_path_length("star", "side") == 3  # REORIENT includes the regrasp
    assert fmb.total_shortest_path_length({s: "side" for s in SHAPES}) == 27
    assert stool.total_shortest_path_length({n: "upright" for n in stool.movable_parts}) == 16
    with pytest.raises(TaskQueryError, match="never spawns 'side'"):
        stool.shortest_path("leg_1", "side")
    with pytest.raises(TaskQueryError, match="no spawn orientation given for: foot_4"):
        stool.total_shortest_path_length({n: "upright" for n in stool.movable_parts[:-1]})


def test_queries_on_the_wrong_part_fail_clearly(stool):
    with pytest.raises(TaskQueryError, match="has no part 'leg_9'; parts: base, leg_1"):
        stool.goal_pose("leg_9")
    with pytest.raises(TaskQueryError, match="is fixed; use fixed_pose"):
        stool.goal_pose("base")
    with pytest.raises(TaskQueryError, match="is not fixed; use goal_pose"):
        stool.fixed_pose("leg_1")
    with pytest.raises(TaskQueryError, match="is fixed; it has no shortest path"):
        stool.shortest_path("base", "upright")


def test_defaults_are_merged_into_parts(stool):
    leg = stool.part("leg_1")
    assert (leg.density, leg.friction) == (1200.0, 0.8)
    assert (leg.tolerances.depth, leg.tolerances.lateral, leg.tolerances.angle_deg) == (
        0.003, 0.002, 3.0)


def test_spec_is_frozen(stool):
    with pytest.raises(AttributeError):
        stool.name = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        stool.parts["leg_1"] = stool.parts["leg_2"]  # type: ignore[index]


def test_geometry_is_built_once(stool):
    assert stool.geometry("leg_1") is stool.geometry("leg_1")


def cad_param(task: TaskSpec, part: str, name: str) -> float:
    """Effective CAD parameter of a part: as written in the task, else the registry default."""
    from arch_bt.cad.registry import CAD_KINDS

    cad = task.part(part).cad
    return cad.params.get(name, CAD_KINDS[cad.kind].params[name].default)


@pytest.mark.parametrize("name", ["beam", "stool"])
def test_furniture_depths_match_the_cad(name):
    """The CAD exposes no per-site depth, so the task files write it: keep them in sync."""
    task = load_task(TASKS / f"{name}.yaml")
    for n in task.movable_parts:
        goal = task.part(n).goal
        if goal.site.startswith("socket_"):  # a leg into the base's blind socket
            expect = cad_param(task, goal.receptacle, "socket_depth_mm")
        else:  # a foot onto a leg's top: the foot's own blind socket
            assert goal.site == "top"
            expect = cad_param(task, n, "socket_depth_mm")
        assert goal.depth == pytest.approx(expect * 1e-3), n
