"""Where PLACE puts a held part down when it is given no pose: a free resting spot in the grasp
region, preferably standing upright.

This is the regrasp-by-placing recovery of a tree without a re-orientation fixture: a part that
fell and was picked up on its side cannot be inserted from that grasp, but stood up on the table
it can be grasped again from above; a part that failed to insert twice, tilted in the fingers,
is put down and regrasped square.

Candidates, best first (pure geometry, no simulator):

1. orientation: ``upright`` (part +z up), then ``as_held`` (the part's present orientation),
   then ``lying`` (on its side: a leg held upright by a level hand too near its foot cannot be
   stood on the table, the wrist would be in it, but it can be laid down with the hand turned
   to point down); each turned about the vertical in ``yaw_steps`` steps, nearest the hand's
   present orientation first (the TCP pose follows from the in-hand transform; a TCP pointing
   up is skipped);
2. position: a grid over the grasp region grown by ``region_margin`` (eight Stool parts fill
   the region itself: no spot in it had room for a level hand) where the part's footprint lies
   inside that area and at least ``gap`` from every other part's footprint (room for the
   fingers when regrasping); the most open first (the hand, 20 cm across, and the arm must fit
   beside the neighbours: nearest-first spots next to where a part fell all had the hand in a
   neighbour), up to ``open_room``, then the nearest; successive orientations take turns over
   the ``spread`` best spots. The height rests the part's lowest point ``drop`` above the
   table.

:func:`choose_put_down` then takes the first candidate the arm reaches (collision-free IK above
it and at it, the held part included), trying at most ``max_ik_per_orientation`` of each family
(a squat part held on its side cannot be stood up: the hand would have to be level below its
own thickness, and every upright candidate fails; it is then put down as it is held).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from arch_bt.cad.polygon import convex_overlap
from arch_bt.geometry import Pose, matrix_to_quat, rotation_angle
from arch_bt.spawn import footprint

ORIENTATIONS = ("upright", "as_held", "lying")


@dataclass(frozen=True)
class PutDownConfig:
    grid_step: float = 0.03  # m between candidate positions
    yaw_steps: int = 12  # orientations about the vertical per family
    gap: float = 0.02  # m kept between the part's footprint and any other part's
    drop: float = 0.003  # m above the table the part is released
    max_ik_per_orientation: int = 16  # candidates tried on the arm per family before the next
    spots_per_yaw: int = 2  # free positions tried per orientation
    spread: int = 8  # the best free positions the orientations take turns over
    open_room: float = 0.12  # m from every other part: beyond this a spot counts as open
    region_margin: float = 0.08  # m the grasp region is grown by (room beside a full region)


@dataclass(frozen=True)
class PutDown:
    pose: Pose  # part pose (world)
    orientation: str  # "upright" | "as_held"


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _resting(vertices: np.ndarray, R: np.ndarray, xy: np.ndarray, drop: float) -> Pose:
    zmin = float((vertices @ R.T)[:, 2].min())
    return Pose((float(xy[0]), float(xy[1]), drop - zmin), tuple(matrix_to_quat(R).tolist()))


def orientations(part_now: Pose, tcp_now: Pose, tcp_from_part: Pose,
                 config: PutDownConfig) -> list[tuple[str, np.ndarray]]:
    """(family, part rotation) candidates, upright first, then by how far the hand must turn."""
    out: list[tuple[int, float, str, np.ndarray]] = []
    part_from_tcp = tcp_from_part.inverse().rotation
    lying = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # 90 deg about x
    bases = {"upright": np.eye(3), "as_held": part_now.rotation, "lying": lying}
    for k, family in enumerate(ORIENTATIONS):
        R0 = bases[family]
        for j in range(config.yaw_steps):
            R = _rz(2.0 * math.pi * j / config.yaw_steps) @ R0
            R_tcp = R @ part_from_tcp
            if R_tcp[2, 2] > 0.2:  # the TCP would point up: out of the hand's reach
                continue
            turn = rotation_angle(tcp_now.rotation.T @ R_tcp)
            out.append((k, turn, family, R))
    out.sort(key=lambda c: (c[0], round(c[1], 6)))
    return [(family, R) for _, _, family, R in out]


def free_spots(vertices: np.ndarray, R: np.ndarray, near_xy: np.ndarray,
               region_lo: np.ndarray, region_hi: np.ndarray, obstacles: list[np.ndarray],
               config: PutDownConfig) -> Iterator[np.ndarray]:
    """Grid positions (nearest ``near_xy`` first) where the part's footprint in rotation ``R``
    lies inside the region and ``gap`` away from every obstacle footprint."""
    fp0 = footprint(vertices, _resting(vertices, R, np.zeros(2), 0.0))
    lo, hi = region_lo - fp0.min(axis=0), region_hi - fp0.max(axis=0)
    if np.any(lo > hi):
        return
    xs = np.arange(lo[0], hi[0] + 1e-9, config.grid_step)
    ys = np.arange(lo[1], hi[1] + 1e-9, config.grid_step)
    grid = np.array([(x, y) for x in xs for y in ys])
    room = np.array([min(config.open_room, _clearance(xy, obstacles)) for xy in grid])
    dist = np.linalg.norm(grid - near_xy[None, :2], axis=1)
    for k in np.lexsort((dist, -np.round(room, 3))):
        fp = fp0 + grid[k]
        if not any(convex_overlap(fp, ob, tol=-config.gap) for ob in obstacles):
            yield grid[k]


def _clearance(xy: np.ndarray, polygons: list[np.ndarray]) -> float:
    """Distance (m) from the point to the nearest polygon (0 inside one; inf without any)."""
    best = math.inf
    for poly in polygons:
        a, b = poly, np.roll(poly, -1, axis=0)
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                                   1e-300), 0.0, 1.0)
        d = float(np.min(np.linalg.norm(a + t[:, None] * ab - xy, axis=1)))
        cross = ab[:, 0] * (xy[1] - a[:, 1]) - ab[:, 1] * (xy[0] - a[:, 0])
        if np.all(cross >= 0) or np.all(cross <= 0):
            d = 0.0  # inside (convex)
        best = min(best, d)
    return best


def candidates(vertices: np.ndarray, part_now: Pose, tcp_now: Pose, tcp_from_part: Pose,
               region_lo: np.ndarray, region_hi: np.ndarray, obstacles: list[np.ndarray],
               config: PutDownConfig) -> Iterator[PutDown]:
    """Every put-down candidate, best first (see the module docstring)."""
    seen: dict[str, int] = {}
    for family, R in orientations(part_now, tcp_now, tcp_from_part, config):
        j = seen.get(family, 0)
        seen[family] = j + 1
        spots = list(itertools.islice(free_spots(vertices, R, part_now.p, region_lo, region_hi,
                                                 obstacles, config), config.spread))
        # the k-th orientation of a family starts k * spots_per_yaw down the list: successive
        # orientations try different places (a neighbour that is in the hand's way at one spot,
        # whatever the yaw, is not at the next)
        for n in range(min(config.spots_per_yaw, len(spots))):
            xy = spots[(j * config.spots_per_yaw + n) % len(spots)]
            yield PutDown(_resting(vertices, R, xy, config.drop), family)


def choose_put_down(cands: Iterator[PutDown], reachable: Callable[[Pose], str],
                    config: PutDownConfig) -> tuple[PutDown | None, str]:
    """The first candidate ``reachable`` accepts (it returns "" or why not), and a summary
    (each distinct reason counted, most frequent first)."""
    tried: dict[str, int] = {}
    per_family: dict[str, int] = {}
    for k, c in enumerate(cands):
        n = per_family.get(c.orientation, 0)
        if n >= config.max_ik_per_orientation:
            continue
        per_family[c.orientation] = n + 1
        why = reachable(c.pose)
        if not why:
            return c, f"{c.orientation} after {k + 1} candidates"
        tried[why] = tried.get(why, 0) + 1
    if not tried:
        return None, "no free spot in the grasp region"
    ranked = sorted(tried.items(), key=lambda kv: -kv[1])
    return None, ("no reachable free spot: " + ", ".join(f"{n} x {w}" for w, n in ranked))


__all__ = ["PutDownConfig", "PutDown", "candidates", "choose_put_down", "free_spots",
           "orientations"]
