"""Part models (surface samples of the CAD) are built once per process per distinct geometry."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arch_bt.tasks import load_task
from tests.conftest import REPO


def test_a_part_model_is_built_once_per_process_and_equals_a_new_build():
    """Every trial of a suite loads its task anew; the nine Stool models cost seconds a trial."""
    from perception.models import build_model, model_from_geometry

    first = load_task(REPO / "tasks" / "beam.yaml").geometry("leg_1")
    again = replace(first)  # the same content, another object (as a plug-in's CAD may build it)
    assert first is not again
    model = model_from_geometry(first)
    assert model_from_geometry(again) is model
    fresh = build_model(again)
    assert np.array_equal(model.points, fresh.points) and np.array_equal(model.normals, fresh.normals)
    assert (model.z_symmetry_order, model.flip_axis) == (fresh.z_symmetry_order, fresh.flip_axis)
    with pytest.raises(ValueError):
        model.points[0, 0] = 1.0  # shared: read-only
    turned = replace(first, z_symmetry_order=1)  # other content: another model
    assert model_from_geometry(turned) is not model
