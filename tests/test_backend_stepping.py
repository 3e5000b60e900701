"""The physics step follows the contact state (arch_bt/backends/stepping.py): the coarse step
runs only in free motion, with nothing but the grasp in contact and nothing near the hand or the
held part; a part other than the held one touched, a held part touching anything, a body near the
hand, or an applied force all keep the validated fine step."""

import numpy as np
import pytest

from arch_bt.geometry import Pose
from skills.cartesian import move_linear
from tests.conftest import box_part

pytestmark = pytest.mark.sim
DOWN = (1.0, 0.0, 0.0, 0.0)


def _count(be, steps=10) -> dict[str, int]:
    before = be.stepping_stats
    be.step(steps)
    after = be.stepping_stats
    return {k: after[k] - before[k] for k in after}


def _coarse(be) -> int:
    return be.workcell.physics.free_substeps


def test_the_shipped_workcell_steps_coarser_only_in_free_motion(backend):
    ph = backend.workcell.physics
    assert ph.substeps == 8 and _coarse(backend) == 4  # 1 ms in contact, 2 ms in free motion


def test_the_empty_arm_in_free_space_runs_the_coarse_step(backend):
    move_linear(backend, Pose((0.45, 0.0, 0.35), DOWN), speed=0.2)
    assert _count(backend) == {"coarse": 10, "fine": 0}


def test_a_part_touching_the_table_awake_keeps_the_fine_step(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    backend.step(2)
    assert not backend.is_resting("peg")  # just dropped: awake, on the table
    assert _count(backend, 2) == {"coarse": 0, "fine": 2}
    backend.step(200)  # at rest, frozen (static): no contact is computed for it any more
    assert backend.is_resting("peg")
    move_linear(backend, Pose((0.45, 0.2, 0.35), DOWN), speed=0.2)
    assert _count(backend)["coarse"] == 10


def test_a_held_part_in_the_air_runs_coarse_and_touching_anything_fine(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.04]), Pose((0.3, 0.3, 0.2)))
    move_linear(backend, Pose((0.45, 0.0, 0.35), DOWN), speed=0.2)
    backend.spawn_in_hand("peg", Pose())  # set-up: the fingers closed on it in the air
    assert backend.gripper_width() < 0.035
    assert _count(backend) == {"coarse": 10, "fine": 0}
    # lowered onto the table: within the guard of it, then touching it
    ee = backend.ee_pose()
    move_linear(backend, Pose((ee.p[0], ee.p[1], 0.055), DOWN), speed=0.1)
    assert _count(backend, 5) == {"coarse": 0, "fine": 5}


def test_a_body_near_the_hand_keeps_the_fine_step(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    backend.step(200)
    assert backend.is_resting("peg")
    move_linear(backend, Pose((0.5, -0.3, 0.115), DOWN), speed=0.2)  # fingertips just above it
    assert _count(backend, 3)["fine"] == 3


def test_an_applied_force_keeps_the_fine_step(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    backend.step(200)
    move_linear(backend, Pose((0.45, 0.2, 0.35), DOWN), speed=0.2)
    backend.apply_force("peg", np.array([0.0, 0.0, 1.0]), 0.02)
    assert _count(backend, 2)["fine"] >= 2
