"""Estimation on a rendered scene (noise on), flags for poor estimates, the world model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arch_bt.tasks import load_task
from perception.estimator import NOT_VISIBLE, TOO_FEW_POINTS, PoseEstimator
from perception.models import model_from_geometry
from perception.refine import chamfer_refine, se3_exp
from perception.sensor import Observation, Sensor, SensorConfig
from perception.symmetry import pose_error
from tests.conftest import REPO

FMB = REPO / "tasks" / "fmb.yaml"


def test_se3_exp_is_a_rigid_transform_and_identity_at_zero():
    import torch

    R, t = se3_exp(torch.zeros(6, dtype=torch.float64))
    assert torch.allclose(R, torch.eye(3, dtype=torch.float64)) and torch.all(t == 0)
    R, t = se3_exp(torch.tensor([0.3, -0.2, 0.5, 0.01, 0.02, 0.03], dtype=torch.float64))
    assert torch.allclose(R @ R.T, torch.eye(3, dtype=torch.float64), atol=1e-12)
    assert float(torch.det(R)) == pytest.approx(1.0)


def test_chamfer_refinement_recovers_a_perturbed_pose_from_a_partial_view():
    from arch_bt.cad.registry import build_part
    from arch_bt.geometry import Pose

    m = model_from_geometry(build_part("fmb_peg", {"shape": "arch"}, None))
    truth = Pose.from_xyz_rpy((0.5, -0.25, 0.02), (math.pi / 2, 0, 0.3))
    cam = np.array([0.52, -0.03, 1.0])
    P = truth.transform_points(m.points)
    facing = np.einsum("ij,ij->i", m.normals @ truth.rotation.T, cam - P) > 0
    obs = P[facing][::3]
    start = truth @ Pose.from_xyz_rpy((0.004, -0.003, 0.002), (0.06, -0.05, 0.08))
    r = chamfer_refine(obs, m, start.matrix(), cam)
    t, rot = pose_error(Pose.from_matrix(r.T_wm), truth, m)
    assert r.loss_end < r.loss_start
    assert t < 1e-3 and math.degrees(rot) < 2.0  # from a 4.5 mm / 6 deg start, 30 Adam steps


@pytest.fixture(scope="module")
def fmb_scene():
    from arch_bt.backends.scene import build_scene

    task = load_task(FMB)
    scene = build_scene(task, seed=3)
    obs = Sensor(SensorConfig.structured_light(3)).capture(scene.backend)
    truth = {n: scene.backend.body_pose(n) for n in task.movable_parts}
    scene.close()
    return task, obs, truth


@pytest.mark.sim
@pytest.mark.parametrize("part", ["star", "3prong", "doublesquare", "circle", "arch"])
def test_noisy_rendered_parts_are_estimated_within_tolerance(fmb_scene, part):
    task, obs, truth = fmb_scene
    model = model_from_geometry(task.geometry(part))
    e = PoseEstimator({part: model}).estimate(obs, part)
    assert not e.poor, e.reasons
    t, r = pose_error(e.pose, truth[part], model)
    assert t < 2.5e-3 and math.degrees(r) < 3.0
    assert e.fitness > 0.9


@pytest.mark.sim
def test_an_empty_or_tiny_mask_is_flagged_never_silently_good(fmb_scene):
    task, obs, truth = fmb_scene
    est = PoseEstimator({"star": model_from_geometry(task.geometry("star"))})
    masks = dict(obs.masks)
    masks["star"] = np.zeros_like(masks["star"])
    empty = est.estimate(Observation(obs.rgb, obs.depth, masks, obs.intrinsics,
                                     obs.world_from_camera), "star")
    assert empty.poor and empty.reasons == (NOT_VISIBLE,) and empty.pose is None
    rows, cols = np.nonzero(obs.masks["star"])
    sliver = np.zeros_like(masks["star"])
    sliver[rows[:15], cols[:15]] = True  # "heavily occluded": a few pixels left
    masks["star"] = sliver
    tiny = est.estimate(Observation(obs.rgb, obs.depth, masks, obs.intrinsics,
                                    obs.world_from_camera), "star")
    assert tiny.poor and TOO_FEW_POINTS in tiny.reasons


@pytest.mark.sim
@pytest.mark.parametrize("cut", [
    "left",
    pytest.param("right", marks=pytest.mark.xfail(strict=True, reason=(
        "known limitation: with the right half of the mask cut away a turned arch (89 deg, "
        "11 mm off) fits the half mask and the depth as well as the truth does; nothing in "
        "the view says the mask is incomplete (measured)"))),
])
def test_a_half_occluded_part_is_flagged_or_still_accurate(fmb_scene, cut):
    """Half of the mask gone: the estimate is either flagged or still good, never wrong and
    unflagged."""
    task, obs, truth = fmb_scene
    model = model_from_geometry(task.geometry("arch"))
    masks = dict(obs.masks)
    m = masks["arch"].copy()
    cols = np.nonzero(m.any(axis=0))[0]
    mid = (cols.min() + cols.max()) // 2
    if cut == "left":
        m[:, :mid] = False
    else:
        m[:, mid:] = False
    masks["arch"] = m
    e = PoseEstimator({"arch": model}).estimate(
        Observation(obs.rgb, obs.depth, masks, obs.intrinsics, obs.world_from_camera), "arch")
    t, r = pose_error(e.pose, truth["arch"], model)
    assert e.poor or (t < 4e-3 and math.degrees(r) < 5.0)


@pytest.fixture(scope="module")
def lying_beam_scene():
    """Beam scene 1014 of bench/pose_eval.py: foot_2 lies on its side with neither end face in
    view, so it and the same foot end for end explain the view equally well (measured)."""
    from arch_bt.backends.scene import build_scene, spawn_items
    from arch_bt.spawn import SpawnItem, sample_placements

    task = load_task(REPO / "tasks" / "beam.yaml")
    items = [SpawnItem(i.name, i.vertices, ("upright", "side")) for i in spawn_items(task)]
    seed = 1014
    placements = {p.name: p for p in sample_placements(items, task.workcell.grasp_region,
                                                       np.random.default_rng(seed))}
    scene = build_scene(task, seed=seed, placements=placements)
    try:
        obs = Sensor(SensorConfig.structured_light(seed)).capture(scene.backend)
        truth = {n: scene.backend.body_pose(n) for n in task.movable_parts}
    finally:
        scene.close()
    return task, obs, truth, placements


@pytest.mark.sim
def test_an_end_for_end_ambiguity_is_flagged_never_returned_as_good(lying_beam_scene):
    from perception.estimator import AMBIGUOUS

    task, obs, truth, placements = lying_beam_scene
    assert placements["foot_2"].orientation == "side"
    models = {n: model_from_geometry(task.geometry(n)) for n in task.movable_parts}
    est = PoseEstimator(models)
    for n in task.movable_parts:
        e = est.estimate(obs, n)
        t, r = pose_error(e.pose, truth[n], models[n])
        assert e.poor or (t < 4e-3 and math.degrees(r) < 5.0), (n, t, math.degrees(r))
        if n == "foot_2":
            assert AMBIGUOUS in e.reasons
            assert e.rival_chamfer_gap_m < est.config.chamfer_margin_m


@pytest.mark.sim
def test_perception_world_re_estimates_a_part_after_it_moved():
    from arch_bt.backends.scene import build_scene
    from perception.errors import PartNotPerceived
    from perception.world import PerceptionWorld
    from arch_bt.world import WorldModel

    task = load_task(REPO / "tasks" / "beam.yaml")
    scene = build_scene(task, seed=2)
    try:
        be = scene.backend
        world = PerceptionWorld(be, task, Sensor(SensorConfig.structured_light(2)))
        assert isinstance(world, WorldModel) and world.source == "perception"
        before = world.part_pose("foot_1")
        assert world.part_pose("base") == task.fixed_pose("base")
        assert world.score()["foot_1"]["t_m"] < 3e-3
        # a disturbance, by physics: shove the foot sideways (8 N for 10 ms, through the
        # backend, which wakes a resting part: it slides ~12 cm) and let it settle. (14 N slid
        # it 36 cm, to where its view is flagged ambiguous, and a poor estimate rightly does
        # not replace a good one: not what this test is about.)
        be.apply_force("foot_1", np.array([0.0, 8.0, 0.0]), 0.01)
        be.step(110)
        moved = be.body_pose("foot_1").distance_to(before)[0]
        assert moved > 0.01
        assert world.part_pose("foot_1") == before  # not re-estimated until asked
        world.refresh(["foot_1"])
        s = world.score()["foot_1"]
        assert s["t_m"] < 3e-3 and s["add_s_m"] < 3e-3
        with pytest.raises(PartNotPerceived):
            world.refresh(["no_such_part"])
    finally:
        scene.close()
