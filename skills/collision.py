"""The FCL collision world the model-based primitives check their motions in.

Two groups of FCL objects: the *robot* (one convex hull per URDF collision mesh, posed by the
numpy FK of :mod:`arch_bt.kinematics`, plus the part held in the gripper, attached to the TCP) and
the *environment* (the table, fixed receptacles and the fixture, every movable part by its convex
collision pieces). Environment poses are set by the caller from the world model
(:meth:`CollisionWorld.set_body_pose`; :class:`skills.motion.MotionServices` does it before each
query), never read from the simulator here.

Allowed pairs are names (robot link names, body names): the base sits on the table, the held part
touches the fingers and the hand, and a caller may allow more for one query (a part the open
fingers are about to surround) with :meth:`CollisionWorld.allowing`.

Robot hulls are padded outwards (``arm_padding`` / ``hand_padding``) so that a plan keeps a margin
for the position-control lag during execution; environment pieces are exact.

python-fcl gotchas handled here (see ``../shared/STACK.md``): Box takes full side lengths,
contacts report *geometry* objects (so every object gets its own geometry and ``id(geometry)`` maps
to its name), BVH signed distance is meaningless (only convex shapes and boxes are used).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import fcl
import numpy as np
from scipy.spatial import ConvexHull

from arch_bt.errors import ArchError
from arch_bt.geometry import Pose
from arch_bt.workcell import TableConfig
from arch_bt.kinematics import RobotModel

log = logging.getLogger(__name__)

ROBOT = "robot"
TABLE = "table"
#: random configurations sampled to find link pairs that can meet (see _self_collision_pairs)
SELF_SAMPLES = 3000
_SELF_PAIR_CACHE: dict[tuple, list[tuple[str, str]]] = {}


class CollisionWorldError(ArchError):
    """Unknown body, duplicate body, or a shape FCL cannot use."""


@dataclass(frozen=True)
class CollisionPair:
    a: str
    b: str

    def __str__(self) -> str:
        return f"{self.a}<->{self.b}"


def convex_geometry(vertices: np.ndarray, padding: float = 0.0) -> fcl.Convex:
    """An fcl.Convex hull of ``vertices`` (N, 3), optionally pushed out by ``padding`` m along
    the vertex normals (average of the incident face normals)."""
    V = np.asarray(vertices, float)
    try:
        hull = ConvexHull(V)
    except Exception as exc:  # noqa: BLE001 - scipy raises QhullError subclasses
        raise CollisionWorldError(f"degenerate convex piece ({len(V)} vertices): {exc}") from None
    keep = hull.vertices
    remap = {int(v): i for i, v in enumerate(keep)}
    P = V[keep]
    centre = P.mean(axis=0)
    faces, normals = [], np.zeros_like(P)
    for tri in hull.simplices:
        a, b, c = V[tri]
        n = np.cross(b - a, c - a)
        if n @ (a - centre) < 0:
            tri = tri[::-1]
            n = -n
        n /= np.linalg.norm(n) + 1e-15
        idx = [remap[int(t)] for t in tri]
        normals[idx] += n
        faces.extend((3, *idx))
    if padding > 0:
        normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-15
        P = P + padding * normals
    return fcl.Convex(P, len(hull.simplices), np.array(faces, dtype=np.int64))


def _coarse_to_fine(n: int) -> list[int]:
    """0..n-1 ordered ends first, then midpoints of ever finer halvings (collisions show early)."""
    order, seen = [], set()
    for i in (0, n - 1):
        if 0 <= i < n and i not in seen:
            order.append(i)
            seen.add(i)
    step = n
    while step > 1:
        for i in range(step // 2, n, step):
            if i not in seen:
                order.append(i)
                seen.add(i)
        step //= 2
    order.extend(i for i in range(n) if i not in seen)
    return order


def _transform(T: np.ndarray) -> fcl.Transform:
    return fcl.Transform(T[:3, :3], T[:3, 3])


class _Body:
    def __init__(self, name: str, objects: list[fcl.CollisionObject], pose: np.ndarray,
                 movable: bool):
        self.name = name
        self.objects = objects  # each piece's object, its local transform is the body's pose
        self.pose = pose  # (4, 4) world
        self.movable = movable


class CollisionWorld:
    """Robot + environment in FCL, with allowed pairs. Not thread-safe (one per planner)."""

    def __init__(self, robot: RobotModel, table: TableConfig | None = None,
                 arm_padding: float = 0.008, hand_padding: float = 0.003):
        self.robot = robot
        self._names: dict[int, str] = {}  # id(geometry) -> body / link name
        self._env: dict[str, _Body] = {}
        self._env_mgr = fcl.DynamicAABBTreeCollisionManager()
        self._env_mgr.setup()
        self._hand_links = {"panda_hand", *self._finger_links()}
        self._paddings = (arm_padding, hand_padding)
        self._links: dict[str, fcl.CollisionObject] = {}
        for link, mesh in robot.meshes.items():
            pad = hand_padding if link in self._hand_links else arm_padding
            geom = convex_geometry(mesh.vertices, pad)
            obj = fcl.CollisionObject(geom, fcl.Transform())
            self._names[id(geom)] = link
            self._links[link] = obj
        self._spheres = {}
        for link, mesh in robot.meshes.items():
            pad = hand_padding if link in self._hand_links else arm_padding
            c = (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0)) / 2
            self._spheres[link] = (c, float(np.linalg.norm(mesh.vertices - c, axis=1).max()) + pad + 1e-3)
        self._T: dict[str, np.ndarray] = {}
        self._robot_mgr = fcl.DynamicAABBTreeCollisionManager()
        self._robot_mgr.registerObjects(list(self._links.values()))
        self._robot_mgr.setup()
        self._attached: dict[str, tuple[list[fcl.CollisionObject], list[np.ndarray], np.ndarray]] = {}
        self._allowed: set[frozenset[str]] = {frozenset((robot.base_link, TABLE))}
        self._extra_allowed: set[frozenset[str]] = set()
        self._self_pairs = self._self_collision_pairs()
        self._sphere_links = list(self._spheres)
        idx = {lk: i for i, lk in enumerate(self._sphere_links)}
        self._sphere_c = np.array([self._spheres[lk][0] for lk in self._sphere_links])
        self._pair_a = np.array([idx[a] for a, _ in self._self_pairs], dtype=int)
        self._pair_b = np.array([idx[b] for _, b in self._self_pairs], dtype=int)
        self._pair_r2 = np.array([(self._spheres[a][1] + self._spheres[b][1]) ** 2
                                  for a, b in self._self_pairs])
        self._request = fcl.CollisionRequest(num_max_contacts=100000, enable_contact=False)
        self.checks = 0  # configurations checked (for benchmarks)
        if table is not None:
            size = np.array(table.size, float)
            T = np.eye(4)
            T[:3, 3] = [table.center_xy[0], table.center_xy[1], -size[2] / 2]
            self._add(TABLE, [fcl.Box(*size)], [np.eye(4)], T, movable=False)

    # ------------------------------------------------------------------ robot description
    def _finger_links(self) -> list[str]:
        wc = self.robot.workcell
        by_joint = {jt.name: jt.child for jt in self.robot._order}
        return [by_joint[j] for j in wc.gripper.finger_joints]

    @property
    def finger_links(self) -> list[str]:
        return self._finger_links()

    def _self_collision_pairs(self) -> list[tuple[str, str]]:
        """Link pairs checked for self-collision: not adjacent in the chain (links without
        geometry are skipped through) and not touching in the home configuration (the SRDF
        "default" rule), fingers and hand excluded among themselves."""
        parent = self.robot.parent_of

        def geo_parent(link: str) -> str | None:
            p = parent.get(link)
            while p is not None and p not in self._links:
                p = parent.get(p)
            return p

        links = list(self._links)
        pairs = []
        for a, b in itertools.combinations(links, 2):
            if geo_parent(a) == b or geo_parent(b) == a:
                continue
            if a in self._hand_links and b in self._hand_links:
                continue
            pairs.append((a, b))
        home = np.array(self.robot.workcell.robot.home)
        req = fcl.CollisionRequest()

        def touching(a: str, b: str) -> bool:
            return bool(fcl.collide(self._links[a], self._links[b], req, fcl.CollisionResult()))

        self._pose_robot(home, self.robot.workcell.gripper.max_width)
        pairs = [(a, b) for a, b in pairs if not touching(a, b)]
        # The "never in collision" rule of MoveIt's setup assistant: pairs that touch in none of
        # SELF_SAMPLES random configurations cannot meet within the joint limits; dropping them
        # halves the cost of a validity check. Deterministic (fixed seed), cached per robot.
        key = (str(self.robot.urdf), tuple(self.robot.lower), tuple(self.robot.upper),
               self._paddings)
        if key not in _SELF_PAIR_CACHE:
            rng = np.random.default_rng(0)
            seen: set[tuple[str, str]] = set()
            w = self.robot.workcell.gripper.max_width
            for _ in range(SELF_SAMPLES):
                self._pose_robot(rng.uniform(self.robot.lower, self.robot.upper), w)
                seen.update(pr for pr in pairs if pr not in seen and touching(*pr))
            _SELF_PAIR_CACHE[key] = [pr for pr in pairs if pr in seen]
        return list(_SELF_PAIR_CACHE[key])

    # ------------------------------------------------------------------ environment
    def _add(self, name: str, geoms: list, local: list[np.ndarray], pose: np.ndarray,
             movable: bool) -> None:
        if name in self._env or name in self._links or name in self._attached:
            raise CollisionWorldError(f"a body named {name!r} already exists")
        objs = []
        for g, L in zip(geoms, local):
            o = fcl.CollisionObject(g, _transform(pose @ L))
            self._names[id(g)] = name
            objs.append(o)
        body = _Body(name, objs, pose, movable)
        body.local = local  # type: ignore[attr-defined]
        self._env[name] = body
        self._env_mgr.registerObjects(objs)
        self._env_mgr.update()

    def add_body(self, name: str, pieces: Sequence[np.ndarray], pose: Pose, movable: bool = True) -> None:
        """A rigid body made of convex pieces (each (K, 3) vertices in the body frame)."""
        if not pieces:
            raise CollisionWorldError(f"body {name!r}: no collision pieces")
        geoms = [convex_geometry(pc) for pc in pieces]
        self._add(name, geoms, [np.eye(4)] * len(geoms), pose.matrix(), movable)

    def add_mesh(self, name: str, vertices: np.ndarray, faces: np.ndarray, pose: Pose,
                 movable: bool = False) -> None:
        """A rigid body that collides as its triangle mesh (a fixed receptacle whose holes no
        convex piece may fill: ``PartGeometry.static_trimesh``), as an FCL BVH model."""
        if len(faces) == 0:
            raise CollisionWorldError(f"body {name!r}: an empty mesh")
        m = fcl.BVHModel()
        m.beginModel(len(vertices), len(faces))
        m.addSubModel(np.asarray(vertices, np.float64), np.asarray(faces, np.int32))
        m.endModel()
        self._add(name, [m], [np.eye(4)], pose.matrix(), movable)

    def add_box(self, name: str, size: Sequence[float], pose: Pose, movable: bool = False) -> None:
        """A box of full side lengths ``size`` centred at ``pose``."""
        self._add(name, [fcl.Box(*map(float, size))], [np.eye(4)], pose.matrix(), movable)

    def has_body(self, name: str) -> bool:
        return name in self._env or name in self._attached

    def body_names(self) -> list[str]:
        return list(self._env) + list(self._attached)

    def movable_bodies(self) -> list[str]:
        return [n for n, b in self._env.items() if b.movable]

    def set_body_pose(self, name: str, pose: Pose) -> None:
        if name in self._attached:
            return  # follows the hand
        body = self._body(name)
        body.pose = pose.matrix()
        for o, L in zip(body.objects, body.local):  # type: ignore[attr-defined]
            T = body.pose @ L
            o.setRotation(T[:3, :3])
            o.setTranslation(T[:3, 3])
        self._env_mgr.update()

    def body_pose(self, name: str) -> Pose:
        return Pose.from_matrix(self._body(name).pose)

    def _body(self, name: str) -> _Body:
        try:
            return self._env[name]
        except KeyError:
            raise CollisionWorldError(
                f"unknown body {name!r}; bodies: {', '.join(self.body_names())}") from None

    # ------------------------------------------------------------------ attachment
    def attach(self, name: str, tcp_from_body: Pose) -> None:
        """The body moves with the TCP from now on (it is held); it may touch hand and fingers."""
        if name in self._attached:
            self.detach(name)
        body = self._body(name)
        for o in body.objects:
            self._env_mgr.unregisterObject(o)
        self._env_mgr.update()
        del self._env[name]
        local = [tcp_from_body.matrix() @ L for L in body.local]  # type: ignore[attr-defined]
        self._attached[name] = (body.objects, local, np.eye(4))
        self._robot_mgr.registerObjects(body.objects)
        self._robot_mgr.update()
        self._held_body = body
        for link in self._hand_links:
            self._allowed.add(frozenset((name, link)))

    def detach(self, name: str, pose: Pose | None = None) -> None:
        """Release a held body; it stays where the hand left it unless ``pose`` is given."""
        if name not in self._attached:
            raise CollisionWorldError(f"{name!r} is not attached")
        objs, local, world = self._attached.pop(name)
        for o in objs:
            self._robot_mgr.unregisterObject(o)
        self._robot_mgr.update()
        body = self._held_body
        body.pose = world if pose is None else pose.matrix()
        self._env[name] = body
        self._env_mgr.registerObjects(objs)
        self.set_body_pose(name, Pose.from_matrix(body.pose))
        for link in self._hand_links:
            self._allowed.discard(frozenset((name, link)))

    @property
    def attached(self) -> list[str]:
        return list(self._attached)

    # ------------------------------------------------------------------ allowed pairs
    def allow(self, a: str, b: str) -> None:
        self._allowed.add(frozenset((a, b)))

    def disallow(self, a: str, b: str) -> None:
        self._allowed.discard(frozenset((a, b)))

    @contextlib.contextmanager
    def allowing(self, pairs: Iterable[tuple[str, str]]) -> Iterator[None]:
        """Allow ``pairs`` for the duration of a block (e.g. the fingers around a target part)."""
        added = {frozenset(p) for p in pairs} - self._allowed - self._extra_allowed
        self._extra_allowed |= added
        try:
            yield
        finally:
            self._extra_allowed -= added

    def _is_allowed(self, a: str, b: str) -> bool:
        k = frozenset((a, b))
        return k in self._allowed or k in self._extra_allowed

    # ------------------------------------------------------------------ queries
    def _pose_robot(self, q: np.ndarray, width: float,
                    T: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        if T is None:
            T = self.robot.link_poses(q, width)
        self._T = T
        for link, obj in self._links.items():
            M = T[link]
            obj.setRotation(M[:3, :3])
            obj.setTranslation(M[:3, 3])
        tcp = T[self.robot.ee_link]
        for name, (objs, local, _) in list(self._attached.items()):
            for o, L in zip(objs, local):
                M = tcp @ L
                o.setRotation(M[:3, :3])
                o.setTranslation(M[:3, 3])
            self._attached[name] = (objs, local, tcp @ np.linalg.inv(local[0]) if local else tcp)
        self._robot_mgr.update()
        return T

    def _self_pairs_now(self) -> list[tuple[str, list[fcl.CollisionObject], str, list[fcl.CollisionObject]]]:
        out = [(a, [self._links[a]], b, [self._links[b]]) for a, b in self._self_pairs]
        for name, (objs, _, _) in self._attached.items():
            for link, lo in self._links.items():
                if not self._is_allowed(name, link):
                    out.append((name, objs, link, [lo]))
        return out

    def collisions(self, q: np.ndarray, width: float | None = None, first_only: bool = False,
                   _T: dict[str, np.ndarray] | None = None,
                   _near: np.ndarray | None = None) -> list[CollisionPair]:
        """Disallowed contacts (robot vs environment, robot vs itself, held part vs robot) at
        arm joints ``q`` and gripper opening ``width`` (default: fully open)."""
        self.checks += 1
        w = self.robot.workcell.gripper.max_width if width is None else width
        self._pose_robot(np.asarray(q, float), w, _T)
        found: list[CollisionPair] = []
        cd = fcl.CollisionData(request=self._request)
        self._robot_mgr.collide(self._env_mgr, cd, fcl.defaultCollisionCallback)
        seen = set()
        for c in cd.result.contacts:
            a, b = self._names.get(id(c.o1), "?"), self._names.get(id(c.o2), "?")
            if (a, b) in seen or self._is_allowed(a, b):
                continue
            seen.add((a, b))
            found.append(CollisionPair(a, b))
            if first_only:
                return found
        req = fcl.CollisionRequest()
        near = self._near_self_pairs(self._T) if _near is None else _near
        for k, (a, oa, b, ob_) in enumerate(self._self_pairs_now()):
            if k < len(near) and not near[k]:
                continue
            if any(fcl.collide(x, y, req, fcl.CollisionResult()) for x in oa for y in ob_):
                found.append(CollisionPair(a, b))
                if first_only:
                    return found
        return found

    def _near_self_pairs(self, T: dict[str, np.ndarray]) -> np.ndarray:
        """(P,) or (N, P) bool: the bounding spheres of self pair p overlap (worth an FCL call).
        ``T`` maps link -> (4, 4) or (N, 4, 4)."""
        M = np.stack([T[lk] for lk in self._sphere_links], axis=-3)  # (..., L, 4, 4)
        c = np.einsum("...lij,lj->...li", M[..., :3, :3], self._sphere_c) + M[..., :3, 3]
        d = c[..., self._pair_a, :] - c[..., self._pair_b, :]  # (..., P, 3)
        return np.einsum("...i,...i->...", d, d) <= self._pair_r2

    def in_collision(self, q: np.ndarray, width: float | None = None) -> bool:
        return bool(self.collisions(q, width, first_only=True))

    def first_invalid(self, Q: np.ndarray, width: float | None = None) -> int:
        """Index of the first configuration of ``Q`` (N, dof) in collision, or -1. Forward
        kinematics runs batched, so checking a dense path costs little more than FCL itself."""
        Q = np.atleast_2d(np.asarray(Q, float))
        w = self.robot.workcell.gripper.max_width if width is None else width
        out = -1
        for start in range(0, len(Q), 256):
            chunk = Q[start:start + 256]
            TB = self.robot.link_poses_batch(chunk, w)
            near = self._near_self_pairs(TB)
            for i in _coarse_to_fine(len(chunk)):
                T = {k: v[i] for k, v in TB.items()}
                if self.collisions(chunk[i], w, first_only=True, _T=T, _near=near[i]):
                    j = start + i
                    out = j if out < 0 else min(out, j)
                    break
            if out >= 0:
                return out
        return out

    def min_distance(self, q: np.ndarray, width: float | None = None) -> float:
        """Smallest distance (m, padded robot) between the robot (held part included) and any
        environment body it is not allowed to touch; 0 when in contact."""
        w = self.robot.workcell.gripper.max_width if width is None else width
        self._pose_robot(np.asarray(q, float), w)
        best = np.inf
        req = fcl.DistanceRequest()
        robot_objs = [(n, [o]) for n, o in self._links.items()]
        robot_objs += [(n, objs) for n, (objs, _, _) in self._attached.items()]
        for name, body in self._env.items():
            for rname, robjs in robot_objs:
                if self._is_allowed(name, rname):
                    continue
                for ro in robjs:
                    for eo in body.objects:
                        d = fcl.distance(ro, eo, req, fcl.DistanceResult())
                        best = min(best, max(d, 0.0))
        return float(best)

    def touching_fingers(self, q: np.ndarray, width: float, tol: float = 0.003) -> list[str]:
        """Movable bodies within ``tol`` of either finger (padded by the hand padding)."""
        self._pose_robot(np.asarray(q, float), width)
        out = []
        req = fcl.DistanceRequest()
        for name, body in self._env.items():
            if not body.movable:
                continue
            for f in self.finger_links:
                if any(fcl.distance(self._links[f], o, req, fcl.DistanceResult()) <= tol
                       for o in body.objects):
                    out.append(name)
                    break
        return out


__all__ = ["CollisionWorld", "CollisionPair", "CollisionWorldError", "convex_geometry", "TABLE", "ROBOT"]
