"""What counts as "inserted": INSERT decides on what the robot knows (its tolerances widened by
the world model's uncertainty about the held part), and a suite scores the trial against ground
truth, whatever the robot booked."""

from __future__ import annotations

import math

import pytest

from arch_bt.geometry import Pose
from arch_bt.suite.episode import truly_assembled
from arch_bt.suite.faults import NoisyWorld
from arch_bt.suite.spec import PoseNoise
from arch_bt.tasks.spec import Tolerances
from arch_bt.world import GroundTruthWorld
from skills.insert.skill import success_tolerances
from tests.conftest import REPO
from tests.test_engine_fakes import FakeBackend

TOL = Tolerances(depth=0.003, lateral=0.002, angle_deg=3.0)


class _Perceived:
    held_pose_uncertainty = (0.004, math.radians(5.0))


def test_with_ground_truth_insert_uses_the_task_tolerances_unchanged():
    assert success_tolerances(TOL, GroundTruthWorld(FakeBackend())) is TOL


def test_with_an_estimated_grasp_lateral_and_angle_widen_by_its_uncertainty_depth_does_not():
    tol = success_tolerances(TOL, _Perceived())
    assert tol.depth == TOL.depth
    assert tol.lateral == pytest.approx(0.006)
    assert tol.angle_deg == pytest.approx(8.0)


def test_a_noisy_world_adds_its_own_noise_bound_to_the_inner_models():
    import numpy as np

    noisy = NoisyWorld(_Perceived(), PoseNoise(translation_mm=2.0, rotation_deg=1.0),
                       np.random.default_rng(0), task=None)
    lat, ang = noisy.held_pose_uncertainty
    assert lat == pytest.approx(0.006) and ang == pytest.approx(math.radians(6.0))


def test_ground_truth_scoring_counts_only_parts_truly_within_tolerance():
    from arch_bt.tasks import load_task

    task = load_task(REPO / "tasks" / "beam.yaml")
    be = FakeBackend(task)
    for p in task.movable_parts:
        be.poses[p] = task.goal_pose(p)
    assert truly_assembled(task, be) == set(task.movable_parts)
    # leg_1 stands 23 mm proud of its socket, with its foot seated on it: the leg is out, the
    # foot is home (a foot's goal follows its leg)
    foot = next(p for p in task.movable_parts if task.part(p).goal.receptacle == "leg_1")
    for p in ("leg_1", foot):
        g = task.goal_pose(p)
        be.poses[p] = Pose(tuple((g.p + [0.0, 0.0, 0.023]).tolist()), g.orientation)
    assert truly_assembled(task, be) == set(task.movable_parts) - {"leg_1"}


@pytest.mark.parametrize("task_name, leg", [("beam", "leg_2"), ("stool", "leg_1")])
def test_a_foot_seated_on_a_leg_inserted_end_for_end_is_home(task_name, leg):
    """A leg is the same object upside down: inserted so, its frame is turned over, and the
    foot's goal it carries must be taken in its other frame (measured: Beam feet seated exactly
    were scored 70 mm off and upside down)."""
    from arch_bt.tasks import load_task

    task = load_task(REPO / "tasks" / f"{task_name}.yaml")
    be = FakeBackend(task)
    for p in task.movable_parts:
        be.poses[p] = task.goal_pose(p)
    flip = task.geometry(leg).flip
    assert flip is not None
    be.poses[leg] = task.goal_pose(leg) @ flip  # the same leg, the same place, end for end
    assert truly_assembled(task, be) == set(task.movable_parts)
