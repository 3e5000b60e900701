"""Back-projection against known geometry: the table plane and a box of known pose."""

from __future__ import annotations

import numpy as np
import pytest

from arch_bt.geometry import Pose
from perception.cloud import backproject, part_cloud, project
from perception.sensor import Sensor, SensorConfig
from tests.conftest import box_part


def test_project_inverts_backproject():
    K = np.array([[500.0, 0, 256], [0, 500.0, 256], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = (0.1, -0.2, 1.0)
    depth = np.random.default_rng(0).uniform(0.5, 1.5, (64, 64))
    pts, pix = backproject(depth, K, T)
    uv, z = project(pts, K, T)
    assert np.allclose(uv[:, ::-1], pix, atol=1e-9)  # (col,row) back to (row,col)
    assert np.allclose(z, depth[pix[:, 0], pix[:, 1]])


@pytest.mark.sim
def test_rendered_box_backprojects_onto_its_true_faces(backend):
    h = np.array([0.03, 0.02, 0.015])
    pose = Pose.from_xyz_rpy((0.48, -0.25, h[2] + 0.0005), (0, 0, 0.4))
    backend.add_part("box", box_part(h), pose, fixed=True)
    obs = Sensor(SensorConfig.ideal()).capture(backend)
    pts, _ = backproject(obs.depth, obs.intrinsics, obs.world_from_camera, obs.masks["table"])
    assert np.abs(pts[:, 2]).max() < 2e-4  # the table top is z = 0
    local = pose.inverse().transform_points(part_cloud(obs, "box", voxel_m=0).points)
    # every point lies on the box surface: on one face, inside the others' extent
    face_dist = np.min(np.abs(np.abs(local) - h), axis=1)
    assert np.median(face_dist) < 1e-4 and np.percentile(face_dist, 95) < 5e-4
    assert np.all(np.abs(local) < h + 1e-3)
    # and the points cover the top face symmetrically (no half-pixel shift)
    top = local[np.abs(local[:, 2] - h[2]) < 5e-4]
    assert np.abs(top[:, 0].max() + top[:, 0].min()) < 1.5e-3
    assert np.abs(top[:, 1].max() + top[:, 1].min()) < 1.5e-3
