"""Shared fixtures. Each test owns its simulator: no physics client is shared between tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent


def bench_module(name: str):
    """A script of bench/ (not a package) imported as a module, for its tests."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, REPO / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
WORKCELL = REPO / "tasks" / "workcells" / "panda_table.yaml"
FMB_CAD = REPO.parent / "shared" / "fmb_cad"  # external test data; never needed at run time


@pytest.fixture
def workcell():
    from arch_bt.workcell import load_workcell

    return load_workcell(WORKCELL)


@pytest.fixture
def backend(workcell):
    from arch_bt.backends.pybullet import PyBulletBackend

    be = PyBulletBackend(workcell)
    yield be
    be.close()


def box_part(half_extents, name: str = "box"):
    """A convex box PartGeometry with a grasp site at its centre."""
    from arch_bt.cad.mesh import box_mesh
    from arch_bt.cad.part import PartGeometry
    from arch_bt.geometry import Pose

    h = np.asarray(half_extents, float)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    return PartGeometry(name=name, solids=(box_mesh(h),), collision=(corners,),
                        analytic_volume=float(np.prod(2 * h)),
                        sites={"grasp": Pose(), "tip": Pose((0, 0, -h[2]))},
                        grasp_width=float(2 * h[0]))
