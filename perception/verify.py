"""How well a pose hypothesis explains one view: the evidence every estimate is judged by.

- **fitness**: fraction of observed points within ``inlier_m`` of the posed model;
- **residual**: RMS distance (m) of those inliers;
- **chamfer**: RMS one-way Chamfer distance (observed -> model), truncated (the refinement's
  objective, on the whole model);
- **violation**: fraction of the posed model's camera-facing points that the image contradicts,
  either lying clearly *in front of* the observed surface at their pixel (free space: the camera
  would have seen them) or landing, visible, on a pixel that is not this part's (dilated) mask.

The one-way Chamfer distance (observed -> model) alone cannot tell a peg seen from its top face
from the same peg flipped to stand on the observed face and rise towards the camera; the
violation term can, because that model would fill space the camera saw through.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from perception.cloud import project
from perception.models import ModelCloud


@dataclass(frozen=True, eq=False)
class ViewContext:
    """The parts of an observation the verifier needs for one part."""

    depth: np.ndarray  # (H, W) observed depth, inf = none
    mask: np.ndarray  # (H, W) bool, this part's mask dilated by `dilate_px`
    intrinsics: np.ndarray
    world_from_camera: np.ndarray

    @property
    def camera_position(self) -> np.ndarray:
        return self.world_from_camera[:3, 3]

    @staticmethod
    def build(depth, mask, K, world_from_camera, dilate_px: int = 2) -> "ViewContext":
        return ViewContext(depth, dilate(mask, dilate_px), K, world_from_camera)


def dilate(mask: np.ndarray, px: int) -> np.ndarray:
    """``mask`` grown by ``px`` pixels (4-neighbourhood), a new array."""
    m = mask.copy()
    for _ in range(px):
        d = m.copy()
        d[1:, :] |= m[:-1, :]
        d[:-1, :] |= m[1:, :]
        d[:, 1:] |= m[:, :-1]
        d[:, :-1] |= m[:, 1:]
        m = d
    return m


@dataclass(frozen=True)
class Evidence:
    fitness: float
    residual_m: float
    violation: float
    chamfer_m: float = float("inf")  # RMS one-way Chamfer distance, truncated at `truncate_m`

    def score(self, violation_weight: float = 1.5) -> float:
        """Higher is better."""
        return self.fitness - violation_weight * self.violation


class ModelIndex:
    """A model's KD-tree, built once per model and shared by every hypothesis."""

    def __init__(self, model: ModelCloud):
        self.model = model
        self.tree = cKDTree(model.points)
        self._coarse: dict[float, object] = {}

    def coarse_o3d(self, spacing_m: float):
        """The model as an open3d cloud with normals, thinned to about one sample per
        ``spacing_m``^2 (a stride over the samples: normals stay exact; cached per spacing)."""
        if spacing_m not in self._coarse:
            import open3d as o3d

            stride = max(1, int(round((spacing_m / self.model.spacing_m) ** 2)))
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.model.points[::stride]))
            pc.normals = o3d.utility.Vector3dVector(self.model.normals[::stride])
            self._coarse[spacing_m] = pc
        return self._coarse[spacing_m]


def facing_points(model: ModelCloud, T_wm: np.ndarray, camera: np.ndarray,
                  cos_min: float = 0.15) -> np.ndarray:
    """(M,3) world points of the posed model whose normals face the camera."""
    P = model.points @ T_wm[:3, :3].T + T_wm[:3, 3]
    N = model.normals @ T_wm[:3, :3].T
    ray = camera - P
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    return P[np.einsum("ij,ij->i", N, ray) > cos_min]


def evaluate(points_w: np.ndarray, index: ModelIndex, T_wm: np.ndarray, view: ViewContext,
             inlier_m: float = 0.003, front_margin_m: float = 0.006,
             max_facing: int = 600, truncate_m: float = 0.004) -> Evidence:
    """Evidence for the model pose ``T_wm`` (part frame -> world) given observed points (N,3)."""
    if len(points_w) == 0:
        return Evidence(0.0, float("inf"), 1.0)
    Tinv = np.linalg.inv(T_wm)
    local = points_w @ Tinv[:3, :3].T + Tinv[:3, 3]
    d, _ = index.tree.query(local, distance_upper_bound=4 * inlier_m)
    inl = d < inlier_m
    fitness = float(inl.mean())
    residual = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else float("inf")
    chamfer = float(np.sqrt(np.mean(np.minimum(d, truncate_m) ** 2)))
    F = facing_points(index.model, T_wm, view.camera_position)
    if len(F) > max_facing:
        F = F[np.linspace(0, len(F) - 1, max_facing).astype(int)]
    if len(F) == 0:
        return Evidence(fitness, residual, 1.0, chamfer)
    uv, z = project(F, view.intrinsics, view.world_from_camera)
    H, W = view.depth.shape
    col, row = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inside = (col >= 0) & (col < W) & (row >= 0) & (row < H) & (z > 0)
    bad = ~inside  # off-image model points: cannot be confirmed; count as contradicted
    zc, rc = col[inside], row[inside]
    zo = view.depth[rc, zc]
    known = np.isfinite(zo)
    in_front = known & (z[inside] < zo - front_margin_m)
    visible_elsewhere = known & (z[inside] < zo + front_margin_m) & ~view.mask[rc, zc]
    bad_inside = in_front | visible_elsewhere
    bad[np.nonzero(inside)[0]] = bad_inside
    return Evidence(fitness, residual, float(bad.mean()), chamfer)


__all__ = ["Evidence", "ModelIndex", "ViewContext", "dilate", "evaluate", "facing_points"]
