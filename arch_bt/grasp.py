"""The gripper convention that links a part's ``grasp`` site to the robot's TCP frame.

A part's ``grasp`` site has the part's orientation (z up when the part is in its goal pose) and
the closing direction along its x axis. The Panda TCP (``panda_grasptarget``) points its z axis
out of the fingers and closes the fingers along its y axis. For a top-down grasp the TCP is
therefore the grasp site turned so that TCP z = -site z and TCP y = site x.
"""

from __future__ import annotations

import numpy as np

from arch_bt.geometry import Pose, matrix_to_quat

#: grasp-site frame -> TCP frame (columns: TCP axes in site coordinates)
SITE_FROM_TCP = Pose((0.0, 0.0, 0.0), tuple(matrix_to_quat(np.array(
    [[0.0, 1.0, 0.0],
     [1.0, 0.0, 0.0],
     [0.0, 0.0, -1.0]])).tolist()))


def tcp_pose_for_grasp(part_pose: Pose, grasp_site: Pose) -> Pose:
    """World TCP pose that holds a part at ``part_pose`` by its grasp site."""
    return part_pose @ grasp_site @ SITE_FROM_TCP


def part_in_tcp(grasp_site: Pose) -> Pose:
    """Pose of the part in the TCP frame when held at its grasp site."""
    return (grasp_site @ SITE_FROM_TCP).inverse()
