"""A held part is tracked by kinematics; a released part stays where the hand left it."""

import numpy as np
import pytest

from arch_bt.backends.scene import build_scene
from arch_bt.geometry import Pose
from arch_bt.tasks import load_task
from perception.world import PerceptionWorld
from skills.cartesian import move_linear
from tests.conftest import REPO

pytestmark = pytest.mark.sim


def test_held_part_follows_the_hand_and_stays_where_released():
    task = load_task(REPO / "tasks" / "beam.yaml")
    scene = build_scene(task, seed=0)
    try:
        be = scene.backend
        world = PerceptionWorld(be, task)
        est0 = world.part_pose("leg_1")
        world.state.held = "leg_1"  # as GRASP books it, right after re-estimating
        ee0 = be.ee_pose()
        up = Pose(tuple((ee0.p + [0.0, 0.05, 0.1]).tolist()), ee0.orientation)
        move_linear(be, up, speed=0.2)
        moved = world.part_pose("leg_1")
        expect = be.ee_pose() @ (ee0.inverse() @ est0)
        assert moved.distance_to(expect)[0] < 1e-9
        assert np.linalg.norm(moved.p - est0.p) > 0.08  # it moved with the hand, not the estimate
        world.state.held = None
        move_linear(be, ee0, speed=0.2)
        assert world.part_pose("leg_1").distance_to(moved)[0] < 1e-3  # frozen at release
        world.refresh(["leg_1"])  # a new estimate replaces the kinematic one
        assert world.part_pose("leg_1").distance_to(moved)[0] > 1e-3
    finally:
        scene.close()


def test_a_poor_estimate_does_not_replace_a_good_one():
    # A Beam leg half hidden by the closing fingers was estimated 48 mm into the table (flagged
    # poor); it replaced the good estimate, GRASP booked the grasp from it, and INSERT then
    # "seated" a leg that stood 23 mm proud and tilted 14 deg.
    from perception.estimator import PoseEstimate

    task = load_task(REPO / "tasks" / "beam.yaml")
    scene = build_scene(task, seed=0)
    try:
        world = PerceptionWorld(scene.backend, task)
        good = world.part_pose("leg_1")
        sunk = Pose(tuple((good.p - [0.0, 0.0, 0.048]).tolist()), good.orientation)
        estimate = world.estimator.estimate
        world.estimator.estimate = lambda obs, n: (PoseEstimate(
            n, sunk, 0.3, 0.004, 0.4, 120, True, ("low fitness",), 0.01) if n == "leg_1"
            else estimate(obs, n))
        world.refresh(["leg_1"])
        assert not world.seen("leg_1")
        assert world.part_pose("leg_1").distance_to(good)[0] < 1e-9
        assert world.estimate("leg_1").poor is False
    finally:
        scene.close()


def _first_leg_estimate_made(reasons, fitness):
    """An estimator patch: leg_1's first estimate comes back poor for ``reasons``, the others
    as the camera gives them; returns the patch and the list of frames leg_1 was estimated in."""
    from dataclasses import replace

    frames = []

    def patch(real):
        def estimate(obs, n):
            e = real(obs, n)
            if n != "leg_1":
                return e
            frames.append(obs)
            return replace(e, poor=True, reasons=reasons, fitness=fitness) if len(frames) == 1 else e
        return estimate
    return patch, frames


def test_a_poor_estimate_in_clear_view_is_looked_at_again_and_the_better_frame_kept():
    """The sensor's noise differs per frame: an upright FMB squarecircle estimated upside down in
    the first frame (low fitness, inconsistent view, ambiguous) was right in the next."""
    from arch_bt.reasons import Reason

    task = load_task(REPO / "tasks" / "beam.yaml")
    scene = build_scene(task, seed=0)
    try:
        world = PerceptionWorld(scene.backend, task)
        assert not world.estimate("leg_1").poor  # this view of leg_1 is a good one
        patch, frames = _first_leg_estimate_made((Reason.LOW_FITNESS,), 0.3)
        world.estimator.estimate = patch(world.estimator.estimate)
        before = world.frames
        world.refresh(["leg_1"])
        assert len(frames) == 2 and frames[0] is not frames[1]  # a second, new frame
        assert world.frames == before + 2
        assert not world.estimate("leg_1").poor and world.seen("leg_1")
    finally:
        scene.close()


def test_an_estimate_poor_only_for_being_ambiguous_is_not_looked_at_again():
    """A part lying on its side with neither end face in view is always ambiguous: another frame
    would not tell, and every refresh would pay for it."""
    from arch_bt.reasons import Reason

    task = load_task(REPO / "tasks" / "beam.yaml")
    scene = build_scene(task, seed=0)
    try:
        world = PerceptionWorld(scene.backend, task)
        patch, frames = _first_leg_estimate_made((Reason.AMBIGUOUS,), 0.9)
        world.estimator.estimate = patch(world.estimator.estimate)
        before = world.frames
        world.refresh(["leg_1"])
        assert len(frames) == 1 and world.frames == before + 1
    finally:
        scene.close()
