"""Model point clouds: surface samples (with normals) of a part's CAD, in the part frame.

The estimator never sees a mesh, only these samples: a parametric :class:`PartGeometry` and an
imported mesh (``arch_bt.cad.importer.load_mesh_file``) give the same kind of model, so the real
FMB meshes can stand in for the parametric pegs (``bench/pose_eval.py --models fmb_mesh``).
"""

from __future__ import annotations

import hashlib
import logging
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from arch_bt.cad.part import PartGeometry
from arch_bt.geometry import Pose
from perception.errors import PerceptionConfigError

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class ModelCloud:
    """Surface samples of one part, part frame; with its symmetry."""

    name: str
    points: np.ndarray  # (N, 3) part frame
    normals: np.ndarray  # (N, 3) outward unit normals
    z_symmetry_order: int  # 1 = none, n = n-fold about the symmetry axis, 0 = continuous
    flip_axis: float | None  # symmetric under 180 deg about this horizontal axis (angle from
    #                          part x about z, rad) through `centre`; None = no flip symmetry
    centre: np.ndarray  # (3,) a point on the symmetry axis (part frame), axis along part z
    spacing_m: float  # mean distance between neighbouring samples

    @property
    def flip_symmetric(self) -> bool:
        return self.flip_axis is not None

    @property
    def diameter(self) -> float:
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        return float(np.linalg.norm(hi - lo))

    @property
    def extents(self) -> np.ndarray:
        return self.points.max(axis=0) - self.points.min(axis=0)

    def transformed(self, model_in_part: Pose) -> "ModelCloud":
        """The same samples expressed in another frame (e.g. a mesh file's frame -> part frame)."""
        R = model_in_part.rotation
        return ModelCloud(self.name, model_in_part.transform_points(self.points),
                          self.normals @ R.T, self.z_symmetry_order, self.flip_axis,
                          model_in_part.transform_points(self.centre[None])[0], self.spacing_m)

    def with_symmetry(self, order: int, flip_axis: float | None) -> "ModelCloud":
        return ModelCloud(self.name, self.points, self.normals, int(order), flip_axis, self.centre,
                          self.spacing_m)


def _sample_mesh(vertices: np.ndarray, faces: np.ndarray, spacing: float,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    cr = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cr, axis=1)
    keep = area2 > 1e-14
    a, b, c, cr, area2 = a[keep], b[keep], c[keep], cr[keep], area2[keep]
    normals = cr / area2[:, None]
    total = 0.5 * area2.sum()
    n = max(200, int(round(total / spacing**2)))
    tri = rng.choice(len(a), size=n, p=area2 / area2.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.column_stack([1 - s, s * (1 - r2), s * r2])  # uniform barycentric
    pts = w[:, :1] * a[tri] + w[:, 1:2] * b[tri] + w[:, 2:] * c[tri]
    return pts, normals[tri]


#: models built in this process, by the content of their geometry (see model_from_geometry)
_MODELS: OrderedDict[tuple, ModelCloud] = OrderedDict()
MODEL_CACHE_SIZE = 64


def _fingerprint(geom: PartGeometry) -> str:
    """A digest of everything a model is built from: the solids' meshes and the declared
    symmetry (a task loaded again builds equal geometries as new objects)."""
    h = hashlib.sha1(repr((geom.name, geom.z_symmetry_order, geom.flip_symmetric,
                           geom.flip_axis_deg)).encode())
    for s in geom.solids:
        h.update(np.ascontiguousarray(s.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(s.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def model_from_geometry(geom: PartGeometry, spacing_m: float = 0.0015, seed: int = 0,
                        detect_symmetry: bool = True) -> ModelCloud:
    """Area-uniform surface samples of ``geom``'s visual mesh, about one per ``spacing_m``^2
    (:func:`build_model`), built once per process for each distinct geometry: every trial of a
    suite loads its task anew, and building the nine Stool models again cost 8-11 s of each
    trial (measured, the 2 cores shared by three processes). The model is deterministic (``seed``), so the one from the cache is the
    one a new build would give; its arrays are read-only."""
    key = (_fingerprint(geom), float(spacing_m), int(seed), bool(detect_symmetry))
    model = _MODELS.get(key)
    if model is None:
        model = build_model(geom, spacing_m, seed, detect_symmetry)
        for a in (model.points, model.normals, model.centre):
            a.setflags(write=False)
        _MODELS[key] = model
        while len(_MODELS) > MODEL_CACHE_SIZE:
            _MODELS.popitem(last=False)
    else:
        _MODELS.move_to_end(key)
    return model


def build_model(geom: PartGeometry, spacing_m: float = 0.0015, seed: int = 0,
                detect_symmetry: bool = True) -> ModelCloud:
    """Area-uniform surface samples of ``geom``'s visual mesh, about one per ``spacing_m``^2.

    The symmetry axis goes through the samples' centroid (the part origin is the profile's
    bounding-box centre, which is not on the 5-fold axis of the star). The declared symmetry
    (``z_symmetry_order``, ``flip_symmetric`` about ``flip_axis_deg``) is checked against the shape and,
    with ``detect_symmetry``, replaced by the measured one when they differ (logged): a symmetry
    the metadata misses (the star and the arch are symmetric under 180 deg about their y axes,
    now declared) makes a correct estimate look 180 deg wrong, and a declared one the shape lacks hides real errors."""
    if not 0.0002 <= spacing_m <= 0.02:
        raise PerceptionConfigError(f"spacing_m: {spacing_m} is out of range [0.0002, 0.02]")
    mesh = geom.visual_mesh()
    pts, nrm = _sample_mesh(mesh.vertices, mesh.faces, spacing_m, np.random.default_rng(seed))
    if len(geom.solids) > 1:
        outer = _outer_surface(pts, nrm, geom.solids)
        pts, nrm = pts[outer], nrm[outer]
    centre = _symmetry_centre(mesh.vertices, mesh.faces)
    model = ModelCloud(geom.name, pts, nrm, int(geom.z_symmetry_order),
                       math.radians(geom.flip_axis_deg) if geom.flip_symmetric else None,
                       centre, spacing_m)
    if detect_symmetry:
        order, flip = measure_symmetry(mesh.vertices, mesh.faces, centre)
        if (order, flip is None) != (model.z_symmetry_order, model.flip_axis is None):
            log.info("%s: declared symmetry (z order %d, flip %s) differs from the shape's "
                     "(z order %d, flip axis %s deg); using the shape's", geom.name,
                     geom.z_symmetry_order, geom.flip_symmetric, order,
                     None if flip is None else round(math.degrees(flip), 1))
        model = model.with_symmetry(order, flip)
    return model


def winding_number(q: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(N,) generalised winding number of a closed mesh at points q (N,3): ~1 inside, ~0 out."""
    out = np.zeros(len(q))
    tri = vertices[faces]  # (F,3,3)
    for s in range(0, len(q), 2000):
        a, b, c = (tri[None, :, k] - q[s:s + 2000, None] for k in range(3))  # (n,F,3)
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("nfi,nfi->nf", a, b) * lc
               + np.einsum("nfi,nfi->nf", b, c) * la + np.einsum("nfi,nfi->nf", c, a) * lb)
        out[s:s + 2000] = 2 * np.arctan2(det, den).sum(axis=1) / (4 * math.pi)
    return out


def _outer_surface(pts: np.ndarray, nrm: np.ndarray, solids) -> np.ndarray:
    """(N,) bool: samples on the part's outer surface. A part built from stacked solids (the
    layers of a foot or a base) has internal faces where two solids touch; a camera never sees
    them, and a model that keeps them lets an observed top face lock onto the internal face
    (measured: a foot estimated 10 mm too high). A sample is internal when a point just outside
    it (along its normal) lies inside another solid."""
    q = pts + 1e-5 * nrm
    inside = np.zeros(len(pts), bool)
    for s in solids:
        lo, hi = s.bounds()
        near = np.all((q > lo - 1e-6) & (q < hi + 1e-6), axis=1) & ~inside
        if near.any():
            inside[near] = winding_number(q[near], s.vertices, s.faces) > 0.5
    return ~inside


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def flip_rotation(axis_angle: float) -> np.ndarray:
    """180 deg about the horizontal axis at ``axis_angle`` from x (about z)."""
    Rz = _rz(axis_angle)
    return Rz @ np.diag([1.0, -1.0, -1.0]) @ Rz.T


def measure_symmetry(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray,
                     tol_m: float = 0.0003, max_order: int = 12) -> tuple[int, float | None]:
    """(z order (0 = continuous), flip axis angle or None) of a closed mesh, about the vertical
    axis through ``centre``: a map is a symmetry when every dense surface sample lands within
    ``tol_m`` of the surface (checked against a dense sample of the same mesh)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(12345)
    ref, _ = _sample_mesh(vertices, faces, 0.0004, rng)
    test, _ = _sample_mesh(vertices, faces, 0.0015, rng)
    tree = cKDTree(ref - centre)
    t = test - centre
    base = float(np.percentile(tree.query(t)[0], 95))

    def symmetric(R: np.ndarray) -> bool:
        return float(np.percentile(tree.query(t @ R.T)[0], 95)) < base + tol_m

    if all(symmetric(_rz(a)) for a in np.radians([7.0, 23.0, 61.0, 97.0, 151.0])):
        order = 0
    else:
        order = next((k for k in range(max_order, 1, -1) if symmetric(_rz(2 * math.pi / k))), 1)
    step = math.pi if order in (0, 1) else math.pi / order  # flip axes repeat after pi / order
    for a in np.arange(0.0, step, math.radians(7.5) if order in (0, 1) else step / 12):
        if symmetric(flip_rotation(float(a))):
            return order, float(a)
    return order, None


def _symmetry_centre(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Centroid of the surface (area-weighted), a point on every symmetry axis of the shape."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    w = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return ((a + b + c) / 3.0 * w[:, None]).sum(axis=0) / w.sum()


def align_model(model: ModelCloud, reference: ModelCloud, max_iter: int = 60) -> tuple[Pose, float]:
    """Pose of ``model``'s frame in ``reference``'s frame (same shape, different frames: a CAD
    file vs the parametric part), by ICP from the 24 axis-aligned rotations after centring the
    bounding boxes. Returns (model_in_reference, RMS distance m)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.points))
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(reference.points))
    tgt.normals = o3d.utility.Vector3dVector(reference.normals)
    c_m = (model.points.min(0) + model.points.max(0)) / 2
    c_r = (reference.points.min(0) + reference.points.max(0)) / 2
    best: tuple[float, np.ndarray] | None = None
    for R in axis_rotations():
        T0 = np.eye(4)
        T0[:3, :3] = R
        T0[:3, 3] = c_r - R @ c_m
        r = reg.registration_icp(src, tgt, 0.01, T0, reg.TransformationEstimationPointToPlane(),
                                 reg.ICPConvergenceCriteria(max_iteration=max_iter))
        d = np.asarray(tgt.compute_point_cloud_distance(src.transform(r.transformation)))
        src.transform(np.linalg.inv(r.transformation))
        rms = float(np.sqrt(np.mean(d**2)))
        if best is None or rms < best[0]:
            best = (rms, r.transformation.copy())
    assert best is not None
    return Pose.from_matrix(best[1]), best[0]


def axis_rotations() -> list[np.ndarray]:
    """The 24 proper rotations that permute the coordinate axes (with signs)."""
    out = []
    eye = np.eye(3)
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        for sx in (1, -1):
            for sy in (1, -1):
                for sz in (1, -1):
                    R = eye[list(perm)] * np.array([sx, sy, sz])[:, None]
                    if np.linalg.det(R) > 0:
                        out.append(R)
    return out


__all__ = ["ModelCloud", "model_from_geometry", "measure_symmetry", "flip_rotation",
           "align_model", "axis_rotations"]
