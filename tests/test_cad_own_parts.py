"""Bringing one's own parts: mesh units, declared sites, profile extrusions, convex
decomposition that keeps holes, and plug-in CAD kinds; every mistake a located error."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from arch_bt.cad.mesh import extrude_region, section_extent
from arch_bt.cad.polygon import rectangle
from arch_bt.cad.registry import (
    CadKind,
    CadLibrary,
    ParamSpec,
    build_part,
    installed_library,
    plugin_kinds,
    validate_params,
)
from arch_bt.errors import ConfigError, GeometryError
from arch_bt.geometry import Pose
from arch_bt.tasks import load_task

REPO = Path(__file__).resolve().parents[1]
WORKCELL = REPO / "tasks" / "workcells" / "panda_table.yaml"
L_MM = [[0, 0], [30, 0], [30, 10], [10, 10], [10, 30], [0, 30]]


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    """One decomposition cache for the module (CoACD takes seconds a mesh)."""
    monkeypatch.setenv("ARCH_BT_CACHE", str(tmp_path_factory.getbasetemp() / "convex_cache"))


def _task(tmp_path: Path, parts: str, extra: str = "") -> Path:
    f = tmp_path / "task.yaml"
    f.write_text(textwrap.dedent(f"""\
        schema: arch-bt/task/1
        name: own
        workcell: {WORKCELL}
        defaults:
          density: 1200
          friction: 0.8
          tolerances: {{depth: 0.003, lateral: 0.002, angle_deg: 3.0}}
          approach_height: 0.10
        """) + extra + "parts:\n" + textwrap.indent(textwrap.dedent(parts), "  ")
        + "shortest_path:\n  upright: [GRASP, INSERT]\n")
    return f


def _issues(path: Path) -> dict[str, str]:
    """YAML path -> the messages there (one line each)."""
    with pytest.raises(ConfigError) as e:
        load_task(path)
    out: dict[str, str] = {}
    for i in e.value.issues:
        out[i.path] = "\n".join(filter(None, (out.get(i.path), i.message)))
    return out


@pytest.fixture
def meshes(tmp_path: Path) -> Path:
    """A 30 x 30 x 80 mm peg and a 100 x 100 x 50 mm block with a 32 mm hole, OBJ in mm."""
    extrude_region(rectangle(30, 30), (), -40, 40).to_obj(tmp_path / "peg.obj")
    extrude_region(rectangle(100, 100), [rectangle(32, 32)], 0, 50).to_obj(tmp_path / "block.obj")
    return tmp_path


BLOCK = """\
        block:
          cad: {kind: mesh, file: block.obj, units: mm}
          fixed: true
          sites: {hole: {xyz: [0, 0, 0.05]}}
"""


# --- units and size -------------------------------------------------------------------------
def test_a_mesh_needs_its_unit():
    assert "units: missing" in validate_params("mesh", {"file": "x.obj"})[0]
    assert "not both" in validate_params("mesh", {"file": "x.obj", "units": "mm",
                                                  "scale": 0.001})[0]
    assert validate_params("mesh", {"file": "x.obj", "units": "in"}) == []


def test_a_millimetre_file_read_as_metres_is_refused_with_the_reason(meshes):
    f = _task(meshes, BLOCK.replace("units: mm", "units: m"))
    msg = _issues(f)["parts.block.cad"]
    assert "larger than the table" in msg and "units: mm" in msg


def test_a_metre_file_read_as_millimetres_is_refused(meshes):
    f = _task(meshes, BLOCK.replace("units: mm", "scale: 0.000001"))
    assert "far too small" in _issues(f)["parts.block.cad"]


# --- declared sites ---------------------------------------------------------------------------
def test_a_mesh_peg_without_sites_is_a_located_error_not_a_key_error(meshes):
    f = _task(meshes, BLOCK + """\
        peg:
          cad: {kind: mesh, file: peg.obj, units: mm}
          spawn: {orientations: [upright]}
          goal: {receptacle: block, site: hole, depth: 0.03, clearance_mm: 1.0}
        """)
    issues = _issues(f)
    assert "no 'tip' site" in issues["parts.peg"] and "no 'grasp' site" in issues["parts.peg"]
    assert all("KeyError" not in m for m in issues.values())


def test_a_receptacle_without_the_goal_site_says_how_to_declare_it(meshes):
    f = _task(meshes, BLOCK.replace("          sites: {hole: {xyz: [0, 0, 0.05]}}\n", "") + """\
        peg:
          cad: {kind: extrusion, profile_mm: [[0, 0], [30, 0], [30, 30], [0, 30]], length_mm: 80}
          spawn: {orientations: [upright]}
          goal: {receptacle: block, site: hole, depth: 0.03, clearance_mm: 1.0}
        """)
    msg = _issues(f)["parts.peg.goal.site"]
    assert "no site 'hole'" in msg and "declare the hole under the receptacle's sites" in msg


def test_a_mesh_joint_must_state_its_clearance(meshes):
    f = _task(meshes, BLOCK + """\
        peg:
          cad: {kind: mesh, file: peg.obj, units: mm}
          sites: {tip: {xyz: [0, 0, -0.04]}, grasp: {xyz: [0, 0, 0.02]}}
          spawn: {orientations: [upright]}
          goal: {receptacle: block, site: hole, depth: 0.03}
        """)
    assert "goal: clearance_mm" in _issues(f)["parts.peg.goal"]


def test_declared_sites_width_and_symmetry_reach_the_part(meshes):
    f = _task(meshes, BLOCK + """\
        peg:
          cad: {kind: mesh, file: peg.obj, units: mm}
          sites:
            tip: {xyz: [0, 0, -0.04]}
            grasp: {xyz: [0, 0, 0.02], rpy_deg: [0, 0, 90]}
          symmetry: {z_order: 4, flip: true}
          spawn: {orientations: [upright]}
          goal: {receptacle: block, site: hole, depth: 0.03, clearance_mm: 1.0}
        """)
    task = load_task(f)
    peg = task.geometry("peg")
    assert peg.sites["tip"].position == pytest.approx((0, 0, -0.04))
    assert peg.grasp_width == pytest.approx(0.03, abs=1e-6)  # measured across the site's x
    assert (peg.z_symmetry_order, peg.flip_symmetric) == (4, True)
    from arch_bt.tasks.joints import joint_clearance

    assert joint_clearance(task, "peg") == pytest.approx(0.001)


def test_a_grasp_wider_than_the_gripper_is_refused(meshes):
    f = _task(meshes, BLOCK + """\
        peg:
          cad: {kind: mesh, file: block.obj, units: mm}
          sites: {tip: {xyz: [0, 0, 0]}, grasp: {xyz: [0, 0, 0.025]}}
          spawn: {orientations: [upright]}
          goal: {receptacle: block, site: hole, depth: 0.03, clearance_mm: 1.0}
        """)
    assert "the gripper opens" in _issues(f)["parts.peg.sites"]


def test_section_extent_is_the_width_at_the_plane():
    box = extrude_region(rectangle(0.04, 0.02), (), -0.05, 0.05)
    assert section_extent(box, Pose((0, 0, 0.01))) == pytest.approx(0.04)
    turned = Pose.from_xyz_rpy((0, 0, 0.01), (0, 0, np.pi / 2))
    assert section_extent(box, turned) == pytest.approx(0.02)
    assert section_extent(box, Pose((0, 0, 0.2))) is None  # the plane misses it


# --- profile extrusion ------------------------------------------------------------------------
def test_an_extruded_profile_has_exact_pieces_volume_and_sites():
    g = build_part("extrusion", {"profile_mm": L_MM, "length_mm": 80})
    area_mm2 = 30 * 10 + 10 * 20
    assert g.volume() == pytest.approx(area_mm2 * 80e-9)
    assert len(g.collision) == 2  # the L: two convex prisms, no hull over the notch
    assert g.sites["tip"].position == pytest.approx((0, 0, -0.04))
    assert g.grasp_width == pytest.approx(0.03)


def test_a_tube_keeps_its_bore():
    g = build_part("extrusion", {"profile_mm": [[0, 0], [40, 0], [40, 40], [0, 40]],
                                 "holes_mm": [[[10, 10], [30, 10], [30, 30], [10, 30]]],
                                 "length_mm": 50})
    assert g.volume() == pytest.approx((1600 - 400) * 50e-9)
    from scipy.spatial import Delaunay

    bore = np.array([[0, 0, z] for z in np.linspace(-0.02, 0.02, 5)])
    assert not any(Delaunay(p).find_simplex(bore).max() >= 0 for p in g.collision)


def test_extrusion_block_has_the_profile_hole_at_the_clearance():
    b = build_part("extrusion_block", {"profile_mm": L_MM, "clearance_mm": 0.5})
    from scipy.spatial import Delaunay

    hulls = [Delaunay(p) for p in b.collision]
    # the L's own outline (centred) fits; a point 1 mm outside the L's outer edge is material
    inside = np.array([[-0.0148, -0.0148, 0.025], [0.0148, -0.0098, 0.01]])
    outside = np.array([[0.0163, -0.0148, 0.025]])
    assert not any(h.find_simplex(inside).max() >= 0 for h in hulls)
    assert any(h.find_simplex(outside)[0] >= 0 for h in hulls)
    assert b.sites["hole"].position == pytest.approx((0, 0, 0.05))


@pytest.mark.parametrize("params, fragment", [
    ({"profile_mm": [[0, 0], [1, 0]], "length_mm": 10}, "at least 3"),
    ({"profile_mm": [[0, 0], [1, "a"], [1, 1]], "length_mm": 10}, "profile_mm[1]"),
    ({"profile_mm": L_MM}, "missing required parameter 'length_mm'"),
])
def test_bad_profiles_are_refused_before_building(params, fragment):
    assert any(fragment in m for m in validate_params("extrusion", params))


def test_a_self_crossing_profile_is_refused_with_a_located_error(tmp_path):
    f = _task(tmp_path, """\
        block:
          cad: {kind: extrusion_block, profile_mm: [[0, 0], [40, 0], [10, 30], [30, 30]]}
          fixed: true
        """)
    assert "not a simple polygon" in _issues(f)["parts.block.cad"]


# --- convex decomposition ----------------------------------------------------------------------
def test_auto_collision_keeps_a_convex_mesh_whole_and_cuts_a_holed_one(meshes):
    lib = installed_library()
    peg = lib.build_part("mesh", {"file": "peg.obj", "units": "mm"}, meshes)
    block = lib.build_part("mesh", {"file": "block.obj", "units": "mm"}, meshes)
    assert len(peg.collision) == 1 and len(block.collision) >= 4
    hull = lib.build_part("mesh", {"file": "block.obj", "units": "mm",
                                   "collision": "convex_hull"}, meshes)
    assert len(hull.collision) == 1  # asked for: the hole is filled


def test_the_decomposition_is_cached_and_a_corrupt_cache_rebuilt(meshes, tmp_path, monkeypatch):
    from arch_bt.cad.convex import cache_dir, decompose_mesh
    from arch_bt.cad.importer import load_mesh_file

    monkeypatch.setenv("ARCH_BT_CACHE", str(tmp_path / "own_cache"))
    mesh = load_mesh_file(meshes / "block.obj", scale=0.001, collision="static_trimesh").solids[0]
    first = decompose_mesh(mesh)
    second = decompose_mesh(mesh)
    assert not first.cached and second.cached and second.seconds < 1.0
    assert [p.tolist() for p in first.pieces] == [p.tolist() for p in second.pieces]
    (f,) = cache_dir().glob("*.npz")
    f.write_bytes(b"not a zip")
    third = decompose_mesh(mesh)
    assert not third.cached and len(third.pieces) == len(first.pieces)


def test_a_decomposition_that_fills_a_hole_is_refused(meshes, monkeypatch):
    import coacd

    from arch_bt.cad.convex import decompose_mesh
    from arch_bt.cad.importer import load_mesh_file

    mesh = load_mesh_file(meshes / "block.obj", scale=0.001, collision="static_trimesh").solids[0]
    monkeypatch.setattr(coacd, "run_coacd", lambda m, **kw: [(np.asarray(mesh.vertices),
                                                                np.zeros((0, 3), int))])
    with pytest.raises(GeometryError, match="adds material"):
        decompose_mesh(mesh, cache=False)


# --- plug-ins ---------------------------------------------------------------------------------
PLUGIN = '''
from arch_bt.cad.registry import CadKind, ParamSpec
from arch_bt.cad.extrusion import extruded_part

def _square_peg(side_mm, length_mm):
    s = side_mm
    return extruded_part([[0, 0], [s, 0], [s, s], [0, s]], length_mm, z_symmetry_order=4,
                         name="square_peg")

def cad_kinds():
    return [CadKind("square_peg", _square_peg,
                    {"side_mm": ParamSpec(float, 30.0, lo=0.0, lo_open=True),
                     "length_mm": ParamSpec(float, 80.0, lo=0.0, lo_open=True)},
                    "a square peg (plug-in)")]
'''


def test_a_task_file_plugin_adds_a_kind(tmp_path):
    (tmp_path / "my_kinds.py").write_text(PLUGIN)
    f = _task(tmp_path, """\
        block:
          cad: {kind: extrusion_block, profile_mm: [[0, 0], [30, 0], [30, 30], [0, 30]]}
          fixed: true
        peg:
          cad: {kind: square_peg, side_mm: 30}
          spawn: {orientations: [upright]}
          goal: {receptacle: block, site: hole, depth: 0.03}
        """, extra="plugins: [my_kinds.py]\n")
    task = load_task(f)
    assert task.geometry("peg").name == "square_peg"
    assert task.geometry("peg").z_symmetry_order == 4
    assert "square_peg" not in installed_library().kinds  # only this task's library


def test_plugin_mistakes_are_located(tmp_path):
    (tmp_path / "dup.py").write_text(PLUGIN.replace('"square_peg", _square_peg',
                                                    '"fmb_peg", _square_peg'))
    (tmp_path / "none.py").write_text("x = 1\n")
    f = _task(tmp_path, """\
        block:
          cad: {kind: fmb_board}
          fixed: true
        """, extra="plugins: [missing.py, dup.py, none.py, no.such.module]\n")
    issues = _issues(f)
    assert "plug-in file not found: 'missing.py'" in issues["plugins[0]"]
    assert "'fmb_peg' is already registered" in issues["plugins[1]"]
    assert "defines no cad_kinds() function" in issues["plugins[2]"]
    assert "cannot be imported" in issues["plugins[3]"]


def test_cad_kinds_lists_shipped_and_plugin_kinds(tmp_path, capsys):
    from arch_bt.cli import main

    (tmp_path / "my_kinds.py").write_text(PLUGIN)
    assert main(["cad", "kinds", "--plugin", str(tmp_path / "my_kinds.py")]) == 0
    out = capsys.readouterr().out
    for kind in ("fmb_peg", "mesh", "extrusion", "extrusion_block", "square_peg"):
        assert f"\n{kind}" in "\n" + out
    assert "units (str, default None): one of m, cm, mm, in" in out


def test_a_library_refuses_what_is_not_a_kind():
    with pytest.raises(GeometryError, match="must return CadKind"):
        CadLibrary({}).extended([object()], "plug-in 'x'")
    k = CadKind("k", lambda: None, {"a": ParamSpec(float, 1.0)})
    with pytest.raises(GeometryError, match="already registered"):
        CadLibrary({}).extended([k, k], "plug-in 'y'")
    assert plugin_kinds  # the public entry of plug-in loading


def test_a_hole_filled_by_a_hull_is_refused_at_load(meshes):
    f = _task(meshes, BLOCK.replace("units: mm}", "units: mm, collision: convex_hull}") + """\
        peg:
          cad: {kind: mesh, file: peg.obj, units: mm}
          sites: {tip: {xyz: [0, 0, -0.04]}, grasp: {xyz: [0, 0, 0.02]}}
          spawn: {orientations: [upright]}
          goal: {receptacle: block, site: hole, depth: 0.03, clearance_mm: 1.0}
        """)
    msg = _issues(f)["parts.peg.goal.site"]
    assert "overlaps 'block'" in msg and "the hole is filled" in msg and "collision: auto" in msg


def test_a_mesh_is_re_framed_by_origin_and_rpy(meshes):
    lib = installed_library()
    g = lib.build_part("mesh", {"file": "block.obj", "units": "mm", "origin": [0, 0, 50],
                                "rpy_deg": [0, 180, 0], "collision": "convex_hull"}, meshes)
    lo, hi = g.bounds()  # the block's top face is now the part's z = 0, its bottom at +50 mm
    assert lo == pytest.approx([-0.05, -0.05, 0.0]) and hi == pytest.approx([0.05, 0.05, 0.05])


def test_an_unset_variable_in_a_mesh_path_is_a_located_error(meshes, monkeypatch):
    monkeypatch.delenv("MY_MESHES", raising=False)
    f = _task(meshes, BLOCK.replace("file: block.obj", 'file: "${MY_MESHES}/block.obj"'))
    assert "environment variable MY_MESHES is not set" in _issues(f)["parts.block.cad"]
    monkeypatch.setenv("MY_MESHES", str(meshes))
    assert load_task(f).geometry("block").sites["hole"].position == pytest.approx((0, 0, 0.05))


FMB_CAD = Path("/work/shared/fmb_cad")


@pytest.mark.skipif(not (FMB_CAD / "board.obj").is_file(), reason="FMB CAD folder not present")
def test_the_real_fmb_task_loads_and_every_peg_fits_its_hole(monkeypatch):
    """tasks/fmb_real.yaml: the real meshes; the hole probe (run at load) checks each peg at
    its goal against the board's triangle mesh, so a wrong site or yaw fails here."""
    monkeypatch.setenv("FMB_CAD", str(FMB_CAD))
    task = load_task(REPO / "tasks" / "fmb_real.yaml")
    assert task.geometry("board").static_trimesh
    for peg in task.movable_parts:
        g = task.geometry(peg)
        assert 0.01 < g.grasp_width < 0.08, peg  # measured from the mesh, fits the gripper
        goal = task.goal_pose(peg)
        tip = goal @ g.sites["tip"]
        assert tip.position[2] == pytest.approx(task.fixed_pose("board").position[2], abs=1e-6)
