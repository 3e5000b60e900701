"""A part's joint with its receptacle: the facts that come from the CAD (clearance, symmetry,
axis), where its goal is, which of its symmetry-equivalent goals to insert at, and how far a
part is from home.

This module is the one definition of "inserted": INSERT books a part home, the engine's
``inserted`` conditions and the privileged oracle judge it, and a suite scores it, all with
:func:`joint_error` and :meth:`InsertionError.within` (the world model's poses for the robot,
ground truth for the oracle and the scorer).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from arch_bt.geometry import Pose
from arch_bt.tasks.spec import TaskQueryError, TaskSpec, Tolerances

#: goal yaws offered for a joint that fits at any yaw (symmetry order 0)
CONTINUOUS_YAWS = 8


class PosedWorld(Protocol):
    """What the joint geometry needs of a world: where a part is (an estimate or the truth)."""

    def part_pose(self, name: str) -> Pose: ...


def cad_clearance_mm(kind: str, params: Mapping[str, Any]) -> float | None:
    """The per-side clearance (mm) a part of this CAD kind is built with; None if the kind
    has no ``clearance_mm`` parameter (a mesh, a plug-in's kind)."""
    from arch_bt.cad.registry import CAD_KINDS

    spec = CAD_KINDS.get(kind)
    if spec is None or "clearance_mm" not in spec.params:
        return None
    return float(dict(params).get("clearance_mm", spec.params["clearance_mm"].default))


def joint_clearance(task: TaskSpec, part: str) -> float:
    """Per-side clearance (m) of ``part``'s joint: stated in the task file (``goal:
    clearance_mm``), else a CAD parameter of whichever side has the hole (the board or base for
    pegs and legs, the foot itself for a foot sliding onto a leg). The loader refuses a joint
    that has neither."""
    spec = task.part(part)
    if spec.goal is None:
        raise TaskQueryError(f"part {part!r} is fixed; it has no joint")
    if spec.goal.clearance_mm is not None:
        return spec.goal.clearance_mm / 1000.0
    for side in (spec, task.part(spec.goal.receptacle)):
        mm = cad_clearance_mm(side.cad.kind, side.cad.params)
        if mm is not None:
            return mm / 1000.0
    raise TaskQueryError(f"neither {part!r} nor its receptacle has a clearance parameter, and "
                         "its goal states none")


def joint_symmetry_order(task: TaskSpec, part: str) -> int:
    """Rotational symmetry of ``part``'s joint about the insertion axis (0 = any rotation fits).

    It is the symmetry of the male feature: the part itself for a peg or a leg going into a
    hole, the receptacle for a part with a ``socket`` that slides onto it (a foot onto a leg:
    a square foot on a round leg may sit at any yaw)."""
    spec = task.part(part)
    if spec.goal is None:
        raise TaskQueryError(f"part {part!r} is fixed; it has no joint")
    geom = task.geometry(part)
    male = task.geometry(spec.goal.receptacle) if "socket" in geom.sites else geom
    return male.z_symmetry_order


def joint_axis_in_part(task: TaskSpec, part: str) -> Pose:
    """A frame in ``part``'s frame on the joint's symmetry axis (its z), at the tip's height:
    the axis that symmetry-equivalent goal yaws turn about.

    A part with a ``socket`` turns about the socket's axis (the leg it slides onto). A male
    part turns about its own axis of symmetry, which passes through its centroid; that is not
    always the frame origin (an FMB peg's origin is its profile's bounding-box centre, which
    for the star is 1.9 mm off its centre)."""
    geom = task.geometry(part)
    tip = geom.sites["tip"]
    if "socket" in geom.sites or joint_symmetry_order(task, part) == 1:
        return tip
    _, com, _, _ = geom.mass_properties(1.0)
    return Pose((float(com[0]), float(com[1]), float(tip.p[2])), tip.orientation)


# --- the goal -----------------------------------------------------------------------------------
def _tilt(a: Pose, b: Pose) -> float:
    """Angle (rad) between the z axes of ``a`` and ``b``."""
    return math.acos(float(np.clip(a.rotation[:, 2] @ b.rotation[:, 2], -1.0, 1.0)))


def joint_goal(task: TaskSpec, world: PosedWorld, part: str) -> Pose:
    """The part's goal where its receptacle *is* in ``world`` (estimated for the robot, true for
    the scorer), not where it should be: a foot's goal follows its leg even if the leg went in a
    little off nominal.

    A receptacle that is the same object upside down (a leg: ``flip``) carries the goal in
    whichever of its two frames is nearer its nominal one: a leg inserted end for end has its
    frame turned over, and the goal carried by that frame was 70 mm off and upside down (measured:
    feet seated exactly on such legs were scored "not assembled" on the Beam).

    A fixed receptacle (the board, a base) is read from ``world`` too: the world models put it
    where the task file does, and the fault injection's bad estimate of it (``insert_fail``)
    must reach INSERT's goal."""
    recep = task.part(part).goal.receptacle
    recep_nominal = task.world_pose(recep)
    recep_actual = world.part_pose(recep)
    flip = task.geometry(recep).flip
    if flip is not None and not task.part(recep).fixed:
        turned = recep_actual @ flip
        if _tilt(turned, recep_nominal) < _tilt(recep_actual, recep_nominal):
            recep_actual = turned
    return recep_actual @ recep_nominal.inverse() @ task.goal_pose(part)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def symmetric_goals(goal: Pose, axis: Pose, order: int, part_yaw_in_goal: float = 0.0) -> list[Pose]:
    """``goal`` turned about the joint's axis (``axis``: a frame in the part's frame, see
    :func:`joint_axis_in_part`) by every symmetry of the joint (``order`` 0: any yaw, sampled
    ``CONTINUOUS_YAWS`` times), nearest first to ``part_yaw_in_goal`` (rad)."""
    n = CONTINUOUS_YAWS if order == 0 else max(1, order)
    period = 2 * math.pi / n
    base = part_yaw_in_goal if order == 0 else 0.0  # any yaw fits: start from the part's own
    yaws = sorted((base + k * period for k in range(n)), key=lambda a: abs(_wrap(a - part_yaw_in_goal)))
    return [goal @ axis @ Pose.from_xyz_rpy((0.0, 0.0, 0.0), (0.0, 0.0, float(a))) @ axis.inverse()
            for a in yaws]


def yaw_in_goal(task: TaskSpec, part: str, goal: Pose, part_pose: Pose) -> float:
    """The part's yaw (rad) about the joint's axis, in the goal's frame."""
    axis = joint_axis_in_part(task, part)
    rel = (goal @ axis).inverse() @ (part_pose @ axis)
    return float(np.arctan2(rel.rotation[1, 0], rel.rotation[0, 0]))


def nearest_symmetric_goal(task: TaskSpec, part: str, goal: Pose, part_pose: Pose) -> Pose:
    """The symmetry-equivalent goal nearest the part's yaw: the one that never twists a
    symmetric part by a whole symmetry period."""
    return symmetric_goals(goal, joint_axis_in_part(task, part), joint_symmetry_order(task, part),
                           yaw_in_goal(task, part, goal, part_pose))[0]


# --- how far from home --------------------------------------------------------------------------
@dataclass(frozen=True)
class InsertionError:
    """How far a part is from its goal, on the joint's axis, in the goal frame. The yaw is not
    part of it: a part seated in its joint has the yaw the joint's clearance gives it (measured:
    real FMB pegs home 0.1 mm short turned 4.2 deg in the real board's holes, against a 3 deg
    tolerance)."""

    depth: float  # m, residual: > 0 means the part sits above its goal depth
    lateral: float  # m
    tilt: float  # rad, between the part's and the goal's z axes

    def within(self, tol: Tolerances) -> bool:
        """Home: the one test of "inserted"."""
        return self.depth <= tol.depth and self.lateral <= tol.lateral and self.tilt <= tol.angle


def joint_error(task: TaskSpec, part: str, part_pose: Pose, goal: Pose) -> InsertionError:
    """How far ``part`` at ``part_pose`` is from ``goal``, measured on the joint's axis (a
    symmetric peg seated at another of its equivalent yaws is home, even where its frame origin
    is off that axis, as the FMB star's is). A part that is the same object upside down (a
    hexagon peg, a leg) is measured in whichever of its two frames is less tilted: its frame is
    only a label."""
    axis = joint_axis_in_part(task, part)
    poses = [part_pose]
    flip = task.geometry(part).flip
    if flip is not None:
        poses.append(part_pose @ flip)
    best = None
    for P in poses:
        d = (goal @ axis).inverse() @ (P @ axis)
        tilt = math.acos(float(np.clip(d.rotation[2, 2], -1.0, 1.0)))
        e = InsertionError(float(d.p[2]), float(np.hypot(d.p[0], d.p[1])), tilt)
        if best is None or e.tilt < best.tilt:
            best = e
    return best


def insertion_error(task: TaskSpec, world: PosedWorld, part: str) -> InsertionError:
    """How far ``part`` is from its goal, both where ``world`` has them."""
    return joint_error(task, part, world.part_pose(part), joint_goal(task, world, part))
