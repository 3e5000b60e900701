"""Beam and Stool parts: closed, exact, and the legs fit the sockets with the set clearance."""

from __future__ import annotations

import numpy as np
import pytest

from arch_bt.cad import furniture
from arch_bt.cad.polygon import circle, convex_hull, rectangle
from arch_bt.cad.part import PartGeometry
from arch_bt.cad.polygon import boundary_distance
from arch_bt.geometry import Pose

o3d = pytest.importorskip("open3d")


def assert_valid_part(part: PartGeometry) -> None:
    """Closed shells, exact volume, convex collision pieces that fill exactly the solid."""
    assert all(s.is_watertight() for s in part.solids)
    assert part.volume() == pytest.approx(part.analytic_volume, rel=1e-6)
    total = 0.0
    for piece in part.collision:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(piece)))
        hull, idx = pc.compute_convex_hull()
        assert len(idx) == len(piece), "piece has interior or duplicated points: not convex"
        total += hull.get_volume()
    assert total == pytest.approx(part.volume(), rel=1e-6)

BUILDERS = ["beam_base", "beam_leg", "beam_foot", "stool_base", "stool_leg", "stool_foot"]


@pytest.mark.parametrize("name", BUILDERS)
def test_part_is_valid(name):
    assert_valid_part(getattr(furniture, name)())


@pytest.mark.parametrize(
    "base, n_sockets", [(furniture.beam_base, 2), (furniture.stool_base, 4)]
)
def test_bases_have_numbered_sockets_on_the_top_face(base, n_sockets):
    part = base()
    top = part.bounds()[1][2]
    names = sorted(k for k in part.sites if k.startswith("socket_"))
    assert names == [f"socket_{i}" for i in range(1, n_sockets + 1)]
    for k in names:
        assert part.sites[k].p[2] == pytest.approx(top)
        assert part.sites[k].orientation == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize("leg", [furniture.beam_leg, furniture.stool_leg])
def test_leg_sites(leg):
    part = leg()
    lo, hi = part.bounds()
    assert part.sites["tip"].p == pytest.approx([0, 0, lo[2]])
    assert part.sites["top"].p == pytest.approx([0, 0, hi[2]])
    assert part.grasp_width == pytest.approx(0.030)
    assert (hi - lo)[2] == pytest.approx(0.120)


@pytest.mark.parametrize("clearance", [0.5, 1.0])
@pytest.mark.parametrize(
    "base, leg_section",
    [
        (furniture.beam_base, rectangle(30.0, 30.0)),
        (furniture.stool_base, circle(15.0, furniture.ROUND_LEG_SEGMENTS)),
    ],
)
def test_socket_clearance_is_exact(base, leg_section, clearance):
    part = base(clearance_mm=clearance)
    site = part.sites["socket_1"].p * 1000
    # the holed top slab: pieces touching the top face; hole boundary = gap to the leg section
    top = part.bounds()[1][2]
    leg = leg_section + site[:2]
    top_slab = [p for p in part.collision if p[:, 2].max() == pytest.approx(top)]
    pieces = [convex_hull(p[:, :2] * 1000) for p in top_slab]
    near = [boundary_distance(leg, p) for p in pieces]
    assert min(near) == pytest.approx(clearance, abs=1e-6)


def test_leg_goal_pose_reaches_the_socket_bottom_and_foot_slides_on_the_leg_top():
    base, leg, foot = furniture.beam_base(), furniture.beam_leg(), furniture.beam_foot()
    leg_goal = Pose() @ base.sites["socket_1"] @ Pose((0, 0, -0.030)) @ leg.sites["tip"].inverse()
    leg_lo = leg.solids[0].transformed(leg_goal).bounds()[0]
    assert leg_lo[2] == pytest.approx(0.040 - 0.030)  # socket floor
    foot_goal = leg_goal @ leg.sites["top"] @ Pose((0, 0, -0.025)) @ foot.sites["tip"].inverse()
    foot_lo, foot_hi = foot.visual_mesh().transformed(foot_goal).bounds()
    leg_top = (leg_goal @ leg.sites["top"]).p[2]
    assert foot_lo[2] == pytest.approx(leg_top - 0.025)
    assert foot_hi[2] - leg_top == pytest.approx(0.035 - 0.025)
    # the foot's socket site is at its opening and its z points out of the opening (down)
    assert foot.sites["socket"].rotation @ np.array([0, 0, 1.0]) == pytest.approx([0, 0, -1.0])


def test_everything_a_gripper_picks_fits_the_panda():
    for name in ["beam_leg", "beam_foot", "stool_leg", "stool_foot"]:
        assert getattr(furniture, name)().grasp_width <= 0.080
    assert furniture.beam_base().grasp_width is None


@pytest.mark.parametrize("foot", [furniture.beam_foot, furniture.stool_foot])
def test_a_foot_is_gripped_on_walls_that_are_each_one_full_height_piece(foot):
    # the fingers hold a foot by two opposite walls (any two: a square foot is grasped at any
    # quarter turn); a wall made of thin strips gives contact normals that hold a finger in
    g = foot()
    pieces = [np.asarray(c) for c in g.collision]
    half = max(float(np.abs(c[:, :2]).max()) for c in pieces)
    lo = min(float(c[:, 2].min()) for c in pieces)
    hi = max(float(c[:, 2].max()) for c in pieces)
    skin = furniture.WALL_SKIN_MM * 1e-3
    for axis in (0, 1):
        for side in (-1.0, 1.0):
            on_wall = [c for c in pieces if np.isclose((side * c[:, axis]).max(), half)]
            for c in on_wall:  # every piece the wall is made of: full height, not a thin strip
                assert np.isclose(c[:, 2].min(), lo) and np.isclose(c[:, 2].max(), hi)
                assert np.ptp(c[:, 0]) >= skin - 1e-9 and np.ptp(c[:, 1]) >= skin - 1e-9
            # and one of them covers the wall between the neighbouring walls' slabs
            assert max(np.ptp(c[:, 1 - axis]) for c in on_wall) >= 2 * (half - skin) - 1e-9
