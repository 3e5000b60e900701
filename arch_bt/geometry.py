"""Rigid transforms in numpy. Quaternions are **xyzw** (the pybullet convention) throughout.

Pure numpy so that the core (task files, CAD, tree engine) never needs a simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if n < 1e-12:
        raise ValueError("zero quaternion")
    return q / n


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a*b (xyzw): rotate by b, then by a."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = quat_normalize(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion xyzw with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = quat_normalize(np.array(q))
    return q if q[3] >= 0 else -q


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Fixed-axis roll (x), pitch (y), yaw (z), radians; R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix."""
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def symmetric_rotation_angle(Ra: np.ndarray, Rb: np.ndarray, z_order: int = 1,
                             flip: np.ndarray | None = None) -> float:
    """Smallest angle (rad) between the orientations ``Ra`` and ``Rb @ S`` over a part's
    symmetries ``S``: turns about part z by 2 pi / ``z_order`` (any turn for 0), and the
    ``flip`` rotation (a half turn about a horizontal part axis, ``PartGeometry.flip``) with
    them. A part's frame is a label; a star turned by a fifth, or a hexagon peg upside down, is
    the same object in the same place."""
    D = np.asarray(Ra, float).T @ np.asarray(Rb, float)
    flips = [np.eye(3)] + ([np.asarray(flip, float)] if flip is not None else [])
    best = math.pi
    for F in flips:
        M = D @ F
        if z_order == 0:  # continuous: what remains is the tilt of the z axes
            best = min(best, float(np.arccos(np.clip(M[2, 2], -1.0, 1.0))))
            continue
        for k in range(max(1, z_order)):
            a = 2.0 * math.pi * k / max(1, z_order)
            c, s = math.cos(a), math.sin(a)
            best = min(best, rotation_angle(M @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])))
    return best


@dataclass(frozen=True)
class Pose:
    """A rigid transform: position (m) and orientation quaternion (xyzw)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    @staticmethod
    def from_xyz_rpy(xyz, rpy=(0.0, 0.0, 0.0)) -> "Pose":
        return Pose(tuple(float(v) for v in xyz), tuple(rpy_to_quat(*rpy).tolist()))

    @staticmethod
    def from_matrix(T: np.ndarray) -> "Pose":
        T = np.asarray(T, dtype=float)
        return Pose(tuple(T[:3, 3].tolist()), tuple(matrix_to_quat(T[:3, :3]).tolist()))

    @property
    def p(self) -> np.ndarray:
        return np.array(self.position, dtype=float)

    @property
    def q(self) -> np.ndarray:
        return np.array(self.orientation, dtype=float)

    @property
    def rotation(self) -> np.ndarray:
        return quat_to_matrix(self.q)

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.p
        return T

    def __matmul__(self, other: "Pose") -> "Pose":
        """Composition: (self @ other) maps other's frame through self."""
        p = self.p + self.rotation @ other.p
        q = quat_normalize(quat_multiply(self.q, other.q))
        return Pose(tuple(p.tolist()), tuple(q.tolist()))

    def inverse(self) -> "Pose":
        qi = quat_conjugate(quat_normalize(self.q))
        p = -(quat_to_matrix(qi) @ self.p)
        return Pose(tuple(p.tolist()), tuple(qi.tolist()))

    def transform_points(self, pts: np.ndarray) -> np.ndarray:
        """(N,3) points in this frame -> parent frame."""
        return np.asarray(pts, dtype=float) @ self.rotation.T + self.p

    def distance_to(self, other: "Pose") -> tuple[float, float]:
        """(translation m, rotation rad) between two poses."""
        dt = float(np.linalg.norm(self.p - other.p))
        dR = self.rotation.T @ other.rotation
        return dt, rotation_angle(dR)
