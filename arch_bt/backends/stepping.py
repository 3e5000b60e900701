"""Each control step's physics step size: the validated fine step wherever there is contact,
a coarser one in free motion (PyBullet only).

Why: the physics is most of a trial's time (71 % of a Stool trial, ``results/suite_speed.json``),
and most of a trial is free motion: the arm moving empty or carrying a part through the air,
where the only contact is the grasp. The fine step (8 substeps of 1 ms at 125 Hz control, 50
solver iterations) was validated for 1.5 mm-clearance insertion; free motion does not need it.

Rule, checked before every control step: the coarse step (``free_substeps`` substeps) runs
only when

1. every contact in the scene is between the hand (its fingers and palm) and one and the same
   part (the grasp, or none at all): no part touches the table, another part, a receptacle or
   the arm;
2. nothing but the robot and that part is within ``guard`` of the hand's links or of that part
   (their bounding boxes grown by ``guard``; the hand moves at most ~3 mm per control step, so a
   new contact starts at the fine step);
3. no external force (a disturbance) is being applied (the caller's check).

Otherwise the fine step runs. Nothing else changes: the solver iterations, the contact
parameters and the control rate stay; every insertion, grasp closure, put-down and push runs
at the fine step. Limitation: the arm's upper links are not guarded (the motion planner keeps
them clear of fixed geometry, and a part they approach is woken, and then touches the table).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

#: (m) free space required around the hand and the grasped part for a coarse step
GUARD = 0.02


@dataclass
class SteppingStats:
    coarse: int = 0  # control steps run at the coarse step
    fine: int = 0


class AdaptiveSubsteps:
    """Chooses the number of physics substeps of the next control step (see module doc)."""

    def __init__(self, client_id: int, robot_uid: int, finger_links: list[int],
                 hand_links: list[int], fine: int, coarse: int, guard: float = GUARD):
        if not 1 <= coarse < fine:
            raise ValueError(f"coarse substeps {coarse} must be in [1, {fine})")
        self.cid, self.robot = client_id, robot_uid
        self.hand = tuple(sorted(set(hand_links) | set(finger_links)))
        self.fine, self.coarse, self.guard = int(fine), int(coarse), float(guard)
        self.stats = SteppingStats()

    def choose(self, force_fine: bool = False) -> int:
        """The substeps of the next control step; ``force_fine``: the fine ones whatever the
        contacts (an external force acts: rule 3)."""
        if not force_fine and self.free_motion():
            self.stats.coarse += 1
            return self.coarse
        self.stats.fine += 1
        return self.fine

    def grasped(self) -> tuple[bool, int | None]:
        """(only grasp contacts, the part the fingers touch or None): rule 1."""
        part = None
        for c in p.getContactPoints(physicsClientId=self.cid):
            a, b, la, lb = c[1], c[2], c[3], c[4]
            if a == self.robot and b == self.robot:
                return False, None
            if a != self.robot and b != self.robot:
                return False, None  # a part on the table, on another part, in a receptacle
            other, link = (b, la) if a == self.robot else (a, lb)
            if link not in self.hand or (part is not None and other != part):
                return False, None
            part = other
        return True, part

    def free_motion(self) -> bool:
        ok, part = self.grasped()
        if not ok:
            return False
        keep = {self.robot} if part is None else {self.robot, part}
        g = self.guard
        boxes = [p.getAABB(self.robot, link, physicsClientId=self.cid) for link in self.hand]
        if part is not None:
            boxes.append(p.getAABB(part, -1, physicsClientId=self.cid))
        for lo, hi in boxes:
            near = p.getOverlappingObjects(np.subtract(lo, g).tolist(), np.add(hi, g).tolist(),
                                           physicsClientId=self.cid) or ()
            if any(uid not in keep for uid, _ in near):
                return False
        return True


__all__ = ["AdaptiveSubsteps", "SteppingStats", "GUARD"]
