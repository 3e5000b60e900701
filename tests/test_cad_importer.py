"""Mesh import: real FMB OBJs, STL round trips, and errors that name the file and line."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from arch_bt.cad.importer import load_mesh_file
from arch_bt.cad.mesh import box_mesh
from arch_bt.errors import MeshFileError

FMB_DIR = Path("/work/shared/fmb_cad")
needs_fmb = pytest.mark.skipif(
    not (FMB_DIR / "measurements.json").is_file(), reason="FMB CAD folder not present"
)


def _measurements() -> dict:
    return json.loads((FMB_DIR / "measurements.json").read_text())["parts"]


FMB_NAMES = sorted(p.stem for p in FMB_DIR.glob("*.obj")) if FMB_DIR.is_dir() else []


@needs_fmb
@pytest.mark.parametrize("name", FMB_NAMES)
def test_real_fmb_meshes_load_watertight_with_readme_volume(name):
    meta = _measurements()[name]
    part = load_mesh_file(FMB_DIR / f"{name}.obj", scale=0.001, collision="convex_hull")
    mesh = part.solids[0]
    assert mesh.is_watertight()
    assert part.volume() * 1e9 == pytest.approx(meta["volume_mm3"], rel=0.005)
    lo, hi = part.bounds()
    assert lo * 1000 == pytest.approx(meta["bbox_min"], abs=0.01)
    assert hi * 1000 == pytest.approx(meta["bbox_max"], abs=0.01)
    assert part.name == name and len(part.collision) == 1


@needs_fmb
def test_static_trimesh_mode_has_no_convex_pieces():
    part = load_mesh_file(FMB_DIR / "board.obj", scale=0.001, collision="static_trimesh")
    assert part.static_trimesh and part.collision == ()


def test_missing_file_names_the_path(tmp_path):
    missing = tmp_path / "nope.obj"
    with pytest.raises(MeshFileError, match="nope.obj"):
        load_mesh_file(missing)


def test_malformed_obj_names_file_and_line(tmp_path):
    f = tmp_path / "bad.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 zero\nf 1 2 3\n")
    with pytest.raises(MeshFileError, match=r"bad\.obj.*line 3"):
        load_mesh_file(f)
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    with pytest.raises(MeshFileError, match="line 4"):
        load_mesh_file(f)


def test_obj_without_faces_is_an_error(tmp_path):
    f = tmp_path / "empty.obj"
    f.write_text("# nothing\nv 0 0 0\n")
    with pytest.raises(MeshFileError, match="no faces"):
        load_mesh_file(f)


def test_obj_polygons_groups_and_split_vertices(tmp_path):
    """Quads are fan-triangulated, duplicated vertices merged, vt/vn ignored, groups kept."""
    lines = ["mtllib x.mtl", "o cube"]
    corners = [(x, y, z) for z in (0, 1) for y in (0, 1) for x in (0, 1)]
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    n = 0
    for q in quads:  # every face gets its own copy of the vertices, as CAD exporters do
        lines += [f"v {c[0]} {c[1]} {c[2]}" for c in (corners[i] for i in q)]
        lines += ["vn 0 0 1", "vt 0 0"]
        lines.append("f " + " ".join(f"{n + k + 1}/1/{len(lines)}" for k in range(4)))
        n += 4
    lines += ["g second", "v 5 5 5", "v 6 5 5", "v 5 6 5", "v 5 5 6"]
    lines += ["f -4 -2 -3", "f -4 -3 -1", "f -4 -1 -2", "f -3 -2 -1"]
    f = tmp_path / "cube.obj"
    f.write_text("\n".join(lines) + "\n")
    part = load_mesh_file(f, collision="convex_groups")
    assert part.solids[0].is_watertight()
    assert part.volume() == pytest.approx(1.0 + 1.0 / 6.0)
    assert [len(p) for p in part.collision] == [8, 4]


def _write_binary_stl(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    with path.open("wb") as fh:
        fh.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for tri in vertices[faces]:
            fh.write(struct.pack("<3f", 0, 0, 0) + tri.astype("<f4").tobytes() + b"\0\0")


def test_binary_stl_round_trip(tmp_path):
    box = box_mesh((10.0, 20.0, 5.0))
    path = tmp_path / "box.stl"
    _write_binary_stl(path, box.vertices, box.faces)
    part = load_mesh_file(path, scale=0.001)
    assert part.solids[0].is_watertight()
    assert part.volume() == pytest.approx(box.volume() * 1e-9, rel=1e-6)
    assert len(part.solids[0].vertices) == 8


def test_ascii_stl(tmp_path):
    box = box_mesh((1.0, 1.0, 1.0))
    body = ["solid box"]
    for tri in box.vertices[box.faces]:
        body += ["facet normal 0 0 0", "outer loop"]
        body += [f"vertex {x} {y} {z}" for x, y, z in tri]
        body += ["endloop", "endfacet"]
    body.append("endsolid box")
    path = tmp_path / "box.stl"
    path.write_text("\n".join(body) + "\n")
    assert load_mesh_file(path).volume() == pytest.approx(8.0)
    path.write_text("solid x\nvertex 1 2\n")
    with pytest.raises(MeshFileError, match="line 2"):
        load_mesh_file(path)
