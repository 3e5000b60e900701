"""Parts extruded from 2-D profiles: the code path of every prismatic part (the FMB pegs, a
user's profile), and a receptacle block with a hole of a profile's shape at a clearance.

Why one path: a profile's exact convex pieces (``decompose``) are both the collision shapes and
the caps of the visual shell, so what the simulator collides is exactly what is drawn and what
the volume and inertia are computed from. A user's extruded peg therefore behaves like an FMB
peg, with no approximate hull anywhere.

Frames (as the FMB pegs and board, :mod:`arch_bt.cad.fmb`):

* extruded part: origin at the profile's bounding-box centre in x/y and at the middle of the
  length in z; +z up in its goal pose, the insertion end at -z. Sites: ``tip`` (centre of the
  -z face) and ``grasp`` (centre of the upper half, fingers closing along part x, or y with
  ``grasp_closing: y``);
* block: origin at its centre in x/y, z = 0 at the bottom; a straight through-hole of the
  profile grown by the clearance, centred; site ``hole`` at the centre of the opening, z out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from arch_bt.cad.decompose import decompose_polygon, decompose_region
from arch_bt.cad.mesh import TriMesh, convex_prism_vertices, extrude_region
from arch_bt.cad.part import PartGeometry
from arch_bt.cad.polygon import (
    Polygon,
    area,
    as_polygon,
    boundary_distance,
    extent,
    miter_offset,
    points_in_polygon,
    rectangle,
    segments_cross,
)
from arch_bt.errors import GeometryError
from arch_bt.geometry import Pose

MM = 1e-3


@dataclass(frozen=True)
class Slab:
    """One extruded layer, millimetres: ``outer`` minus ``holes`` between ``z0`` < ``z1``."""

    outer: Polygon
    holes: tuple[Polygon, ...]
    z0: float
    z1: float


def build_slabs(slabs: Sequence[Slab]) -> tuple[tuple[TriMesh, ...], tuple[np.ndarray, ...],
                                                 float]:
    """(closed shells, convex collision pieces, volume) in metres of a stack of slabs."""
    solids: list[TriMesh] = []
    collision: list[np.ndarray] = []
    vol = 0.0
    for s in slabs:
        pieces = decompose_region(s.outer, list(s.holes)) if s.holes else \
            decompose_polygon(s.outer)
        mesh = extrude_region(s.outer, list(s.holes), s.z0, s.z1, pieces=pieces)
        solids.append(TriMesh(mesh.vertices * MM, mesh.faces))
        collision += [convex_prism_vertices(p, s.z0, s.z1) * MM for p in pieces]
        vol += (area(s.outer) - sum(area(h) for h in s.holes)) * (s.z1 - s.z0)
    return tuple(solids), tuple(collision), vol * MM**3


def grasp_site(z_mm: float, closing: str) -> Pose:
    """The grasp site at height ``z_mm`` whose x axis is the fingers' closing direction."""
    q = (0.0, 0.0, 0.0, 1.0) if closing == "x" else (0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5))
    return Pose((0.0, 0.0, z_mm * MM), q)


# --- parameters ---------------------------------------------------------------------------------
def polygon_problems(where: str, value: Any) -> list[str]:
    """Problems with a polygon parameter (a list of [x, y] in mm), without building anything."""
    if not isinstance(value, (list, tuple)) or len(value) < 3:
        return [f"{where}: expected a list of at least 3 [x, y] vertices (mm), got {value!r}"]
    for i, v in enumerate(value):
        if (not isinstance(v, (list, tuple)) or len(v) != 2
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool)
                           and math.isfinite(c) for c in v)):
            return [f"{where}[{i}]: expected [x, y] (two finite numbers, mm), got {v!r}"]
    return []


def _simple(poly: Polygon, what: str) -> Polygon:
    """The polygon if it is simple with a positive area (else GeometryError naming it)."""
    p = as_polygon(poly, what)
    if area(p) <= 1e-9 * float(np.ptp(p, axis=0).max()) ** 2:
        raise GeometryError(f"{what}: has no area")
    if segments_cross(p, p):  # adjacent edges share an end: only real crossings count
        raise GeometryError(f"{what}: its edges cross (not a simple polygon)")
    return p


def _centred(outer: Polygon, holes: Sequence[Polygon]) -> tuple[Polygon, list[Polygon]]:
    lo, hi = outer.min(axis=0), outer.max(axis=0)
    c = (lo + hi) / 2
    return outer - c, [h - c for h in holes]


def check_holes(outer: Polygon, holes: Sequence[Polygon], what: str,
                outside: str = "", overlap: str = "") -> None:
    """Holes must lie strictly inside the outline and apart from each other (else no valid
    solid); ``outside`` / ``overlap``: advice appended to the message."""
    for i, h in enumerate(holes):
        if not np.all(points_in_polygon(h, outer)) or boundary_distance(h, outer) <= 0:
            raise GeometryError(f"{what}: hole {i} is not strictly inside the outline{outside}")
        for j in range(i):
            if boundary_distance(h, holes[j]) <= 0 or points_in_polygon(h[:1], holes[j])[0]:
                raise GeometryError(f"{what}: holes {j} and {i} overlap{overlap}")


# --- builders -----------------------------------------------------------------------------------
def extruded_part(profile_mm: Sequence[Sequence[float]], length_mm: float,
                  holes_mm: Sequence[Sequence[Sequence[float]]] = (),
                  z_symmetry_order: int = 1, flip_symmetric: bool = False,
                  grasp_closing: str = "x", name: str = "extrusion") -> PartGeometry:
    """A straight prism of ``profile_mm`` (minus ``holes_mm``, through) of ``length_mm``."""
    if not length_mm > 0:
        raise GeometryError(f"extrusion: length_mm must be positive, got {length_mm}")
    if grasp_closing not in ("x", "y"):
        raise GeometryError(f"extrusion: grasp_closing must be 'x' or 'y', got {grasp_closing!r}")
    outer = _simple(np.asarray(profile_mm, float), "extrusion.profile_mm")
    holes = [_simple(np.asarray(h, float), f"extrusion.holes_mm[{i}]")
             for i, h in enumerate(holes_mm)]
    outer, holes = _centred(outer, holes)
    check_holes(outer, holes, "extrusion")
    zlo, zhi = -length_mm / 2, length_mm / 2
    solids, collision, vol = build_slabs([Slab(outer, tuple(holes), zlo, zhi)])
    width = float(extent(outer)[0 if grasp_closing == "x" else 1])
    return PartGeometry(
        name=name, solids=solids, collision=collision, analytic_volume=vol,
        sites={"tip": Pose((0.0, 0.0, zlo * MM)), "grasp": grasp_site(length_mm / 4,
                                                                       grasp_closing)},
        z_symmetry_order=int(z_symmetry_order), flip_symmetric=bool(flip_symmetric),
        grasp_width=width * MM)


def extrusion_block(profile_mm: Sequence[Sequence[float]], clearance_mm: float = 1.0,
                    size_mm: Sequence[float] | None = None, thickness_mm: float = 50.0,
                    name: str = "extrusion_block") -> PartGeometry:
    """A block with one straight through-hole: ``profile_mm`` grown by ``clearance_mm``."""
    if not 0 <= clearance_mm < 5:
        raise GeometryError(f"extrusion_block: clearance_mm must be in [0, 5), got "
                            f"{clearance_mm}")
    if not thickness_mm > 0:
        raise GeometryError(f"extrusion_block: thickness_mm must be positive, got "
                            f"{thickness_mm}")
    prof, _ = _centred(_simple(np.asarray(profile_mm, float), "extrusion_block.profile_mm"), [])
    hole = miter_offset(prof, clearance_mm) if clearance_mm > 0 else prof
    span = extent(hole)
    sx, sy = (float(span[0]) + 60.0, float(span[1]) + 60.0) if size_mm is None else \
        (float(size_mm[0]), float(size_mm[1]))
    outer = rectangle(sx, sy)
    check_holes(outer, [hole], "extrusion_block", outside=": size_mm too small for the hole?")
    solids, collision, vol = build_slabs([Slab(outer, (hole,), 0.0, thickness_mm)])
    return PartGeometry(name=name, solids=solids, collision=collision, analytic_volume=vol,
                        sites={"hole": Pose((0.0, 0.0, thickness_mm * MM))})


def extrusion_problems(params: Mapping[str, Any]) -> list[str]:
    """The extrusion kinds' parameter checks that a type table cannot say."""
    out = []
    if "profile_mm" in params:
        out += polygon_problems("profile_mm", params["profile_mm"])
    holes = params.get("holes_mm", [])
    if not isinstance(holes, (list, tuple)):
        out.append(f"holes_mm: expected a list of polygons, got {holes!r}")
    else:
        for i, h in enumerate(holes):
            out += polygon_problems(f"holes_mm[{i}]", h)
    size = params.get("size_mm")
    if size is not None and (not isinstance(size, (list, tuple)) or len(size) != 2 or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and c > 0 for c in size)):
        out.append(f"size_mm: expected [x, y] (two positive numbers, mm), got {size!r}")
    return out


__all__ = ["MM", "Slab", "build_slabs", "check_holes", "extruded_part", "extrusion_block", "grasp_site",
           "extrusion_problems", "polygon_problems"]
