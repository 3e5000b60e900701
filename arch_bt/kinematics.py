"""Numpy forward kinematics of a serial arm read from its URDF, for the collision world
(:class:`RobotModel`) and the backend's servo IK (:class:`ArmChain`).

Why not PyBullet: the planner checks thousands of configurations per query and must not touch
the simulated state; a pure-numpy chain is as fast (tens of microseconds) and side-effect free.
The chain and the collision meshes come from the same URDF the backend loads, so the two agree
(``tests/test_kinematics.py`` compares the TCP with the backend's to 1e-6 m).

Only what the Panda URDF uses is supported: revolute / prismatic / fixed joints, one mesh per
link's ``<collision>``. The two finger joints are driven together by the gripper width.
"""

from __future__ import annotations

import math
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


def _read_joints(urdf: Path, root: ET.Element, workcell: WorkcellConfig
                 ) -> tuple[dict[str, _Joint], dict[str, _Joint], str]:
    """The URDF's joints by name and by child link, and its root link."""
    joints: dict[str, _Joint] = {}
    by_child: dict[str, _Joint] = {}
    for j in root.findall("joint"):
        axis_el = j.find("axis")
        axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
        jt = _Joint(j.get("name"), j.get("type"), j.find("parent").get("link"),
                    j.find("child").get("link"), _origin(j.find("origin")), axis)
        if jt.kind not in ("revolute", "prismatic", "fixed", "continuous"):
            raise KinematicsError(f"{urdf}: joint {jt.name!r} of type {jt.kind!r} unsupported")
        joints[jt.name] = jt
        by_child[jt.child] = jt
    for name in (*workcell.robot.arm_joints, *workcell.gripper.finger_joints):
        if name not in joints:
            raise KinematicsError(f"{urdf}: joint {name!r} not found")
    links = [lk.get("name") for lk in root.findall("link")]
    roots = [lk for lk in links if lk not in by_child]
    if len(roots) != 1:
        raise KinematicsError(f"{urdf}: expected one root link, found {roots}")
    return joints, by_child, roots[0]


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
        joints, by_child, base_link = _read_joints(self.urdf, root, workcell)
        self.base_link = base_link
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


class ArmChain:
    """The joints from the robot base to the TCP only, with the fixed transforms between the
    arm joints folded together: forward kinematics, the geometric Jacobian and a Newton IK for
    small moves, in numpy (the backend's IK for the servo loops; tens of microseconds a step
    where PyBullet's damped IK costs about a millisecond, measured)."""

    def __init__(self, workcell: WorkcellConfig):
        r = workcell.robot
        urdf = resolve_urdf(workcell)
        joints, by_child, base_link = _read_joints(urdf, ET.parse(urdf).getroot(), workcell)
        path: list[_Joint] = []
        link = r.ee_link
        while link != base_link:
            if link not in by_child:
                raise KinematicsError(f"{urdf}: link {link!r} is not below the root {base_link!r}")
            path.append(by_child[link])
            link = by_child[link].parent
        path.reverse()
        index = {n: i for i, n in enumerate(r.arm_joints)}
        # T = C[0] M(q_a0) C[1] M(q_a1) ... C[n]: C the folded fixed transforms
        fixed, arm, axes = [r.base.matrix()], [], []
        for jt in path:
            fixed[-1] = fixed[-1] @ jt.origin
            if jt.kind == "fixed":
                continue
            if jt.name not in index or jt.kind not in ("revolute", "continuous"):
                raise KinematicsError(f"{urdf}: joint {jt.name!r} between the base and "
                                      f"{r.ee_link!r} is not one of the arm's revolute joints")
            arm.append(index[jt.name])
            axes.append(jt.axis / np.linalg.norm(jt.axis))
            fixed.append(np.eye(4))
        if sorted(arm) != list(range(len(index))):
            raise KinematicsError(f"{urdf}: the chain to {r.ee_link!r} does not hold every arm "
                                  f"joint once: {[r.arm_joints[i] for i in arm]}")
        self._fixed, self._arm, self._axes = fixed, arm, axes
        self._z = [bool(a[0] == 0.0 and a[1] == 0.0) for a in axes]
        self._rows = [F[:3].tolist() for F in fixed]  # 3 x 4 affine rows
        self._axes_l = [a.tolist() for a in axes]
        self.lower, self.upper = np.array(r.joint_lower), np.array(r.joint_upper)

    def frames(self, q: np.ndarray, joints: bool = True
               ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The TCP's world pose (4, 4), and (with ``joints``) each arm joint's world axis and
        point (n, 3), in the chain's order. Plain Python floats: on 4x4 matrices numpy's
        per-call cost is most of the work (measured: 60 against 170 microseconds, Panda)."""
        ql = np.asarray(q, float).tolist()
        T = self._rows[0]
        axes, points = [], []
        for k, (i, a) in enumerate(zip(self._arm, self._axes_l)):
            if joints:
                axes.append([r[0] * a[0] + r[1] * a[1] + r[2] * a[2] for r in T])
                points.append([r[3] for r in T])
            C = self._rows[k + 1]
            if self._z[k]:  # Rz(v) @ C by rows: the Panda's every joint
                c, s = math.cos(ql[i] * a[2]), math.sin(ql[i] * a[2])
                M = ([c * x - s * y for x, y in zip(C[0], C[1])],
                     [s * x + c * y for x, y in zip(C[0], C[1])], C[2])
            else:
                M = (_rotation(np.array(a), ql[i]) @ np.vstack([C, [0.0, 0.0, 0.0, 1.0]]))[:3].tolist()
            T = [[r[0] * M[0][j] + r[1] * M[1][j] + r[2] * M[2][j] for j in range(3)]
                 + [r[0] * M[0][3] + r[1] * M[1][3] + r[2] * M[2][3] + r[3]] for r in T]
        out = np.eye(4)
        out[:3] = T
        if not joints:
            return out, None, None
        return out, np.array(axes), np.array(points)

    def tcp_matrix(self, q: np.ndarray) -> np.ndarray:
        return self.frames(q, joints=False)[0]

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The TCP pose (4, 4) and the geometric Jacobian (6, dof) at ``q``: rows linear then
        angular velocity of the TCP in world axes, columns the arm joints in their order."""
        T, z, o = self.frames(q)
        e = T[:3, 3].tolist()
        J = np.zeros((6, len(self._arm)))
        for k, (i, a, b) in enumerate(zip(self._arm, z.tolist(), o.tolist())):
            d0, d1, d2 = e[0] - b[0], e[1] - b[1], e[2] - b[2]
            J[:, i] = (a[1] * d2 - a[2] * d1, a[2] * d0 - a[0] * d2, a[0] * d1 - a[1] * d0,
                       a[0], a[1], a[2])
        return T, J

    def newton_ik(self, target: Pose, seed: np.ndarray, tol_pos: float = 1e-8,
                  tol_rot: float = 1e-7, iterations: int = 6, damping: float = 1e-6,
                  reach: tuple[float, float] | None = None) -> tuple[np.ndarray, float, float]:
        """Damped Newton steps from ``seed`` towards ``target``: the last joints and their
        position and orientation errors (m, rad), whether or not they met the tolerances (the
        joint limits are the caller's test). The Jacobian of the seed is kept while each step
        cuts the error tenfold (a chord method: from a seed a few millimetres off, two steps
        reach 1e-7 m) and taken again where it does not. Meant for such seeds: with ``reach``
        (m, rad), a seed farther off than that is returned as it is, with its errors."""
        q = np.array(seed, dtype=float)
        Rt, pt = target.rotation, target.p

        def error(T: np.ndarray) -> tuple[np.ndarray, float, float]:
            e = np.concatenate([pt - T[:3, 3], _rotvec(Rt @ T[:3, :3].T)])
            return e, float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))

        T, J = self.jacobian(q)
        e, dp, dr = error(T)
        if reach is not None and (dp > reach[0] or dr > reach[1]):
            return q, dp, dr
        lam2 = damping * damping
        step = J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(6))
        for _ in range(iterations):
            if dp < tol_pos and dr < tol_rot:
                break
            q = q + step @ e
            before = dp + dr
            T = self.tcp_matrix(q)
            e, dp, dr = error(T)
            if dp + dr > 0.1 * before:  # the chord is poor here: the Jacobian of this q
                T, J = self.jacobian(q)
                step = J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(6))
        return q, dp, dr


def _rotation(axis: np.ndarray, v: float) -> np.ndarray:
    """(4, 4) rotation by ``v`` about the unit ``axis``."""
    M = np.eye(4)
    if axis[0] == 0.0 and axis[1] == 0.0:  # about z, the common case
        c, s = np.cos(v * axis[2]), np.sin(v * axis[2])
        M[0, 0], M[0, 1], M[1, 0], M[1, 1] = c, -s, s, c
        return M
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    M[:3, :3] = np.eye(3) + np.sin(v) * K + (1 - np.cos(v)) * (K @ K)
    return M


def _rotvec(R: np.ndarray) -> np.ndarray:
    """The rotation vector of ``R`` (angle below pi)."""
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    th = float(np.arccos(c))
    if th < 1e-6:
        return 0.5 * v
    return th / (2.0 * np.sin(th)) * v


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
    if jt.kind == "prismatic":
        M = np.eye(4)
        M[:3, 3] = jt.axis * v
        return M
    return _rotation(jt.axis / np.linalg.norm(jt.axis), v)


__all__ = ["ArmChain", "RobotModel", "LinkMesh", "KinematicsError", "resolve_urdf"]
