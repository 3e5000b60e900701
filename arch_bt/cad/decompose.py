"""Exact convex decomposition of planar regions (polygons with holes, unions of polygons).

Why: the simulator collides compounds of convex hulls, so a non-convex profile (star, arch, a
board with 13 holes) must be cut into convex pieces that tile it exactly, otherwise a peg would
hit phantom material or fall through a gap.

Algorithm (robust, no special cases for degeneracies):
1. vertical strips: break at every vertex x; inside one strip the region is a stack of
   trapezoids between consecutive crossing edges (even-odd rule); each is convex;
2. join a strip's trapezoid with the next strip's one when both are bounded by the same two
   edges (the union is again a trapezoid: this gives the classic trapezoidal map);
3. greedy merge of touching pieces whose union is convex (hull area == sum of areas).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from arch_bt.cad.polygon import (
    Polygon,
    area,
    as_polygon,
    convex_hull,
    is_convex,
    orient_ccw,
    points_in_polygon,
    remove_collinear,
    segments_cross,
    signed_area,
)
from arch_bt.errors import GeometryError

log = logging.getLogger(__name__)


def decompose_polygon(poly: np.ndarray) -> list[Polygon]:
    """Convex pieces of one simple polygon (returned unchanged if already convex)."""
    return decompose_union([poly])


def decompose_union(polys: Sequence[np.ndarray]) -> list[Polygon]:
    """Convex pieces of a union of disjoint simple polygons (e.g. the three prongs of 3prong)."""
    rings = [orient_ccw(as_polygon(p, f"polygon {i}")) for i, p in enumerate(polys)]
    if not rings:
        raise GeometryError("decompose_union: no polygons")
    for i in range(len(rings)):
        for j in range(i):
            if segments_cross(rings[i], rings[j]) or points_in_polygon(rings[i][:1], rings[j])[0]:
                raise GeometryError(f"decompose_union: polygons {j} and {i} overlap")
    if all(is_convex(r) for r in rings):
        return [remove_collinear(r) for r in rings]
    return _decompose(rings)


def decompose_region(
    outer: np.ndarray | None, holes: Sequence[np.ndarray] = ()
) -> list[Polygon]:
    """Convex pieces of `outer` minus disjoint `holes` that lie strictly inside it.

    With ``outer=None`` the region is the union of the (disjoint) `holes` polygons instead.
    """
    if outer is None:
        return decompose_union(holes)
    outer = orient_ccw(as_polygon(outer, "outer"))
    hs = [orient_ccw(as_polygon(h, f"hole {i}")) for i, h in enumerate(holes)]
    if not hs and is_convex(outer):
        return [remove_collinear(outer)]
    for i, h in enumerate(hs):
        if segments_cross(h, outer) or not np.all(points_in_polygon(h, outer)):
            raise GeometryError(f"decompose_region: hole {i} is not strictly inside the outline")
        for j in range(i):
            if segments_cross(h, hs[j]) or points_in_polygon(h[:1], hs[j])[0]:
                raise GeometryError(f"decompose_region: holes {j} and {i} overlap")
            if points_in_polygon(hs[j][:1], h)[0]:
                raise GeometryError(f"decompose_region: hole {j} lies inside hole {i}")
    return _decompose([outer, *hs])


def _cluster(values: np.ndarray, tol: float) -> np.ndarray:
    """Sorted unique values with neighbours closer than tol merged (to avoid sliver strips)."""
    v = np.sort(values)
    keep = np.concatenate([[True], np.diff(v) > tol])
    return v[keep]


def _decompose(rings: list[np.ndarray]) -> list[Polygon]:
    allpts = np.concatenate(rings)
    scale = float(np.ptp(allpts, axis=0).max())
    tol = 1e-9 * scale
    xs = _cluster(allpts[:, 0], tol)
    # snap every vertex x to its breakpoint so that strips and vertices agree bit for bit
    snapped = []
    for r in rings:
        r = r.copy()
        idx = np.clip(np.searchsorted(xs, r[:, 0] - tol), 0, len(xs) - 1)
        r[:, 0] = xs[idx]
        snapped.append(r)
    a = np.concatenate(snapped)
    b = np.concatenate([np.roll(r, -1, axis=0) for r in snapped])
    left = a[:, 0] <= b[:, 0]
    x0 = np.where(left, a[:, 0], b[:, 0])
    y0 = np.where(left, a[:, 1], b[:, 1])
    x1 = np.where(left, b[:, 0], a[:, 0])
    y1 = np.where(left, b[:, 1], a[:, 1])
    nonvert = x1 > x0

    def y_at(e: int, x: float) -> float:
        if x == x0[e]:
            return float(y0[e])
        if x == x1[e]:
            return float(y1[e])
        return float(y0[e] + (y1[e] - y0[e]) * (x - x0[e]) / (x1[e] - x0[e]))

    # 1+2: strips, joined while the bounding edge pair stays the same
    open_runs: dict[tuple[int, int], float] = {}
    runs: list[tuple[int, int, float, float]] = []
    for k in range(len(xs) - 1):
        xa, xb = float(xs[k]), float(xs[k + 1])
        xm = 0.5 * (xa + xb)
        cross = np.nonzero(nonvert & (x0 <= xa) & (x1 >= xb))[0]
        ym = y0[cross] + (y1[cross] - y0[cross]) * (xm - x0[cross]) / (x1[cross] - x0[cross])
        order = cross[np.argsort(ym, kind="stable")]
        if len(order) % 2:
            raise GeometryError("decompose: region boundary is not closed or self-intersects")
        labels = {(int(order[i]), int(order[i + 1])) for i in range(0, len(order), 2)}
        for lab in list(open_runs):
            if lab not in labels:
                runs.append((*lab, open_runs.pop(lab), xa))
        for lab in labels:
            open_runs.setdefault(lab, xa)
    xend = float(xs[-1])
    runs.extend((*lab, xs_, xend) for lab, xs_ in open_runs.items())

    pieces: list[np.ndarray] = []
    for eb, et, xa, xb in runs:
        quad = np.array(
            [[xa, y_at(eb, xa)], [xb, y_at(eb, xb)], [xb, y_at(et, xb)], [xa, y_at(et, xa)]]
        )
        if signed_area(quad) <= tol * scale:
            continue
        pieces.append(remove_collinear(quad))
    n_trap = len(pieces)
    pieces = _greedy_merge(pieces, tol)
    log.debug("decompose: %d trapezoids -> %d convex pieces", n_trap, len(pieces))
    return pieces


def _greedy_merge(pieces: list[np.ndarray], tol: float) -> list[np.ndarray]:
    """Merge touching pieces while their union is convex (hull area equals the sum of areas)."""
    pieces = list(pieces)
    areas = [area(p) for p in pieces]
    lo = np.array([p.min(axis=0) for p in pieces])
    hi = np.array([p.max(axis=0) for p in pieces])
    alive = np.ones(len(pieces), dtype=bool)
    i = 0
    while i < len(pieces):
        if not alive[i]:
            i += 1
            continue
        touch = (
            alive
            & np.all(lo <= hi[i] + tol, axis=1)
            & np.all(hi >= lo[i] - tol, axis=1)
        )
        touch[i] = False
        merged = False
        for j in np.nonzero(touch)[0]:
            hull = convex_hull(np.concatenate([pieces[i], pieces[j]]))
            if len(hull) < 3:
                continue
            ha, sa = area(hull), areas[i] + areas[j]
            if ha - sa <= 1e-10 * sa:
                pieces[i], areas[i] = hull, sa
                lo[i], hi[i] = hull.min(axis=0), hull.max(axis=0)
                alive[j] = False
                merged = True
                break
        if not merged:
            i += 1
    return [pieces[k] for k in range(len(pieces)) if alive[k]]
