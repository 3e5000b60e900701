"""The table as a physical constraint on an estimate: a rigid part does not sink into it.

A one-way Chamfer fit of a prism seen from above slides along its axis where the view does not
pin it (the top face is a small share of the points). Measured on the Stool (seed 2000): a leg
standing on the table, put down there by PLACE, was estimated 32 mm too low, i.e. 32 mm into
the table top, flagged poor but taken, and every top grasp planned on it hit the leg on the
way down (13 failures in a row). No part can rest below the table top, so an estimate whose
lowest model point lies below it is lifted straight up until that point is on it. The
converse (a part floating above the table) is not corrected here: a part may rest on another
one, and telling that needs the other parts' poses.
"""

from __future__ import annotations

import numpy as np

from arch_bt.geometry import Pose
from perception.models import ModelCloud

#: (m) the table top's height in the world (the backend builds the table under z = 0)
TABLE_Z = 0.0
#: (m) how far below the table top an estimate's lowest point may be before it is lifted: the
#: noise model's depth error and the model's sampling
SINK_TOLERANCE = 0.002


def lowest_point_z(pose: Pose, model: ModelCloud) -> float:
    """World height of the part's lowest surface sample at ``pose``."""
    return float(pose.transform_points(model.points)[:, 2].min())


def lift_out_of_table(pose: Pose, model: ModelCloud, table_z: float = TABLE_Z,
                      tolerance: float = SINK_TOLERANCE) -> tuple[Pose, float]:
    """(pose, lift m): ``pose`` raised along world z so that the model's lowest point is on the
    table top, when it lies more than ``tolerance`` below it; else ``pose`` and 0."""
    sink = table_z - lowest_point_z(pose, model)
    if sink <= tolerance:
        return pose, 0.0
    p = np.asarray(pose.position, float) + np.array([0.0, 0.0, sink])
    return Pose(tuple(p.tolist()), pose.orientation), float(sink)


__all__ = ["lift_out_of_table", "lowest_point_z", "TABLE_Z", "SINK_TOLERANCE"]
