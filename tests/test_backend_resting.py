"""Resting parts are static until something moving comes near (arch_bt/backends/resting.py).

The contract: freezing never moves a part; a mover (the hand, a held or falling part, an
applied force) always finds the part dynamic again before it can touch it; and freezing makes the
loaded workcells step several times faster."""

import numpy as np
import pytest

from arch_bt.backends.pybullet import PyBulletBackend
from arch_bt.geometry import Pose
from skills.cartesian import ForceGuard, move_linear
from tests.conftest import box_part

pytestmark = pytest.mark.sim
DOWN = (1.0, 0.0, 0.0, 0.0)


def _rest(backend, name, steps=100):
    backend.step(steps)
    assert backend.is_resting(name)


def test_a_part_at_rest_is_frozen_without_moving(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    backend.step(60)
    before = backend.body_pose("peg")
    _rest(backend, "peg")
    after = backend.body_pose("peg")
    dt, dr = before.distance_to(after)
    assert dt < 2e-4 and dr < 2e-3  # it had stopped; being frozen moved it no further
    backend.step(200)
    assert backend.body_pose("peg") == after  # frozen: exactly where it was


def test_the_hand_wakes_a_frozen_part_before_it_touches_it_and_pushes_it(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    _rest(backend, "peg", 150)
    before = backend.body_pose("peg").p
    # fingers open, come down beside the part, then sweep through it sideways
    backend.gripper_command(0.0, 20.0)
    move_linear(backend, Pose((0.5, -0.36, 0.25), DOWN), speed=0.3)
    move_linear(backend, Pose((0.5, -0.36, 0.03), DOWN), speed=0.1)
    out = move_linear(backend, Pose((0.5, -0.22, 0.03), DOWN), speed=0.05,
                      guard=ForceGuard(threshold=60.0, axis=(0.0, 1.0, 0.0)))
    moved = np.linalg.norm(backend.body_pose("peg").p[:2] - before[:2])
    assert moved > 0.02, f"the hand swept through the part's place but it moved {moved * 1000:.1f} mm ({out})"


def test_an_applied_force_wakes_a_frozen_part(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    _rest(backend, "peg", 150)
    before = backend.body_pose("peg").p
    backend.apply_force("peg", np.array([40.0, 0.0, 0.0]), 0.05)
    backend.step(60)
    assert np.linalg.norm(backend.body_pose("peg").p[:2] - before[:2]) > 0.005


def test_a_part_falling_onto_a_frozen_one_wakes_it(backend):
    backend.add_part("low", box_part([0.03, 0.03, 0.01]), Pose((0.5, -0.3, 0.0102)))
    _rest(backend, "low", 150)
    low0 = backend.body_pose("low")
    # dropped off-centre onto the resting plate: the plate must take the impact dynamically
    backend.add_part("high", box_part([0.01, 0.01, 0.01]), Pose((0.51, -0.3, 0.15)))
    for _ in range(60):
        backend.step()
        if not backend.is_resting("low"):
            break
    assert not backend.is_resting("low")
    backend.step(150)
    assert backend.body_pose("high").p[2] == pytest.approx(0.03, abs=2e-3)  # on the plate
    assert backend.body_pose("low").distance_to(low0)[0] < 2e-3  # which took the impact


def test_restoring_a_state_makes_frozen_parts_dynamic(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.2)))
    s = backend.save_state()
    backend.step(200)
    assert backend.is_resting("peg")
    backend.restore_state(s)
    assert not backend.is_resting("peg")
    backend.step(30)
    assert backend.body_pose("peg").p[2] < 0.2  # falls again after the rewind


def test_every_part_of_a_settled_stool_scene_rests_and_the_arm_moving_away_wakes_none():
    """What makes the loaded workcells fast (bench/workcell_speed.py measures it): once the
    spawned parts have settled they are all static, and a motion of the arm far from them leaves
    them so."""
    from arch_bt.backends.scene import build_scene
    from arch_bt.tasks import load_task
    from tests.conftest import REPO

    task = load_task(REPO / "tasks" / "stool.yaml")
    scene = build_scene(task, seed=3)
    try:
        be = scene.backend
        be.step(400)
        assert all(be.is_resting(n) for n in task.movable_parts)
        q0 = be.joint_positions()
        for k in range(100):
            be.command_joint_positions(q0 + 0.2 * np.sin(k / 40.0) * np.array([1, .5, 0, .5, 0, .5, 0]))
            be.step()
        assert all(be.is_resting(n) for n in task.movable_parts)
    finally:
        scene.close()


def _closest(backend, name, within):
    import pybullet as p

    return p.getClosestPoints(backend.robot_uid, backend.body_uid(name), within,
                              physicsClientId=backend.client_id)


def test_a_frozen_part_is_woken_before_any_robot_geometry_is_within_the_wake_distance(backend):
    """The wake test is the true distance (boxes only pre-filter): at every control step at
    which the hand's geometry is within half the margin of the part, the part is dynamic."""
    from arch_bt.backends.resting import RestConfig

    margin = RestConfig().margin
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    _rest(backend, "peg", 150)
    move_linear(backend, Pose((0.38, -0.3, 0.06), DOWN), speed=0.2)
    assert backend.is_resting("peg") and not _closest(backend, "peg", margin)
    q = backend.joint_positions()
    woke_at = None
    for k in range(50):  # sideways towards the part, 2 mm per control step
        target = Pose((0.38 + 0.002 * k, -0.3, 0.06), DOWN)
        q = backend.solve_ik(target, seed=q)
        backend.command_joint_positions(q)
        backend.step()
        if _closest(backend, "peg", margin / 2):
            assert not backend.is_resting("peg"), f"frozen with the hand within {margin / 2} m"
        if woke_at is None and not backend.is_resting("peg"):
            woke_at = k
    assert woke_at is not None


def test_the_hand_beyond_the_wake_distance_leaves_a_frozen_part_frozen(backend):
    """The hand's bounding boxes overlap the part's box grown by the margin while its geometry
    stays 5 cm away (measured: the boxes alone woke parts that never moved)."""
    import numpy as np
    import pybullet as p

    from arch_bt.backends.resting import RestConfig

    margin = RestConfig().margin
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0502)))
    _rest(backend, "peg", 150)
    move_linear(backend, Pose((0.42, -0.3, 0.08), DOWN), speed=0.2)
    backend.step(20)
    lo, hi = p.getAABB(backend.body_uid("peg"), -1, physicsClientId=backend.client_id)
    near = p.getOverlappingObjects(np.subtract(lo, margin).tolist(), np.add(hi, margin).tolist(),
                                   physicsClientId=backend.client_id)
    assert any(uid == backend.robot_uid for uid, _ in near)  # the boxes say "near"
    assert not _closest(backend, "peg", margin)  # the geometry does not
    assert backend.is_resting("peg")
