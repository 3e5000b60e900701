"""Workcell description: typed, frozen configuration loaded strictly from YAML.

The robot is data (URDF, links, limits, home pose). Nothing here touches a simulator; the
PyBullet backend consumes a :class:`WorkcellConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arch_bt.geometry import Pose
from arch_bt.yamlio import Issues, Section, load_yaml

SCHEMA = "arch-bt/workcell/1"


@dataclass(frozen=True)
class RobotConfig:
    urdf: str
    base: Pose
    ee_link: str
    arm_joints: tuple[str, ...]
    joint_lower: tuple[float, ...]
    joint_upper: tuple[float, ...]
    velocity_limits: tuple[float, ...]
    acceleration_limits: tuple[float, ...]
    torque_limits: tuple[float, ...]
    home: tuple[float, ...]
    reach: float
    shoulder_height: float

    @property
    def dof(self) -> int:
        return len(self.arm_joints)

    @property
    def shoulder(self) -> np.ndarray:
        return self.base.transform_points(np.array([[0.0, 0.0, self.shoulder_height]]))[0]

    def within_reach(self, point: np.ndarray, margin: float = 0.0) -> bool:
        return float(np.linalg.norm(np.asarray(point) - self.shoulder)) <= self.reach - margin


@dataclass(frozen=True)
class GripperConfig:
    finger_joints: tuple[str, str]
    max_width: float
    max_force: float
    grasp_force: float
    finger_friction: float


@dataclass(frozen=True)
class FTSensorConfig:
    joint: str
    filter_alpha: float


@dataclass(frozen=True)
class TableConfig:
    size: tuple[float, float, float]
    center_xy: tuple[float, float]
    friction: float


@dataclass(frozen=True)
class Region:
    """Axis-aligned rectangle on the table top."""

    center_xy: tuple[float, float]
    size_xy: tuple[float, float]

    @property
    def lo(self) -> np.ndarray:
        return np.array(self.center_xy) - np.array(self.size_xy) / 2

    @property
    def hi(self) -> np.ndarray:
        return np.array(self.center_xy) + np.array(self.size_xy) / 2

    def contains_xy(self, xy, margin: float = 0.0) -> bool:
        xy = np.asarray(xy)[:2]
        return bool(np.all(xy >= self.lo + margin) and np.all(xy <= self.hi - margin))


@dataclass(frozen=True)
class CameraConfig:
    width: int
    height: int
    fov_y_deg: float
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    near: float
    far: float

    def intrinsics(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """3x3 pinhole matrix K (pixels) matching the OpenGL projection used to render
        (square pixels: PyBullet's aspect is width / height). Optionally for another size."""
        W, H = width or self.width, height or self.height
        f = H / (2.0 * math.tan(math.radians(self.fov_y_deg) / 2.0))
        return np.array([[f, 0, W / 2.0], [0, f, H / 2.0], [0, 0, 1.0]])

    def world_from_camera(self) -> np.ndarray:
        """4x4 pose of the camera in the world; camera frame is x right, y down, z forward."""
        eye, target, up = (np.array(v, dtype=float) for v in (self.eye, self.target, self.up))
        z = target - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, up)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
        return T


@dataclass(frozen=True)
class PhysicsConfig:
    control_hz: float
    substeps: int
    solver_iterations: int
    collision_margin: float
    gravity: float
    #: resting parts are static until a mover comes near (arch_bt/backends/resting.py)
    freeze_resting_parts: bool = True
    #: substeps of a control step in free motion (arch_bt/backends/stepping.py); 0: always
    #: ``substeps``
    free_substeps: int = 0

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def physics_dt(self) -> float:
        return 1.0 / (self.control_hz * self.substeps)


@dataclass(frozen=True)
class WorkcellConfig:
    name: str
    file: str
    robot: RobotConfig
    gripper: GripperConfig
    ft_sensor: FTSensorConfig
    table: TableConfig
    grasp_region: Region
    receptacle: Pose
    fixture: Pose
    camera: CameraConfig
    physics: PhysicsConfig


def read_pose(sec: Section | None) -> Pose | None:
    """``{xyz: [x, y, z], rpy_deg: [r, p, y]}`` -> Pose (None if invalid; issues recorded)."""
    if sec is None or not sec.ok:
        return None
    sec.check_keys(required=["xyz"], optional=["rpy_deg"])
    xyz = sec.vector("xyz", 3)
    rpy = sec.vector("rpy_deg", 3, default=(0.0, 0.0, 0.0))
    if xyz is None or rpy is None:
        return None
    return Pose.from_xyz_rpy(xyz, np.radians(rpy))


def load_workcell(path: str | Path, issues: Issues | None = None) -> WorkcellConfig | None:
    """Load a workcell file. With ``issues`` given, problems are added there and None may be
    returned; without it, a ConfigError listing every problem is raised."""
    own = issues is None
    issues = issues if issues is not None else Issues()
    before = len(issues.items)  # a shared collector may already hold the task file's problems
    doc = load_yaml(path)
    root = Section.root(doc, issues)
    root.check_keys(
        required=["schema", "name", "robot", "gripper", "ft_sensor", "table", "grasp_region",
                  "receptacle", "fixture", "camera", "physics"],
    )
    schema = root.string("schema", default=None)
    if schema is not None and schema != SCHEMA:
        root.error("schema", f"unsupported schema {schema!r}; expected {SCHEMA!r}")
    name = root.string("name", default="")

    r = root.section("robot")
    robot = None
    if r is not None:
        keys = ["urdf", "base", "ee_link", "arm_joints", "joint_lower", "joint_upper",
                "velocity_limits", "acceleration_limits", "torque_limits", "home", "reach",
                "shoulder_height"]
        r.check_keys(required=keys)
        joints = r.string_list("arm_joints", default=None)
        n = len(joints) if joints else 7
        lower, upper = r.vector("joint_lower", n), r.vector("joint_upper", n)
        home = r.vector("home", n)
        if lower and upper and any(lo >= hi for lo, hi in zip(lower, upper)):
            r.error("joint_upper", "every upper joint limit must exceed its lower limit")
        if lower and upper and home and any(
            not lo <= h <= hi for lo, h, hi in zip(lower, home, upper)
        ):
            r.error("home", "home pose must lie within the joint limits")
        vals = dict(
            urdf=r.string("urdf"), base=read_pose(r.section("base")), ee_link=r.string("ee_link"),
            arm_joints=joints, joint_lower=lower, joint_upper=upper,
            velocity_limits=r.vector("velocity_limits", n, lo=1e-6),
            acceleration_limits=r.vector("acceleration_limits", n, lo=1e-6),
            torque_limits=r.vector("torque_limits", n, lo=1e-6), home=home,
            reach=r.number("reach", lo=0.05), shoulder_height=r.number("shoulder_height", lo=0.0),
        )
        if all(v is not None for v in vals.values()):
            robot = RobotConfig(**vals)

    g = root.section("gripper")
    gripper = None
    if g is not None:
        g.check_keys(required=["finger_joints", "max_width", "max_force", "grasp_force",
                               "finger_friction"])
        fj = g.string_list("finger_joints")
        if fj is not None and len(fj) != 2:
            g.error("finger_joints", "expected exactly two finger joints")
            fj = None
        max_force = g.number("max_force", lo=0.1)
        vals = dict(finger_joints=fj, max_width=g.number("max_width", lo=0.001, hi=0.5),
                    max_force=max_force, grasp_force=g.number("grasp_force", lo=0.1),
                    finger_friction=g.number("finger_friction", lo=0.0))
        if max_force and vals["grasp_force"] and vals["grasp_force"] > max_force:
            g.error("grasp_force", f"grasp_force exceeds max_force ({max_force} N)")
        if all(v is not None for v in vals.values()):
            gripper = GripperConfig(**vals)  # type: ignore[arg-type]

    f = root.section("ft_sensor")
    ft = None
    if f is not None:
        f.check_keys(required=["joint", "filter_alpha"])
        j, a = f.string("joint"), f.number("filter_alpha", lo=1e-3, hi=1.0)
        ft = FTSensorConfig(j, a) if j is not None and a is not None else None

    t = root.section("table")
    table = None
    if t is not None:
        t.check_keys(required=["size", "center_xy", "friction"])
        vals = dict(size=t.vector("size", 3, lo=1e-3), center_xy=t.vector("center_xy", 2),
                    friction=t.number("friction", lo=0.0))
        table = TableConfig(**vals) if all(v is not None for v in vals.values()) else None

    gr = root.section("grasp_region")
    region = None
    if gr is not None:
        gr.check_keys(required=["center_xy", "size_xy"])
        c, s = gr.vector("center_xy", 2), gr.vector("size_xy", 2, lo=1e-3)
        region = Region(c, s) if c and s else None

    receptacle = read_pose(root.section("receptacle"))
    fixture = read_pose(root.section("fixture"))

    c = root.section("camera")
    camera = None
    if c is not None:
        c.check_keys(required=["width", "height", "fov_y_deg", "eye", "target", "up", "near", "far"])
        vals = dict(width=c.number("width", lo=16, hi=4096, integer=True),
                    height=c.number("height", lo=16, hi=4096, integer=True),
                    fov_y_deg=c.number("fov_y_deg", lo=1.0, hi=170.0),
                    eye=c.vector("eye", 3), target=c.vector("target", 3), up=c.vector("up", 3),
                    near=c.number("near", lo=1e-4), far=c.number("far", lo=1e-3))
        if vals["near"] and vals["far"] and vals["near"] >= vals["far"]:
            c.error("far", "far must exceed near")
        if all(v is not None for v in vals.values()):
            if np.linalg.norm(np.subtract(vals["target"], vals["eye"])) < 1e-6:
                c.error("target", "target must differ from eye")
            elif np.linalg.norm(np.cross(np.subtract(vals["target"], vals["eye"]),
                                         vals["up"])) < 1e-9:
                c.error("up", "up must not be parallel to the viewing direction")
            else:
                camera = CameraConfig(**vals)  # type: ignore[arg-type]

    ph = root.section("physics")
    physics = None
    if ph is not None:
        ph.check_keys(required=["control_hz", "substeps", "solver_iterations", "collision_margin",
                                "gravity"], optional=["freeze_resting_parts", "free_substeps"])
        vals = dict(control_hz=ph.number("control_hz", lo=1.0, hi=10000.0),
                    substeps=ph.number("substeps", lo=1, hi=100, integer=True),
                    solver_iterations=ph.number("solver_iterations", lo=1, hi=1000, integer=True),
                    collision_margin=ph.number("collision_margin", lo=0.0, hi=0.01),
                    gravity=ph.number("gravity", lo=-100.0, hi=0.0))
        freeze = ph.boolean("freeze_resting_parts", default=True)
        free = ph.number("free_substeps", lo=1, hi=100, integer=True, default=0)
        if (free and vals["substeps"] is not None and (free > vals["substeps"]
                                                        or vals["substeps"] % free)):
            ph.error("free_substeps", f"{free} must divide substeps "
                     f"({vals['substeps']}): the coarse step is a whole number of fine ones")
            free = None
        physics = (PhysicsConfig(**vals, freeze_resting_parts=bool(freeze),
                                 free_substeps=int(free))
                   if all(v is not None for v in vals.values()) and free is not None else None)

    parts = (robot, gripper, ft, table, region, receptacle, fixture, camera, physics)
    if own:
        issues.raise_if_any()
    if len(issues.items) > before or any(p is None for p in parts):
        return None
    return WorkcellConfig(name, doc.file, *parts)  # type: ignore[arg-type]
