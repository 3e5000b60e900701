"""Beam and Stool assembly parts (our own design, sized for a Franka Panda gripper, 80 mm max).

A task assembles base <- legs <- feet: each leg goes into a blind socket of the base, each foot
slides onto a leg's top. Sockets are the leg's section offset by `clearance_mm` per side, so the
fit is set by one number.

Frames: fixed bases have z = 0 at their bottom (like the FMB board), origin at the bbox centre in
x/y. Legs and feet have their origin at the centre of the part, +z up in the goal pose.
Blind sockets are built as two closed layers: a slab with the through-hole plus a solid slab.
"""

from __future__ import annotations

import math

import numpy as np

from arch_bt.cad.decompose import decompose_polygon, decompose_region
from arch_bt.cad.mesh import TriMesh, convex_prism_vertices, extrude_region
from arch_bt.cad.polygon import Polygon, area, circle, extent, miter_offset, rectangle
from arch_bt.cad.part import PartGeometry
from arch_bt.errors import GeometryError
from arch_bt.geometry import Pose

MM = 1e-3
PANDA_MAX_OPENING_MM = 80.0
LEG_GRASP_BELOW_TOP_MM = 28.0  # grasp site depth below a leg's top face


def _positive(**kw: float) -> None:
    for k, v in kw.items():
        if not v > 0:
            raise GeometryError(f"{k} must be positive, got {v}")


def _layers(
    outer: Polygon,
    holes: list[Polygon],
    z_lo: float,
    z_hi: float,
    z_split: float,
    holes_above: bool,
) -> tuple[list[TriMesh], list[np.ndarray], float]:
    """Two stacked closed slabs: one with `holes` (through), one solid; output in metres."""
    if not z_lo < z_split < z_hi:
        raise GeometryError("socket depth must be smaller than the part height")
    holed = (z_split, z_hi) if holes_above else (z_lo, z_split)
    solid = (z_lo, z_split) if holes_above else (z_split, z_hi)
    p_holed = decompose_region(outer, holes)
    p_solid = decompose_polygon(outer)
    meshes = [
        extrude_region(outer, holes, *holed, pieces=p_holed),
        extrude_region(outer, (), *solid, pieces=p_solid),
    ]
    pieces = [convex_prism_vertices(p, *holed) for p in p_holed]
    pieces += [convex_prism_vertices(p, *solid) for p in p_solid]
    vol = (area(outer) - sum(area(h) for h in holes)) * (holed[1] - holed[0])
    vol += area(outer) * (solid[1] - solid[0])
    return (
        [TriMesh(m.vertices * MM, m.faces) for m in meshes],
        [p * MM for p in pieces],
        vol * MM**3,
    )


def _base(
    name: str,
    outer: Polygon,
    leg_section: Polygon,
    centres: list[tuple[float, float]],
    height_mm: float,
    depth_mm: float,
    clearance_mm: float,
    z_symmetry_order: int,
) -> PartGeometry:
    if clearance_mm < 0:
        raise GeometryError(f"clearance_mm must be >= 0, got {clearance_mm}")
    hole = miter_offset(leg_section, clearance_mm)
    holes = [hole + np.array(c) for c in centres]
    solids, collision, vol = _layers(outer, holes, 0.0, height_mm, height_mm - depth_mm, True)
    sites = {
        f"socket_{i}": Pose((x * MM, y * MM, height_mm * MM)) for i, (x, y) in enumerate(centres, 1)
    }
    return PartGeometry(
        name=name,
        solids=tuple(solids),
        collision=tuple(collision),
        analytic_volume=vol,
        sites=sites,
        z_symmetry_order=z_symmetry_order,
    )


def _leg(name: str, section: Polygon, length_mm: float, z_sym: int) -> PartGeometry:
    _positive(length_mm=length_mm)
    w = extent(section)[0]
    if w > PANDA_MAX_OPENING_MM:
        raise GeometryError(f"{name}: {w} mm does not fit the gripper ({PANDA_MAX_OPENING_MM} mm)")
    h = length_mm / 2
    mesh = extrude_region(section, (), -h, h, pieces=[section])
    return PartGeometry(
        name=name,
        solids=(TriMesh(mesh.vertices * MM, mesh.faces),),
        collision=(convex_prism_vertices(section, -h, h) * MM,),
        analytic_volume=area(section) * length_mm * MM**3,
        sites={
            "tip": Pose((0.0, 0.0, -h * MM)),
            "top": Pose((0.0, 0.0, h * MM)),
            # Held near the top: the Panda palm is ~38 mm above the TCP, so grasping a 120 mm
            # leg at its middle would press its top into the palm.
            "grasp": Pose((0.0, 0.0, (h - LEG_GRASP_BELOW_TOP_MM) * MM)),
        },
        z_symmetry_order=z_sym,
        flip_symmetric=True,
        grasp_width=w * MM,
    )


def _foot(
    name: str,
    size_mm: float,
    height_mm: float,
    depth_mm: float,
    leg_section: Polygon,
    clearance_mm: float,
) -> PartGeometry:
    _positive(size_mm=size_mm, height_mm=height_mm, socket_depth_mm=depth_mm)
    if size_mm > PANDA_MAX_OPENING_MM:
        raise GeometryError(f"{name}: {size_mm} mm does not fit the gripper")
    if clearance_mm < 0:
        raise GeometryError(f"clearance_mm must be >= 0, got {clearance_mm}")
    outer = rectangle(size_mm, size_mm)
    hole = miter_offset(leg_section, clearance_mm)
    h = height_mm / 2
    solids, _, vol = _layers(outer, [hole], -h, h, -h + depth_mm, False)
    collision = _gripped_block_pieces(size_mm, hole, -h, h, -h + depth_mm)
    opening = Pose((0.0, 0.0, -h * MM))
    return PartGeometry(
        name=name,
        solids=tuple(solids),
        collision=tuple(collision),
        analytic_volume=vol,
        sites={
            "tip": opening,
            # z points out of the opening (down), as for every hole site
            "socket": opening @ Pose.from_xyz_rpy((0, 0, 0), (math.pi, 0, 0)),
            "grasp": Pose((0.0, 0.0, 0.0)),
        },
        z_symmetry_order=4,
        grasp_width=size_mm * MM,
    )


#: Thickness of the outer-wall slabs of a part the gripper holds by its walls (see below).
WALL_SKIN_MM = 3.0


def _gripped_block_pieces(size_mm: float, hole: Polygon, z_lo: float, z_hi: float,
                          z_split: float) -> tuple[np.ndarray, ...]:
    """Collision pieces (metres) of a square block with a blind socket opening at ``z_lo``, for
    a part held by its outer walls (a foot): four full-height wall slabs ``WALL_SKIN_MM`` thick,
    the ring between them and the socket (convex strips, full height), and a plug over the
    socket's bottom. The same solid as two stacked slabs, but every outer wall is one flat piece.

    Why: the plain decomposition of the holed slab covers two of the walls with eight strips,
    some 1.2 mm wide, with a seam to the solid slab above. Measured (Stool suite, trials 9 and
    18): a finger pad pressing 1 mm into such strips gets contact normals along the strips'
    slanted sides (the shortest way out of a thin piece), which hold the finger in: the gripper,
    commanded open at its full 30 N, stayed at 53.6 mm against 29 N of contact force and the foot
    left with the hand."""
    t = WALL_SKIN_MM
    half = size_mm / 2
    if np.abs(hole).max() >= half - t:
        raise GeometryError(f"socket ({2 * np.abs(hole).max():.1f} mm) leaves no room for "
                            f"{t} mm walls in a {size_mm} mm block")
    walls = [rectangle(t, size_mm, (-half + t / 2, 0.0)), rectangle(t, size_mm, (half - t / 2, 0.0)),
             rectangle(size_mm - 2 * t, t, (0.0, -half + t / 2)),
             rectangle(size_mm - 2 * t, t, (0.0, half - t / 2))]
    ring = decompose_region(rectangle(size_mm - 2 * t, size_mm - 2 * t), [hole])
    pieces = [convex_prism_vertices(q, z_lo, z_hi) for q in walls + ring]
    pieces += [convex_prism_vertices(q, z_split, z_hi) for q in decompose_polygon(hole)]
    return tuple(p * MM for p in pieces)


def _square_leg_section(side_mm: float) -> Polygon:
    _positive(leg_side_mm=side_mm)
    return rectangle(side_mm, side_mm)


#: Facets of the round stool legs and their sockets. A convex piece can touch only one facet of a
#: hole, so a socket costs at least this many collision pieces, and every piece in contact costs
#: narrow-phase time. 16 facets keep a Stool scene fast; with 1 mm clearance a 16-gon leg still
#: fits its socket at any rotation (vertex radius 15 mm < socket apothem 15.7 mm).
ROUND_LEG_SEGMENTS = 16


def _round_leg_section(diameter_mm: float, segments: int = ROUND_LEG_SEGMENTS) -> Polygon:
    _positive(leg_diameter_mm=diameter_mm)
    return circle(diameter_mm / 2, segments)


def beam_base(
    length_mm: float = 300.0,
    width_mm: float = 70.0,
    height_mm: float = 40.0,
    socket_depth_mm: float = 30.0,
    socket_spacing_mm: float = 180.0,
    leg_side_mm: float = 30.0,
    clearance_mm: float = 1.0,
) -> PartGeometry:
    """Long block with two square blind sockets along x (socket_1 at -x, socket_2 at +x)."""
    _positive(length_mm=length_mm, width_mm=width_mm, height_mm=height_mm)
    c = socket_spacing_mm / 2
    return _base(
        "beam_base",
        rectangle(length_mm, width_mm),
        _square_leg_section(leg_side_mm),
        [(-c, 0.0), (c, 0.0)],
        height_mm,
        socket_depth_mm,
        clearance_mm,
        2,
    )


def beam_leg(side_mm: float = 30.0, length_mm: float = 120.0) -> PartGeometry:
    return _leg("beam_leg", _square_leg_section(side_mm), length_mm, 4)


def beam_foot(
    size_mm: float = 50.0,
    height_mm: float = 35.0,
    socket_depth_mm: float = 25.0,
    leg_side_mm: float = 30.0,
    clearance_mm: float = 1.0,
) -> PartGeometry:
    return _foot(
        "beam_foot",
        size_mm,
        height_mm,
        socket_depth_mm,
        _square_leg_section(leg_side_mm),
        clearance_mm,
    )


def stool_base(
    size_mm: float = 220.0,
    height_mm: float = 40.0,
    socket_depth_mm: float = 30.0,
    socket_inset_mm: float = 40.0,
    leg_diameter_mm: float = 30.0,
    clearance_mm: float = 1.0,
) -> PartGeometry:
    """Square seat with 4 round blind sockets; socket_1..4 at (+,+), (-,+), (-,-), (+,-)."""
    _positive(size_mm=size_mm, height_mm=height_mm, socket_inset_mm=socket_inset_mm)
    c = size_mm / 2 - socket_inset_mm
    return _base(
        "stool_base",
        rectangle(size_mm, size_mm),
        _round_leg_section(leg_diameter_mm),
        [(c, c), (-c, c), (-c, -c), (c, -c)],
        height_mm,
        socket_depth_mm,
        clearance_mm,
        4,
    )


def stool_leg(diameter_mm: float = 30.0, length_mm: float = 120.0) -> PartGeometry:
    return _leg("stool_leg", _round_leg_section(diameter_mm), length_mm, 0)


def stool_foot(
    size_mm: float = 50.0,
    height_mm: float = 35.0,
    socket_depth_mm: float = 25.0,
    leg_diameter_mm: float = 30.0,
    clearance_mm: float = 1.0,
) -> PartGeometry:
    return _foot(
        "stool_foot",
        size_mm,
        height_mm,
        socket_depth_mm,
        _round_leg_section(leg_diameter_mm),
        clearance_mm,
    )
