"""FMB parts built from the README measurements: sizes, exact volumes, clearances, hole layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arch_bt.cad.decompose import decompose_union
from arch_bt.cad.fmb import (
    FMB_SHAPES,
    fmb_board,
    fmb_fixture,
    fmb_hole_polygons_mm,
    fmb_peg,
    peg_section,
)
from arch_bt.cad.part import PartGeometry
from arch_bt.cad.polygon import (
    area,
    boundary_distance,
    convex_hull,
    convex_overlap,
    extent,
    min_gap,
    transform2d,
)
from arch_bt.geometry import Pose

o3d = pytest.importorskip("open3d")

# README "bbox x×y" (mm) of each peg; stepped pegs: overall (= base) extent.
README_BBOX_MM = {
    "hexagon": (29.43, 33.19),
    "star": (35.33, 33.60),
    "squarecircle": (40.00, 15.00),
    "3prong": (40.00, 37.32),
    "circle": (32.43, 32.43),
    "oval": (34.75, 23.16),
    "arch": (38.61, 23.17),
    "doublesquare": (40.15, 15.44),
    "rectangle": (32.43, 20.85),
}
# README "rel. board centre" column (mm): hole bbox centre relative to the board centre.
README_HOLES_MM = {
    "circle": (-7.033, -2.471),
    "hexagon": (-74.113, -71.345),
    "arch": (67.966, -71.525),
    "rectangle": (68.913, 65.475),
    "oval": (-6.457, 66.319),
    "star": (-73.034, 0.840),
    "doublesquare": (67.875, -3.874),
    "squarecircle": (-72.000, 67.799),
    "3prong": (-7.271, -68.119),
}


@pytest.fixture(scope="module")
def boards() -> dict[float, PartGeometry]:
    return {c: fmb_board(clearance_mm=c) for c in (0.5, 1.5)}


def _hull_volume(piece: np.ndarray) -> tuple[float, int]:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(piece)))
    hull, idx = pc.compute_convex_hull()
    return hull.get_volume(), len(idx)


def assert_valid_part(part: PartGeometry) -> None:
    """Closed shells, exact volume, convex collision pieces that fill exactly the solid."""
    for s in part.solids:
        assert s.is_watertight()
    assert part.volume() == pytest.approx(part.analytic_volume, rel=1e-6)
    total = 0.0
    for piece in part.collision:
        vol, n_hull_vertices = _hull_volume(piece)
        assert n_hull_vertices == len(piece), "piece has interior or duplicated points: not convex"
        total += vol
    assert total == pytest.approx(part.volume(), rel=1e-6)


@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_peg_is_a_valid_part(shape):
    assert_valid_part(fmb_peg(shape))


@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_peg_size_matches_readme(shape):
    lo, hi = fmb_peg(shape).bounds()
    size_mm = (hi - lo) * 1000
    assert size_mm[:2] == pytest.approx(README_BBOX_MM[shape], abs=0.1)
    assert size_mm[2] == pytest.approx(100.0)
    # frame: bbox centre in x/y, middle of the length in z
    assert (lo + hi) / 2 == pytest.approx([0, 0, 0], abs=1e-9)


def test_3prong_base_is_the_triangle_grown_by_10mm():
    sec = peg_section("3prong")
    assert extent(sec.base) == pytest.approx([40.0, 37.32], abs=0.005)
    assert extent(np.concatenate(sec.profile)) == pytest.approx([32.0, 29.32], abs=0.01)


@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_peg_sites_tip_and_grasp(shape):
    peg = fmb_peg(shape)
    lo, hi = peg.bounds()
    tip = peg.sites["tip"]
    assert tip.position == pytest.approx((0.0, 0.0, lo[2]))
    assert tip.orientation == (0.0, 0.0, 0.0, 1.0)
    assert lo[2] < peg.sites["grasp"].p[2] < hi[2]
    assert 0 < peg.grasp_width <= 0.08  # fits a Panda gripper


@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_both_finger_pads_touch_a_peg_near_its_grasp_axis(shape):
    """The fingers close along the grasp site's x axis; each pad's contact with the section
    there lies within 5 mm of the axis (the 3prong closed along its own x touched two rounded
    corners 8.7 mm off it, and the part turned in the grasp during INSERT's search)."""
    peg = fmb_peg(shape)
    site = peg.sites["grasp"]
    z = site.p[2]
    pts = np.concatenate([c for c in peg.collision if c[:, 2].min() <= z <= c[:, 2].max()])
    closing = site.rotation[:2, 0]
    along_pad = np.array([-closing[1], closing[0]])
    xy = pts[:, :2] - site.p[:2]
    for sign in (1.0, -1.0):
        reach = sign * xy @ closing
        touching = reach > reach.max() - 0.0005
        lo, hi = np.sort(xy[touching] @ along_pad)[[0, -1]]  # the contact: a point or a flat face
        assert max(0.0, lo, -hi) < 0.005
    assert peg.grasp_width == pytest.approx(float(np.ptp(xy @ closing)), abs=1e-6)


@pytest.mark.parametrize("shape", ["squarecircle", "doublesquare", "3prong"])
def test_stepped_pegs_put_the_prongs_at_minus_z(shape):
    peg = fmb_peg(shape)
    prong_lo, prong_hi = (np.min([s.bounds()[k] for s in peg.solids[:-1]], axis=0) for k in (0, 1))
    base_lo, base_hi = peg.solids[-1].bounds()
    assert prong_lo[2] == pytest.approx(-0.05) and base_hi[2] == pytest.approx(0.05)
    assert np.max([s.bounds()[1][2] for s in peg.solids[:-1]]) == pytest.approx(base_lo[2])
    assert extent(peg_section(shape).base) == pytest.approx(README_BBOX_MM[shape], abs=0.1)


def test_symmetries():
    sym = {s: (fmb_peg(s).z_symmetry_order, fmb_peg(s).flip_symmetric) for s in FMB_SHAPES}
    assert sym["hexagon"] == (6, True) and sym["star"] == (5, True)
    assert sym["circle"] == (0, True) and sym["3prong"] == (3, False)
    assert sym["arch"] == (1, True) and sym["rectangle"] == (2, True)
    # the star and the arch turn end for end about part y, the others about part x
    assert {s for s in FMB_SHAPES if fmb_peg(s).flip_axis_deg == 90.0} == {"star", "arch"}


def test_non_convex_pegs_collide_as_their_real_shape():
    star = fmb_peg("star")
    assert len(star.collision) > 1
    hull_area = area(convex_hull(np.concatenate([p[:, :2] for p in star.collision])))
    assert star.volume() < 0.9 * hull_area * 0.1  # the pieces do not fill the star's hull


def test_board_is_a_valid_part(boards):
    for board in boards.values():
        assert_valid_part(board)
        lo, hi = board.bounds()
        assert (hi - lo) * 1000 == pytest.approx([230.0, 230.0, 50.0])
        assert lo[2] == pytest.approx(0.0)
        assert len(board.collision) < 400


def test_hole_sites_match_readme_table(boards):
    board = boards[1.5]
    assert set(board.sites) == {f"hole_{s}" for s in FMB_SHAPES}
    for shape, (x, y) in README_HOLES_MM.items():
        site = board.sites[f"hole_{shape}"]
        assert site.p * 1000 == pytest.approx([x, y, 50.0], abs=1e-6)
        yaw = math.degrees(math.atan2(site.rotation[1, 0], site.rotation[0, 0])) % 360
        assert yaw == pytest.approx(180.0 if shape == "3prong" else 0.0, abs=1e-6)


def _placed_profile(board: PartGeometry, shape: str, dx_mm: float = 0.0) -> list[np.ndarray]:
    """Peg profile pieces (mm) placed at the hole site, optionally shifted along board x."""
    site = board.sites[f"hole_{shape}"]
    yaw = math.atan2(site.rotation[1, 0], site.rotation[0, 0])
    x, y = site.p[:2] * 1000
    return [transform2d(p, yaw, x + dx_mm, y) for p in decompose_union(peg_section(shape).profile)]


def _board_pieces_mm(board: PartGeometry) -> list[np.ndarray]:
    return [convex_hull(p[:, :2] * 1000) for p in board.collision]


@pytest.mark.parametrize("clearance", [0.5, 1.5])
@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_hole_clearance_is_exact(shape, clearance):
    gaps = [
        min_gap(p, h)
        for p, h in zip(peg_section(shape).profile, fmb_hole_polygons_mm(shape, clearance))
    ]
    assert min(gaps) >= clearance - 1e-9
    assert min(gaps) == pytest.approx(clearance, abs=1e-6)  # equal on the flats


@pytest.mark.parametrize("clearance", [0.5, 1.5])
@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_peg_fits_its_hole_and_not_when_shifted(boards, shape, clearance):
    board = boards[clearance]
    pieces = _board_pieces_mm(board)
    inserted = _placed_profile(board, shape)
    assert not any(convex_overlap(a, b, tol=1e-9) for a in inserted for b in pieces)
    gap = min(boundary_distance(a, b) for a in inserted for b in pieces)
    assert gap == pytest.approx(clearance, abs=1e-6)
    shifted = _placed_profile(board, shape, dx_mm=2 * clearance)
    assert any(convex_overlap(a, b, tol=1e-6) for a in shifted for b in pieces)


def test_fixture_is_a_valid_part_shaped_like_the_real_one():
    fx = fmb_fixture()
    assert_valid_part(fx)
    lo, hi = fx.bounds()
    assert (hi - lo) * 1000 == pytest.approx([107.65, 120.0, 76.30], abs=0.5)
    slot = fx.sites["slot"]
    assert slot.p[2] == pytest.approx(0.007)  # on the base plate's top surface
    assert 0.007 < slot.p[0] < hi[0]


def test_goal_pose_formula_seats_the_peg_tip_at_the_requested_depth(boards):
    board = boards[1.5]
    peg = fmb_peg("3prong")
    depth = 0.03
    site = board.sites["hole_3prong"]
    goal = Pose((0.1, 0.2, 0.0)) @ site @ Pose((0, 0, -depth)) @ peg.sites["tip"].inverse()
    tip_world = goal @ peg.sites["tip"]
    assert tip_world.p == pytest.approx([0.1 + site.p[0], 0.2 + site.p[1], 0.05 - depth])


def test_3prong_hole_prongs_sit_where_the_real_board_has_them(boards):
    """README: Ø≈14.9 holes at (−13.045, −91.714), (6.955, −91.714), (−3.045, −74.393), mesh frame."""
    board_centre = np.array([4.143, -14.934])
    real = np.array([[-13.045, -91.714], [6.955, -91.714], [-3.045, -74.393]]) - board_centre
    site = boards[1.5].sites["hole_3prong"]
    centres_m = np.array([[*(p.mean(axis=0) / 1000), 0.0] for p in peg_section("3prong").profile])
    ours = site.transform_points(centres_m)[:, :2] * 1000
    for r in real:
        assert min(np.linalg.norm(ours - r, axis=1)) < 0.1
