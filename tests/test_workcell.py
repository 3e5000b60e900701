"""The workcell file is data: loaded strictly, every problem reported with file, path and line."""

from pathlib import Path

import numpy as np
import pytest

from arch_bt.errors import ConfigError
from arch_bt.workcell import load_workcell
from tests.conftest import WORKCELL


def test_default_workcell_loads_with_panda_limits_and_512_camera(workcell):
    assert workcell.robot.dof == 7
    assert workcell.robot.ee_link == "panda_grasptarget"
    assert workcell.camera.width == workcell.camera.height == 512
    assert workcell.physics.control_hz == 125 and workcell.physics.substeps == 8
    assert workcell.physics.collision_margin <= 1e-4


def test_camera_intrinsics_and_extrinsics_are_consistent(workcell):
    cam = workcell.camera
    K, T = cam.intrinsics(), cam.world_from_camera()
    # The target projects to the image centre.
    p_cam = np.linalg.inv(T) @ np.array([*cam.target, 1.0])
    uv = K @ (p_cam[:3] / p_cam[2])
    assert np.allclose(uv[:2], [cam.width / 2, cam.height / 2], atol=1e-6)
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)


def test_grasp_region_is_within_reach(workcell):
    r = workcell.robot
    lo, hi = workcell.grasp_region.lo, workcell.grasp_region.hi
    for x in (lo[0], hi[0]):
        for y in (lo[1], hi[1]):
            assert r.within_reach(np.array([x, y, 0.05]), margin=0.02)


def _broken(tmp_path: Path, replace: dict[str, str]) -> Path:
    text = WORKCELL.read_text()
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    out = tmp_path / "wc.yaml"
    out.write_text(text)
    return out


def test_all_problems_are_reported_together_with_lines(tmp_path):
    path = _broken(tmp_path, {
        "  max_width: 0.08": "  max_width: 0.08\n  colour: red",          # unknown key
        "  substeps: 8 ": "  substeps: 0 ",                                 # out of range
        "  fov_y_deg: 50.0": "  fov_y_deg: wide",                           # wrong type
    })
    with pytest.raises(ConfigError) as e:
        load_workcell(path)
    msgs = [str(i) for i in e.value.issues]
    assert len(msgs) == 3, msgs
    assert any("gripper.colour" in m and "unknown key 'colour'" in m for m in msgs)
    assert any("physics.substeps" in m and "out of range" in m for m in msgs)
    assert any("camera.fov_y_deg" in m and "expected a number" in m for m in msgs)
    assert all(m.startswith(str(path) + ":") for m in msgs)  # file:line prefix
    line_of = {i.path: i.line for i in e.value.issues}
    assert path.read_text().splitlines()[line_of["gripper.colour"] - 1].strip() == "colour: red"


def test_a_free_motion_step_that_is_no_whole_number_of_fine_ones_is_rejected(tmp_path):
    """The coarse step (arch_bt/backends/stepping.py) is free_substeps of the control period;
    it must be a whole number of fine substeps."""
    path = _broken(tmp_path, {"  free_substeps: 4 ": "  free_substeps: 3 "})
    with pytest.raises(ConfigError, match=r"physics.free_substeps.*3 must divide substeps \(8\)"):
        load_workcell(path)


def test_home_pose_outside_limits_is_rejected(tmp_path):
    path = _broken(tmp_path, {"home: [0.0, -1.0,": "home: [5.0, -1.0,"})
    with pytest.raises(ConfigError, match=r"robot.home.*within the joint limits"):
        load_workcell(path)


def test_missing_file_names_the_file(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml.*file not found"):
        load_workcell(tmp_path / "nope.yaml")
