"""Global first estimate without a prior pose: a rotation grid, each hypothesis ICP-polished,
ranked by the view evidence (:mod:`perception.verify`).

Why not FPFH + RANSAC or point-pair-feature voting (CPPF++'s trained weights are not available):
the parts here are small prisms, 15-50 mm across, seen by a 512x512 camera from 1 m, i.e. at
~1.8 mm per pixel, so a part's cloud is 300-1300 points on a few planar faces. FPFH histograms on
planar faces are degenerate (every point on a face has the same descriptor), so RANSAC
correspondences are mostly wrong and its result varies with the seed (STACK.md measured 2-27 deg
/ 1-19 mm on a larger part); PPF voting needs a dense model hash table and a vote per scene pair,
too slow in Python to meet 0.3 s per part. A coverage grid of SO(3) is deterministic, cheap on
clouds this small (one point-to-plane ICP is ~1 ms), and ICP's basin of convergence on these
shapes (~35 deg) is wider than the grid's spacing, so one hypothesis always starts in the right
basin; the verifier then picks it, using free-space and silhouette evidence that a descriptor
match never looks at. The grid is thinned by the part's z symmetry (hypotheses that differ only by
a symmetry map are the same hypothesis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from perception.cloud import project
from perception.models import ModelCloud, axis_rotations
from perception.verify import Evidence, ModelIndex, ViewContext, evaluate

_reg = o3d.pipelines.registration


def super_fibonacci_rotations(n: int) -> np.ndarray:
    """(n, 3, 3) near-uniform rotations (Alexa, "Super-Fibonacci spirals", CVPR 2022)."""
    phi, psi = math.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(n) + 0.5
    r, R = np.sqrt(s / n), np.sqrt(1.0 - s / n)
    a, b = 2 * math.pi * s / phi, 2 * math.pi * s / psi
    q = np.column_stack([r * np.sin(a), r * np.cos(a), R * np.sin(b), R * np.cos(b)])  # xyzw
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], 1)


@dataclass(frozen=True)
class GlobalConfig:
    grid_size: int = 144  # rotations before symmetry thinning
    icp_distance_m: float = 0.012
    icp_iterations: int = 15
    keep: int = 3  # best hypotheses handed to refinement
    reseed: int = 0  # best hypotheses re-seeded with their 23 face swaps
    verify: int = 16  # ICP results (best by ICP fitness) scored by the view evidence
    coarse_voxel_m: float = 0.004  # scene and model resolution of the grid stage
    point_to_plane: bool = True  # point-to-plane slides along the big faces of a partial view


@dataclass(frozen=True, eq=False)
class Hypothesis:
    T_wm: np.ndarray  # (4,4) part frame -> world
    evidence: Evidence


def rotation_grid(model: ModelCloud, size: int) -> np.ndarray:
    """Grid rotations (part frame -> world), thinned by the z symmetry: with n-fold symmetry only
    1/n of the yaw range around part z is distinct, so the grid is n times coarser to begin with
    and topped up to at least ``size / n`` distinct rotations (continuous: ``size / 6``)."""
    n = model.z_symmetry_order
    fold = 6 if n == 0 else max(1, n)
    if model.flip_symmetric:
        fold *= 2
    return super_fibonacci_rotations(max(12, int(math.ceil(size / fold))))


def visible_mask(points_w: np.ndarray, view: ViewContext, cell_px: float = 4.0,
                 depth_tol_m: float = 0.003) -> np.ndarray:
    """(N,) bool: points not hidden by nearer points of the same cloud (a point z-buffer on a grid
    of ``cell_px`` pixels)."""
    uv, z = project(points_w, view.intrinsics, view.world_from_camera)
    cell = np.floor(uv / cell_px).astype(np.int64)
    key = cell[:, 0] * 100003 + cell[:, 1]
    order = np.lexsort((z, key))
    k_sorted = key[order]
    first = np.r_[True, k_sorted[1:] != k_sorted[:-1]]
    zmin_sorted = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
    zmin = np.empty(len(z))
    zmin[order] = z[order][zmin_sorted]
    return z <= zmin + depth_tol_m


def _initial_translation(model_pts: np.ndarray, R: np.ndarray, centroid: np.ndarray,
                         view: ViewContext) -> np.ndarray:
    """Place the model so that the centroid of its visible samples (z-buffered from the camera,
    so hidden faces such as a socket's far wall do not count) meets the observed centroid
    (the observed cloud is the near side only)."""
    P = model_pts @ R.T
    t = centroid - P.mean(axis=0)
    for _ in range(2):  # visibility barely depends on t: two passes settle it
        vis = visible_mask(P + t, view)
        t = centroid - P[vis].mean(axis=0)
    return t


def coarse_source(points_w: np.ndarray, cfg: GlobalConfig):
    """The observed cloud as ICP's source at the grid stage's resolution."""
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_w))
    return src.voxel_down_sample(cfg.coarse_voxel_m) if cfg.coarse_voxel_m > 0 else src


def icp_polish(src, index: ModelIndex, T_wm: np.ndarray, cfg: GlobalConfig) -> tuple[float, np.ndarray]:
    """ICP of the observed cloud ``src`` onto the model from the part pose ``T_wm``; returns
    (ICP rank: fitness - normalised inlier RMSE, polished part pose)."""
    tgt = index.coarse_o3d(cfg.coarse_voxel_m)
    crit = _reg.ICPConvergenceCriteria(max_iteration=cfg.icp_iterations)
    est = (_reg.TransformationEstimationPointToPlane() if cfg.point_to_plane
           else _reg.TransformationEstimationPointToPoint())
    r = _reg.registration_icp(src, tgt, cfg.icp_distance_m, np.linalg.inv(T_wm), est, crit)
    T = np.linalg.inv(r.transformation)
    # a degenerate point-to-plane system (few correspondences on one plane) can throw the pose
    # arbitrarily far (measured with the FMB meshes: 100 km); ICP moves a pose by a few
    # correspondence distances at most, so anything farther keeps the start
    if not np.all(np.isfinite(T)) or np.linalg.norm(T[:3, 3] - T_wm[:3, 3]) > 5 * cfg.icp_distance_m:
        return -1.0, T_wm
    # ICP's own fitness and inlier RMSE rank cheaply; only the best go to the verifier
    return r.fitness - r.inlier_rmse / cfg.icp_distance_m, T


def global_estimate(points_w: np.ndarray, index: ModelIndex, view: ViewContext,
                    cfg: GlobalConfig = GlobalConfig()) -> list[Hypothesis]:
    """Best ``cfg.keep`` hypotheses, best first. Needs a non-empty cloud."""
    model = index.model
    src = coarse_source(points_w, cfg)
    model_pts = np.asarray(index.coarse_o3d(cfg.coarse_voxel_m).points)
    centroid = points_w.mean(axis=0)

    def icp(R: np.ndarray) -> tuple[float, np.ndarray]:
        T_wm = np.eye(4)
        T_wm[:3, :3] = R
        T_wm[:3, 3] = _initial_translation(model_pts, R, centroid, view)
        return icp_polish(src, index, T_wm, cfg)

    converged = sorted((icp(R) for R in rotation_grid(model, cfg.grid_size)), key=lambda c: -c[0])
    out = [Hypothesis(T, evaluate(points_w, index, T, view))
           for _, T in converged[: cfg.verify]]
    # Face swaps of the best: box-like parts (a foot is 50x50x35 mm) have ICP minima that differ
    # by a quarter or half turn about a face axis, and the grid cell of the true pose may still
    # converge to a swapped one; re-seeding from the 23 axis permutations of the winner's frame
    # finds the true face assignment, and the verifier tells them apart.
    out.sort(key=lambda h: -h.evidence.score())
    for h in out[: cfg.reseed]:
        for A in axis_rotations()[1:]:
            _, T = icp(h.T_wm[:3, :3] @ A)
            out.append(Hypothesis(T, evaluate(points_w, index, T, view)))
    out.sort(key=lambda h: -h.evidence.score())
    return _distinct(out, cfg.keep)


def _distinct(hyps: list[Hypothesis], keep: int, t_tol: float = 0.003,
              r_tol: float = math.radians(5)) -> list[Hypothesis]:
    """The first ``keep`` hypotheses that are not near-duplicates of a better one."""
    chosen: list[Hypothesis] = []
    for h in hyps:
        dup = False
        for c in chosen:
            dt = np.linalg.norm(h.T_wm[:3, 3] - c.T_wm[:3, 3])
            ca = (np.trace(h.T_wm[:3, :3].T @ c.T_wm[:3, :3]) - 1) / 2
            if dt < t_tol and math.acos(max(-1.0, min(1.0, ca))) < r_tol:
                dup = True
                break
        if not dup:
            chosen.append(h)
            if len(chosen) == keep:
                break
    return chosen


__all__ = ["GlobalConfig", "Hypothesis", "global_estimate", "coarse_source", "icp_polish", "rotation_grid",
           "super_fibonacci_rotations"]
