"""Back-projection of a depth image and one masked point cloud per part (open3d).

Pixel convention (measured, not assumed): pybullet's renderer samples pixel (row v, column u) on
the ray through the continuous image point (u + 0, v + 1) of the pinhole K of
:meth:`CameraConfig.intrinsics` (principal point W/2, H/2): the lower-left corner of the pixel,
because OpenGL counts rows from the bottom. Using the pixel centre (u + 0.5, v + 0.5) instead
shifts every cloud by half a pixel (0.8 mm at 1 m) in both image axes, which alone would use up
half of the 1.5 mm error budget; tests/test_perception_cloud.py pins the convention on known
geometry. Change :data:`PIXEL_OFFSET` for a sensor that samples pixel centres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from perception.sensor import Observation

PIXEL_OFFSET = (0.0, 1.0)  # (du, dv): image point of pixel (v, u) is (u + du, v + dv)


def backproject(depth: np.ndarray, K: np.ndarray, world_from_camera: np.ndarray,
                mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Valid (finite) pixels of ``depth`` (optionally within ``mask``) -> (points (N,3) world,
    pixel indices (N,2) as (row, col))."""
    z = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    if mask is not None:
        ok &= mask
    v, u = np.nonzero(ok)
    zz = z[v, u]
    x = (u + PIXEL_OFFSET[0] - K[0, 2]) * zz / K[0, 0]
    y = (v + PIXEL_OFFSET[1] - K[1, 2]) * zz / K[1, 1]
    pc = np.column_stack([x, y, zz])  # (N, 3) camera frame
    pw = pc @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]
    return pw, np.column_stack([v, u])


def project(points: np.ndarray, K: np.ndarray, world_from_camera: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """(N,3) world points -> (pixel (N,2) as continuous (col, row) of the pixel grid, depth (N,))."""
    T = np.linalg.inv(world_from_camera)
    pc = np.asarray(points, float) @ T[:3, :3].T + T[:3, 3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * pc[:, 0] / z + K[0, 2] - PIXEL_OFFSET[0]
        v = K[1, 1] * pc[:, 1] / z + K[1, 2] - PIXEL_OFFSET[1]
    return np.column_stack([u, v]), z


@dataclass(frozen=True, eq=False)
class PartCloud:
    """The observed points of one part, cleaned and downsampled, in world coordinates."""

    name: str
    points: np.ndarray  # (N, 3) world
    raw_count: int  # masked valid pixels before cleaning
    camera_position: np.ndarray  # (3,) world

    def __len__(self) -> int:
        return len(self.points)


def part_cloud(obs: Observation, name: str, voxel_m: float = 0.002,
               outlier_neighbours: int = 12, outlier_std: float = 2.0) -> PartCloud:
    """Masked back-projection of one part, voxel-downsampled, with statistical outliers (flying
    pixels, mask bleed onto the table) removed. An absent mask gives an empty cloud."""
    mask = obs.masks.get(name)
    cam = obs.world_from_camera[:3, 3].copy()
    if mask is None or not mask.any():
        return PartCloud(name, np.zeros((0, 3)), 0, cam)
    pts, _ = backproject(obs.depth, obs.intrinsics, obs.world_from_camera, mask)
    raw = len(pts)
    if raw == 0:
        return PartCloud(name, np.zeros((0, 3)), 0, cam)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if voxel_m > 0:
        pcd = pcd.voxel_down_sample(voxel_m)
    if len(pcd.points) > outlier_neighbours + 1:
        pcd, _ = pcd.remove_statistical_outlier(outlier_neighbours, outlier_std)
    return PartCloud(name, np.asarray(pcd.points).copy(), raw, cam)


__all__ = ["backproject", "project", "PartCloud", "part_cloud"]
