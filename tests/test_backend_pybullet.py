"""The PyBullet backend: friction grasps, wrist wrench, IK, camera, state, isolation."""

import numpy as np
import pytest

from arch_bt.backend import Backend
from arch_bt.backends.pybullet import PyBulletBackend
from arch_bt.errors import BackendError
from arch_bt.geometry import Pose
from skills.cartesian import ForceGuard, MoveOutcome, move_linear
from tests.conftest import box_part

pytestmark = pytest.mark.sim
DOWN = (1.0, 0.0, 0.0, 0.0)  # TCP z pointing at the table


def test_implements_the_backend_protocol(backend):
    assert isinstance(backend, Backend)
    assert backend.control_dt == pytest.approx(1 / 125)


def test_step_advances_sim_time_at_the_control_rate(backend):
    backend.step(125)
    assert backend.sim_time == pytest.approx(1.0)
    assert backend.step_count == 125


def test_part_dropped_comes_to_rest_on_the_table(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.08)))
    backend.step(250)
    pose = backend.body_pose("peg")
    assert pose.position[2] == pytest.approx(0.05, abs=1e-3)
    assert np.linalg.norm(backend.body_velocity("peg")) < 1e-3


def test_body_pose_is_the_part_frame_even_with_an_offset_centre_of_mass(backend):
    from arch_bt.cad.mesh import box_mesh
    from arch_bt.cad.part import PartGeometry

    lopsided = PartGeometry("l", (box_mesh([0.01, 0.01, 0.01], Pose((0.03, 0, 0))),),
                            (np.array([[x, y, z] for x in (0.02, 0.04) for y in (-.01, .01)
                                       for z in (-.01, .01)]),))
    target = Pose((0.4, 0.0, 0.5), (0, 0, 0.38268343, 0.92387953))
    backend.add_part("l", lopsided, target)
    dt, dr = backend.body_pose("l").distance_to(target)
    assert dt < 1e-9 and dr < 1e-6


def test_ik_reaches_a_pose_to_a_tenth_of_a_millimetre_and_leaves_the_state_alone(backend):
    q_before = backend.joint_positions()
    target = Pose((0.5, -0.2, 0.2), DOWN)
    q = backend.solve_ik(target)
    assert q is not None
    dt, dr = backend.forward_kinematics(q).distance_to(target)
    assert dt < 1e-4 and dr < 1e-3
    assert np.allclose(backend.joint_positions(), q_before)


def test_ik_returns_none_for_an_unreachable_pose(backend):
    assert backend.solve_ik(Pose((1.5, 0.0, 0.3), DOWN)) is None


def test_ik_gives_up_on_a_seed_once_its_repeats_stall_far_from_the_target(backend, monkeypatch):
    import arch_bt.backends.pybullet as pb

    calls = []
    solver = pb.p.calculateInverseKinematics
    monkeypatch.setattr(pb.p, "calculateInverseKinematics",
                        lambda *a, **k: calls.append(1) or solver(*a, **k))
    # straight above the base: inside the reach sphere, ~0.3 m from any pose the arm can take
    assert backend.solve_ik(Pose((0.0, 0.0, 1.15), DOWN), iterations=50) is None
    assert len(calls) <= 4  # not the 50 repeats asked for
    calls.clear()
    # reachable, but from home the damped IK gains slowly: the repeats go on until it is there
    # (300 random reachable poses from home, 50 repeats: 167 solved with and without giving up,
    # in the same numbers of repeats; the 50-repeat failures fell from 30 to 14)
    target = Pose((0.636, 0.449, 0.095), (0.9072, 0.3795, -0.0036, 0.1817))
    q = backend.solve_ik(target, iterations=50)
    assert q is not None and backend.forward_kinematics(q).distance_to(target)[0] < 1e-4
    assert len(calls) >= 10


def test_friction_grasp_lifts_a_part_and_the_wrench_feels_its_weight(backend):
    peg = box_part([0.015, 0.015, 0.05])
    backend.add_part("peg", peg, Pose((0.5, -0.25, 0.0501)))
    backend.step(50)
    assert move_linear(backend, Pose((0.5, -0.25, 0.25), DOWN), speed=0.2).outcome is MoveOutcome.REACHED
    backend.step(30)
    backend.tare_wrench()
    assert move_linear(backend, Pose((0.5, -0.25, 0.07), DOWN), speed=0.1).outcome is MoveOutcome.REACHED
    backend.gripper_command(0.0, 30.0)
    backend.step(60)
    assert backend.gripper_width() == pytest.approx(0.030, abs=1.5e-3)  # fingers on the part
    assert move_linear(backend, Pose((0.5, -0.25, 0.25), DOWN), speed=0.1).outcome is MoveOutcome.REACHED
    backend.step(60)
    z = backend.body_pose("peg").position[2]
    assert z == pytest.approx(0.25 - 0.02, abs=3e-3)  # rose with the hand, no slip
    mass = peg.mass_properties(1200.0)[0]
    assert backend.wrench()[2] == pytest.approx(-mass * 9.81, abs=0.4)  # load pulls down


def test_pushing_a_held_part_onto_the_table_trips_the_force_guard(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.3, 0.3, 0.05)))
    move_linear(backend, Pose((0.5, -0.1, 0.25), DOWN), speed=0.2)
    backend.spawn_in_hand("peg", Pose((0, 0, 0.02)))
    backend.step(30)
    backend.tare_wrench()
    r = move_linear(backend, Pose((0.5, -0.1, 0.0), DOWN), speed=0.005, guard=ForceGuard(15.0))
    assert r.outcome is MoveOutcome.FORCE_GUARD
    assert 15.0 < r.peak_force < 40.0  # guard trips without ramming the part
    assert backend.body_pose("peg").position[2] == pytest.approx(0.05, abs=2e-3)
    assert backend.wrench()[2] > 10.0  # the table pushes up on the part


def test_camera_render_has_metric_depth_and_named_segmentation(backend):
    backend.add_part("peg", box_part([0.02, 0.02, 0.05]), Pose((0.48, -0.28, 0.05)))
    img = backend.render()
    cam = backend.workcell.camera
    assert img.rgb.shape == (cam.height, cam.width, 3) and img.rgb.dtype == np.uint8
    assert img.depth.shape == (cam.height, cam.width)
    labels = {img.labels[i] for i in np.unique(img.segmentation) if i >= 0}
    assert {"table", "peg"} <= labels
    # Depth at the peg's top centre pixel equals the camera height minus the peg height.
    top = np.array([0.48, -0.28, 0.10, 1.0])
    p_cam = np.linalg.inv(img.world_from_camera) @ top
    u, v, _ = img.intrinsics @ (p_cam[:3] / p_cam[2])
    assert img.depth[int(v), int(u)] == pytest.approx(p_cam[2], abs=3e-3)
    assert img.labels[img.segmentation[int(v), int(u)]] == "peg"


def test_save_and_restore_state_rewinds_the_world(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.2)))
    sid = backend.save_state()
    backend.step(100)
    assert backend.body_pose("peg").position[2] < 0.1
    backend.restore_state(sid)
    assert backend.body_pose("peg").position[2] == pytest.approx(0.2, abs=1e-9)


def test_two_backends_are_independent(workcell):
    a, b = PyBulletBackend(workcell), PyBulletBackend(workcell)
    try:
        a.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.3)))
        a.step(50)
        b.step(10)
        assert "peg" not in b.body_names()
        assert a.sim_time != b.sim_time
    finally:
        a.close()
        b.close()


def test_unknown_body_and_bad_command_are_clear_errors(backend):
    with pytest.raises(BackendError, match="unknown body 'nope'"):
        backend.body_pose("nope")
    with pytest.raises(BackendError, match=r"shape \(7,\)"):
        backend.command_joint_positions(np.zeros(3))


def test_an_applied_force_pushes_a_resting_part_through_the_physics(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0501)))
    backend.step(400)  # long enough to fall asleep
    before = backend.body_pose("peg").p
    backend.apply_force("peg", np.array([0.0, 30.0, 0.0]), duration_s=0.05)
    backend.step(60)
    moved = backend.body_pose("peg").p - before
    assert moved[1] > 0.005 and abs(moved[0]) < moved[1]


def test_a_density_change_scales_mass_and_inertia_together(backend):
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0501)), friction=0.8)
    before = backend.body_dynamics("peg")
    assert before.mass > 0 and before.friction == pytest.approx(0.8)
    backend.set_body_dynamics("peg", friction=0.3, mass_scale=2.0)
    after = backend.body_dynamics("peg")
    assert after.mass == pytest.approx(2.0 * before.mass)
    assert np.allclose(after.inertia, 2.0 * np.asarray(before.inertia))
    assert after.friction == pytest.approx(0.3)


def test_a_fixed_body_has_no_mass_to_scale_and_bad_dynamics_are_refused(backend):
    backend.add_part("post", box_part([0.02, 0.02, 0.05]), Pose((0.5, 0.2, 0.05)), fixed=True)
    backend.set_body_dynamics("post", friction=0.5)  # friction is fine
    with pytest.raises(BackendError, match="'post' is fixed"):
        backend.set_body_dynamics("post", mass_scale=1.5)
    backend.add_part("peg", box_part([0.015, 0.015, 0.05]), Pose((0.5, -0.3, 0.0501)))
    with pytest.raises(BackendError, match="mass_scale must be > 0"):
        backend.set_body_dynamics("peg", mass_scale=0.0)
    with pytest.raises(BackendError, match="friction must be >= 0"):
        backend.set_body_dynamics("peg", friction=-0.1)


def test_the_cpu_time_of_the_steps_is_accounted_by_kind(backend):
    before = backend.step_cpu
    backend.step(20)
    after = backend.step_cpu
    assert after.physics_s > before.physics_s and after.step_overhead_s > before.step_overhead_s
    # a copy: what the caller holds does not move on with the backend
    backend.step(1)
    assert backend.step_cpu.physics_s > after.physics_s
