"""Stale finger contacts (arch_bt/backends/contacts.py): a contact that Bullet's manifold keeps
as penetrating while the geometry of the pair is clear is discarded, so it cannot hold the
fingers shut; a contact the geometry confirms is kept."""

import math

import pybullet as p
import pybullet_data
import pytest

from arch_bt.backends.contacts import StaleContactGuard

pytestmark = pytest.mark.sim
FINGERS = (9, 10)


@pytest.fixture
def hand_on_a_box():
    """A Panda whose fingers press 1 mm into each side of a box (one physics step taken, so
    the manifold holds the contacts), gravity off."""
    cid = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        robot = p.loadURDF("franka_panda/panda.urdf", useFixedBase=True, physicsClientId=cid)
        for f in FINGERS:
            p.resetJointState(robot, f, 0.02, physicsClientId=cid)
        # the pads' closest points: the box goes between them, 1 mm wider than their gap
        near = min(p.getClosestPoints(robot, robot, 0.1, FINGERS[0], FINGERS[1],
                                      physicsClientId=cid), key=lambda c: c[8])
        gap, a, b = near[8], near[5], near[6]
        mid = [(x + y) / 2 for x, y in zip(a, b)]
        yaw = math.atan2(b[1] - a[1], b[0] - a[0])  # the closing axis (horizontal here)
        half = [gap / 2 + 0.001, 0.005, 0.005]
        box = p.createMultiBody(0.05, p.createCollisionShape(p.GEOM_BOX, halfExtents=half,
                                                             physicsClientId=cid),
                                basePosition=mid,
                                baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
                                physicsClientId=cid)
        p.setGravity(0, 0, 0, physicsClientId=cid)
        yield cid, robot, box
    finally:
        p.disconnect(cid)


def _finger_contacts(cid, robot, box):
    return [c for f in FINGERS
            for c in p.getContactPoints(robot, box, f, -1, physicsClientId=cid)]


def test_a_contact_the_geometry_confirms_is_kept(hand_on_a_box):
    cid, robot, box = hand_on_a_box
    p.stepSimulation(physicsClientId=cid)
    assert any(c[8] < -0.0005 for c in _finger_contacts(cid, robot, box))
    guard = StaleContactGuard(cid, robot, list(FINGERS))
    assert guard.check() == 0 and _finger_contacts(cid, robot, box)


def test_a_manifold_point_that_reads_deep_where_the_pair_is_clear_is_discarded(hand_on_a_box):
    cid, robot, box = hand_on_a_box
    p.stepSimulation(physicsClientId=cid)
    assert _finger_contacts(cid, robot, box)
    for f in FINGERS:  # the fingers now stand 5 mm clear; the manifold still has the old points
        p.resetJointState(robot, f, 0.025, physicsClientId=cid)
    assert any(c[8] < -0.0005 for c in _finger_contacts(cid, robot, box))
    guard = StaleContactGuard(cid, robot, list(FINGERS))
    assert guard.check() >= 1 and guard.cleared >= 1  # Bullet drops the box's other pair too
    assert _finger_contacts(cid, robot, box) == []
    p.stepSimulation(physicsClientId=cid)  # rebuilt from the geometry: clear, so none
    assert all(c[8] > 0 for c in _finger_contacts(cid, robot, box))
