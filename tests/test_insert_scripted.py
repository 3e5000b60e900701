"""The scripted compliant INSERT baseline's phases, on hand-built observations (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest

from skills.insert.observation import OBS_DIM
from skills.insert.scripted import ScriptedInsert, SpiralConfig


def obs(h_mm: float = 5.0, fz: float = 0.0, fxy=(0.0, 0.0), xy_mm=(0.0, 0.0)) -> np.ndarray:
    o = np.zeros(OBS_DIM, np.float32)
    o[0:2] = np.asarray(xy_mm) / 5.0
    o[2] = h_mm / 10.0
    o[3] = (h_mm + 50.0) / 50.0
    o[7:10] = (0.0, 0.0, -1.0)
    o[10:12] = np.asarray(fxy) / 20.0
    o[12] = fz / 20.0
    return o


@pytest.fixture
def policy():
    return ScriptedInsert(SpiralConfig(), dt=2 / 125)


def test_it_descends_until_the_surface_pushes_back_then_searches(policy):
    a = policy.act(obs(h_mm=5.0))
    assert policy.phase == "descend" and a[2] < 0
    policy.act(obs(h_mm=0.5, fz=8.0))
    assert policy.phase == "search"


def test_a_drop_below_the_contact_height_starts_the_insertion(policy):
    policy.act(obs(h_mm=0.0, fz=8.0))
    policy.act(obs(h_mm=-1.0, fz=8.0))
    assert policy.phase == "search"
    a = policy.act(obs(h_mm=-2.0, fz=2.0))
    assert policy.phase == "insert" and a[2] == pytest.approx(-1.0)


def test_a_false_drop_that_stops_under_force_goes_back_to_searching(policy):
    c = policy.config
    policy.act(obs(h_mm=0.0, fz=8.0))
    policy.act(obs(h_mm=-2.0, fz=8.0))
    assert policy.phase == "insert"
    for _ in range(int(np.ceil(c.stall_s / policy.dt)) + 1):
        policy.act(obs(h_mm=-2.0, fz=12.0))  # pushing, not moving: on the surface after all
    assert policy.phase == "search"
    assert policy._contact_h == pytest.approx(-0.002)  # re-measured where it stopped


def test_deep_in_the_hole_a_stop_is_not_taken_for_a_false_drop(policy):
    c = policy.config
    policy.act(obs(h_mm=0.0, fz=8.0))
    policy.act(obs(h_mm=-2.0, fz=2.0))
    policy.act(obs(h_mm=-30.0, fz=2.0))
    for _ in range(int(np.ceil(c.stall_s / policy.dt)) + 1):
        policy.act(obs(h_mm=-30.0, fz=12.0))
    assert policy.phase == "insert"


def test_in_the_hole_it_gives_way_to_the_walls(policy):
    policy.act(obs(h_mm=0.0, fz=8.0))
    policy.act(obs(h_mm=-2.0, fz=2.0))
    a = policy.act(obs(h_mm=-10.0, fz=2.0, fxy=(2.0, -1.0)))
    assert a[0] > 0 > a[1]  # moves along the push
    assert a[0] == pytest.approx(2.0 / policy.config.comply_force)


def test_the_normal_force_is_held_near_the_press_force_while_searching(policy):
    c = policy.config
    policy.act(obs(h_mm=0.0, fz=8.0))
    assert policy.act(obs(h_mm=0.0, fz=c.press_force - 2))[2] < 0  # too light: press
    assert policy.act(obs(h_mm=0.0, fz=c.press_force + 6))[2] > 0  # too hard: ease off


def test_the_spiral_widens_from_where_contact_was_made(policy):
    policy.act(obs(h_mm=0.0, fz=8.0, xy_mm=(1.0, 0.0)))
    radii = []
    for _ in range(400):
        policy.act(obs(h_mm=0.0, fz=8.0, xy_mm=(1.0, 0.0)))
        r = policy.config.pitch * policy._theta / (2 * np.pi)
        radii.append(r)
    assert radii[-1] > radii[10] > 0
    assert max(radii) <= policy.config.max_radius + policy.config.pitch
