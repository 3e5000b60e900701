"""Looking again: move the arm out of the camera's view and re-estimate parts.

A perceived pose the robot is about to act on must come from a frame in which the arm did not
hide the part (perception/world.py: ``needs_look``). When it does not, the primitive first moves
the arm to the workcell's home configuration (tucked: out of the overhead camera's view, see
``tasks/workcells/*.yaml``) with a planned motion, then captures a new frame. With ground truth
nothing ever needs a look and this costs nothing.
"""

from __future__ import annotations

import logging
from collections.abc import Generator

import numpy as np

from skills.motion import plan_and_execute

log = logging.getLogger(__name__)

#: rad: the arm counts as at home (already out of the view) within this of every joint
AT_HOME_TOL = 0.05


def look_again(ctx, names: list[str]) -> Generator[None, None, list[str]]:
    """Look at ``names`` again if any of them needs it; returns those looked at (empty when
    none needed it). A failure to reach home is logged and the frame captured from where the arm
    is (the world model then keeps what it cannot see well). Only for an arm that holds nothing
    it could drop."""
    need = [n for n in names if ctx.world.needs_look(n)]
    if not need:
        return []
    yield from out_of_view(ctx, f"look again at {need}")
    ctx.world.refresh(need)
    log.info("looked again at %s: %s", ", ".join(need),
             ", ".join(f"{n} {'seen' if ctx.world.seen(n) else 'not seen'}" for n in need))
    return need


def out_of_view(ctx, why: str) -> Generator[None, None, bool]:
    """Move the arm home (out of the camera's view) unless it is there; returns whether it is
    there (a failure to get there is logged: the caller then sees from where the arm is)."""
    home = np.array(ctx.task.workcell.robot.home, float)
    if np.max(np.abs(ctx.backend.joint_positions() - home)) <= AT_HOME_TOL:
        return True
    moved = yield from plan_and_execute(ctx, (home,))
    if not moved.ok:
        log.info("%s: no way home (%s); estimating from here", why, moved.message)
    return bool(moved.ok)


__all__ = ["look_again", "out_of_view", "AT_HOME_TOL"]
