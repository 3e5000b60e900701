"""Closed meshes: volume, watertightness, inertia, and conforming extrusions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arch_bt.cad.fmb import board_holes_mm
from arch_bt.cad.mesh import TriMesh, box_mesh, convex_prism_vertices, extrude_region
from arch_bt.cad.part import PartGeometry
from arch_bt.cad.polygon import area, circle, rectangle
from arch_bt.errors import GeometryError
from arch_bt.geometry import Pose

o3d = pytest.importorskip("open3d")


def _o3d_watertight(m: TriMesh) -> bool:
    om = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.array(m.vertices)),
        o3d.utility.Vector3iVector(np.array(m.faces)),
    )
    return bool(om.is_watertight() and om.is_orientable())


def test_box_volume_bounds_and_pose():
    b = box_mesh((0.1, 0.2, 0.3))
    assert b.is_watertight()
    assert b.volume() == pytest.approx(0.2 * 0.4 * 0.6)
    moved = b.transformed(Pose.from_xyz_rpy((1.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2)))
    lo, hi = moved.bounds()
    assert lo == pytest.approx([0.8, -0.1, -0.3]) and hi == pytest.approx([1.2, 0.1, 0.3])
    assert moved.volume() == pytest.approx(b.volume())


def test_open_or_flipped_meshes_are_not_watertight():
    b = box_mesh((1, 1, 1))
    assert not TriMesh(b.vertices, b.faces[:-1]).is_watertight()
    flipped = b.faces.copy()
    flipped[0] = flipped[0][::-1]
    assert not TriMesh(b.vertices, flipped).is_watertight()
    with pytest.raises(GeometryError):
        TriMesh(b.vertices, b.faces + 100)


def test_mesh_arrays_are_read_only():
    b = box_mesh((1, 1, 1))
    with pytest.raises(ValueError):
        b.vertices[0, 0] = 5.0


def test_merged_keeps_both_shells():
    a = box_mesh((1, 1, 1))
    b = box_mesh((1, 1, 1), Pose((3.0, 0.0, 0.0)))
    m = a.merged([b])
    assert m.is_watertight() and m.volume() == pytest.approx(16.0)


def test_extruded_board_is_conforming_and_watertight():
    outer = rectangle(230.0, 230.0)
    holes = [h for hs in board_holes_mm(1.5).values() for h in hs]
    m = extrude_region(outer, holes, 0.0, 50.0)
    assert m.is_watertight()
    assert _o3d_watertight(m)  # independent check: no T-junctions, consistent orientation
    assert m.volume() == pytest.approx((area(outer) - sum(area(h) for h in holes)) * 50.0, rel=1e-9)


def test_extrude_rejects_empty_height():
    with pytest.raises(GeometryError):
        extrude_region(rectangle(1, 1), (), 1.0, 1.0)


def test_convex_prism_vertices():
    v = convex_prism_vertices(rectangle(2.0, 2.0), -1.0, 1.0)
    assert v.shape == (8, 3) and set(v[:, 2]) == {-1.0, 1.0}


def test_mass_properties_of_a_box_match_the_formula():
    a, b, c = 0.1, 0.2, 0.3  # full sizes
    part = PartGeometry(
        name="box",
        solids=(box_mesh((a / 2, b / 2, c / 2), Pose.from_xyz_rpy((1.0, 2.0, 3.0))),),
        collision=(convex_prism_vertices(rectangle(a, b), -c / 2, c / 2),),
    )
    mass, com, inertia, quat = part.mass_properties(1000.0)
    assert mass == pytest.approx(1000 * a * b * c)
    assert com == pytest.approx([1.0, 2.0, 3.0])
    expected = mass / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    assert np.sort(inertia) == pytest.approx(np.sort(expected))
    assert np.linalg.norm(quat) == pytest.approx(1.0)


def test_mass_properties_of_a_rotated_box_find_its_principal_axes():
    pose = Pose.from_xyz_rpy((0, 0, 0), (0.3, -0.2, 0.7))
    part = PartGeometry(
        name="box", solids=(box_mesh((0.05, 0.1, 0.2), pose),), collision=(np.eye(4, 3),)
    )
    _, _, inertia, q = part.mass_properties(1.0)
    R = Pose((0, 0, 0), q).rotation
    cov_axes = R.T @ pose.rotation  # principal axes expressed in the box frame: a permutation
    assert np.abs(cov_axes).round(6).sum(axis=0) == pytest.approx([1, 1, 1])


def test_cylinder_like_prism_inertia():
    r, h = 0.02, 0.1
    poly = circle(r, 256)
    m = extrude_region(poly, (), -h / 2, h / 2)
    part = PartGeometry("cyl", (m,), (convex_prism_vertices(poly, -h / 2, h / 2),))
    mass, com, inertia, _ = part.mass_properties(1000.0)
    assert com == pytest.approx([0, 0, 0], abs=1e-12)
    assert max(inertia) == pytest.approx(mass * (3 * r * r + h * h) / 12, rel=1e-3)
    assert min(inertia) == pytest.approx(mass * r * r / 2, rel=1e-3)


def test_to_obj_writes_loadable_file(tmp_path):
    from arch_bt.cad.importer import load_mesh_file

    b = box_mesh((0.5, 0.5, 0.5))
    b.to_obj(tmp_path / "box.obj")
    part = load_mesh_file(tmp_path / "box.obj")
    assert part.solids[0].is_watertight() and part.volume() == pytest.approx(1.0)

