"""Symmetry-aware pose errors and canonicalisation.

A part with ``z_symmetry_order`` n looks the same after a rotation of 2 pi / n about its symmetry
axis (part z through the model's centre; 0 = any angle), and a flip-symmetric part also after
180 deg about a horizontal axis through the centre (part x for ``PartGeometry.flip_symmetric``;
:func:`perception.models.measure_symmetry` finds the axis of shapes such as the star). Symmetry maps are rigid transforms of the part frame
``S`` with ``shape(T @ S) == shape(T)``; they include a translation when the part origin is not on
the axis (the star's origin is its bounding-box centre).
"""

from __future__ import annotations

import math

import numpy as np

from arch_bt.geometry import Pose, rotation_angle
from perception.models import ModelCloud, flip_rotation


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])




def _about_centre(R: np.ndarray, c: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = c - R @ c
    return T


def symmetry_transforms(order: int, flip: float | None, centre=(0.0, 0.0, 0.0),
                        continuous_steps: int = 360) -> list[np.ndarray]:
    """(4,4) part-frame symmetry maps, identity first; a continuous symmetry is sampled at
    ``continuous_steps`` angles (callers that need the exact optimum use :func:`canonicalize`)."""
    if order < 0:
        raise ValueError(f"z_symmetry_order must be >= 0, got {order}")
    n = continuous_steps if order == 0 else order
    c = np.asarray(centre, float)
    base = [_rz(2 * math.pi * k / n) for k in range(n)]
    rots = base + ([b @ flip_rotation(flip) for b in base] if flip is not None else [])
    return [_about_centre(R, c) for R in rots]


def _best_z_angle(M: np.ndarray) -> float:
    """Angle a maximising trace(M @ Rz(a)) for a 3x3 M."""
    return math.atan2(M[0, 1] - M[1, 0], M[0, 0] + M[1, 1])


def nearest_equivalent(pose: Pose, reference_rotation: np.ndarray, order: int, flip: float | None,
                       centre=(0.0, 0.0, 0.0)) -> Pose:
    """The symmetry-equivalent of ``pose`` whose rotation is nearest ``reference_rotation``."""
    T = pose.matrix()
    R, Rr = T[:3, :3], np.asarray(reference_rotation, float)
    c = np.asarray(centre, float)
    cands: list[np.ndarray] = []
    flips = [np.eye(3), flip_rotation(flip)] if flip is not None else [np.eye(3)]
    for F in flips:
        if order == 0:
            # maximise trace(Rr^T R F Rz(a))  ->  closed form
            a = _best_z_angle(Rr.T @ R @ F)
            cands.append(F @ _rz(a))
        else:
            cands.extend(F @ _rz(2 * math.pi * k / order) for k in range(order))
    # note F @ Rz vs Rz @ F both generate the same group (Rz(a) F = F Rz(-a))
    best = min(cands, key=lambda S: rotation_angle(Rr.T @ R @ S))
    return Pose.from_matrix(T @ _about_centre(best, c))


def canonicalize(pose: Pose, model: ModelCloud, reference: Pose | None = None) -> Pose:
    """Report the symmetry-equivalent pose nearest the canonical one (``reference``'s rotation,
    identity = part axes aligned with the world's by default)."""
    if model.z_symmetry_order == 1 and model.flip_axis is None:
        return pose
    Rr = np.eye(3) if reference is None else reference.rotation
    return nearest_equivalent(pose, Rr, model.z_symmetry_order, model.flip_axis, model.centre)


def pose_error(estimate: Pose, truth: Pose, model: ModelCloud) -> tuple[float, float]:
    """(translation m, rotation rad) between an estimate and the truth, modulo the symmetry: the
    estimate is first replaced by its equivalent nearest the truth's rotation."""
    e = nearest_equivalent(estimate, truth.rotation, model.z_symmetry_order, model.flip_axis,
                           model.centre)
    return e.distance_to(truth)


def add_s(estimate: Pose, truth: Pose, model: ModelCloud, max_points: int = 2000) -> float:
    """ADD-S (m): mean distance from each model point under the estimate to the nearest model
    point under the truth (symmetry-agnostic by construction)."""
    from scipy.spatial import cKDTree

    pts = model.points
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
    a = estimate.transform_points(pts)
    b = truth.transform_points(model.points)
    d, _ = cKDTree(b).query(a)
    return float(np.mean(d))


__all__ = ["symmetry_transforms", "nearest_equivalent", "canonicalize", "pose_error", "add_s"]
