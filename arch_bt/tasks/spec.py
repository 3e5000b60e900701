"""Typed, frozen description of an assembly task (schema ``arch-bt/task/1``).

A :class:`TaskSpec` is what the loader returns once *every* check has passed: references are
resolved, the dependency graph is acyclic, CAD parameters are valid, meshes exist and every goal
is within the robot's reach. Values that the file takes from ``defaults`` are already merged into
each :class:`PartSpec`, so consumers never look at the defaults themselves.

Conventions: lengths in metres, angles in degrees where the name says ``_deg``, poses in the world
frame of the workcell (robot base at the origin, z up, table top at z = 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from arch_bt.errors import ArchError
from arch_bt.geometry import Pose
from arch_bt.workcell import WorkcellConfig

if TYPE_CHECKING:  # the CAD package is pure numpy, but the spec only needs its type
    from arch_bt.cad.part import PartGeometry

SCHEMA = "arch-bt/task/1"
ORIENTATIONS = ("upright", "side")
PRIMITIVES = ("GRASP", "PLACE", "MOVE", "INSERT", "REORIENT")
#: Workcell anchors a fixed part's ``pose`` may name instead of giving ``{xyz, rpy_deg}``.
POSE_ANCHORS = ("receptacle", "fixture")


class TaskQueryError(ArchError, KeyError):
    """A TaskSpec was asked about a part it does not have, or in a way that part cannot answer
    (the goal of a fixed part, the shortest path of an orientation it never spawns in)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True)
class Tolerances:
    """When an insertion counts as a success: residual depth, lateral offset and tilt."""

    depth: float  # m, goal depth minus achieved depth
    lateral: float  # m, in the site's xy plane
    angle_deg: float  # deg, between the part's and the goal's z axes (and yaw)

    @property
    def angle(self) -> float:
        return math.radians(self.angle_deg)


@dataclass(frozen=True)
class CadSpec:
    """What to build: a CAD registry ``kind`` and its parameters (everything but ``kind``)."""

    kind: str
    params: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class GoalSpec:
    """Where a movable part ends: ``depth`` below ``site`` of ``receptacle``, turned by
    ``yaw_deg`` about the site's z axis."""

    receptacle: str
    site: str
    depth: float  # m, how far the part's tip goes below the site along the site's -z
    yaw_deg: float = 0.0
    #: per-side clearance stated in the task file (mm), for a joint whose CAD has no
    #: ``clearance_mm`` parameter (a mesh); None: the CAD's (arch_bt.tasks.joints)
    clearance_mm: float | None = None


@dataclass(frozen=True)
class PartSpec:
    """One part of the task, with the defaults already merged in."""

    name: str
    cad: CadSpec
    fixed: bool
    density: float  # kg/m^3
    friction: float
    tolerances: Tolerances
    pose: Pose | None = None  # world pose of a fixed part; None for movable parts
    pose_anchor: str | None = None  # workcell anchor the fixed pose came from, if any
    orientations: tuple[str, ...] = ()  # spawn orientations of a movable part
    goal: GoalSpec | None = None  # None for fixed parts
    requires: tuple[str, ...] = ()  # extra prerequisites as written (receptacle not included)


@dataclass(frozen=True)
class TaskSpec:
    """A validated task. Build one with :func:`arch_bt.tasks.load_task`.

    ``order`` and ``levels`` contain only the *movable* parts: fixed parts are in place before
    the first primitive runs, so they are never scheduled. ``levels[0]`` needs nothing but the
    fixed parts; every part of ``levels[k]`` needs only parts of earlier levels.
    ``edges`` are ``(prerequisite, dependent)`` pairs between movable parts.
    """

    name: str
    description: str
    file: str
    workcell: WorkcellConfig
    parts: Mapping[str, PartSpec]
    order: tuple[str, ...]
    levels: tuple[tuple[str, ...], ...]
    edges: tuple[tuple[str, str], ...]
    shortest_paths: Mapping[str, tuple[str, ...]]  # spawn orientation -> primitives
    approach_height: float
    _geometries: Mapping[str, PartGeometry] = field(repr=False, compare=False)
    _poses: Mapping[str, Pose] = field(repr=False, compare=False)  # fixed pose or goal pose

    # --- parts -----------------------------------------------------------------------------
    def part(self, name: str) -> PartSpec:
        try:
            return self.parts[name]
        except KeyError:
            raise TaskQueryError(
                f"task {self.name!r} has no part {name!r}; parts: {', '.join(self.parts)}"
            ) from None

    @property
    def fixed_parts(self) -> tuple[str, ...]:
        return tuple(n for n, p in self.parts.items() if p.fixed)

    @property
    def movable_parts(self) -> tuple[str, ...]:
        return tuple(n for n, p in self.parts.items() if not p.fixed)

    def geometry(self, name: str) -> PartGeometry:
        """The part's built CAD (built once, at load time, through the CAD registry's cache)."""
        self.part(name)
        return self._geometries[name]

    # --- poses -----------------------------------------------------------------------------
    def fixed_pose(self, name: str) -> Pose:
        """World pose of a fixed part (from its ``pose`` or the workcell anchor it names)."""
        p = self.part(name)
        if not p.fixed:
            raise TaskQueryError(f"part {name!r} is not fixed; use goal_pose()")
        return self._poses[name]

    def goal_pose(self, name: str) -> Pose:
        """Nominal world pose of a movable part once assembled, chained through receptacles:
        ``receptacle_pose @ site @ Rz(yaw) @ T(0, 0, -depth) @ tip^-1``, where the receptacle's
        pose is its fixed pose or, for a movable receptacle, its own goal pose."""
        p = self.part(name)
        if p.fixed:
            raise TaskQueryError(f"part {name!r} is fixed; use fixed_pose()")
        return self._poses[name]

    def world_pose(self, name: str) -> Pose:
        """Fixed pose of a fixed part, goal pose of a movable one (the assembled state)."""
        self.part(name)
        return self._poses[name]

    # --- dependencies ----------------------------------------------------------------------
    def prerequisites(self, name: str) -> tuple[str, ...]:
        """Movable parts that must be in place before ``name`` (direct ones, declaration order):
        its receptacle when that is movable, plus its ``requires``."""
        self.part(name)
        return tuple(a for a, b in self.edges if b == name)

    def dependents(self, name: str) -> tuple[str, ...]:
        self.part(name)
        return tuple(b for a, b in self.edges if a == name)

    # --- shortest paths (for SPL) ----------------------------------------------------------
    def shortest_path(self, name: str, orientation: str) -> tuple[str, ...]:
        """Primitives that assemble ``name`` from spawn ``orientation`` in the fewest steps."""
        p = self.part(name)
        if p.fixed:
            raise TaskQueryError(f"part {name!r} is fixed; it has no shortest path")
        if orientation not in p.orientations:
            raise TaskQueryError(
                f"part {name!r} never spawns {orientation!r}; its orientations: "
                f"{', '.join(p.orientations)}"
            )
        return self.shortest_paths[orientation]

    def shortest_path_length(self, name: str, orientation: str) -> int:
        return len(self.shortest_path(name, orientation))

    def total_shortest_path_length(self, orientations: Mapping[str, str]) -> int:
        """Primitives for a whole episode, given each movable part's spawn orientation."""
        missing = [n for n in self.movable_parts if n not in orientations]
        if missing:
            raise TaskQueryError(f"no spawn orientation given for: {', '.join(missing)}")
        extra = [n for n in orientations if n not in self.parts or self.parts[n].fixed]
        if extra:
            raise TaskQueryError(f"not movable parts of {self.name!r}: {', '.join(extra)}")
        return sum(self.shortest_path_length(n, o) for n, o in orientations.items())
