"""Seeded sampling of initial part poses in the grasp region.

Pure numpy: parts are described by their vertices, so the sampler knows each part's footprint and
the height at which it rests on the table in a given orientation. ``upright`` stands a part in its
goal orientation (part +z up); ``side`` lays it on its side (rotated 90 deg about the part x
axis), which for FMB pegs means the fixture is needed before insertion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arch_bt.cad.polygon import convex_hull, convex_overlap
from arch_bt.errors import ArchError
from arch_bt.geometry import Pose, quat_multiply, rpy_to_quat
from arch_bt.workcell import Region

ORIENTATIONS = ("upright", "side")

_BASE_ROTATION = {
    "upright": np.array([0.0, 0.0, 0.0, 1.0]),
    "side": rpy_to_quat(math.pi / 2, 0.0, 0.0),
}


class SpawnError(ArchError):
    """The parts do not fit in the grasp region without overlapping."""


@dataclass(frozen=True)
class SpawnItem:
    name: str
    vertices: np.ndarray  # (N, 3) part-frame points (the visual mesh vertices)
    orientations: tuple[str, ...]


@dataclass(frozen=True)
class Placement:
    name: str
    pose: Pose
    orientation: str


def resting_pose(vertices: np.ndarray, orientation: str, xy, yaw: float,
                 drop_height: float = 0.001) -> Pose:
    """Pose that puts the part's lowest point ``drop_height`` above the table (z = 0)."""
    if orientation not in _BASE_ROTATION:
        raise ValueError(f"unknown orientation {orientation!r}; expected one of {ORIENTATIONS}")
    q = quat_multiply(rpy_to_quat(0.0, 0.0, yaw), _BASE_ROTATION[orientation])
    R = Pose((0.0, 0.0, 0.0), tuple(q)).rotation
    zmin = float((vertices @ R.T)[:, 2].min())
    return Pose((float(xy[0]), float(xy[1]), drop_height - zmin), tuple(q.tolist()))


def footprint(vertices: np.ndarray, pose: Pose) -> np.ndarray:
    """(K, 2) convex footprint of the part on the table at ``pose``."""
    return convex_hull(pose.transform_points(vertices)[:, :2])


def sample_placements(items: list[SpawnItem], region: Region, rng: np.random.Generator,
                      gap: float = 0.012, tries_per_part: int = 300,
                      restarts: int = 100) -> list[Placement]:
    """Non-overlapping resting poses for every item, each footprint fully inside ``region``
    (``gap`` apart, so that fingers fit between parts). Sequential rejection sampling, restarted
    from scratch when a part no longer fits; deterministic for a given ``rng`` state."""
    for _ in range(restarts):
        out = _try_place(items, region, rng, gap, tries_per_part)
        if out is not None:
            return out
    raise SpawnError(f"could not place {len(items)} parts in the grasp region {region.size_xy} "
                     f"without overlap ({restarts} restarts); enlarge the region or spawn fewer")


def _try_place(items, region, rng, gap, tries) -> list[Placement] | None:
    placed: list[np.ndarray] = []
    out: list[Placement] = []
    lo, hi = region.lo, region.hi
    for item in items:
        orient = item.orientations[int(rng.integers(len(item.orientations)))]
        for _ in range(tries):
            yaw = float(rng.uniform(-math.pi, math.pi))
            pose = resting_pose(item.vertices, orient, (0.0, 0.0), yaw)
            fp0 = footprint(item.vertices, pose)
            flo, fhi = lo - fp0.min(axis=0), hi - fp0.max(axis=0)
            if np.any(flo > fhi):
                continue
            xy = rng.uniform(flo, fhi)
            fp = fp0 + xy
            if not any(convex_overlap(fp, other, tol=-gap) for other in placed):
                break
        else:
            return None
        placed.append(fp)
        pose = Pose((float(xy[0]), float(xy[1]), pose.position[2]), pose.orientation)
        out.append(Placement(item.name, pose, orient))
    return out
