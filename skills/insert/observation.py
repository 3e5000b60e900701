"""What the INSERT policy sees, built identically in training and at run time.

Everything is expressed relative to the goal ``g`` (the *estimated* goal pose of the part) and
about the part's insertion end (its ``tip`` site), estimated from the TCP through the nominal
grasp. That is what makes one policy goal-conditioned across parts: a hexagon peg, a beam leg and
a foot (whose ``tip`` is its socket opening) all look alike in these coordinates.

Observation (OBS_DIM = 28), each block scaled to about unit range:

====  ==============================================================  ==========
 idx  quantity                                                        scale
====  ==============================================================  ==========
 0-1  tip position in g's xy plane (relative to the goal tip)         5 mm
  2   tip height above the opening (tip z - depth), g's z             10 mm
  3   tip height above the goal (remaining depth), g's z              50 mm
 4-6  tip orientation error w.r.t. g, rotation vector in g            0.05 rad
 7-9  gravity direction in the tip frame (the EE's absolute tilt)     1
10-12 filtered wrist force, g axes (tared before the insertion)       20 N
13-15 filtered wrist torque, g axes                                   0.5 N m
16-18 tip linear velocity, g axes                                     20 mm/s
19-21 tip angular velocity, g axes                                    0.1 rad/s
22-27 previous action                                                 1
====  ==============================================================  ==========

The absolute EE *position* is deliberately not observed: it would tie the policy to where the
training receptacle stood; the EE's pose enters through its relation to g and its tilt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arch_bt.backend import Backend
from arch_bt.geometry import Pose
from arch_bt.grasp import part_in_tcp
from skills.insert.controller import matrix_to_rotvec

OBS_DIM = 28


@dataclass(frozen=True)
class InsertFrames:
    """The frames one insertion is defined by (all from the task and the goal estimate)."""

    goal: Pose  # g: estimated goal pose of the part (world)
    depth: float  # m, how far the tip goes below the receptacle opening
    tcp_from_part: Pose  # nominal grasp: part frame in the TCP frame
    tip: Pose  # the part's tip site (part frame)

    @staticmethod
    def for_part(goal: Pose, geometry, depth: float) -> "InsertFrames":
        return InsertFrames(goal, float(depth), part_in_tcp(geometry.sites["grasp"]),
                            geometry.sites["tip"])

    @property
    def tcp_from_tip(self) -> Pose:
        return self.tcp_from_part @ self.tip

    @property
    def goal_tip(self) -> Pose:
        return self.goal @ self.tip

    def tcp_for_part_pose(self, part_pose: Pose) -> Pose:
        return part_pose @ self.tcp_from_part.inverse()

    def estimated_tip(self, tcp: Pose) -> Pose:
        return tcp @ self.tcp_from_tip


def wrench_in_goal(frames: InsertFrames, wrench_world: np.ndarray) -> np.ndarray:
    R = frames.goal.rotation
    w = np.asarray(wrench_world, float)
    return np.concatenate([R.T @ w[:3], R.T @ w[3:]])


def build_observation(backend: Backend, frames: InsertFrames, wrench_world: np.ndarray,
                      prev_action: np.ndarray) -> np.ndarray:
    """(OBS_DIM,) float32 observation. ``wrench_world`` is the (possibly noisy) tared wrench."""
    tcp = backend.ee_pose()
    tip = frames.estimated_tip(tcp)
    gt = frames.goal_tip
    rel = gt.inverse() @ tip
    Rg = frames.goal.rotation
    rv = matrix_to_rotvec(rel.rotation)
    gravity_tip = tip.rotation.T @ np.array([0.0, 0.0, -1.0])
    wg = wrench_in_goal(frames, wrench_world)
    vel = backend.ee_velocity()
    # tip velocity = TCP velocity + w x r(tcp->tip)
    r = tip.p - tcp.p
    v_tip = vel[:3] + np.cross(vel[3:], r)
    obs = np.concatenate([
        rel.p[:2] / 0.005,
        [(rel.p[2] - frames.depth) / 0.010, rel.p[2] / 0.050],
        rv / 0.05,  # rel is in the goal tip's axes
        gravity_tip,
        wg[:3] / 20.0,
        wg[3:] / 0.5,
        (Rg.T @ v_tip) / 0.020,
        (Rg.T @ vel[3:]) / 0.10,
        np.asarray(prev_action, float),
    ])
    return np.clip(obs, -50.0, 50.0).astype(np.float32)
