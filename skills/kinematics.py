"""Numpy forward kinematics of a serial arm read from its URDF, for the collision world.

Why not PyBullet: the planner checks thousands of configurations per query and must not touch
the simulated state; a pure-numpy chain is as fast (tens of microseconds) and side-effect free.
The chain and the collision meshes come from the same URDF the backend loads, so the two agree
(``tests/test_motion_collision.py`` compares the TCP with the backend's to 1e-6 m).

Only what the Panda URDF uses is supported: revolute / prismatic / fixed joints, one mesh per
link's ``<collision>``. The two finger joints are driven together by the gripper width.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arch_bt.errors import ArchError
from arch_bt.geometry import Pose, rpy_to_quat, quat_to_matrix
from arch_bt.workcell import WorkcellConfig

_PYBULLET_DATA = "pybullet_data:"


#: rad from every joint limit that counts as clear of the limits (a servoed straight-line motion
#: that starts closer can run into a limit on the way)
CLEAR_OF_LIMITS = 0.25

class KinematicsError(ArchError):
    """The URDF cannot be read as a serial chain with the configured joints."""


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str  # "revolute" | "prismatic" | "fixed"
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent -> joint frame at q = 0
    axis: np.ndarray  # (3,)


@dataclass(frozen=True)
class LinkMesh:
    link: str
    vertices: np.ndarray  # (N, 3) in the link frame (collision origin applied)


def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is None:
        return T
    xyz = [float(v) for v in el.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in el.get("rpy", "0 0 0").split()]
    T[:3, :3] = quat_to_matrix(rpy_to_quat(*rpy))
    T[:3, 3] = xyz
    return T


def resolve_urdf(workcell: WorkcellConfig) -> Path:
    spec = workcell.robot.urdf
    if spec.startswith(_PYBULLET_DATA):
        import pybullet_data  # data files only; no simulator is started

        return Path(pybullet_data.getDataPath()) / spec[len(_PYBULLET_DATA):]
    path = Path(spec)
    if not path.is_absolute():
        path = Path(workcell.file).parent / path
    if not path.exists():
        raise KinematicsError(f"robot URDF not found: {spec!r} (resolved to {path})")
    return path


def _read_obj_vertices(path: Path) -> np.ndarray:
    verts = []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
    if not verts:
        raise KinematicsError(f"{path}: no vertices")
    return np.array(verts)


class RobotModel:
    """Serial chain from the robot base to the TCP plus every link's collision mesh.

    ``link_poses(q, width)`` returns a dict link name -> (4, 4) world pose; ``tcp(q)`` the TCP
    (``robot.ee_link``) as a :class:`Pose`.
    """

    def __init__(self, workcell: WorkcellConfig):
        self.workcell = workcell
        r = workcell.robot
        self.urdf = resolve_urdf(workcell)
        root = ET.parse(self.urdf).getroot()
        joints: dict[str, _Joint] = {}
        by_child: dict[str, _Joint] = {}
        for j in root.findall("joint"):
            axis_el = j.find("axis")
            axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
            jt = _Joint(j.get("name"), j.get("type"), j.find("parent").get("link"),
                        j.find("child").get("link"), _origin(j.find("origin")), axis)
            if jt.kind not in ("revolute", "prismatic", "fixed", "continuous"):
                raise KinematicsError(f"{self.urdf}: joint {jt.name!r} of type {jt.kind!r} unsupported")
            joints[jt.name] = jt
            by_child[jt.child] = jt
        for name in (*r.arm_joints, *workcell.gripper.finger_joints):
            if name not in joints:
                raise KinematicsError(f"{self.urdf}: joint {name!r} not found")
        links = [lk.get("name") for lk in root.findall("link")]
        roots = [lk for lk in links if lk not in by_child]
        if len(roots) != 1:
            raise KinematicsError(f"{self.urdf}: expected one root link, found {roots}")
        self.base_link = roots[0]
        self.ee_link = r.ee_link
        # topological order: parents before children
        order: list[_Joint] = []
        frontier = [self.base_link]
        while frontier:
            parent = frontier.pop(0)
            for jt in joints.values():
                if jt.parent == parent:
                    order.append(jt)
                    frontier.append(jt.child)
        self._order = order
        self._arm_index = {n: i for i, n in enumerate(r.arm_joints)}
        self._fingers = tuple(workcell.gripper.finger_joints)
        self._base = r.base.matrix()
        self.links = [self.base_link] + [jt.child for jt in order]
        self.parent_of = {jt.child: jt.parent for jt in order}
        self.meshes = self._collision_meshes(root)
        self.lower = np.array(r.joint_lower)
        self.upper = np.array(r.joint_upper)

    def _collision_meshes(self, root: ET.Element) -> dict[str, LinkMesh]:
        out = {}
        for lk in root.findall("link"):
            col = lk.find("collision")
            if col is None:
                continue
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            fname = mesh.get("filename")
            if fname.startswith("package://"):
                fname = fname[len("package://"):]
            path = (self.urdf.parent / fname) if not os.path.isabs(fname) else Path(fname)
            scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
            V = _read_obj_vertices(path) * scale
            T = _origin(col.find("origin"))
            out[lk.get("name")] = LinkMesh(lk.get("name"), V @ T[:3, :3].T + T[:3, 3])
        return out

    @property
    def dof(self) -> int:
        return len(self._arm_index)

    def limit_margin(self, q: np.ndarray) -> np.ndarray:
        """Per joint, how far ``q`` is from its nearer joint limit (rad; negative outside)."""
        q = np.asarray(q, float)
        return np.minimum(q - self.lower, self.upper - q)

    def link_poses(self, q: np.ndarray, finger_width: float = 0.0) -> dict[str, np.ndarray]:
        """World pose (4, 4) of every link for arm joints ``q`` and gripper opening (m)."""
        q = np.asarray(q, float)
        T = {self.base_link: self._base}
        for jt in self._order:
            M = T[jt.parent] @ jt.origin
            if jt.kind != "fixed":
                if jt.name in self._arm_index:
                    v = q[self._arm_index[jt.name]]
                elif jt.name in self._fingers:
                    v = finger_width / 2.0
                else:
                    v = 0.0
                M = M @ _joint_motion(jt, v)
            T[jt.child] = M
        return T

    def link_poses_batch(self, Q: np.ndarray, finger_width: float = 0.0) -> dict[str, np.ndarray]:
        """:meth:`link_poses` for many configurations at once: (N, dof) -> link -> (N, 4, 4)."""
        Q = np.atleast_2d(np.asarray(Q, float))
        n = len(Q)
        T = {self.base_link: np.broadcast_to(self._base, (n, 4, 4))}
        for jt in self._order:
            M = T[jt.parent] @ jt.origin
            if jt.kind != "fixed":
                if jt.name in self._arm_index:
                    v = Q[:, self._arm_index[jt.name]]
                else:
                    v = np.full(n, finger_width / 2.0 if jt.name in self._fingers else 0.0)
                M = M @ _joint_motion_batch(jt, v)
            T[jt.child] = M
        return T

    def tcp_matrix(self, q: np.ndarray) -> np.ndarray:
        return self.link_poses(q)[self.ee_link]

    def tcp(self, q: np.ndarray) -> Pose:
        return Pose.from_matrix(self.tcp_matrix(q))

    def link_pose(self, q: np.ndarray, link: str, finger_width: float = 0.0) -> np.ndarray:
        return self.link_poses(q, finger_width)[link]


def _joint_motion_batch(jt: _Joint, v: np.ndarray) -> np.ndarray:
    M = np.tile(np.eye(4), (len(v), 1, 1))
    if jt.kind == "prismatic":
        M[:, :3, 3] = v[:, None] * jt.axis
        return M
    a = jt.axis / np.linalg.norm(jt.axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    M[:, :3, :3] = (np.eye(3) + np.sin(v)[:, None, None] * K
                    + (1 - np.cos(v))[:, None, None] * (K @ K))
    return M


def _joint_motion(jt: _Joint, v: float) -> np.ndarray:
    M = np.eye(4)
    if jt.kind == "prismatic":
        M[:3, 3] = jt.axis * v
        return M
    a = jt.axis
    if a[0] == 0 and a[1] == 0:  # rotation about z, the common case
        c, s = np.cos(v * a[2]), np.sin(v * a[2])
        M[0, 0], M[0, 1], M[1, 0], M[1, 1] = c, -s, s, c
        return M
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    M[:3, :3] = np.eye(3) + np.sin(v) * K + (1 - np.cos(v)) * (K @ K)
    return M


__all__ = ["RobotModel", "LinkMesh", "KinematicsError", "resolve_urdf"]
