"""The small interface that skills, conditions and the tree engine talk to.

Implemented for PyBullet in :mod:`arch_bt.backends.pybullet`; nothing in the core imports a
simulator. Array shapes are given in comments; all quantities are SI (m, rad, N, N m, s).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from arch_bt.geometry import Pose


class Contact(NamedTuple):
    body_a: str
    body_b: str
    link_a: int  # -1 for a body's base
    link_b: int
    position_on_a: np.ndarray  # (3,) world
    normal_on_b: np.ndarray  # (3,) world, from b towards a
    distance: float  # negative when penetrating
    normal_force: float  # N


class CameraImage(NamedTuple):
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metric distance along the optical axis; inf = no hit
    segmentation: np.ndarray  # (H, W) int32 body id, -1 = background
    labels: dict[int, str]  # body id -> body name
    intrinsics: np.ndarray  # (3, 3) pinhole K in pixels
    world_from_camera: np.ndarray  # (4, 4); camera frame x right, y down, z forward


@runtime_checkable
class Backend(Protocol):
    """A simulated (or real) workcell stepped at the control rate."""

    @property
    def control_dt(self) -> float: ...

    @property
    def sim_time(self) -> float: ...

    @property
    def step_count(self) -> int: ...

    def step(self, n: int = 1) -> None:
        """Advance ``n`` control periods (each runs the physics substeps)."""

    # --- arm -----------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray: ...  # (dof,)

    def joint_velocities(self) -> np.ndarray: ...  # (dof,)

    def command_joint_positions(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Position targets (dof,) held until the next command."""

    def ee_pose(self) -> Pose: ...

    def ee_velocity(self) -> np.ndarray: ...  # (6,) linear, angular, world frame

    def wrench(self) -> np.ndarray:
        """(6,) filtered force and torque measured by the wrist sensor, world axes, acting on
        the hand from the environment and payload (gravity of the held part included)."""

    def solve_ik(self, pose: Pose, seed: np.ndarray | None = None) -> np.ndarray | None:
        """Joint positions (dof,) that put the end effector at ``pose`` (within limits), or None.
        Does not change the simulated state."""

    def forward_kinematics(self, q: np.ndarray) -> Pose: ...

    # --- gripper -------------------------------------------------------------------------
    def gripper_command(self, width: float, force: float) -> None:
        """Drive the fingers towards ``width`` (m) pushing with at most ``force`` (N)."""

    def gripper_width(self) -> float: ...

    # --- world (ground truth: evaluation and oracles only) -------------------------------
    def body_names(self) -> list[str]: ...

    def body_pose(self, name: str) -> Pose: ...

    def body_velocity(self, name: str) -> np.ndarray: ...  # (6,)

    def contacts(self, a: str, b: str | None = None) -> list[Contact]: ...

    # --- sensors -------------------------------------------------------------------------
    def render(self) -> CameraImage: ...

    # --- state ---------------------------------------------------------------------------
    def save_state(self) -> int: ...

    def restore_state(self, state_id: int) -> None: ...

    def close(self) -> None: ...
