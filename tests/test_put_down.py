"""Where PLACE puts a part down when it is given no pose (skills/put_down.py): upright before
as-held, the hand turning as little as possible, free of other parts' footprints, inside the
grasp region; and, in the simulator, a Stool leg picked up on its side is stood up and can then
be grasped from above."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arch_bt.geometry import Pose, rpy_to_quat
from arch_bt.spawn import footprint
from skills.put_down import (PutDownConfig, _clearance, candidates, choose_put_down, free_spots,
                             orientations)

# a 3 x 3 x 12 cm bar (a Stool leg), axis along part z
BAR = np.array([[x, y, z] for x in (-0.015, 0.015) for y in (-0.015, 0.015) for z in (-0.06, 0.06)])
LO, HI = np.array([0.33, -0.40]), np.array([0.63, -0.16])
DOWN = Pose((0.5, -0.3, 0.2), tuple(rpy_to_quat(math.pi, 0.0, 0.0).tolist()))  # TCP at the table


def lying_in_hand() -> tuple[Pose, Pose]:
    """(part pose, tcp_from_part): the bar lying along world x, grasped from above."""
    part = Pose((0.5, -0.3, 0.2), tuple(rpy_to_quat(0.0, math.pi / 2, 0.0).tolist()))
    return part, DOWN.inverse() @ part


def upright_in_hand() -> tuple[Pose, Pose]:
    part = Pose((0.5, -0.3, 0.2))
    return part, DOWN.inverse() @ part


def test_a_part_held_on_its_side_is_offered_upright_first_with_the_hand_level():
    part, tcp_from_part = lying_in_hand()
    cands = orientations(part, DOWN, tcp_from_part, PutDownConfig())
    family, R = cands[0]
    assert family == "upright" and R[2, 2] == pytest.approx(1.0)
    R_tcp = R @ tcp_from_part.inverse().rotation
    assert abs(R_tcp[2, 2]) < 1e-9  # the approach axis is horizontal: the hand stands it up
    assert any(f == "as_held" for f, _ in cands)
    assert [f for f, _ in cands] == sorted((f for f, _ in cands),
                                           key=("upright", "as_held", "lying").index)


def test_a_part_held_upright_is_put_down_without_turning_the_hand():
    part, tcp_from_part = upright_in_hand()
    family, R = orientations(part, DOWN, tcp_from_part, PutDownConfig())[0]
    R_tcp = R @ tcp_from_part.inverse().rotation
    assert family == "upright" and np.allclose(R_tcp, DOWN.rotation, atol=1e-9)


def test_orientations_that_point_the_hand_up_are_never_offered():
    part, tcp_from_part = upright_in_hand()
    for _, R in orientations(part, DOWN, tcp_from_part, PutDownConfig()):
        assert (R @ tcp_from_part.inverse().rotation)[2, 2] <= 0.2


def test_free_spots_stay_inside_the_region_clear_of_other_parts_most_open_then_nearest():
    cfg = PutDownConfig()
    other = footprint(BAR, Pose((0.45, -0.30, 0.06)))
    near = np.array([0.45, -0.30])  # where the part fell: right next to the other one
    spots = list(free_spots(BAR, np.eye(3), near, LO, HI, [other], cfg))
    assert spots, "a nearly empty region has room"
    for xy in spots:
        fp = footprint(BAR, Pose((float(xy[0]), float(xy[1]), 0.06)))
        assert np.all(fp >= LO - 1e-9) and np.all(fp <= HI + 1e-9)
        # at least the gap from the other part (axis-aligned squares: the centre distance)
        assert max(abs(xy[0] - 0.45), abs(xy[1] + 0.30)) >= 0.03 + cfg.gap - 1e-9
    room = [round(min(cfg.open_room, _clearance(xy, [other])), 3) for xy in spots]
    assert room == sorted(room, reverse=True)  # room for the hand first
    assert room[0] == pytest.approx(cfg.open_room)
    first_open = [xy for xy, r in zip(spots, room) if r == room[0]]
    d = [np.linalg.norm(xy - near) for xy in first_open]
    assert d == sorted(d)  # then the nearest


def test_successive_orientations_try_different_spots():
    cfg = PutDownConfig()
    part, tcp_from_part = upright_in_hand()
    cands = list(candidates(BAR, part, DOWN, tcp_from_part, LO, HI, [], cfg))
    first = [tuple(np.round(c.pose.p[:2], 4)) for c in cands[:2 * cfg.spots_per_yaw]]
    assert len(set(first)) == len(first)  # two orientations, four different places


def test_a_full_region_has_no_free_spot_and_says_so():
    cfg = PutDownConfig()
    wall = np.array([[LO[0] - 0.1, LO[1] - 0.1], [HI[0] + 0.1, LO[1] - 0.1],
                     [HI[0] + 0.1, HI[1] + 0.1], [LO[0] - 0.1, HI[1] + 0.1]])
    part, tcp_from_part = upright_in_hand()
    cands = candidates(BAR, part, DOWN, tcp_from_part, LO, HI, [wall], cfg)
    found, why = choose_put_down(cands, lambda pose: "", cfg)
    assert found is None and why == "no free spot in the grasp region"


def test_candidates_rest_on_the_table_and_the_first_reachable_one_is_chosen():
    cfg = PutDownConfig()
    part, tcp_from_part = lying_in_hand()
    cands = list(candidates(BAR, part, DOWN, tcp_from_part, LO, HI, [], cfg))
    for c in cands:
        lowest = c.pose.transform_points(BAR)[:, 2].min()
        assert lowest == pytest.approx(cfg.drop)
    # the arm reaches nothing upright: the part is put down as it is held
    found, why = choose_put_down(iter(cands), lambda pose: "" if pose.rotation[2, 2] < 0.5 else
                                 "no_ik", cfg)
    assert found is not None and found.orientation == "as_held"
    assert why.startswith("as_held")


def test_every_unreachable_candidate_is_counted_by_reason_and_bounded_per_family():
    cfg = PutDownConfig(max_ik_per_orientation=3)
    part, tcp_from_part = lying_in_hand()
    asked = []
    found, why = choose_put_down(candidates(BAR, part, DOWN, tcp_from_part, LO, HI, [], cfg),
                                 lambda pose: asked.append(pose) or "collision", cfg)
    assert found is None and why == "no reachable free spot: 9 x collision"
    assert len(asked) == 9  # 3 upright + 3 as held + 3 lying


@pytest.mark.sim
def test_a_stool_leg_picked_up_on_its_side_is_stood_up_and_grasped_from_above():
    from dataclasses import replace

    from arch_bt.backends.scene import build_scene, spawn_items
    from arch_bt.skill import run_to_completion
    from arch_bt.spawn import Placement, resting_pose, sample_placements
    from arch_bt.tasks import load_task
    from arch_bt.world import GroundTruthWorld
    from skills.grasp import Grasp
    from skills.motion import MotionContext, MotionServices
    from skills.place import Place
    from tests.conftest import REPO

    t = load_task(REPO / "tasks" / "stool.yaml")
    items = {i.name: i for i in spawn_items(t)}
    lying = sample_placements([replace(items["leg_1"], orientations=("side",))],
                              t.workcell.grasp_region, np.random.default_rng(0))[0]
    placements = {"leg_1": lying}
    for k, n in enumerate(n for n in t.movable_parts if n != "leg_1"):
        placements[n] = Placement(n, resting_pose(items[n].vertices, "upright",
                                                  (0.05 + 0.07 * k, -0.62), 0.0), "upright")
    scene = build_scene(t, placements=placements, settle_s=0.3)
    try:
        be = scene.backend
        mo = MotionServices.build(t)
        world = GroundTruthWorld(be)
        mo.sync(world, be)
        ctx = MotionContext(be, world, t, mo)
        r = run_to_completion(Grasp().execute(ctx, Grasp.Params("leg_1")), be, 4000)
        assert r.ok and r.message.startswith("side grasp"), r.message
        r = run_to_completion(Place().execute(ctx, Place.Params("leg_1")), be, 6000)
        assert r.ok, r.message
        assert world.state.held is None
        assert be.body_pose("leg_1").rotation[2, 2] > math.cos(math.radians(5))  # standing
        r = run_to_completion(Grasp().execute(ctx, Grasp.Params("leg_1")), be, 4000)
        assert r.ok and r.message.startswith("top grasp"), r.message
    finally:
        scene.close()
