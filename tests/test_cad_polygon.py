"""Planar geometry and exact convex decomposition: the base everything else is extruded from."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arch_bt.cad.decompose import decompose_polygon, decompose_region, decompose_union
from arch_bt.cad.fmb import FMB_SHAPES, board_holes_mm, peg_section
from arch_bt.cad.mesh import extrude_region
from arch_bt.cad.polygon import (
    area,
    circle,
    convex_overlap,
    extent,
    is_convex,
    miter_offset,
    min_gap,
    orient_ccw,
    point_in_polygon,
    points_in_polygon,
    rectangle,
    regular_polygon,
    rounded_convex,
    signed_area,
    transform2d,
)
from arch_bt.errors import GeometryError

STAR = np.array(
    [
        [r * math.cos(math.pi / 2 + k * math.pi / 5), r * math.sin(math.pi / 2 + k * math.pi / 5)]
        for k, r in enumerate([10.0, 4.0] * 5)
    ]
)


def test_area_and_orientation():
    sq = rectangle(2.0, 3.0)
    assert area(sq) == pytest.approx(6.0)
    assert signed_area(sq[::-1]) == pytest.approx(-6.0)
    assert signed_area(orient_ccw(sq[::-1])) == pytest.approx(6.0)


def test_regular_polygon_and_circle_keep_an_exact_bbox():
    hexa = regular_polygon(6, 2.0, math.pi / 2)
    assert hexa[0] == pytest.approx([0.0, 2.0])
    assert extent(circle(5.0, 32)) == pytest.approx([10.0, 10.0])
    assert area(circle(1.0, 256)) == pytest.approx(math.pi, rel=1e-3)


def test_rounded_convex_is_the_minkowski_sum_with_a_disk():
    core = rectangle(4.0, 2.0)
    r = rounded_convex(core, 1.0, 64)
    assert is_convex(r)
    assert extent(r) == pytest.approx([6.0, 4.0])
    # area of core + perimeter * r + pi r^2 (chords make it slightly smaller)
    assert area(r) == pytest.approx(8.0 + 12.0 + math.pi, rel=1e-3)
    stadium = rounded_convex(np.array([[-1.0, 0.0], [1.0, 0.0]]), 1.0, 8)
    assert extent(stadium) == pytest.approx([4.0, 2.0])


def test_miter_offset_moves_every_edge_by_d_also_at_reflex_corners():
    big = miter_offset(STAR, 0.5)
    assert min_gap(STAR, big) == pytest.approx(0.5, abs=1e-12)
    sq = miter_offset(rectangle(2.0, 2.0), 0.25)
    assert extent(sq) == pytest.approx([2.5, 2.5])
    shrunk = miter_offset(rectangle(2.0, 2.0), -0.25)
    assert area(shrunk) == pytest.approx(1.5**2)
    with pytest.raises(GeometryError, match="too large"):
        miter_offset(rectangle(2.0, 2.0), -1.5)


def test_point_in_polygon_and_min_gap():
    sq = rectangle(2.0, 2.0)
    assert point_in_polygon([0.0, 0.0], sq) and not point_in_polygon([1.5, 0.0], sq)
    pts = np.array([[0, 0], [5, 5], [0.9, -0.9]])
    assert points_in_polygon(pts, sq).tolist() == [True, False, True]
    inner = transform2d(rectangle(1.0, 1.0), 0.0, 0.2, 0.0)
    assert min_gap(inner, sq) == pytest.approx(0.3)
    assert min_gap(transform2d(inner, 0.0, 1.0, 0.0), sq) <= 0.0  # pokes out


def test_convex_overlap_ignores_touching():
    a = rectangle(1.0, 1.0)
    assert not convex_overlap(a, transform2d(a, 0.0, 1.0, 0.0))
    assert convex_overlap(a, transform2d(a, 0.3, 0.9, 0.0))


def _assert_exact_tiling(pieces, outer, holes=()):
    """Pieces are convex, interior-disjoint, inside the region, and their areas sum to its area."""
    region_area = (area(outer) if outer is not None else 0.0) + (
        -1 if outer is not None else 1
    ) * sum(area(h) for h in holes)
    assert sum(area(p) for p in pieces) == pytest.approx(region_area, rel=1e-9)
    for p in pieces:
        assert is_convex(p), p
        c = p.mean(axis=0)
        inside_hole = any(point_in_polygon(c, h) for h in holes)
        if outer is not None:
            assert point_in_polygon(c, outer) and not inside_hole
        else:
            assert inside_hole
    lo = np.array([p.min(0) for p in pieces])
    hi = np.array([p.max(0) for p in pieces])
    for i, p in enumerate(pieces):
        near = np.nonzero(np.all(lo < hi[i], axis=1) & np.all(hi > lo[i], axis=1))[0]
        for j in near[near > i]:
            assert not convex_overlap(p, pieces[j], tol=1e-9 * float(extent(p).max())), (i, j)


@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_peg_profiles_decompose_exactly(shape):
    sec = peg_section(shape)
    pieces = decompose_union(sec.profile)
    _assert_exact_tiling(pieces, None, sec.profile)
    for comp in sec.profile:
        _assert_exact_tiling(decompose_polygon(comp), comp)


@pytest.mark.parametrize("shape", FMB_SHAPES)
def test_hole_regions_decompose_exactly(shape):
    holes = [miter_offset(p, 1.5) for p in peg_section(shape).profile]
    outer = rectangle(80.0, 70.0)
    _assert_exact_tiling(decompose_region(outer, holes), outer, holes)


def test_star_and_arch_need_several_pieces():
    assert len(decompose_polygon(STAR)) > 1
    assert len(decompose_polygon(peg_section("arch").profile[0])) > 1
    assert len(decompose_polygon(rectangle(1.0, 1.0))) == 1


@pytest.mark.parametrize("clearance", [0.5, 1.5])
def test_board_region_decomposes_exactly_into_few_pieces(clearance):
    outer = rectangle(230.0, 230.0)
    holes = [h for hs in board_holes_mm(clearance).values() for h in hs]
    pieces = decompose_region(outer, holes)
    _assert_exact_tiling(pieces, outer, holes)
    assert len(pieces) < 400


def test_region_with_outer_none_is_the_union_of_the_polygons():
    prongs = list(peg_section("3prong").profile)
    assert len(decompose_region(None, prongs)) == 3


def test_overlapping_holes_are_rejected():
    outer = rectangle(10.0, 10.0)
    with pytest.raises(GeometryError, match="overlap"):
        decompose_region(outer, [rectangle(2.0, 2.0), rectangle(2.0, 2.0, (1.0, 0.5))])
    with pytest.raises(GeometryError, match="inside the outline"):
        decompose_region(outer, [rectangle(2.0, 2.0, (5.0, 0.0))])


def _random_region(seed: int):
    """A plate with randomly rotated FMB holes on a jittered grid (fixed seed)."""
    rng = np.random.default_rng(seed)
    shapes = list(FMB_SHAPES)
    holes = []
    for ix in range(3):
        for iy in range(3):
            shape = shapes[rng.integers(len(shapes))]
            d, yaw = rng.uniform(0.1, 2.0), rng.uniform(0, 2 * math.pi)
            x, y = -60.0 + 60.0 * ix + rng.uniform(-3, 3), -60.0 + 60.0 * iy + rng.uniform(-3, 3)
            for h in peg_section(shape).profile:
                holes.append(transform2d(miter_offset(h, d), yaw, x, y))
    return rectangle(190.0, 190.0), holes


@pytest.mark.parametrize("seed", range(5))
def test_randomly_rotated_holes_decompose_exactly_and_extrude_watertight(seed):
    outer, holes = _random_region(seed)
    pieces = decompose_region(outer, holes)
    _assert_exact_tiling(pieces, outer, holes)
    mesh = extrude_region(outer, holes, 0.0, 10.0, pieces=pieces)
    assert mesh.is_watertight()
    expected = (area(outer) - sum(area(h) for h in holes)) * 10.0
    assert mesh.volume() == pytest.approx(expected, rel=1e-9)
