"""Convex decomposition of any closed mesh (CoACD), checked and cached on disk by mesh hash.

Why: the simulator collides convex pieces. One hull of a receptacle fills its holes (nothing
can go in) and one hull of a non-convex peg is larger than the peg. CoACD (collision-aware
approximate convex decomposition, Wei et al., SIGGRAPH 2022) cuts a mesh into convex pieces
that keep its holes and concavities; it is the current choice of simulation pipelines.

Checked: the pieces' total volume against the mesh's. Pieces that add material (a filled
hole, a bridged notch) or lose it (a gap a part could fall through) beyond
:data:`VOLUME_TOLERANCE` are refused with a :class:`~arch_bt.errors.GeometryError`.

Cached: a decomposition takes seconds to a minute (the 13-hole FMB board), so it is stored as
``<hash>.npz`` under ``$ARCH_BT_CACHE/convex`` (default ``~/.cache/arch-bt/convex``), the hash
being of the mesh's vertices and faces, the parameters and the CoACD version; a second build
reads it back in milliseconds. A corrupt cache file is rebuilt, never trusted.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arch_bt.cad.mesh import TriMesh
from arch_bt.errors import GeometryError

log = logging.getLogger(__name__)

CACHE_ENV = "ARCH_BT_CACHE"
#: relative volume error of a decomposition that is accepted (pieces' hulls against the mesh)
VOLUME_TOLERANCE = 0.05
#: a mesh is convex when its volume is within this fraction of its hull's
CONVEX_TOLERANCE = 0.005
#: CoACD's concavity threshold (its default); smaller: more, tighter pieces
THRESHOLD = 0.05


@dataclass(frozen=True)
class Decomposition:
    pieces: tuple[np.ndarray, ...]  # (K, 3) vertices of each convex piece, the mesh's units
    volume_ratio: float  # sum of the pieces' hull volumes / the mesh's volume
    seconds: float  # time to decompose (or to read the cache)
    cached: bool


def cache_dir() -> Path:
    root = os.environ.get(CACHE_ENV)
    return (Path(root) if root else Path.home() / ".cache" / "arch-bt") / "convex"


def hull_volume(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    return float(ConvexHull(np.asarray(points, float)).volume)


def hull_equations(pieces: tuple[np.ndarray, ...] | list[np.ndarray]) -> list[np.ndarray]:
    """Each convex piece's facet planes, (F, 4) with n . x + d <= 0 inside."""
    from scipy.spatial import ConvexHull

    return [ConvexHull(np.asarray(piece, float)).equations for piece in pieces]


def points_inside(pieces: tuple[np.ndarray, ...] | list[np.ndarray], points: np.ndarray,
                  margin: float = 0.0, equations: list[np.ndarray] | None = None) -> np.ndarray:
    """(N,) True where a point lies inside some convex piece by more than ``margin`` (m);
    ``equations``: the pieces' :func:`hull_equations`, when already computed."""
    pts = np.asarray(points, float).reshape(-1, 3)
    out = np.zeros(len(pts), bool)
    for eq in equations if equations is not None else hull_equations(pieces):
        out |= np.all(pts @ eq[:, :3].T + eq[:, 3] < -margin, axis=1)
    return out


def is_convex(mesh: TriMesh) -> bool:
    """True when the closed mesh fills its convex hull (within :data:`CONVEX_TOLERANCE`)."""
    return mesh.volume() >= (1.0 - CONVEX_TOLERANCE) * hull_volume(mesh.vertices)


def _key(mesh: TriMesh, threshold: float, seed: int) -> str:
    import coacd

    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, "<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.faces, "<i8").tobytes())
    h.update(repr((threshold, seed, getattr(coacd, "__version__", "?"))).encode())
    return h.hexdigest()[:32]


def _read_cache(path: Path) -> tuple[np.ndarray, ...] | None:
    try:
        with np.load(path) as z:
            n = int(z["n"])
            return tuple(np.array(z[f"p{i}"], float) for i in range(n))
    except FileNotFoundError:
        return None
    except Exception as e:  # a truncated or foreign file: rebuild it
        log.warning("%s: unreadable decomposition cache (%s); decomposing again", path, e)
        return None


def _write_cache(path: Path, pieces: tuple[np.ndarray, ...]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez_compressed(tmp, n=len(pieces), **{f"p{i}": p for i, p in enumerate(pieces)})
    os.replace(tmp, path)  # atomic: parallel workers never read half a file


def decompose_mesh(mesh: TriMesh, name: str = "mesh", threshold: float = THRESHOLD,
                   seed: int = 0, cache: bool = True) -> Decomposition:
    """Convex pieces of a closed (watertight) mesh; GeometryError when the pieces do not
    reproduce its volume."""
    if not mesh.is_watertight():
        raise GeometryError(f"{name}: the mesh is not watertight, so its holes and volume are "
                            "undefined; repair it, or use collision: convex_hull explicitly")
    vol = mesh.volume()
    if not vol > 0:
        raise GeometryError(f"{name}: the mesh encloses no volume ({vol:g}); are its faces "
                            "wound inwards?")
    t0 = time.perf_counter()
    path = cache_dir() / f"{_key(mesh, threshold, seed)}.npz"
    pieces = _read_cache(path) if cache else None
    cached = pieces is not None
    if pieces is None:
        import coacd

        coacd.set_log_level("error")
        out = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, float),
                                         np.asarray(mesh.faces, np.int64)),
                              threshold=threshold, seed=seed)
        pieces = tuple(np.array(v, float) for v, _ in out if len(v) >= 4)
        if cache:
            _write_cache(path, pieces)
    dt = time.perf_counter() - t0
    ratio = sum(hull_volume(p) for p in pieces) / vol
    if abs(ratio - 1.0) > VOLUME_TOLERANCE:
        what = "adds material (a hole or a notch filled?)" if ratio > 1 else \
            "loses material (a gap?)"
        raise GeometryError(f"{name}: the convex decomposition {what}: its {len(pieces)} "
                            f"pieces hold {ratio:.3f} x the mesh's volume (accepted: "
                            f"1 +- {VOLUME_TOLERANCE}); try a smaller threshold")
    log.info("%s: %d convex pieces, volume ratio %.4f, %.2f s%s", name, len(pieces), ratio, dt,
             " (cache)" if cached else "")
    return Decomposition(pieces, ratio, dt, cached)


__all__ = ["CACHE_ENV", "Decomposition", "THRESHOLD", "VOLUME_TOLERANCE", "cache_dir",
           "decompose_mesh", "hull_equations", "hull_volume", "is_convex", "points_inside"]
