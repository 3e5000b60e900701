"""Planar polygons as (N,2) numpy arrays: the profiles that every CAD part is extruded from.

Convention: counter-clockwise, no repeated closing vertex. Units are whatever the caller uses
(the FMB builders work in millimetres and convert to metres only when making meshes), so every
tolerance here is relative to the size of the input.
"""

from __future__ import annotations

import numpy as np

from arch_bt.errors import GeometryError

Polygon = np.ndarray  # (N,2) float64, CCW, no closing vertex


def as_polygon(poly: np.ndarray, what: str = "polygon") -> Polygon:
    """Validate and copy to a float (N,2) array; GeometryError says what was expected."""
    arr = np.asarray(poly, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise GeometryError(f"{what}: expected an (N>=3, 2) array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise GeometryError(f"{what}: contains non-finite coordinates")
    return arr.copy()


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area; positive for counter-clockwise polygons."""
    p = np.asarray(poly, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def area(poly: np.ndarray) -> float:
    """Unsigned area."""
    return abs(signed_area(poly))


def centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid (2,) of a simple polygon."""
    p = np.asarray(poly, dtype=float)
    q = np.roll(p, -1, axis=0)
    cr = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    a = 0.5 * cr.sum()
    if abs(a) < 1e-300:
        return p.mean(axis=0)
    return np.array([((p[:, 0] + q[:, 0]) * cr).sum(), ((p[:, 1] + q[:, 1]) * cr).sum()]) / (6 * a)


def orient_ccw(poly: np.ndarray) -> Polygon:
    """Return a counter-clockwise copy (reversed if it was clockwise)."""
    p = as_polygon(poly)
    return p[::-1].copy() if signed_area(p) < 0 else p


def bounds2d(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(poly, dtype=float)
    return p.min(axis=0), p.max(axis=0)


def extent(poly: np.ndarray) -> np.ndarray:
    """Bounding-box size (2,)."""
    lo, hi = bounds2d(poly)
    return hi - lo


def _scale(poly: np.ndarray) -> float:
    lo, hi = bounds2d(poly)
    return max(float(np.max(hi - lo)), 1e-300)


def is_convex(poly: np.ndarray, rel_tol: float = 1e-9) -> bool:
    """True when every turn is a left turn (collinear vertices allowed), for a CCW polygon."""
    p = np.asarray(poly, dtype=float)
    e = np.roll(p, -1, axis=0) - p
    en = np.roll(e, -1, axis=0)
    cross = e[:, 0] * en[:, 1] - e[:, 1] * en[:, 0]
    tol = rel_tol * _scale(p) ** 2
    return bool(np.all(cross >= -tol)) and signed_area(p) > 0


def regular_polygon(n: int, radius: float, phase: float = 0.0) -> Polygon:
    """n vertices on a circle of `radius`; vertex 0 at angle `phase` (rad)."""
    if n < 3 or radius <= 0:
        raise GeometryError(f"regular_polygon needs n >= 3 and radius > 0 (got n={n}, r={radius})")
    t = phase + 2 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(t), radius * np.sin(t)], axis=1)


def circle(radius: float, n: int = 32) -> Polygon:
    """Inscribed n-gon with a vertex on +x (n divisible by 4 keeps the bbox exactly 2r square)."""
    return regular_polygon(n, radius, 0.0)


def rectangle(width: float, height: float, center: tuple[float, float] = (0.0, 0.0)) -> Polygon:
    if width <= 0 or height <= 0:
        raise GeometryError(f"rectangle needs positive sizes (got {width} x {height})")
    cx, cy = center
    w, h = width / 2, height / 2
    return np.array([[cx - w, cy - h], [cx + w, cy - h], [cx + w, cy + h], [cx - w, cy + h]])


def rounded_convex(core: np.ndarray, radius: float, segments_per_corner: int = 4) -> Polygon:
    """Minkowski sum of a convex polygon with a disk, arcs tessellated by their chords.

    The core may be degenerate (two points = a segment, giving a stadium). Flats are exact; arc
    vertices sit on the true arc, so an even `segments_per_corner` puts a vertex at each corner's
    bisector (which keeps bounding boxes exact for symmetric cores).
    """
    c = np.asarray(core, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) < 2:
        raise GeometryError(f"rounded_convex: core must be (N>=2,2), got {c.shape}")
    if radius <= 0 or segments_per_corner < 1:
        raise GeometryError("rounded_convex: radius must be > 0 and segments_per_corner >= 1")
    if len(c) >= 3:
        c = orient_ccw(c)
        if not is_convex(c):
            raise GeometryError("rounded_convex: core polygon is not convex")
    n = len(c)
    e = np.roll(c, -1, axis=0) - c
    ang_n = np.arctan2(-e[:, 0], e[:, 1])  # angle of the outward (right-hand) normal of each edge
    out = []
    for i in range(n):
        a0 = ang_n[i - 1]
        sweep = (ang_n[i] - a0) % (2 * np.pi)
        if sweep < 1e-12:  # collinear corner: no arc
            sweep = 0.0
        k = segments_per_corner if sweep > 0 else 0
        for j in range(k + 1):
            t = a0 + sweep * j / max(k, 1)
            out.append(c[i] + radius * np.array([np.cos(t), np.sin(t)]))
    return _dedupe(np.array(out))


def _dedupe(poly: np.ndarray, rel_tol: float = 1e-12) -> Polygon:
    """Drop consecutive (cyclic) duplicate vertices."""
    tol = rel_tol * _scale(poly)
    keep = np.linalg.norm(poly - np.roll(poly, -1, axis=0), axis=1) > tol
    return poly[keep]


def remove_collinear(poly: np.ndarray, rel_tol: float = 1e-12) -> Polygon:
    """Drop vertices where the boundary goes straight on (and duplicates)."""
    p = _dedupe(np.asarray(poly, dtype=float))
    tol = rel_tol * _scale(p) ** 2
    changed = True
    while changed and len(p) > 3:
        prev, nxt = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
        cross = (p[:, 0] - prev[:, 0]) * (nxt[:, 1] - p[:, 1]) - (p[:, 1] - prev[:, 1]) * (
            nxt[:, 0] - p[:, 0]
        )
        dots = np.einsum("ij,ij->i", p - prev, nxt - p)
        straight = (np.abs(cross) <= tol) & (dots > 0)
        changed = bool(straight.any())
        if changed:
            p = p[~straight]
    return p


def miter_offset(poly: np.ndarray, d: float) -> Polygon:
    """Move every edge outward by `d` (inward for d < 0); vertices at the offset lines' crossings.

    This is how a hole gets its clearance: each edge of the hole is parallel to a peg edge at
    exactly `d`, also at reflex corners (star, arch notch), so the minimum gap is `d`.
    Raises GeometryError if an edge would flip (offset larger than the geometry allows).
    """
    p = orient_ccw(poly)
    e = np.roll(p, -1, axis=0) - p
    ln = np.linalg.norm(e, axis=1)
    if np.any(ln <= 0):
        raise GeometryError("miter_offset: polygon has repeated vertices")
    u = e / ln[:, None]
    nrm = np.stack([u[:, 1], -u[:, 0]], axis=1)  # outward normal of edge i (CCW)
    n_prev, n_cur = np.roll(nrm, 1, axis=0), nrm
    # vertex i: intersection of offset lines of edge i-1 and edge i: p + d*(n_prev+n_cur)/(1+cos)
    cosang = np.einsum("ij,ij->i", n_prev, n_cur)
    if np.any(cosang <= -1 + 1e-9):
        raise GeometryError("miter_offset: polygon has a spike (edge turning back on itself)")
    out = p + d * (n_prev + n_cur) / (1.0 + cosang)[:, None]
    e_new = np.roll(out, -1, axis=0) - out
    if np.any(np.einsum("ij,ij->i", e_new, e) <= 0):
        raise GeometryError(f"miter_offset: offset {d} is too large for the polygon's edges")
    return out


def transform2d(poly: np.ndarray, angle: float = 0.0, dx: float = 0.0, dy: float = 0.0) -> Polygon:
    """Rotate by `angle` (rad) about the origin, then translate by (dx, dy)."""
    p = np.asarray(poly, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    return p @ np.array([[c, s], [-s, c]]) + np.array([dx, dy])


def points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test for (M,2) points -> (M,) bool. Points exactly on the boundary are undefined."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(poly, dtype=float)
    b = np.roll(a, -1, axis=0)
    px, py = pts[:, 0:1], pts[:, 1:2]  # (M,1)
    ay, by_ = a[None, :, 1], b[None, :, 1]
    straddle = (ay > py) != (by_ > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = a[None, :, 0] + (py - ay) * (b[None, :, 0] - a[None, :, 0]) / (by_ - ay)
    crossings = straddle & (px < xint)
    return (crossings.sum(axis=1) % 2) == 1


def point_in_polygon(point: np.ndarray, poly: np.ndarray) -> bool:
    return bool(points_in_polygon(np.asarray(point, dtype=float)[None, :], poly)[0])


def _point_segment_dist(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M,2) points vs (K,2)-(K,2) segments -> (M,K) distances."""
    d = b - a  # (K,2)
    l2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    w = pts[:, None, :] - a[None, :, :]  # (M,K,2)
    t = np.clip(np.einsum("mkj,kj->mk", w, d) / l2, 0.0, 1.0)
    proj = a[None, :, :] + t[..., None] * d[None, :, :]
    return np.linalg.norm(pts[:, None, :] - proj, axis=2)


def boundary_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Minimum distance between the boundaries of two polygons (0 if they cross)."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if segments_cross(pa, pb):
        return 0.0
    d1 = _point_segment_dist(pa, pb, np.roll(pb, -1, axis=0)).min()
    d2 = _point_segment_dist(pb, pa, np.roll(pa, -1, axis=0)).min()
    return float(min(d1, d2))


def min_gap(inner: np.ndarray, outer: np.ndarray) -> float:
    """Clearance of `inner` inside `outer`: min boundary distance, negative if inner pokes out."""
    gap = boundary_distance(inner, outer)
    if gap == 0.0 or not np.all(points_in_polygon(inner, outer)):
        return -gap if gap > 0 else 0.0
    return gap


def segments_cross(a: np.ndarray, b: np.ndarray) -> bool:
    """True if any edge of polygon a properly intersects any edge of polygon b."""
    a0, a1 = a, np.roll(a, -1, axis=0)
    b0, b1 = b, np.roll(b, -1, axis=0)

    def orient(p, q, r):  # sign of cross(q-p, r-p), broadcast (A,B)
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
            r[..., 0] - p[..., 0]
        )

    A0, A1 = a0[:, None, :], a1[:, None, :]
    B0, B1 = b0[None, :, :], b1[None, :, :]
    o1 = orient(A0, A1, B0)
    o2 = orient(A0, A1, B1)
    o3 = orient(B0, B1, A0)
    o4 = orient(B0, B1, A1)
    return bool(np.any((o1 * o2 < 0) & (o3 * o4 < 0)))


def convex_hull(points: np.ndarray) -> Polygon:
    """Andrew's monotone chain, CCW, collinear points dropped."""
    pts = np.unique(np.asarray(points, dtype=float), axis=0)
    if len(pts) < 3:
        return pts
    tol = 1e-14 * max(float(np.ptp(pts, axis=0).max()), 1e-300) ** 2

    def half(seq: np.ndarray) -> list[np.ndarray]:
        h: list[np.ndarray] = []
        for p in seq:
            while len(h) >= 2:
                o, a = h[-2], h[-1]
                if (a[0] - o[0]) * (p[1] - o[1]) - (a[1] - o[1]) * (p[0] - o[0]) <= tol:
                    h.pop()
                else:
                    break
            h.append(p)
        return h

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def convex_overlap(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    """Separating-axis test for two convex polygons: True if they overlap by more than `tol`.

    Touching (shared edges, contact) is not overlap, which is what clearance tests need.
    """
    for poly in (a, b):
        e = np.roll(poly, -1, axis=0) - poly
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        pa, pb = a @ nrm.T, b @ nrm.T  # (Na,E), (Nb,E)
        sep = np.minimum(pa.max(0) - pb.min(0), pb.max(0) - pa.min(0))
        if np.any(sep <= tol):
            return False
    return True
