"""docs/own_parts.md, run as written: a user's OBJ peg and one-hole block (millimetres) become
a validated task, a render and an INSERT benchmark with nothing but that page.

The task file is the page's first YAML block and the commands are its bash block, so the page
cannot drift from the code. The meshes are the ones the page describes, written here as a CAD
tool would export them (OBJ, millimetres)."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from arch_bt.cad.mesh import extrude_region
from arch_bt.cad.polygon import rectangle

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "own_parts.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", DOC.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A folder laid out as the page says: my_parts/ beside the repository's tasks/."""
    root = tmp_path_factory.mktemp("user")
    (root / "tasks").symlink_to(REPO / "tasks")
    meshes = root / "my_parts" / "meshes"
    meshes.mkdir(parents=True)
    # peg: 30 x 30 mm, 80 mm long, origin at its centre; block: 100 x 100 x 50 mm, a 32 x 32 mm
    # through-hole, origin at the centre of its bottom face (the page's section 1)
    extrude_region(rectangle(30, 30), (), -40, 40).to_obj(meshes / "peg.obj")
    extrude_region(rectangle(100, 100), [rectangle(32, 32)], 0, 50).to_obj(meshes / "block.obj")
    (root / "my_parts" / "task.yaml").write_text(_blocks("yaml")[0])
    return root


@pytest.fixture(scope="module")
def env(project, tmp_path_factory) -> dict:
    import os

    cache = tmp_path_factory.mktemp("cache")  # the decomposition cache, shared by this module
    return {**os.environ, "ARCH_BT_CACHE": str(cache),
            "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}


def _run(line: str, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    argv = shlex.split(line.split("#")[0])
    if argv[0] == "python":
        argv[0] = sys.executable
        argv[1] = str(REPO / argv[1])  # bench/ lives in the repository
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


def _commands() -> list[str]:
    return [ln for ln in _blocks("bash")[0].splitlines() if ln.strip()]


def test_the_page_validates_its_task_and_lists_the_kinds(project, env):
    for line in _commands()[:3]:  # cad kinds, task validate, task show
        r = _run(line, project, env)
        assert r.returncode == 0, (line, r.stdout, r.stderr)
    out = _run(_commands()[0], project, env).stdout
    assert "mesh:" in out and "units" in out and "extrusion:" in out


def test_the_block_keeps_its_hole_and_the_peg_its_sites(project, env, monkeypatch):
    from arch_bt.cad.convex import hull_volume
    from arch_bt.tasks import load_task

    monkeypatch.setenv("ARCH_BT_CACHE", env["ARCH_BT_CACHE"])
    task = load_task(project / "my_parts" / "task.yaml")
    peg, block = task.geometry("peg"), task.geometry("block")
    assert len(peg.collision) == 1  # convex: one hull
    assert peg.grasp_width == pytest.approx(0.030, abs=1e-6)  # measured at the grasp site
    assert peg.z_symmetry_order == 4 and peg.flip_symmetric
    assert len(block.collision) > 1  # decomposed, not one hull
    total = sum(hull_volume(p) for p in block.collision)
    assert total == pytest.approx(block.volume(), rel=0.05)
    # hole probe: a 30 mm peg's section fits down the hole's axis, and material is where it was
    from scipy.spatial import Delaunay

    hulls = [Delaunay(p) for p in block.collision]
    g = np.linspace(-0.0145, 0.0145, 5)
    pin = np.array([(x, y, z) for x in g for y in g for z in np.linspace(0.001, 0.049, 9)])
    assert not any(h.find_simplex(pin).max() >= 0 for h in hulls), "the hole is filled"
    wall = np.array([[0.03, 0.0, 0.025], [0.0, -0.04, 0.01], [0.045, 0.045, 0.049]])
    assert all(any(h.find_simplex(w[None])[0] >= 0 for h in hulls) for w in wall)
    # the goal: the peg's tip 30 mm down the hole
    goal = task.goal_pose("peg")
    tip = goal @ peg.sites["tip"]
    hole = task.fixed_pose("block") @ block.sites["hole"]
    assert np.allclose(tip.position, np.asarray(hole.position) - [0, 0, 0.030], atol=1e-9)


@pytest.mark.sim
def test_the_page_renders_and_benchmarks_insert(project, env):
    render, bench = _commands()[3], _commands()[4]
    r = _run(render, project, env)
    assert r.returncode == 0, r.stderr
    png = project / "my_parts" / "render.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the page's benchmark, at CI size: 3 trials at the perfect goal
    r = _run(bench.replace("--trials 20", "--trials 3").replace("--noise 0 2", "--noise 0"),
             project, env)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((project / "my_parts" / "insert_eval.json").read_text())
    (row,) = doc["rows"]
    assert row["case"] == "my_peg/peg" and row["clearance_mm"] == 1.0  # as the goal states
    res = row["results"]["scripted"]
    assert res["n"] == 3 and res["ok"] >= 2, res  # 1 mm clearance, exact goal: it goes in
