"""Symmetry-aware pose errors and canonicalisation, the symmetry group measured from the model's
points, and the look-alike maps that are not symmetries.

A part with ``z_symmetry_order`` n looks the same after a rotation of 2 pi / n about its symmetry
axis (part z through the model's centre; 0 = any angle), and a flip-symmetric part also after
180 deg about a horizontal axis through the centre (at ``flip_axis`` from part x). Symmetry maps
are rigid transforms of the part frame ``S`` with ``shape(T @ S) == shape(T)``; they include a
translation when the part origin is not on the axis (the star's origin is its bounding-box
centre).

The CAD metadata used to under-declare (``PartGeometry`` said the star and the arch had no flip
symmetry, yet both map onto themselves under 180 deg about part y; now declared with
``flip_axis_deg``), so the group is read off the
shape: :func:`measure_point_symmetry` tests candidate maps on the model's own point set
(:func:`is_symmetry`), and :func:`with_true_symmetry` replaces an incomplete declaration.
:func:`perception.models.model_from_geometry` already measures it on the mesh; a model built
without that (an imported mesh, ``detect_symmetry=False``) goes through
:func:`with_true_symmetry`.

:func:`alternative_maps` lists what a partial view confuses with the truth although the shape is
not symmetric under it (a foot end for end, a peg upside down): the estimator refines those too
and flags the estimate when the view cannot tell them apart.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from arch_bt.geometry import Pose, rotation_angle
from perception.models import ModelCloud, flip_rotation

log = logging.getLogger(__name__)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])




def _about_centre(R: np.ndarray, c: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = c - R @ c
    return T


def symmetry_transforms(order: int, flip: float | None, centre=(0.0, 0.0, 0.0),
                        continuous_steps: int = 360) -> list[np.ndarray]:
    """(4,4) part-frame symmetry maps, identity first; a continuous symmetry is sampled at
    ``continuous_steps`` angles (callers that need the exact optimum use :func:`canonicalize`)."""
    if order < 0:
        raise ValueError(f"z_symmetry_order must be >= 0, got {order}")
    n = continuous_steps if order == 0 else order
    c = np.asarray(centre, float)
    base = [_rz(2 * math.pi * k / n) for k in range(n)]
    rots = base + ([b @ flip_rotation(flip) for b in base] if flip is not None else [])
    return [_about_centre(R, c) for R in rots]


def _best_z_angle(M: np.ndarray) -> float:
    """Angle a maximising trace(M @ Rz(a)) for a 3x3 M."""
    return math.atan2(M[0, 1] - M[1, 0], M[0, 0] + M[1, 1])


def nearest_equivalent(pose: Pose, reference_rotation: np.ndarray, order: int, flip: float | None,
                       centre=(0.0, 0.0, 0.0)) -> Pose:
    """The symmetry-equivalent of ``pose`` whose rotation is nearest ``reference_rotation``."""
    T = pose.matrix()
    R, Rr = T[:3, :3], np.asarray(reference_rotation, float)
    c = np.asarray(centre, float)
    cands: list[np.ndarray] = []
    flips = [np.eye(3), flip_rotation(flip)] if flip is not None else [np.eye(3)]
    for F in flips:
        if order == 0:
            # maximise trace(Rr^T R F Rz(a))  ->  closed form
            a = _best_z_angle(Rr.T @ R @ F)
            cands.append(F @ _rz(a))
        else:
            cands.extend(F @ _rz(2 * math.pi * k / order) for k in range(order))
    # note F @ Rz vs Rz @ F both generate the same group (Rz(a) F = F Rz(-a))
    best = min(cands, key=lambda S: rotation_angle(Rr.T @ R @ S))
    return Pose.from_matrix(T @ _about_centre(best, c))


def canonicalize(pose: Pose, model: ModelCloud, reference: Pose | None = None) -> Pose:
    """Report the symmetry-equivalent pose nearest the canonical one (``reference``'s rotation,
    identity = part axes aligned with the world's by default)."""
    if model.z_symmetry_order == 1 and model.flip_axis is None:
        return pose
    Rr = np.eye(3) if reference is None else reference.rotation
    return nearest_equivalent(pose, Rr, model.z_symmetry_order, model.flip_axis, model.centre)


def pose_error(estimate: Pose, truth: Pose, model: ModelCloud) -> tuple[float, float]:
    """(translation m, rotation rad) between an estimate and the truth, modulo the symmetry: the
    estimate is first replaced by its equivalent nearest the truth's rotation."""
    e = nearest_equivalent(estimate, truth.rotation, model.z_symmetry_order, model.flip_axis,
                           model.centre)
    return e.distance_to(truth)


def symmetry_excess(model: ModelCloud, T: np.ndarray) -> float:
    """How far (m) the part-frame map ``T`` (4,4) is from mapping the model's point set onto
    itself: the mean nearest-neighbour distance from the mapped even samples to the odd ones,
    minus the same distance unmapped (the sampling's own floor). ~0 for a true symmetry; a map
    the shape lacks moves some surface off the surface (measured: >= 0.2 mm for the nearest
    misses, e.g. a hexagon turned 45 deg or a star turned 90 deg; the real symmetries all
    stay within 0.03 mm)."""
    A = model.points[::2]
    tree = _tree(model)
    base = float(tree.query(A)[0].mean())
    return float(tree.query(A @ T[:3, :3].T + T[:3, 3])[0].mean()) - base


_TREES: dict[int, object] = {}


def _tree(model: ModelCloud):
    """KD-tree of the model's odd samples, cached per model object."""
    from scipy.spatial import cKDTree

    key = id(model)
    hit = _TREES.get(key)
    if hit is None or hit[0] is not model:
        hit = (model, cKDTree(model.points[1::2]))
        _TREES[key] = hit
    return hit[1]


def is_symmetry(model: ModelCloud, T: np.ndarray, tol_m: float = 0.0001) -> bool:
    """The model's point set maps onto itself under ``T`` (see :func:`symmetry_excess`)."""
    return symmetry_excess(model, T) < tol_m


def measure_point_symmetry(model: ModelCloud, max_order: int = 12,
                           tol_m: float = 0.0001) -> tuple[int, float | None]:
    """The symmetry group of the model's points about the vertical axis through
    ``model.centre``: (z order, 0 = continuous; flip axis angle from part x, or None). The CAD
    metadata may be incomplete (``PartGeometry`` declares the star and the arch without their
    180 deg turn about part y); this reads the group off the shape itself."""
    c = model.centre

    def sym(R: np.ndarray) -> bool:
        return is_symmetry(model, _about_centre(R, c), tol_m)

    if all(sym(_rz(a)) for a in np.radians([7.0, 23.0, 61.0, 97.0, 151.0])):
        order = 0
    else:
        # every multiple must map onto itself: a sampled hexagon turned by 360/7 deg is only
        # 8.6 deg off a symmetry, within the sampling's resolution, but twice that is not
        order = next((k for k in range(max_order, 1, -1)
                      if all(sym(_rz(2 * math.pi * j / k)) for j in range(1, k))), 1)
    step = math.pi if order in (0, 1) else math.pi / order  # flip axes repeat after pi / order
    for a in np.arange(0.0, step, math.radians(7.5) if order in (0, 1) else step / 12):
        if sym(flip_rotation(float(a))):
            return order, float(a)
    return order, None


def with_true_symmetry(model: ModelCloud) -> ModelCloud:
    """``model`` with the symmetry group measured from its points when it differs from the
    declared one (logged); unchanged otherwise."""
    order, flip = measure_point_symmetry(model)
    same_flip = (flip is None) == (model.flip_axis is None) and (
        flip is None or is_symmetry(model, _about_centre(flip_rotation(model.flip_axis),
                                                         model.centre)))
    if order == model.z_symmetry_order and same_flip:
        return model
    log.info("%s: declared symmetry (z order %d, flip %s) is not the shape's (z order %d, flip "
             "axis %s deg); using the shape's", model.name, model.z_symmetry_order,
             model.flip_axis, order, None if flip is None else round(math.degrees(flip), 1))
    return model.with_symmetry(order, flip)


def look_alike_centre(model: ModelCloud) -> np.ndarray:
    """The point the look-alike maps turn about: on the symmetry axis (``model.centre``'s x, y)
    for an n-fold part, else the bounding box's centre; at the bounding box's mid-height. A
    flip about the surface centroid instead would move a foot by twice its centroid's offset
    (1.7 mm towards the socket end): when the camera sees neither end face, nothing in the
    cloud corrects that, and the look-alike would be judged on a wrong offset rather than on
    its shape."""
    lo, hi = model.points.min(axis=0), model.points.max(axis=0)
    c = (lo + hi) / 2
    if model.z_symmetry_order != 1:
        c[:2] = model.centre[:2]
    return c


def alternative_maps(model: ModelCloud, tol_m: float = 0.0001) -> list[np.ndarray]:
    """Part-frame maps (4,4) that a partial view can confuse with the truth but that are NOT
    symmetries of the shape: the half turns about part x, y and z (end for end, upside down)
    and, for an n-fold part, the turn by half a symmetry step (pi / n), about
    :func:`look_alike_centre`; one representative per class modulo the symmetry group (checked
    on the model's points). Cached per model."""
    key = ("alt", id(model))
    hit = _TREES.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    c = look_alike_centre(model)
    n = model.z_symmetry_order
    rots = [_rz(math.pi), flip_rotation(0.0), flip_rotation(math.pi / 2)]
    if n >= 2:
        rots.append(_rz(math.pi / n))
    out: list[np.ndarray] = []
    for R in rots:
        T = _about_centre(R, c)
        # modulo the symmetry: the map's rotation part is what matters (the offset is the
        # turning point's choice), so compare rotations about the symmetry centre
        Tc = _about_centre(R, model.centre)
        if is_symmetry(model, Tc, tol_m):
            continue
        if any(is_symmetry(model, np.linalg.inv(_about_centre(A[:3, :3], model.centre)) @ Tc,
                           tol_m) for A in out):
            continue  # the same look-alike as one already listed (modulo the symmetry)
        out.append(T)
    _TREES[key] = (model, out)
    return out


def add_s(estimate: Pose, truth: Pose, model: ModelCloud, max_points: int = 2000) -> float:
    """ADD-S (m): mean distance from each model point under the estimate to the nearest model
    point under the truth (symmetry-agnostic by construction)."""
    from scipy.spatial import cKDTree

    pts = model.points
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
    a = estimate.transform_points(pts)
    b = truth.transform_points(model.points)
    d, _ = cKDTree(b).query(a)
    return float(np.mean(d))


__all__ = ["symmetry_transforms", "nearest_equivalent", "canonicalize", "pose_error", "add_s",
           "symmetry_excess", "is_symmetry", "measure_point_symmetry", "with_true_symmetry",
           "alternative_maps", "look_alike_centre"]
