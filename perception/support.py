"""The table as a physical constraint on an estimate: a free rigid part rests on something.

A one-way Chamfer fit of a prism seen from above slides along its axis where the view does not
pin it (its top face is a small share of the points). Measured on the Stool (seed 2000): a leg
standing on the table was estimated 17 to 32 mm too *high* (not flagged poor: the grasp booked
from it was 17 mm off and the part had to be put down and grasped again), and after PLACE stood
it back on the table, 32 mm too *low*, i.e. into the table top (flagged poor but taken: 13 top
grasps planned on it hit the leg on the way down, and the trial failed).

Two rules, in the world frame (the table top is z = ``TABLE_Z``):

- **No part sinks into the table**: an estimate whose lowest model point lies more than
  ``tolerance`` below the top is lifted straight up until that point is on it.
- **A free part with nothing under it rests on the table**: an estimate whose lowest point is
  more than ``tolerance`` above the top, and whose footprint (its box in x-y, grown by
  ``margin``) meets the box of no other body (the other parts as believed, the fixed parts), is
  lowered straight down onto it. A part that may rest on another one is left where the camera
  put it.

Neither rule applies to a held or assembled part (the caller's business).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arch_bt.geometry import Pose

#: (m) the table top's height in the world (the backend builds the table under z = 0)
TABLE_Z = 0.0
#: (m) how far from the table top an estimate's lowest point may be before it is moved: the
#: noise model's depth error and the model's sampling
TOLERANCE = 0.002
#: (m) how far apart two bodies' boxes must be in x-y for one not to rest on the other
MARGIN = 0.005


@dataclass(frozen=True)
class Box:
    """An axis-aligned world box (m)."""

    lo: np.ndarray  # (3,)
    hi: np.ndarray  # (3,)

    @staticmethod
    def of(points: np.ndarray) -> "Box":
        return Box(points.min(axis=0), points.max(axis=0))

    def meets_xy(self, other: "Box", margin: float = 0.0) -> bool:
        return bool(np.all(self.lo[:2] - margin <= other.hi[:2])
                    and np.all(other.lo[:2] - margin <= self.hi[:2]))


def lowest_point_z(pose: Pose, points: np.ndarray) -> float:
    """World height of the lowest of ``points`` (part frame) at ``pose``."""
    return float(pose.transform_points(points)[:, 2].min())


def onto_table(pose: Pose, points: np.ndarray, others: list[Box], table_z: float = TABLE_Z,
               tolerance: float = TOLERANCE, margin: float = MARGIN) -> tuple[Pose, float]:
    """(pose, dz m): ``pose`` moved along world z by ``dz`` under the two rules of the module
    docstring (``points``: the part's surface samples, part frame; ``others``: the boxes of the
    bodies it could rest on); ``dz`` is 0 when neither applies."""
    world = pose.transform_points(points)
    gap = float(world[:, 2].min()) - table_z
    if gap < -tolerance:
        dz = -gap  # sunk into the table
    elif gap > tolerance and not any(Box.of(world).meets_xy(o, margin) for o in others):
        dz = -gap  # floating, with nothing under it
    else:
        return pose, 0.0
    p = np.asarray(pose.position, float) + np.array([0.0, 0.0, dz])
    return Pose(tuple(p.tolist()), pose.orientation), float(dz)


__all__ = ["onto_table", "lowest_point_z", "Box", "TABLE_Z", "TOLERANCE", "MARGIN"]
