"""Load OBJ / STL files as PartGeometry.

Why merge vertices: CAD exporters (the FMB OBJs among them) split vertices by normal, so the raw
mesh is a soup of disconnected faces; merging coincident positions makes it a closed shell
again, and only then are its volume and inertia meaningful.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

import numpy as np

from arch_bt.cad.mesh import TriMesh
from arch_bt.cad.part import PartGeometry
from arch_bt.errors import GeometryError, MeshFileError
from arch_bt.geometry import Pose

log = logging.getLogger(__name__)

#: ``auto``: one hull when the mesh is convex, else ``decompose`` (never a silent hull of a
#: non-convex part); ``decompose``: CoACD pieces that keep holes and concavities
#: (:mod:`arch_bt.cad.convex`); ``convex_hull``: one hull (the holes are filled);
#: ``convex_groups``: one hull per OBJ group; ``static_trimesh``: the mesh itself, fixed bodies
COLLISION_MODES = ("auto", "decompose", "convex_hull", "convex_groups", "static_trimesh")
#: metres per file unit
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
_STL_RECORD = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
_OBJ_IGNORED = {"vt", "vn", "vp", "mtllib", "usemtl", "s", "l", "p", "#"}


def load_mesh_file(
    path: str | Path,
    scale: float = 1.0,
    name: str | None = None,
    collision: str = "auto",
    frame: Pose | None = None,
) -> PartGeometry:
    """Read an OBJ or STL mesh, scale it to metres and wrap it as a part.

    collision (:data:`COLLISION_MODES`): "auto" (one hull if the mesh is convex, else
    "decompose"), "decompose" (CoACD convex pieces keeping holes and concavities, cached),
    "convex_hull" (one piece, all vertices: the simulator takes their hull, filling any hole),
    "convex_groups" (one hull per OBJ ``o``/``g`` group), "static_trimesh" (collide as the mesh
    itself; only valid for fixed bodies).

    frame: the part frame in the (scaled) file's coordinates; the vertices are expressed in it
    (default: the file's own frame).
    """
    p = Path(path)
    if collision not in COLLISION_MODES:
        raise MeshFileError(p, f"collision must be one of {COLLISION_MODES}, got {collision!r}")
    if not scale > 0:
        raise MeshFileError(p, f"scale must be positive, got {scale}")
    if not p.is_file():
        raise MeshFileError(p, "file not found")
    suffix = p.suffix.lower()
    if suffix == ".obj":
        verts, faces, groups = _read_obj(p)
    elif suffix == ".stl":
        verts, faces = _read_stl(p)
        groups = np.zeros(len(faces), dtype=np.int64)
    else:
        raise MeshFileError(p, f"unsupported mesh format {suffix!r} (expected .obj or .stl)")
    if len(faces) == 0:
        raise MeshFileError(p, "no faces")
    verts = verts * float(scale)
    if frame is not None:
        verts = frame.inverse().transform_points(verts)
    verts, faces, keep = _merge_vertices(verts, faces)
    groups = groups[keep]
    mesh = TriMesh(verts, faces)
    if not mesh.is_watertight():
        log.warning("%s: mesh is not watertight after merging vertices; volume is unreliable", p)
    if collision == "auto":
        from arch_bt.cad.convex import is_convex

        collision = "convex_hull" if mesh.is_watertight() and is_convex(mesh) else "decompose"
    if collision == "decompose":
        from arch_bt.cad.convex import decompose_mesh

        try:
            pieces = decompose_mesh(mesh, name=str(p)).pieces
        except GeometryError as e:
            raise MeshFileError(p, str(e).removeprefix(f"{p}: ")) from None
    elif collision == "convex_groups":
        pieces = tuple(
            mesh.vertices[np.unique(faces[groups == g])] for g in np.unique(groups)
        )
        pieces = tuple(pc for pc in pieces if len(pc) >= 4)
    elif collision == "convex_hull":
        pieces = (mesh.vertices,)
    else:
        pieces = ()
    return PartGeometry(
        name=name or p.stem,
        solids=(mesh,),
        collision=pieces,
        static_trimesh=collision == "static_trimesh",
    )


def _merge_vertices(
    verts: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weld coincident vertices, drop faces that became degenerate. Returns the kept-face mask."""
    size = float(np.ptp(verts, axis=0).max()) if len(verts) else 1.0
    tol = max(size, 1e-300) * 1e-9
    keys = np.round(verts / tol).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    f = inverse.reshape(-1)[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    return verts[first], f[keep], keep


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    verts: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    groups: list[int] = []
    group_names: dict[str, int] = {}
    group = 0
    try:
        text = path.read_text(errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise MeshFileError(path, f"cannot read: {exc}") from exc
    for lineno, line in enumerate(text.splitlines(), start=1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        key = tok[0]
        if key == "v":
            try:
                xyz = tuple(float(t) for t in tok[1:4])
            except ValueError:
                raise MeshFileError(path, f"line {lineno}: bad vertex {line.strip()!r}") from None
            if len(xyz) != 3 or len(tok) > 5:
                raise MeshFileError(path, f"line {lineno}: vertex needs 3 coordinates")
            verts.append(xyz)  # type: ignore[arg-type]
        elif key == "f":
            if len(tok) < 4:
                raise MeshFileError(path, f"line {lineno}: face needs at least 3 vertices")
            idx = []
            for t in tok[1:]:
                try:
                    i = int(t.split("/")[0])
                except ValueError:
                    raise MeshFileError(path, f"line {lineno}: bad face index {t!r}") from None
                i = i - 1 if i > 0 else len(verts) + i
                if i < 0 or i >= len(verts) or t.split("/")[0] in ("0", "-0"):
                    raise MeshFileError(path, f"line {lineno}: face index {t!r} out of range")
                idx.append(i)
            for k in range(1, len(idx) - 1):  # fan-triangulate polygons
                faces.append((idx[0], idx[k], idx[k + 1]))
                groups.append(group)
        elif key in ("o", "g"):
            gname = " ".join(tok[1:]) or f"_{lineno}"
            group = group_names.setdefault(gname, len(group_names))
        elif key in _OBJ_IGNORED:
            continue
        else:
            raise MeshFileError(path, f"line {lineno}: unknown OBJ statement {key!r}")
    return (
        np.array(verts, dtype=float).reshape(-1, 3),
        np.array(faces, dtype=np.int64).reshape(-1, 3),
        np.array(groups, dtype=np.int64),
    )


def _read_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    data = path.read_bytes()
    if len(data) >= 84:
        (n,) = struct.unpack("<I", data[80:84])
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(data, dtype=_STL_RECORD, count=n, offset=84)
            tri = rec["v"].astype(np.float64).reshape(-1, 3)
            return tri, np.arange(3 * n, dtype=np.int64).reshape(-1, 3)
    if not data.lstrip().startswith(b"solid"):
        raise MeshFileError(path, "neither a binary STL (size mismatch) nor an ASCII STL")
    pts: list[tuple[float, float, float]] = []
    for lineno, line in enumerate(data.decode("ascii", errors="replace").splitlines(), start=1):
        tok = line.split()
        if tok and tok[0] == "vertex":
            try:
                if len(tok) != 4:
                    raise ValueError
                pts.append((float(tok[1]), float(tok[2]), float(tok[3])))
            except ValueError:
                raise MeshFileError(path, f"line {lineno}: bad vertex {line.strip()!r}") from None
        elif tok and tok[0] not in ("solid", "facet", "outer", "endloop", "endfacet", "endsolid"):
            raise MeshFileError(path, f"line {lineno}: unknown STL statement {tok[0]!r}")
    if len(pts) % 3:
        raise MeshFileError(path, "vertex count is not a multiple of 3")
    v = np.array(pts, dtype=float).reshape(-1, 3)
    return v, np.arange(len(v), dtype=np.int64).reshape(-1, 3)
