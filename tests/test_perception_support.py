"""The table as a constraint on estimates: a part estimated sunk into the table top is lifted
onto it (perception.support); a part on or above it is left alone."""

from __future__ import annotations

import math

import pytest

from arch_bt.geometry import Pose
from arch_bt.tasks import load_task
from perception.models import model_from_geometry
from perception.support import SINK_TOLERANCE, lift_out_of_table, lowest_point_z
from tests.conftest import REPO


@pytest.fixture(scope="module")
def leg():
    task = load_task(REPO / "tasks" / "stool.yaml")
    return model_from_geometry(task.geometry("leg_1"))


def _standing(model) -> Pose:
    """The leg upright with its lowest point on the table top."""
    p = Pose((0.5, -0.4, 0.0), (0.0, 0.0, 0.24, 0.97))
    z = lowest_point_z(p, model)
    return Pose((0.5, -0.4, -z), p.orientation)


def test_an_estimate_sunk_into_the_table_is_lifted_straight_up_onto_it(leg):
    """Measured on the Stool: a leg standing on the table estimated 32 mm too low."""
    rest = _standing(leg)
    sunk = Pose((rest.position[0], rest.position[1], rest.position[2] - 0.032), rest.orientation)
    lifted, dz = lift_out_of_table(sunk, leg)
    assert dz == pytest.approx(0.032, abs=1e-9)
    assert lifted.distance_to(rest)[0] < 1e-9 and lifted.orientation == sunk.orientation


def test_a_part_on_or_above_the_table_is_left_alone(leg):
    rest = _standing(leg)
    for dz in (0.0, -SINK_TOLERANCE / 2, 0.017):  # on it, within the noise, floating
        p = Pose((rest.position[0], rest.position[1], rest.position[2] + dz), rest.orientation)
        assert lift_out_of_table(p, leg) == (p, 0.0)


def test_a_tilted_part_is_lifted_by_its_lowest_point(leg):
    lying = Pose((0.5, -0.4, 0.0), (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)))
    lifted, dz = lift_out_of_table(lying, leg)
    assert dz > 0 and lowest_point_z(lifted, leg) == pytest.approx(0.0, abs=1e-9)
