"""Closed triangle meshes and the extrusions every parametric part is made of.

Why conforming caps matter: the visual mesh, the volume and the inertia are all computed from
these shells, and a T-junction (a vertex of one triangle lying on the edge of another) makes a
shell leak for every watertightness check and for pybullet's mesh loader.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arch_bt.cad.decompose import decompose_region
from arch_bt.cad.polygon import as_polygon, is_convex, orient_ccw
from arch_bt.errors import GeometryError
from arch_bt.geometry import Pose

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class TriMesh:
    """Triangle mesh: vertices (V,3) float64 metres, faces (F,3) int64, outward CCW winding.

    Arrays are made read-only so that cached parts cannot be modified by a caller.
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=np.float64).reshape(-1, 3)
        f = np.array(self.faces, dtype=np.int64).reshape(-1, 3)
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise GeometryError(f"TriMesh: face index out of range 0..{len(v) - 1}")
        v.flags.writeable = False
        f.flags.writeable = False
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)

    def volume(self) -> float:
        """Signed volume by the divergence theorem (positive for outward winding)."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def is_watertight(self) -> bool:
        """Every edge is used by exactly two faces, in opposite directions."""
        if len(self.faces) == 0:
            return False
        f = self.faces
        directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        if np.any(directed[:, 0] == directed[:, 1]):
            return False
        n = int(self.vertices.shape[0])
        code = directed[:, 0] * n + directed[:, 1]
        rev = directed[:, 1] * n + directed[:, 0]
        uniq, counts = np.unique(code, return_counts=True)
        if np.any(counts != 1):
            return False
        return bool(np.all(np.isin(rev, uniq, assume_unique=False)))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def transformed(self, pose: Pose) -> "TriMesh":
        return TriMesh(pose.transform_points(self.vertices), self.faces)

    def merged(self, others: Iterable["TriMesh"]) -> "TriMesh":
        """One mesh holding this and the others (shells stay separate, indices shifted)."""
        vs, fs, off = [self.vertices], [self.faces], len(self.vertices)
        for m in others:
            vs.append(m.vertices)
            fs.append(m.faces + off)
            off += len(m.vertices)
        return TriMesh(np.concatenate(vs), np.concatenate(fs))

    def covariance(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Unit-density (volume, first moment (3,), second moment (3,3)) about the origin."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 * signed tet volume
        vol = det.sum() / 6.0
        first = (det[:, None] * (a + b + c)).sum(axis=0) / 24.0
        s = a + b + c
        # integral of x x^T over tet (0,a,b,c) = det/120 * (a a^T + b b^T + c c^T + s s^T)
        outer = (
            np.einsum("i,ij,ik->jk", det, a, a)
            + np.einsum("i,ij,ik->jk", det, b, b)
            + np.einsum("i,ij,ik->jk", det, c, c)
            + np.einsum("i,ij,ik->jk", det, s, s)
        )
        return float(vol), first, outer / 120.0

    def to_obj(self, path: str | Path) -> None:
        """Write a plain OBJ (1-based faces); what pybullet's createVisualShape can load."""
        p = Path(path)
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in self.vertices]
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in self.faces]
        p.write_text("\n".join(lines) + "\n")


def box_mesh(half_extents: Sequence[float], pose: Pose | None = None) -> TriMesh:
    """Closed box centred on `pose` (identity by default)."""
    hx, hy, hz = (float(h) for h in half_extents)
    if min(hx, hy, hz) <= 0:
        raise GeometryError(f"box_mesh: half extents must be positive, got {half_extents}")
    sq = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    m = extrude_convex(sq, -hz, hz)
    return m.transformed(pose) if pose is not None else m


def convex_prism_vertices(poly: np.ndarray, z0: float, z1: float) -> np.ndarray:
    """(2N,3) corner points of a convex prism: one collision piece for the simulator."""
    p = np.asarray(poly, dtype=float)
    n = len(p)
    bot = np.column_stack([p, np.full(n, float(z0))])
    top = np.column_stack([p, np.full(n, float(z1))])
    return np.concatenate([bot, top])


def extrude_convex(poly: np.ndarray, z0: float, z1: float) -> TriMesh:
    """Closed prism of one convex polygon (a fan cap is enough, no T-junctions possible)."""
    p = orient_ccw(poly)
    if not is_convex(p):
        raise GeometryError("extrude_convex: polygon is not convex; use extrude_region")
    return extrude_region(p, (), z0, z1, pieces=[p])


def extrude_region(
    outer: np.ndarray,
    holes: Sequence[np.ndarray] = (),
    z0: float = 0.0,
    z1: float = 1.0,
    pieces: Sequence[np.ndarray] | None = None,
) -> TriMesh:
    """Closed, watertight prism of `outer` minus `holes` between z0 < z1.

    `pieces` (convex decomposition of the region) may be passed to reuse the collision pieces.
    Caps: a fan from each piece's centroid through every cap point on its boundary; side walls
    are split at the same points, so caps and walls share every edge.
    """
    if not z1 > z0:
        raise GeometryError(f"extrude_region: need z1 > z0 (got {z0}, {z1})")
    outer = orient_ccw(as_polygon(outer, "outer"))
    hs = [orient_ccw(as_polygon(h, "hole")) for h in holes]
    if pieces is None:
        pieces = decompose_region(outer, hs)
    pieces = [np.asarray(p, dtype=float) for p in pieces]
    rings = [outer] + [h[::-1] for h in hs]  # material boundary: outer CCW, holes CW
    scale = float(np.ptp(outer, axis=0).max())
    tol = 1e-9 * scale

    raw = np.concatenate([*rings, *pieces])
    keys = np.round(raw / tol).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    pts = raw[first]  # (P,2) every cap point
    inverse = inverse.reshape(-1)

    def ring_ids(poly: np.ndarray, ids: np.ndarray) -> list[int]:
        """Indices of the cap points along a closed ring, including points on its edges."""
        out: list[int] = []
        q = np.roll(poly, -1, axis=0)
        for k in range(len(poly)):
            a, b = poly[k], q[k]
            d = b - a
            ln = float(np.hypot(*d))
            w = pts - a
            t = (w @ d) / (ln * ln)
            dist = np.abs(w[:, 0] * d[1] - w[:, 1] * d[0]) / ln
            on = np.nonzero((dist < tol) & (t > tol / ln) & (t < 1 - tol / ln))[0]
            out.append(int(ids[k]))
            out.extend(int(i) for i in on[np.argsort(t[on])])
        return out

    offsets = np.cumsum([0] + [len(r) for r in [*rings, *pieces]])
    n_rings = len(rings)
    npts = len(pts)
    faces: list[tuple[int, int, int]] = []
    centres: list[np.ndarray] = []
    for pi, piece in enumerate(pieces):
        k = n_rings + pi
        ring = ring_ids(piece, inverse[offsets[k] : offsets[k + 1]])
        if len(ring) == len(piece) and _strictly_convex(piece):
            # nothing inserted on its edges: a fan from a corner is conforming and smaller
            for i in range(1, len(ring) - 1):
                faces.append((npts + ring[0], npts + ring[i], npts + ring[i + 1]))
                faces.append((ring[0], ring[i + 1], ring[i]))
            continue
        c_bot = 2 * npts + 2 * len(centres)
        c_top = c_bot + 1
        centres.append(piece.mean(axis=0))
        for i in range(len(ring)):
            u, v = ring[i], ring[(i + 1) % len(ring)]
            faces.append((c_top, npts + u, npts + v))  # top cap, normal +z
            faces.append((c_bot, v, u))  # bottom cap, normal -z
    for k, ring_poly in enumerate(rings):
        ring = ring_ids(ring_poly, inverse[offsets[k] : offsets[k + 1]])
        for i in range(len(ring)):
            u, v = ring[i], ring[(i + 1) % len(ring)]
            faces.append((u, v, npts + v))
            faces.append((u, npts + v, npts + u))
    cen = np.array(centres).reshape(-1, 2)
    verts = np.concatenate(
        [
            np.column_stack([pts, np.full(npts, z0)]),
            np.column_stack([pts, np.full(npts, z1)]),
            np.column_stack([np.repeat(cen, 2, axis=0), np.tile([z0, z1], len(cen))]),
        ]
    )
    return TriMesh(verts, np.array(faces, dtype=np.int64))


def _strictly_convex(poly: np.ndarray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    en = np.roll(e, -1, axis=0)
    cross = e[:, 0] * en[:, 1] - e[:, 1] * en[:, 0]
    return bool(np.all(cross > 1e-12 * float(np.ptp(poly, axis=0).max()) ** 2))


def merge_meshes(meshes: Sequence[TriMesh]) -> TriMesh:
    if not meshes:
        raise GeometryError("merge_meshes: nothing to merge")
    return meshes[0].merged(meshes[1:])


def section_extent(mesh: TriMesh, frame: Pose, axis: int = 0) -> float | None:
    """Width along ``frame``'s ``axis`` of the mesh's cross-section by ``frame``'s x-y plane
    (e.g. the finger span at a grasp site); None when the plane misses the mesh."""
    R = frame.rotation
    local = (np.asarray(mesh.vertices) - np.asarray(frame.position)) @ R  # into the frame
    tri = local[np.asarray(mesh.faces)]  # (F, 3, 3)
    z = tri[..., 2]
    pts = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        za, zb = z[:, a], z[:, b]
        cross = (za < 0) != (zb < 0)
        t = za[cross] / (za[cross] - zb[cross])
        pts.append(tri[cross, a] + t[:, None] * (tri[cross, b] - tri[cross, a]))
    p = np.concatenate(pts)
    if not len(p):
        return None
    return float(p[:, axis].max() - p[:, axis].min())


def points_in_mesh(mesh: TriMesh, points: np.ndarray) -> np.ndarray:
    """(N,) True for the points inside a closed mesh (ray parity: crossings of a ray in a fixed,
    generic direction)."""
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]  # (F, 3, 3)
    d = np.array([0.9351, 0.2937, 0.1983])  # generic: no edge or face is parallel to it
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    out = np.zeros(len(points), bool)
    for k, p in enumerate(np.asarray(points, float).reshape(-1, 3)):
        s = p - tri[:, 0]
        u = inv * np.einsum("ij,ij->i", s, h)
        q = np.cross(s, e1)
        v = inv * (q @ d)
        t = inv * np.einsum("ij,ij->i", e2, q)
        out[k] = np.count_nonzero(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)) % 2 == 1
    return out
