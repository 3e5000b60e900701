"""Symmetry: measured from the shape, symmetry-aware errors, canonicalisation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from arch_bt.cad.registry import build_part
from arch_bt.geometry import Pose
from perception.models import model_from_geometry
from perception.symmetry import (add_s, alternative_maps, canonicalize, is_symmetry,
                                 measure_point_symmetry, nearest_equivalent, pose_error,
                                 with_true_symmetry)


def peg(shape):
    return model_from_geometry(build_part("fmb_peg", {"shape": shape}, None))


@pytest.mark.parametrize("shape, order, flips", [
    ("hexagon", 6, True), ("circle", 0, True), ("rectangle", 2, True), ("squarecircle", 1, False),
    ("3prong", 3, False), ("star", 5, True),  # the star's mirror axis is its y axis, not x
])
def test_symmetry_is_measured_from_the_shape(shape, order, flips):
    m = peg(shape)
    assert m.z_symmetry_order == order
    assert m.flip_symmetric is flips


@pytest.mark.parametrize("shape, turn_deg", [("hexagon", 60), ("rectangle", 180), ("star", 72),
                                              ("3prong", 120), ("circle", 37)])
def test_a_symmetric_turn_is_no_error(shape, turn_deg):
    m = peg(shape)
    truth = Pose.from_xyz_rpy((0.5, -0.2, 0.05), (0.3, -0.2, 1.0))
    c = m.centre
    about = Pose(tuple(c)) @ Pose.from_xyz_rpy((0, 0, 0), (0, 0, math.radians(turn_deg))) @ \
        Pose(tuple(-c))
    est = truth @ about
    t, r = pose_error(est, truth, m)
    assert t < 1e-9 and r < 1e-6
    assert add_s(est, truth, m) < m.spacing_m  # sample-to-sample distance only


def test_an_asymmetric_turn_is_an_error():
    m = peg("squarecircle")
    truth = Pose.from_xyz_rpy((0.5, -0.2, 0.05))
    est = truth @ Pose.from_xyz_rpy((0, 0, 0), (0, 0, math.pi))
    assert math.degrees(pose_error(est, truth, m)[1]) == pytest.approx(180, abs=1e-6)


def test_canonicalize_reports_the_equivalent_nearest_the_world_axes():
    m = peg("hexagon")
    est = Pose.from_xyz_rpy((0.4, 0.0, 0.05), (0, 0, math.radians(200)))
    can = canonicalize(est, m)
    assert math.degrees(can.distance_to(Pose(can.position))[1]) <= 30 + 1e-6
    assert pose_error(can, est, m) == pytest.approx((0.0, 0.0), abs=1e-9)
    ref = Pose(orientation=tuple(Pose.from_xyz_rpy((0, 0, 0), (0, 0, math.radians(70))).orientation))
    assert math.degrees(canonicalize(est, m, ref).distance_to(ref)[1]) == pytest.approx(10, abs=1e-6)


def test_continuous_symmetry_closed_form_matches_a_search():
    m = peg("circle")
    est = Pose.from_xyz_rpy((0, 0, 0), (0.4, 0.1, 2.0))
    ref = np.eye(3)
    best = nearest_equivalent(est, ref, 0, m.flip_axis, m.centre)
    search = min(math.degrees(Pose.from_xyz_rpy((0, 0, 0), (0.4, 0.1, 2.0 + a)).distance_to(Pose())[1])
                 for a in np.radians(np.arange(0, 360, 0.25)))
    assert math.degrees(best.distance_to(Pose(best.position))[1]) <= search + 1e-3


def _turn(model, R):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = model.centre - R @ model.centre
    return T


HALF_TURN_Y = np.diag([-1.0, 1.0, -1.0])


@pytest.mark.parametrize("shape", ["star", "arch"])
def test_the_half_turn_about_y_is_declared_and_agrees_with_the_points(shape):
    geom = build_part("fmb_peg", {"shape": shape}, None)
    assert geom.flip_symmetric and geom.flip_axis_deg == 90.0  # about part y
    assert np.allclose(geom.flip.rotation, HALF_TURN_Y)
    declared = model_from_geometry(geom, detect_symmetry=False)
    assert declared.flip_axis == pytest.approx(math.pi / 2)
    m = replace(declared, flip_axis=None)  # as the CAD used to declare it
    assert is_symmetry(m, _turn(m, HALF_TURN_Y))
    assert not is_symmetry(m, _turn(m, np.diag([1.0, -1.0, -1.0])))  # about x: not
    order, flip = measure_point_symmetry(m)
    assert order == {"star": 5, "arch": 1}[shape] and flip is not None  # one of its axes
    fixed = with_true_symmetry(m)
    truth = Pose.from_xyz_rpy((0.5, -0.2, 0.02), (math.pi / 2, 0.1, 0.7))
    est = truth @ Pose.from_matrix(_turn(m, HALF_TURN_Y))
    for model in (fixed, declared):
        t, r = pose_error(est, truth, model)
        assert t < 1e-9 and r < 1e-6  # the same surface: no error
    assert math.degrees(pose_error(est, truth, m)[1]) == pytest.approx(180, abs=1e-6)


def test_point_measured_symmetry_agrees_with_the_mesh_for_every_fmb_peg():
    for shape in ("hexagon", "star", "squarecircle", "3prong", "circle", "oval", "arch",
                  "doublesquare", "rectangle"):
        m = peg(shape)
        order, flip = measure_point_symmetry(m)
        assert order == m.z_symmetry_order, shape
        assert (flip is None) == (m.flip_axis is None), shape


def test_look_alikes_are_the_flips_the_shape_lacks():
    foot = model_from_geometry(build_part("beam_foot", {}, None))
    alts = alternative_maps(foot)
    # end for end (a half turn about a horizontal axis) and a turn by half the 4-fold step
    angles = sorted(round(math.degrees(Pose.from_matrix(A).distance_to(Pose())[1])) for A in alts)
    assert angles == [45, 180]
    assert all(not is_symmetry(foot, _turn(foot, A[:3, :3])) for A in alts)
    assert alternative_maps(peg("circle")) == []  # every half turn of a cylinder is a symmetry
    assert len(alternative_maps(peg("squarecircle"))) == 3  # x, y and z half turns all differ
