"""The table as a constraint on estimates (perception.support): a free part estimated sunk into
the table top is lifted onto it; one floating with nothing under it is lowered onto it; one
that may rest on another body is left where the camera put it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arch_bt.geometry import Pose
from arch_bt.tasks import load_task
from perception.models import model_from_geometry
from perception.support import TOLERANCE, Box, lowest_point_z, onto_table
from tests.conftest import REPO


@pytest.fixture(scope="module")
def leg() -> np.ndarray:
    task = load_task(REPO / "tasks" / "stool.yaml")
    return model_from_geometry(task.geometry("leg_1")).points


def _standing(points, x=0.5, y=-0.4) -> Pose:
    """The leg upright with its lowest point on the table top."""
    p = Pose((x, y, 0.0), (0.0, 0.0, 0.24, 0.97))
    return Pose((x, y, -lowest_point_z(p, points)), p.orientation)


def _up(p: Pose, dz: float) -> Pose:
    return Pose((p.position[0], p.position[1], p.position[2] + dz), p.orientation)


def test_an_estimate_sunk_into_the_table_is_lifted_straight_up_onto_it(leg):
    """Measured on the Stool: a leg standing on the table estimated 32 mm too low."""
    rest = _standing(leg)
    moved, dz = onto_table(_up(rest, -0.032), leg, [])
    assert dz == pytest.approx(0.032, abs=1e-9)
    assert moved.distance_to(rest)[0] < 1e-9 and moved.orientation == rest.orientation


def test_a_floating_estimate_with_nothing_under_it_is_lowered_onto_the_table(leg):
    """... and 17 to 32 mm too high, not flagged poor."""
    rest = _standing(leg)
    elsewhere = Box(np.array([0.8, 0.2, 0.0]), np.array([0.9, 0.3, 0.05]))
    moved, dz = onto_table(_up(rest, 0.017), leg, [elsewhere])
    assert dz == pytest.approx(-0.017, abs=1e-9) and moved.distance_to(rest)[0] < 1e-9


def test_a_floating_estimate_over_another_body_is_left_alone(leg):
    """It may rest on that body (a peg standing in the fixture, a part on another part)."""
    rest = _standing(leg)
    under = Box(np.array([0.45, -0.45, 0.0]), np.array([0.55, -0.35, 0.03]))
    high = _up(rest, 0.03)
    assert onto_table(high, leg, [under]) == (high, 0.0)


def test_a_part_within_the_tolerance_of_the_table_is_left_alone(leg):
    rest = _standing(leg)
    for dz in (0.0, -TOLERANCE / 2, TOLERANCE / 2):
        p = _up(rest, dz)
        assert onto_table(p, leg, []) == (p, 0.0)


def test_a_tilted_part_is_moved_by_its_lowest_point(leg):
    lying = Pose((0.5, -0.4, 0.0), (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)))
    moved, dz = onto_table(lying, leg, [])
    assert dz > 0 and lowest_point_z(moved, leg) == pytest.approx(0.0, abs=1e-9)
