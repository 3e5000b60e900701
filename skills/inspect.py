"""INSPECT: look at the parts booked home from a clear view, and withdraw the bookings the
camera contradicts look after look.

Why (measured on the Beam with faults, 50 seeds): 11 of 14 failures ended with every part
booked home and one truly out of its joint (a pushed leg, the feet put on it), and 13 of those
14 parts had last been checked with the arm hiding 30-99 % of them: the camera's checks come
with the re-estimates made while the arm works over the assembly. Here the arm first goes home
(out of the overhead camera's view), then the camera looks ``looks`` times (each frame with its
own sensor noise); a part contradicted by every look is not assembled any more
(:meth:`perception.world.PerceptionWorld.withdraw`: its belief becomes the camera's pose), and
INSPECT fails with ``contradicted``, so a tree can go back to assembling. A part the camera does
not see well in some look keeps its booking. With true poses there is nothing to inspect.

Preconditions: the hand holds nothing (it goes home). Postcondition: none beyond its result
(it moves no part; what it found is in its result and in the bookings it withdrew).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from arch_bt.reasons import Reason
from arch_bt.skill import SkillResult, SkillRun, Violation
from skills.look import out_of_view
from skills.motion import missing_services, services_of


class Inspect:
    name: ClassVar[str] = "INSPECT"

    @dataclass(frozen=True)
    class Params:
        looks: int = 2  # frames, each must contradict a booked part for it to be withdrawn

    Params: ClassVar[type]

    def preconditions(self, ctx, params) -> list[Violation]:
        if services_of(ctx) is None:
            return missing_services()
        if not isinstance(params.looks, int) or params.looks < 1:
            return [Violation(Reason.BAD_PARAMS, f"INSPECT looks must be an integer >= 1, "
                                                 f"got {params.looks!r}")]
        if ctx.world.state.held is not None:
            return [Violation(Reason.GRIPPER_NOT_EMPTY,
                              f"the gripper holds {ctx.world.state.held!r}")]
        return []

    def postconditions(self, ctx, params) -> list[Violation]:
        return []

    def execute(self, ctx, params) -> SkillRun:
        pre = self.preconditions(ctx, params)
        if pre:
            return SkillResult.from_violations(pre)
        world = ctx.world
        booked = [n for n in ctx.task.movable_parts if n in world.state.done]
        if world.source == "ground_truth" or not booked:
            return SkillResult.success("nothing to inspect" if booked else "nothing booked yet")
        home = yield from out_of_view(ctx, "INSPECT")
        against = set(booked)
        unseen: set[str] = set()
        for _ in range(params.looks):
            world.refresh(booked)
            checks = world.camera_checks()
            seen = {n for n in booked if checks.get(n, {}).get("seen")}
            unseen |= set(booked) - seen
            against &= {n for n in seen if world.contradicted(n)}
            yield
        for n in sorted(against):
            world.withdraw(n)
        details = {"withdrawn": sorted(against), "not_seen": sorted(unseen),
                   "from_home": home, "looks": params.looks}
        if against:
            return SkillResult.failure(
                Reason.CONTRADICTED, f"the camera sees {', '.join(sorted(against))} off "
                f"{'its joint' if len(against) == 1 else 'their joints'} in every one of "
                f"{params.looks} looks: booking withdrawn", **details)
        return SkillResult.success(f"{len(booked)} booked parts, none contradicted"
                                   + (f" ({', '.join(sorted(unseen))} not seen well)"
                                      if unseen else ""), **details)


__all__ = ["Inspect"]
