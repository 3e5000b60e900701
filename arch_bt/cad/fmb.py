"""Parametric Functional Manipulation Benchmark parts: 9 Small pegs, the Small board, the fixture.

Dimensions come from the real FMB CAD (see /work/shared/fmb_cad/README.md, mm); the builders take
millimetres (``_mm`` parameters) and output metres. Building the parts ourselves (instead of
loading the OBJs) gives exact clearances, exact convex collision pieces and analytic volumes.

Peg frame: origin at the profile's bounding-box centre in x/y and at the middle of the length in
z; +z up in the goal (inserted) pose, so the insertion end is at -z. The stepped pegs
(squarecircle, doublesquare, 3prong) have their prong section at -z (z = -L/2 ... -L/2 + prong
length) and the wider base above it; this is the real mesh mirrored in z (their OBJs put the
prongs at +z).

Board frame: origin at the board's bbox centre in x/y, z = 0 at the bottom, top at +thickness.
Fixture frame: x = 0 at the back wall's outer face (the fixture extends towards +x), y = 0 at
its centre, z = 0 at the bottom of the base plate.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from arch_bt.cad.decompose import decompose_polygon, decompose_region
from arch_bt.cad.extrusion import Slab, build_slabs, check_holes, grasp_site
from arch_bt.cad.mesh import TriMesh, convex_prism_vertices, extrude_region
from arch_bt.cad.polygon import (
    Polygon,
    area,
    convex_hull,
    circle,
    extent,
    miter_offset,
    rectangle,
    rounded_convex,
    transform2d,
)
from arch_bt.cad.part import PartGeometry
from arch_bt.errors import GeometryError
from arch_bt.geometry import Pose

log = logging.getLogger(__name__)

MM = 1e-3
FMB_SHAPES: tuple[str, ...] = (
    "hexagon",
    "star",
    "squarecircle",
    "3prong",
    "circle",
    "oval",
    "arch",
    "doublesquare",
    "rectangle",
)

# Hole centres relative to the board's bbox centre (README "rel. board centre"), mm, yaw deg.
HOLE_LAYOUT_MM: dict[str, tuple[float, float, float]] = {
    "circle": (-7.033, -2.471, 0.0),
    "hexagon": (-74.113, -71.345, 0.0),
    "arch": (67.966, -71.525, 0.0),
    "rectangle": (68.913, 65.475, 0.0),
    "oval": (-6.457, 66.319, 0.0),
    "star": (-73.034, 0.840, 0.0),
    "doublesquare": (67.875, -3.874, 0.0),
    "squarecircle": (-72.000, 67.799, 0.0),
    "3prong": (-7.271, -68.119, 180.0),
}


@dataclass(frozen=True)
class PegSection:
    """Cross-sections of one peg in mm: the insertion profile and, for stepped pegs, the base."""

    profile: tuple[Polygon, ...]  # disjoint components that go into the hole
    base: Polygon | None  # None for straight (single-profile) pegs
    prong_fraction: float  # share of the length taken by the prongs (stepped pegs)
    z_symmetry_order: int
    flip_symmetric: bool
    # The fingers close along the peg's x axis, or along y where x would put them on two
    # rounded corners off the pad centres (the 3prong: along x they touch the base's two upper
    # corners 8.7 mm off the grasp axis; along y one pad lies flat on the base's straight edge
    # and the other on the opposite corner, both on the axis).
    grasp_closing: str = "x"
    flip_axis_deg: float = 0.0  # the flip's axis from part x (the star and the arch: part y)


def _hexagon() -> PegSection:
    flats, corners = 29.425, 33.19  # across flats (x), across rounded corners (y)
    c30 = math.cos(math.pi / 6)
    apothem = (corners / 2 - flats / 2) / (1 / c30 - 1)  # core hexagon apothem
    rho = flats / 2 - apothem  # corner radius
    core = np.array(
        [[(apothem / c30) * math.cos(a), (apothem / c30) * math.sin(a)] for a in
         np.pi / 2 + np.arange(6) * np.pi / 3]
    )
    return PegSection((rounded_convex(core, rho, 2),), None, 1.0, 6, True)


def _star() -> PegSection:
    width, height, area_mm2 = 35.328, 33.599, 575.069  # bbox and README volume / length
    r_out = width / (2 * math.cos(math.radians(18)))
    r_in = area_mm2 / (5 * r_out * math.sin(math.radians(36)))
    ang = np.pi / 2 + np.arange(10) * np.pi / 5
    rad = np.where(np.arange(10) % 2 == 0, r_out, r_in)
    pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    pts[:, 1] -= r_out * (1 - math.cos(math.radians(36))) / 2  # bbox centre at the origin
    if abs(extent(pts)[1] - height) > 0.01:
        raise GeometryError("star: outer radius inconsistent with the README bbox")
    return PegSection((pts,), None, 1.0, 5, True, flip_axis_deg=90.0)


def _circle() -> PegSection:
    return PegSection((circle(32.432 / 2, 32),), None, 1.0, 0, True)


def _oval() -> PegSection:
    w, h = 34.749, 23.164
    seg = np.array([[-(w - h) / 2, 0.0], [(w - h) / 2, 0.0]])
    return PegSection((rounded_convex(seg, h / 2, 8),), None, 1.0, 2, True)


def _arch() -> PegSection:
    w, h, r, n = 38.61, 23.166, 12.36, 12
    t = np.pi - np.arange(1, n) * np.pi / n
    arc = np.stack([r * np.cos(t), -h / 2 + r * np.sin(t)], axis=1)
    pts = np.concatenate(
        [
            [[-w / 2, -h / 2], [-r, -h / 2]],
            arc,
            [[r, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]],
        ]
    )
    return PegSection((pts,), None, 1.0, 1, True, flip_axis_deg=90.0)


def _rectangle() -> PegSection:
    w, h, r = 32.432, 20.849, 2.5
    return PegSection((rounded_convex(rectangle(w - 2 * r, h - 2 * r), r, 2),), None, 1.0, 2, True)


def _squarecircle() -> PegSection:
    side, dia, pitch = 15.0, 15.0, 25.0  # 40 x 15 overall
    sq = rectangle(side, side, (-pitch / 2, 0.0))
    ci = circle(dia / 2, 24) + np.array([pitch / 2, 0.0])
    rounded_sq = rounded_convex(rectangle(side - 6, side - 6, (-pitch / 2, 0.0)), 3.0, 4)
    base = convex_hull(np.concatenate([rounded_sq, ci]))
    return PegSection((sq, ci), base, 0.5, 1, False)


def _doublesquare() -> PegSection:
    side, pitch, width, r = 15.443, 24.71, 40.153, 1.86
    squares = tuple(rectangle(side, side, (s * pitch / 2, 0.0)) for s in (-1, 1))
    base = rounded_convex(rectangle(width - 2 * r, side - 2 * r), r, 2)
    return PegSection(squares, base, 0.5, 2, False)


def _3prong() -> PegSection:
    side, prong_r, base_r = 20.0, 6.0, 10.0
    hgt = side * math.sqrt(3) / 2
    centres = np.array([[0.0, -hgt / 2], [side / 2, hgt / 2], [-side / 2, hgt / 2]])
    prongs = tuple(circle(prong_r, 12) + c for c in centres)
    base = rounded_convex(centres, base_r, 4)
    return PegSection(prongs, base, 0.6, 3, False, grasp_closing="y")


_SECTIONS = {
    "hexagon": _hexagon,
    "star": _star,
    "squarecircle": _squarecircle,
    "3prong": _3prong,
    "circle": _circle,
    "oval": _oval,
    "arch": _arch,
    "doublesquare": _doublesquare,
    "rectangle": _rectangle,
}


def peg_section(shape: str) -> PegSection:
    """The mm cross-sections of one FMB peg (part frame)."""
    try:
        return _SECTIONS[shape]()
    except KeyError:
        known = ", ".join(FMB_SHAPES)
        raise GeometryError(f"unknown FMB shape {shape!r}; known: {known}") from None


def fmb_profile_mm(shape: str) -> tuple[Polygon, ...]:
    """Insertion profile components (mm, peg frame)."""
    return peg_section(shape).profile


def fmb_hole_polygons_mm(shape: str, clearance_mm: float) -> list[Polygon]:
    """The board holes of one shape in its hole-site frame (mm): profile offset by clearance."""
    return [miter_offset(p, clearance_mm) for p in fmb_profile_mm(shape)]


def _scaled(mesh: TriMesh, s: float = MM) -> TriMesh:
    return TriMesh(mesh.vertices * s, mesh.faces)


def _prisms(pieces: list[Polygon], z0: float, z1: float) -> list[np.ndarray]:
    return [convex_prism_vertices(p, z0, z1) * MM for p in pieces]


def fmb_peg(shape: str, length_mm: float = 100.0) -> PartGeometry:
    """One FMB peg; stepped pegs keep their README prong/base length ratio."""
    sec = peg_section(shape)
    if not length_mm > 0:
        raise GeometryError(f"fmb_peg: length_mm must be positive, got {length_mm}")
    zlo, zhi = -length_mm / 2, length_mm / 2
    z_split = zlo + sec.prong_fraction * length_mm
    slabs = [Slab(comp, (), zlo, z_split) for comp in sec.profile]
    if sec.base is not None:
        slabs.append(Slab(sec.base, (), z_split, zhi))
        grasp_z, grasp_section = (z_split + zhi) / 2, sec.base
    else:
        grasp_z, grasp_section = length_mm / 4, sec.profile[0]  # centre of the upper half
    solids, collision, vol = build_slabs(slabs)
    axis = {"x": 0, "y": 1}[sec.grasp_closing]
    grasp_w = extent(grasp_section)[axis]
    return PartGeometry(
        name=f"fmb_{shape}",
        solids=tuple(solids),
        collision=tuple(collision),
        analytic_volume=vol,
        sites={
            "tip": Pose((0.0, 0.0, zlo * MM)),
            # the grasp site's x axis is the closing direction (arch_bt.grasp)
            "grasp": grasp_site(grasp_z, sec.grasp_closing),
        },
        z_symmetry_order=sec.z_symmetry_order,
        flip_symmetric=sec.flip_symmetric,
        flip_axis_deg=sec.flip_axis_deg,
        grasp_width=grasp_w * MM,
    )


def board_holes_mm(clearance_mm: float) -> dict[str, list[Polygon]]:
    """Every hole polygon in board coordinates (mm), by shape."""
    out = {}
    for shape in FMB_SHAPES:
        x, y, yaw = HOLE_LAYOUT_MM[shape]
        holes = fmb_hole_polygons_mm(shape, clearance_mm)
        out[shape] = [transform2d(h, math.radians(yaw), x, y) for h in holes]
    return out


def fmb_board(
    clearance_mm: float = 1.5, thickness_mm: float = 50.0, size_mm: float = 230.0
) -> PartGeometry:
    """The Small board: a plate with one straight through-hole per peg (13 holes in all)."""
    if not 0 <= clearance_mm < 5:
        raise GeometryError(f"fmb_board: clearance_mm must be in [0, 5), got {clearance_mm}")
    if not thickness_mm > 0:
        raise GeometryError(f"fmb_board: thickness_mm must be positive, got {thickness_mm}")
    outer = rectangle(size_mm, size_mm)
    holes = [h for hs in board_holes_mm(clearance_mm).values() for h in hs]
    check_holes(outer, holes, "fmb_board", outside="; use a larger board",
                overlap="; clearance too large")
    pieces = decompose_region(outer, holes)
    mesh = extrude_region(outer, holes, 0.0, thickness_mm, pieces=pieces)
    vol = (area(outer) - sum(area(h) for h in holes)) * thickness_mm
    sites = {
        f"hole_{s}": Pose.from_xyz_rpy(
            (x * MM, y * MM, thickness_mm * MM), (0.0, 0.0, math.radians(yaw))
        )
        for s, (x, y, yaw) in HOLE_LAYOUT_MM.items()
    }
    log.debug("fmb_board: %d holes, %d convex pieces", len(holes), len(pieces))
    return PartGeometry(
        name="fmb_board",
        solids=(_scaled(mesh),),
        collision=tuple(_prisms(pieces, 0.0, thickness_mm)),
        analytic_volume=vol * MM**3,
        sites=sites,
    )


def fmb_fixture(
    plate_mm: float = 7.0,
    width_mm: float = 120.0,
    base_length_mm: float = 73.27,
    lip_angle_deg: float = 50.0,
    lip_length_mm: float = 42.75,
    slot_offset_mm: float = 20.0,
) -> PartGeometry:
    """The re-orientation fixture: base plate, back wall with a concave top edge, inclined lip.

    Built from 7 mm plates, each an extruded (convex-decomposed) profile: the wall is a y-z profile
    extruded along x, base + lip one x-z profile extruded along y; they touch at x = plate.
    The two screw holes of the real base are left out (they do not touch a peg).
    Site ``slot``: on the base's top surface, centred in y, `slot_offset_mm` in front of the back
    wall's inner face; a peg lying on its side along x, released with its end over the slot, tips
    against the wall and ends up standing. Identity rotation (x away from the wall).
    """
    t = plate_mm
    if min(plate_mm, width_mm, base_length_mm, lip_length_mm) <= 0 or not 0 < lip_angle_deg < 90:
        raise GeometryError("fmb_fixture: sizes must be positive and the lip angle in (0, 90)")
    # wall top heights (mm above the base bottom) at |y|; concave, from the real mesh
    ys = np.array([0.0, 15.0, 30.0, 45.0, 55.0, 60.0]) * (width_mm / 120.0)
    zs = np.array([57.0, 57.8, 60.3, 64.6, 71.9, 76.3])
    top = np.concatenate([np.stack([ys[::-1], zs[::-1]], 1), np.stack([-ys[1:], zs[1:]], 1)])
    wall = np.concatenate([[[-width_mm / 2, 0.0], [width_mm / 2, 0.0]], top])
    a = math.radians(lip_angle_deg)
    u, n_in = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    x_out = t + base_length_mm  # lip outer face meets the base bottom here
    p_top = np.array([x_out, 0.0]) + lip_length_mm * u
    # inner face (parallel, t inside) meets the base top z = t at x_in
    inner0 = np.array([x_out, 0.0]) + t * n_in
    s = (t - inner0[1]) / u[1]
    x_in = inner0[0] + s * u[0]
    side = np.array([[t, 0.0], [x_out, 0.0], p_top, p_top + t * n_in, [x_in, t], [t, t]])
    # y-z wall -> part: (u, v, w) = (y, z, x); x-z profile -> part: (u, v, w) = (x, z, -y)
    r_wall = Pose.from_matrix(np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]]))
    r_side = Pose.from_xyz_rpy((0, 0, 0), (math.pi / 2, 0, 0))
    solids, collision = [], []
    vol = 0.0
    for prof, w0, w1, pose in (
        (wall, 0.0, t, r_wall),
        (side, -width_mm / 2, width_mm / 2, r_side),
    ):
        pieces = decompose_polygon(prof)
        solids.append(_scaled(extrude_region(prof, (), w0, w1, pieces=pieces).transformed(pose)))
        collision += [pose.transform_points(convex_prism_vertices(p, w0, w1)) * MM for p in pieces]
        vol += area(prof) * (w1 - w0)
    return PartGeometry(
        name="fmb_fixture",
        solids=tuple(solids),
        collision=tuple(collision),
        analytic_volume=vol * MM**3,
        sites={"slot": Pose(((t + slot_offset_mm) * MM, 0.0, t * MM))},
    )
