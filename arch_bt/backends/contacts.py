"""Stale finger contacts are dropped while the gripper opens (PyBullet only).

Why: Bullet keeps contact points in a persistent manifold from step to step and refreshes them
by moving the stored points with the bodies. A point stored with its normal the wrong way round
then reads deeper the further the bodies separate, and is never dropped (a point leaves the
manifold only once it reads separated). Measured on the real-mesh FMB arch (4 of 20 trials, seeds
3126, 3133, 3134, 3136 of ``scenarios/fmb_real.yaml``): commanded open, the fingers stopped at 43
mm, each held by a manifold point 1.01 mm "deep" with its normal pointing into the finger and
30 N on it (the fingers' whole force), while a fresh query of the same pair
(``getClosestPoints``) found the finger 1.01 mm *clear* of the arch. The fingers could not
open, and the arm carried the arch up by the friction of that phantom contact.

What: while the fingers are commanded wider than they are, every control step compares each
finger contact the manifold reports as penetrating with a fresh closest-point query of the same
pair of links; where the geometry is in fact clear, the pair's collision filter is switched off
and on again, which makes Bullet drop the cached points of the part's pairs (measured: the other
finger's too). The next physics step builds those contacts afresh from the geometry, so a finger
that truly touches the part still touches it, and the part still rests on what it rests on. Nothing is moved and no force is applied: only a cache that
contradicts the geometry is thrown away.
"""

from __future__ import annotations

import logging

import pybullet as p

log = logging.getLogger(__name__)

#: m: a manifold point this much deeper than the fresh query of its pair is stale
STALE_MARGIN = 2e-4
#: m: how far the fresh query looks for the pair's closest points
QUERY_DISTANCE = 0.005


class StaleContactGuard:
    """Drops stale manifold points between the fingers and what they touch."""

    def __init__(self, cid: int, robot_uid: int, finger_links: list[int]):
        self._cid = cid
        self._robot = robot_uid
        self._fingers = list(finger_links)
        self.cleared = 0  # stale pairs found and discarded, for the trial's statistics

    def check(self) -> int:
        """Compare the fingers' manifold points with the geometry; discard stale pairs.
        Returns how many pairs were discarded."""
        n = 0
        for f in self._fingers:
            pairs = {(c[2], c[4]): c[8] for c in
                     p.getContactPoints(bodyA=self._robot, linkIndexA=f, physicsClientId=self._cid)
                     if c[8] < -STALE_MARGIN}
            for (body, link), depth in pairs.items():
                if not p.getContactPoints(self._robot, body, f, link, physicsClientId=self._cid):
                    continue  # already dropped with another pair of the same part
                fresh = p.getClosestPoints(self._robot, body, QUERY_DISTANCE, f, link,
                                           physicsClientId=self._cid)
                true_distance = min((c[8] for c in fresh), default=QUERY_DISTANCE)
                if true_distance - depth > STALE_MARGIN and true_distance > 0.0:
                    p.setCollisionFilterPair(self._robot, body, f, link, 0, physicsClientId=self._cid)
                    p.setCollisionFilterPair(self._robot, body, f, link, 1, physicsClientId=self._cid)
                    log.debug("finger link %d: dropped a stale contact with body %d link %d "
                              "(manifold %.2f mm deep, geometry %.2f mm clear)", f, body, link,
                              -depth * 1e3, true_distance * 1e3)
                    n += 1
        self.cleared += n
        return n


__all__ = ["StaleContactGuard", "STALE_MARGIN"]
