"""PyBullet implementation of :class:`arch_bt.backend.Backend`.

One physics client per instance (``p.DIRECT`` unless a GUI is requested); every call passes
``physicsClientId``, so several backends can live in one process. Design choices, each measured
(see ``../shared/STACK.md`` notes reproduced in the tests):

* 125 Hz control with 8 substeps (1 kHz physics) and 50 solver iterations keeps 1.5 mm-clearance
  insertion stable; only in free motion (the grasp the only contact, nothing near the hand) a
  control step runs ``free_substeps`` coarser substeps (``arch_bt/backends/stepping.py``).
* Every part and receptacle gets a collision margin of 1e-4 m: the default margin blocks pegs that
  are inside the clearance.
* The URDF's finger ``<mimic>`` is ignored by PyBullet, so the fingers are coupled with a gear
  constraint; they are position-controlled with the requested force as the motor limit.
* Grasps are friction only: there is no constraint between hand and part, ever.
* PyBullet reports a base pose in its inertial (COM) frame; the backend converts to the part frame
  in both directions so callers only ever see part-frame poses.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data

from arch_bt.backend import CameraImage, Contact
from arch_bt.backends.contacts import StaleContactGuard
from arch_bt.backends.resting import RestingParts
from arch_bt.backends.stepping import AdaptiveSubsteps
from arch_bt.errors import BackendError
from arch_bt.geometry import Pose
from arch_bt.kinematics import ArmChain, KinematicsError
from arch_bt.workcell import WorkcellConfig

log = logging.getLogger(__name__)

_PYBULLET_DATA = "pybullet_data:"
#: Rolling resistance (m) of parts: plastic on wood is about 1e-4 m. Without it a round peg
#: lying on the table rocks on its facets for seconds after being dropped.
ROLLING_FRICTION = 1e-4
#: Bodies slower than this (m/s, rad/s) for Bullet's deactivation time (2 s) go to sleep; a
#: contact with an active body (the hand, another part) wakes them. (The speed-up for resting
#: parts is :mod:`arch_bt.backends.resting`: sleeping alone saves nothing here.)
SLEEP_THRESHOLD = 0.005


@dataclass(frozen=True)
class _Body:
    uid: int
    inertial: Pose  # link frame -> inertial frame (identity for bodies without one)
    fixed: bool


@dataclass(frozen=True)
class BodyDynamics:
    mass: float  # kg; 0 for a fixed body
    inertia: tuple[float, float, float]  # kg m^2, principal, in the inertial frame
    friction: float  # lateral (Coulomb) coefficient


@dataclass
class StepCpu:
    """Where :meth:`PyBulletBackend.step` spends its time, in CPU seconds of this process
    (``time.process_time``: on a machine whose cores are shared it still says what the step
    costs; on an idle one it is the wall time of a worker)."""

    physics_fine_s: float = 0.0  # stepSimulation (and the wrench read) at the validated step
    physics_coarse_s: float = 0.0  # the same at the free-motion step
    step_overhead_s: float = 0.0  # resting parts, the choice of step, commands, stale contacts

    @property
    def physics_s(self) -> float:
        return self.physics_fine_s + self.physics_coarse_s


def _resolve_urdf(spec: str, base_dir: Path | None) -> str:
    if spec.startswith(_PYBULLET_DATA):
        return os.path.join(pybullet_data.getDataPath(), spec[len(_PYBULLET_DATA):])
    path = Path(spec)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.exists():
        raise BackendError(f"robot URDF not found: {spec!r} (resolved to {path})")
    return str(path)


#: m: fingers commanded this much wider than they are count as opening (stale contacts checked)
OPENING_SLACK = 0.001

#: (m, rad) a target this close to the seed's TCP is solved on the numpy chain (a servo step
#: moves the TCP about a millimetre; planning's IK queries start far away)
NEWTON_REACH = (0.01, 0.1)
#: (m, rad) the numpy IK's precision: what PyBullet's damped IK reaches with 100 iterations
NEWTON_TOL = (1e-7, 1e-6)
#: Newton steps at most (two from a servo step's seed, measured)
NEWTON_STEPS = 4

#: PyBullet's default motor position gain (POSITION_CONTROL), at the fine physics step
POSITION_GAIN = 0.1


class PyBulletBackend:
    """A workcell in PyBullet: robot, table, fixed receptacles and free parts."""

    def __init__(self, workcell: WorkcellConfig, gui: bool = False):
        self.workcell = workcell
        self._cid = p.connect(p.GUI if gui else p.DIRECT)
        if self._cid < 0:
            raise BackendError("could not connect to PyBullet")
        self._tmp = Path(tempfile.mkdtemp(prefix="arch_bt_pb_"))
        self._bodies: dict[str, _Body] = {}
        self._names_by_uid: dict[int, str] = {}
        self._steps = 0
        self._cpu = StepCpu()
        self._forces: list[list] = []  # [uid, force, remaining substeps]
        ph = workcell.physics
        p.setGravity(0, 0, ph.gravity, physicsClientId=self._cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=ph.physics_dt, numSolverIterations=ph.solver_iterations,
            numSubSteps=0, physicsClientId=self._cid,
        )
        self._build_table()
        self._build_robot()
        self._resting = RestingParts(self._cid, self.robot_uid) if ph.freeze_resting_parts else None
        self._stepping = (AdaptiveSubsteps(self._cid, self.robot_uid, self._fingers,
                                           self._hand_links, ph.substeps, ph.free_substeps)
                          if 0 < ph.free_substeps < ph.substeps else None)
        self._substeps_now = ph.substeps
        self._contacts = StaleContactGuard(self._cid, self.robot_uid, self._fingers)
        self._wrench_filtered = np.zeros(6)
        self._wrench_bias = np.zeros(6)
        self.reset_robot()

    # ------------------------------------------------------------------ construction
    @property
    def client_id(self) -> int:
        return self._cid

    def _build_table(self) -> None:
        t = self.workcell.table
        half = np.array(t.size) / 2
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=self._cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(),
                                  rgbaColor=[0.55, 0.45, 0.35, 1], physicsClientId=self._cid)
        uid = p.createMultiBody(0, col, vis, basePosition=[t.center_xy[0], t.center_xy[1], -half[2]],
                                physicsClientId=self._cid)
        p.changeDynamics(uid, -1, lateralFriction=t.friction, physicsClientId=self._cid)
        self._register("table", uid, Pose(), fixed=True)

    def _build_robot(self) -> None:
        r = self.workcell.robot
        base_dir = Path(self.workcell.file).parent
        urdf = _resolve_urdf(r.urdf, base_dir)
        uid = p.loadURDF(urdf, basePosition=list(r.base.position), baseOrientation=list(r.base.orientation),
                         useFixedBase=True, flags=p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT,
                         physicsClientId=self._cid)
        self.robot_uid = uid
        self._register("robot", uid, Pose(), fixed=True)
        try:  # the same URDF and base as here, in numpy: the servo loops' IK (solve_ik)
            self._chain = ArmChain(self.workcell)
        except KinematicsError as e:
            raise BackendError(f"{self.workcell.file}: {e}") from None
        by_name: dict[str, int] = {}
        link_by_name: dict[str, int] = {}
        for j in range(p.getNumJoints(uid, physicsClientId=self._cid)):
            info = p.getJointInfo(uid, j, physicsClientId=self._cid)
            by_name[info[1].decode()] = j
            link_by_name[info[12].decode()] = j

        def joint(name: str) -> int:
            if name not in by_name:
                raise BackendError(f"{self.workcell.file}: joint {name!r} not in {urdf}; "
                                   f"joints: {', '.join(by_name)}")
            return by_name[name]

        self._arm = [joint(n) for n in r.arm_joints]
        self._fingers = [joint(n) for n in self.workcell.gripper.finger_joints]
        # the hand: the fingers' parent link(s)
        self._hand_links = sorted({p.getJointInfo(uid, f, physicsClientId=self._cid)[16]
                                   for f in self._fingers} - {-1})
        self._ft_joint = joint(self.workcell.ft_sensor.joint)
        if r.ee_link not in link_by_name:
            raise BackendError(f"{self.workcell.file}: ee_link {r.ee_link!r} not in {urdf}")
        self._ee = link_by_name[r.ee_link]
        self._movable = [j for j in range(p.getNumJoints(uid, physicsClientId=self._cid))
                         if p.getJointInfo(uid, j, physicsClientId=self._cid)[2] != p.JOINT_FIXED]
        self._arm_in_movable = [self._movable.index(j) for j in self._arm]
        p.enableJointForceTorqueSensor(uid, self._ft_joint, True, physicsClientId=self._cid)
        c = p.createConstraint(uid, self._fingers[0], uid, self._fingers[1], p.JOINT_GEAR,
                               [1, 0, 0], [0, 0, 0], [0, 0, 0], physicsClientId=self._cid)
        p.changeConstraint(c, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=self._cid)
        for f in self._fingers:
            p.changeDynamics(uid, f, lateralFriction=self.workcell.gripper.finger_friction,
                             spinningFriction=0.01, physicsClientId=self._cid)
        # Joint damping in the URDF is tiny; velocity-level damping keeps position control calm.
        for j in self._arm:
            p.changeDynamics(uid, j, linearDamping=0, angularDamping=0, physicsClientId=self._cid)
        self._q_cmd = np.array(r.home, dtype=float)
        self._finger_cmd = (self.workcell.gripper.max_width / 2, self.workcell.gripper.grasp_force)

    def _register(self, name: str, uid: int, inertial: Pose, fixed: bool) -> None:
        if name in self._bodies:
            raise BackendError(f"a body named {name!r} already exists")
        self._bodies[name] = _Body(uid, inertial, fixed)
        self._names_by_uid[uid] = name

    def add_part(self, name: str, geometry, pose: Pose, fixed: bool = False,
                 density: float = 1200.0, friction: float = 0.8,
                 color: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)) -> int:
        """Create a body from a :class:`arch_bt.cad.part.PartGeometry` at ``pose`` (part frame)."""
        cid = self._cid
        if geometry.static_trimesh:
            if not fixed:
                raise BackendError(f"part {name!r}: a concave trimesh collides only as a fixed body")
            V, F = self._visual_arrays(geometry)
            col = p.createCollisionShape(p.GEOM_MESH, vertices=V.tolist(), indices=F.ravel().tolist(),
                                         flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
        else:
            obj = self._tmp / f"{name}_collision.obj"
            self._write_convex_pieces(obj, geometry.collision)
            col = p.createCollisionShape(p.GEOM_MESH, fileName=str(obj), physicsClientId=cid)
        V, F = self._visual_arrays(geometry)
        vis = p.createVisualShape(p.GEOM_MESH, vertices=V.tolist(), indices=F.ravel().tolist(),
                                  rgbaColor=list(color), physicsClientId=cid)
        if fixed:
            mass, inertial, diag = 0.0, Pose(), None
        else:
            mass, com, diag, axes = geometry.mass_properties(density)
            inertial = Pose(tuple(np.asarray(com, float).tolist()), tuple(np.asarray(axes, float).tolist()))
        uid = p.createMultiBody(
            mass, col, vis, basePosition=list(pose.position), baseOrientation=list(pose.orientation),
            baseInertialFramePosition=list(inertial.position),
            baseInertialFrameOrientation=list(inertial.orientation), physicsClientId=cid,
        )
        kw = dict(lateralFriction=friction, spinningFriction=0.001, rollingFriction=ROLLING_FRICTION,
                  collisionMargin=self.workcell.physics.collision_margin)
        if diag is not None:
            kw["localInertiaDiagonal"] = list(np.asarray(diag, float))
            # Bullet's sleeping is kept on, but it does not skip a resting multibody part's
            # narrow phase (measured); the saving comes from arch_bt/backends/resting.py.
            kw["activationState"] = p.ACTIVATION_STATE_ENABLE_SLEEPING
            kw["sleepThreshold"] = SLEEP_THRESHOLD
        p.changeDynamics(uid, -1, physicsClientId=cid, **kw)
        self._register(name, uid, inertial, fixed)
        if not fixed and self._resting is not None:
            self._resting.add(uid)
        self.reset_body_pose(name, pose)  # get/reset work on the inertial frame: be exact
        return uid

    @staticmethod
    def _visual_arrays(geometry) -> tuple[np.ndarray, np.ndarray]:
        mesh = geometry.visual_mesh()
        return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)

    @staticmethod
    def _write_convex_pieces(path: Path, pieces) -> None:
        """One OBJ object per convex piece: PyBullet makes a compound of their convex hulls."""
        lines, offset = [], 1
        for k, piece in enumerate(pieces):
            piece = np.asarray(piece, float)
            lines.append(f"o piece{k}")
            lines.extend(f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in piece)
            # The hull is computed from the vertices; faces only need to reference all of them.
            n = len(piece)
            lines.extend(f"f {offset} {offset + i} {offset + i + 1}" for i in range(1, n - 1))
            offset += n
        path.write_text("\n".join(lines) + "\n")

    # ------------------------------------------------------------------ stepping
    @property
    def control_dt(self) -> float:
        return self.workcell.physics.control_dt

    @property
    def sim_time(self) -> float:
        return self._steps * self.control_dt

    @property
    def step_count(self) -> int:
        return self._steps

    def step(self, n: int = 1) -> None:
        rest, cpu, clock = self._resting, self._cpu, time.process_time
        for _ in range(n):
            t0 = clock()
            if rest is not None:
                rest.before_step()
            sub = self._choose_substeps()
            self._apply_commands()
            acc = np.zeros(6)
            t1 = clock()
            for _ in range(sub):
                self._apply_external_forces()
                p.stepSimulation(physicsClientId=self._cid)
                acc += self._raw_wrench()
            t2 = clock()
            a = self.workcell.ft_sensor.filter_alpha
            self._wrench_filtered = (1 - a) * self._wrench_filtered + a * (acc / sub)
            self._steps += 1
            if self._finger_cmd[0] * 2.0 > self.gripper_width() + OPENING_SLACK:
                self._contacts.check()  # opening: no stale finger contact may hold them
            if rest is not None:
                rest.after_step()
            if sub == self.workcell.physics.substeps:
                cpu.physics_fine_s += t2 - t1
            else:
                cpu.physics_coarse_s += t2 - t1
            cpu.step_overhead_s += (t1 - t0) + (clock() - t2)

    def _choose_substeps(self) -> int:
        """The fine substeps, or the coarse ones in free motion (arch_bt/backends/stepping.py;
        never while an external force acts)."""
        ph = self.workcell.physics
        sub = ph.substeps
        if self._stepping is not None:
            sub = self._stepping.choose(force_fine=bool(self._forces))
        if sub != self._substeps_now:
            p.setPhysicsEngineParameter(fixedTimeStep=self.control_dt / sub,
                                        physicsClientId=self._cid)
            self._substeps_now = sub
        return sub

    @property
    def stale_contacts_dropped(self) -> int:
        """Finger contact manifolds discarded as stale so far (arch_bt/backends/contacts.py)."""
        return self._contacts.cleared

    @property
    def stepping_stats(self) -> dict[str, int]:
        """Control steps run at the coarse and at the fine physics step so far."""
        if self._stepping is None:
            return {"coarse": 0, "fine": self._steps}
        return {"coarse": self._stepping.stats.coarse, "fine": self._stepping.stats.fine}

    @property
    def step_cpu(self) -> StepCpu:
        """CPU seconds spent in :meth:`step` so far, by kind (a copy; measured, so not part
        of what a trial decided)."""
        return dataclasses.replace(self._cpu)

    def _wake(self, uid: int) -> None:
        if self._resting is not None:
            self._resting.wake(uid)

    def is_resting(self, name: str) -> bool:
        """True while ``name`` is frozen at rest (see :mod:`arch_bt.backends.resting`)."""
        return self._resting is not None and self._resting.is_frozen(self._body(name).uid)

    def apply_force(self, name: str, force: np.ndarray, duration_s: float) -> None:
        """Push a body: ``force`` (N, world frame) at its centre of mass for ``duration_s``.
        Disturbances and fault injection use it; the force acts through the physics."""
        force = np.asarray(force, dtype=float)
        if force.shape != (3,):
            raise BackendError(f"force must have shape (3,), got {force.shape}")
        n = max(1, int(round(duration_s / self.workcell.physics.physics_dt)))
        self._wake(self._body(name).uid)
        self._forces.append([self._body(name).uid, force.tolist(), n])

    def _apply_external_forces(self) -> None:
        if not self._forces:
            return
        for item in self._forces:
            uid, force, _ = item
            p.changeDynamics(uid, -1, activationState=p.ACTIVATION_STATE_WAKE_UP,
                             physicsClientId=self._cid)
            com = p.getBasePositionAndOrientation(uid, physicsClientId=self._cid)[0]
            p.applyExternalForce(uid, -1, force, com, p.WORLD_FRAME, physicsClientId=self._cid)
            item[2] -= 1
        self._forces = [f for f in self._forces if f[2] > 0]

    def _position_gain(self) -> float:
        """The motors' position gain at the current physics step: PyBullet's default at the
        fine step; at the coarse step the gain that corrects the same share of a position
        error per control step, 1 - (1 - kp)^(fine / coarse) (measured: the held-part tracking
        error of a straight-line move then matches the fine step's to 0.05 mm; with the fine
        step's gain it was 1.5x larger)."""
        ph = self.workcell.physics
        if self._substeps_now == ph.substeps:
            return POSITION_GAIN
        return 1.0 - (1.0 - POSITION_GAIN) ** (ph.substeps / self._substeps_now)

    def _apply_commands(self) -> None:
        r = self.workcell.robot
        kp = self._position_gain()
        p.setJointMotorControlArray(
            self.robot_uid, self._arm, p.POSITION_CONTROL, targetPositions=self._q_cmd.tolist(),
            forces=list(r.torque_limits), positionGains=[kp] * len(self._arm),
            physicsClientId=self._cid,
        )
        half, force = self._finger_cmd
        p.setJointMotorControlArray(
            self.robot_uid, self._fingers, p.POSITION_CONTROL, targetPositions=[half, half],
            forces=[force, force], positionGains=[kp, kp], physicsClientId=self._cid,
        )

    # ------------------------------------------------------------------ arm
    def reset_robot(self, q: np.ndarray | None = None, gripper_width: float | None = None) -> None:
        """Set joints instantaneously (episode set-up only, never during an evaluation)."""
        q = np.array(self.workcell.robot.home if q is None else q, dtype=float)
        for j, v in zip(self._arm, q):
            p.resetJointState(self.robot_uid, j, v, 0.0, physicsClientId=self._cid)
        w = self.workcell.gripper.max_width if gripper_width is None else gripper_width
        for f in self._fingers:
            p.resetJointState(self.robot_uid, f, w / 2, 0.0, physicsClientId=self._cid)
        self._q_cmd = q.copy()
        self._finger_cmd = (w / 2, self.workcell.gripper.grasp_force)
        self._wrench_filtered = np.zeros(6)

    def joint_positions(self) -> np.ndarray:
        states = p.getJointStates(self.robot_uid, self._arm, physicsClientId=self._cid)
        return np.array([s[0] for s in states])

    def joint_velocities(self) -> np.ndarray:
        states = p.getJointStates(self.robot_uid, self._arm, physicsClientId=self._cid)
        return np.array([s[1] for s in states])

    def command_joint_positions(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self._arm),):
            raise BackendError(f"joint command must have shape ({len(self._arm)},), got {q.shape}")
        r = self.workcell.robot
        self._q_cmd = np.clip(q, r.joint_lower, r.joint_upper)

    @property
    def commanded_joint_positions(self) -> np.ndarray:
        return self._q_cmd.copy()

    def ee_pose(self) -> Pose:
        s = p.getLinkState(self.robot_uid, self._ee, computeForwardKinematics=True,
                           physicsClientId=self._cid)
        return Pose(tuple(s[4]), tuple(s[5]))

    def ee_velocity(self) -> np.ndarray:
        s = p.getLinkState(self.robot_uid, self._ee, computeLinkVelocity=True,
                           computeForwardKinematics=True, physicsClientId=self._cid)
        return np.array([*s[6], *s[7]])

    def _raw_wrench(self) -> np.ndarray:
        """Load on the hand (environment + payload + the hand's own weight), world axes.

        PyBullet reports the reaction of the flange on the hand in the joint frame; the load is
        its negative. A hanging hand reads about -m_hand*g in z; pushing down on a surface
        raises Fz. Tare it in free space with :meth:`tare_wrench`."""
        fx = np.array(p.getJointState(self.robot_uid, self._ft_joint, physicsClientId=self._cid)[2])
        s = p.getLinkState(self.robot_uid, self._ft_joint, computeForwardKinematics=True,
                           physicsClientId=self._cid)
        R = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        return -np.concatenate([R @ fx[:3], R @ fx[3:]])

    def wrench(self) -> np.ndarray:
        return self._wrench_filtered - self._wrench_bias

    def tare_wrench(self) -> None:
        """Zero the sensor at the current reading (as one tares a real F/T sensor)."""
        self._wrench_bias = self._wrench_filtered.copy()

    def _set_arm(self, q: np.ndarray) -> None:
        for j, v in zip(self._arm, q):
            p.resetJointState(self.robot_uid, j, v, 0.0, physicsClientId=self._cid)

    def forward_kinematics(self, q: np.ndarray) -> Pose:
        saved = [(s[0], s[1]) for s in p.getJointStates(self.robot_uid, self._arm, physicsClientId=self._cid)]
        try:
            self._set_arm(np.asarray(q, float))
            return self.ee_pose()
        finally:
            for j, (v, w) in zip(self._arm, saved):
                p.resetJointState(self.robot_uid, j, v, w, physicsClientId=self._cid)

    def solve_ik(self, pose: Pose, seed: np.ndarray | None = None, tol_pos: float = 1e-4,
                 tol_rot: float = 1e-3, iterations: int = 6, restarts: int = 0,
                 rng: np.random.Generator | None = None) -> np.ndarray | None:
        """Plain damped IK repeated from ``seed`` (it converges to ~1e-6 m where the null-space
        variant stalls at ~1 mm), then checked against tolerances and joint limits. With
        ``restarts`` > 0, failures are retried from seeds drawn uniformly within the limits."""
        q = self._solve_ik_from(pose, seed, tol_pos, tol_rot, iterations)
        if q is not None or restarts <= 0:
            return q
        r = self.workcell.robot
        rng = rng if rng is not None else np.random.default_rng(0)
        for _ in range(restarts):
            q = self._solve_ik_from(pose, rng.uniform(r.joint_lower, r.joint_upper), tol_pos,
                                    tol_rot, iterations)
            if q is not None:
                return q
        return None

    def _solve_ik_from(self, pose: Pose, seed: np.ndarray | None, tol_pos: float, tol_rot: float,
                       iterations: int) -> np.ndarray | None:
        q = self._newton_ik(pose, seed, tol_pos, tol_rot)
        if q is not None:
            return q
        return self._pybullet_ik(pose, seed, tol_pos, tol_rot, iterations)

    def _newton_ik(self, pose: Pose, seed: np.ndarray | None, tol_pos: float,
                   tol_rot: float) -> np.ndarray | None:
        """A target within :data:`NEWTON_REACH` of the seed's TCP (every servo step): damped
        Newton steps on the numpy chain, to the precision PyBullet's IK reaches (1e-7 m), the
        simulated state untouched; None where that does not give an answer within the
        tolerances and the joint limits (PyBullet's IK is tried then)."""
        q0 = np.asarray(self.joint_positions() if seed is None else seed, float)
        q, dp, dr = self._chain.newton_ik(pose, q0, tol_pos=NEWTON_TOL[0], tol_rot=NEWTON_TOL[1],
                                          iterations=NEWTON_STEPS, reach=NEWTON_REACH)
        lo, hi = self._chain.lower, self._chain.upper
        if dp < tol_pos and dr < tol_rot and np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6):
            return np.clip(q, lo, hi)
        return None

    def _pybullet_ik(self, pose: Pose, seed: np.ndarray | None, tol_pos: float, tol_rot: float,
                     iterations: int) -> np.ndarray | None:
        r = self.workcell.robot
        saved = [(s[0], s[1]) for s in p.getJointStates(self.robot_uid, self._arm, physicsClientId=self._cid)]
        q = np.array(self.joint_positions() if seed is None else seed, dtype=float)
        lo, hi = np.array(r.joint_lower), np.array(r.joint_upper)
        result = None
        err_before = np.inf
        dt = dr = np.inf
        try:
            for _ in range(iterations):
                self._set_arm(q)
                sol = p.calculateInverseKinematics(
                    self.robot_uid, self._ee, list(pose.position), list(pose.orientation),
                    maxNumIterations=100, residualThreshold=1e-7, physicsClientId=self._cid,
                )
                q = np.array(sol)[self._arm_in_movable]
                self._set_arm(q)
                dt, dr = self.ee_pose().distance_to(pose)  # the arm is at q from here on
                if dt < tol_pos and dr < tol_rot:
                    break
                # over 100x the tolerance away and a repeat gains under 1 %: the target is out of
                # reach from this seed (at that pace it would not get there in the repeats left;
                # measured: repeats return the same pose, 312 mm off, to 5 digits), so the
                # caller's next seed is due. Near the tolerance slow progress goes on: callers
                # rely on many repeats there
                err = dt / tol_pos + dr / tol_rot
                if err > 100.0 and err > 0.99 * err_before:
                    break
                err_before = err
            if iterations < 1:
                self._set_arm(q)
                dt, dr = self.ee_pose().distance_to(pose)
            if dt < tol_pos and dr < tol_rot and np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6):
                result = np.clip(q, lo, hi)
        finally:
            for j, (v, w) in zip(self._arm, saved):
                p.resetJointState(self.robot_uid, j, v, w, physicsClientId=self._cid)
        return result

    # ------------------------------------------------------------------ gripper
    def gripper_command(self, width: float, force: float) -> None:
        g = self.workcell.gripper
        width = float(np.clip(width, 0.0, g.max_width))
        force = float(np.clip(force, 0.0, g.max_force))
        self._finger_cmd = (width / 2, force)

    def gripper_width(self) -> float:
        states = p.getJointStates(self.robot_uid, self._fingers, physicsClientId=self._cid)
        return float(states[0][0] + states[1][0])

    def spawn_in_hand(self, name: str, tcp_from_part: Pose, force: float | None = None,
                      close_s: float = 0.4) -> float:
        """Episode set-up: start with ``name`` held by friction at ``tcp_from_part``.

        Gravity is switched off while the fingers close on the part (so it does not fall during
        set-up), then restored; from then on the part is held by friction alone. Returns the
        finger width on the part. Never use this during an evaluation: it places a body."""
        g = self.workcell.gripper
        force = g.grasp_force if force is None else force
        p.setGravity(0, 0, 0, physicsClientId=self._cid)
        try:
            self.gripper_command(g.max_width, force)
            self.reset_body_pose(name, self.ee_pose() @ tcp_from_part)
            self.gripper_command(0.0, force)
            self.step(max(1, int(round(close_s / self.control_dt))))
        finally:
            p.setGravity(0, 0, self.workcell.physics.gravity, physicsClientId=self._cid)
        self.step(int(round(0.1 / self.control_dt)))
        return self.gripper_width()

    # ------------------------------------------------------------------ world
    def body_names(self) -> list[str]:
        return list(self._bodies)

    def _body(self, name: str) -> _Body:
        try:
            return self._bodies[name]
        except KeyError:
            raise BackendError(f"unknown body {name!r}; bodies: {', '.join(self._bodies)}") from None

    def body_uid(self, name: str) -> int:
        return self._body(name).uid

    def body_pose(self, name: str) -> Pose:
        b = self._body(name)
        pos, orn = p.getBasePositionAndOrientation(b.uid, physicsClientId=self._cid)
        return Pose(tuple(pos), tuple(orn)) @ b.inertial.inverse()

    def body_velocity(self, name: str) -> np.ndarray:
        lin, ang = p.getBaseVelocity(self._body(name).uid, physicsClientId=self._cid)
        return np.array([*lin, *ang])

    def body_dynamics(self, name: str) -> BodyDynamics:
        """A body's mass (kg; 0 for a fixed body), principal inertia (kg m^2) and lateral
        friction coefficient, as the physics uses them."""
        info = p.getDynamicsInfo(self._body(name).uid, -1, physicsClientId=self._cid)
        return BodyDynamics(float(info[0]), tuple(float(v) for v in info[2]), float(info[1]))

    def set_body_dynamics(self, name: str, *, friction: float | None = None,
                          mass_scale: float | None = None) -> None:
        """Scene set-up only (domain randomisation before an episode): set the lateral friction,
        and scale a movable body's mass and inertia together (its density: the mass alone would
        leave the inertia of the old mass)."""
        b = self._body(name)
        kw: dict = {}
        if friction is not None:
            if not friction >= 0.0:
                raise BackendError(f"body {name!r}: friction must be >= 0, got {friction}")
            kw["lateralFriction"] = float(friction)
        if mass_scale is not None:
            if b.fixed:
                raise BackendError(f"body {name!r} is fixed: it has no mass to scale")
            if not mass_scale > 0.0:
                raise BackendError(f"body {name!r}: mass_scale must be > 0, got {mass_scale}")
            d = self.body_dynamics(name)
            kw["mass"] = d.mass * mass_scale
            kw["localInertiaDiagonal"] = [v * mass_scale for v in d.inertia]
        if kw:
            self._wake(b.uid)
            p.changeDynamics(b.uid, -1, physicsClientId=self._cid, **kw)

    def reset_body_pose(self, name: str, pose: Pose) -> None:
        """Place a body instantaneously (scene set-up only, never during an evaluation)."""
        b = self._body(name)
        self._wake(b.uid)
        com = pose @ b.inertial
        p.resetBasePositionAndOrientation(b.uid, list(com.position), list(com.orientation),
                                          physicsClientId=self._cid)
        p.resetBaseVelocity(b.uid, [0, 0, 0], [0, 0, 0], physicsClientId=self._cid)

    def contacts(self, a: str, b: str | None = None) -> list[Contact]:
        ua = self._body(a).uid
        kw = {"bodyA": ua}
        if b is not None:
            kw["bodyB"] = self._body(b).uid
        out = []
        for c in p.getContactPoints(physicsClientId=self._cid, **kw):
            out.append(Contact(self._names_by_uid.get(c[1], str(c[1])), self._names_by_uid.get(c[2], str(c[2])),
                               c[3], c[4], np.array(c[5]), np.array(c[7]), c[8], c[9]))
        return out

    def closest_distance(self, a: str, b: str, max_distance: float = 0.05) -> float:
        pts = p.getClosestPoints(self._body(a).uid, self._body(b).uid, max_distance,
                                 physicsClientId=self._cid)
        return min((c[8] for c in pts), default=float("inf"))

    def finger_links(self) -> list[int]:
        return list(self._fingers)

    # ------------------------------------------------------------------ camera
    def render(self, camera=None, width: int | None = None, height: int | None = None) -> CameraImage:
        cam = camera or self.workcell.camera
        W, H = width or cam.width, height or cam.height
        view = p.computeViewMatrix(cam.eye, cam.target, cam.up, physicsClientId=self._cid)
        proj = p.computeProjectionMatrixFOV(cam.fov_y_deg, W / H, cam.near, cam.far,
                                            physicsClientId=self._cid)
        _, _, rgba, depth_buf, seg = p.getCameraImage(
            W, H, view, proj, renderer=p.ER_TINY_RENDERER,
            flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=self._cid,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(H, W, 4)
        depth_buf = np.asarray(depth_buf, dtype=np.float64).reshape(H, W)
        near, far = cam.near, cam.far
        z = far * near / (far - (far - near) * depth_buf)
        z[depth_buf >= 1.0 - 1e-7] = np.inf
        seg = np.asarray(seg, dtype=np.int64).reshape(H, W)
        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1).astype(np.int32)
        K = cam.intrinsics(W, H)
        return CameraImage(rgba[..., :3].copy(), z.astype(np.float32), body,
                           dict(self._names_by_uid), K, cam.world_from_camera())

    # ------------------------------------------------------------------ state
    def save_state(self) -> int:
        return p.saveState(physicsClientId=self._cid)

    def restore_state(self, state_id: int) -> None:
        """Restores positions, velocities and contacts. Motor targets are the backend's own
        commands: they are reset to the restored joint positions so nothing lunges. Frozen
        resting parts are made dynamic first (a saved state knows nothing of freezing)."""
        if self._resting is not None:
            self._resting.wake_all()
        p.restoreState(stateId=state_id, physicsClientId=self._cid)
        self._q_cmd = self.joint_positions()
        w = self.gripper_width()
        self._finger_cmd = (w / 2, self._finger_cmd[1])

    def remove_state(self, state_id: int) -> None:
        p.removeState(state_id, physicsClientId=self._cid)

    def close(self) -> None:
        if getattr(self, "_cid", -1) >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            except p.error:  # already disconnected
                pass
            self._cid = -1
        if hasattr(self, "_tmp"):
            shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> "PyBulletBackend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; close() is the contract
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

