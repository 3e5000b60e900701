"""Compose a simulated workcell for a task: robot + table (the backend), the fixture, the task's
fixed receptacles, and every movable part resting at a seeded initial pose in the grasp region.

Set-up places bodies directly (that is what "spawn" means); after :func:`build_scene` returns,
bodies only move through physics.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from arch_bt.backends.pybullet import PyBulletBackend
from arch_bt.cad.registry import build_part
from arch_bt.geometry import Pose
from arch_bt.spawn import Placement, SpawnItem, sample_placements
from arch_bt.tasks import TaskSpec

log = logging.getLogger(__name__)

FIXTURE = "fixture"
_FIXTURE_COLOR = (0.25, 0.25, 0.28, 1.0)
_RECEPTACLE_COLOR = (0.75, 0.15, 0.15, 1.0)

_PALETTE = [
    (0.85, 0.37, 0.0), (0.0, 0.45, 0.70), (0.0, 0.62, 0.45), (0.94, 0.89, 0.26),
    (0.80, 0.47, 0.65), (0.34, 0.71, 0.91), (0.90, 0.62, 0.0), (0.55, 0.35, 0.64),
    (0.6, 0.6, 0.6),
]


@dataclass
class Scene:
    task: TaskSpec
    backend: PyBulletBackend
    placements: dict[str, Placement]
    build_seconds: float

    def close(self) -> None:
        self.backend.close()


def part_color(index: int) -> tuple[float, float, float, float]:
    return (*_PALETTE[index % len(_PALETTE)], 1.0)


def spawn_items(task: TaskSpec, orientations: tuple[str, ...] | None = None) -> list[SpawnItem]:
    """What the spawner places; ``orientations`` (if given) restricts every part's choices."""
    items = []
    for n in task.movable_parts:
        allowed = task.part(n).orientations
        if orientations is not None:
            allowed = tuple(o for o in allowed if o in orientations) or allowed
        items.append(SpawnItem(n, np.asarray(task.geometry(n).visual_mesh().vertices), allowed))
    return items


def build_scene(task: TaskSpec, seed: int = 0, gui: bool = False, settle_s: float = 0.5,
                placements: dict[str, Placement] | None = None,
                orientations: tuple[str, ...] | None = None, friction_scale: float = 1.0,
                mass_scale: float = 1.0) -> Scene:
    """Build the workcell for ``task`` with parts at seeded initial poses, then let them settle.
    ``friction_scale`` and ``mass_scale`` randomize the parts' physics (suites draw them)."""
    t0 = time.perf_counter()
    wc = task.workcell
    be = PyBulletBackend(wc, gui=gui)
    try:
        # The re-orientation fixture belongs to the workcell; a task may also list it as a
        # fixed part anchored at the workcell's fixture pose (FMB does), then it is built once.
        if not any(task.part(n).pose_anchor == "fixture" for n in task.fixed_parts):
            be.add_part(FIXTURE, build_part("fmb_fixture", {}, None), wc.fixture, fixed=True,
                        color=_FIXTURE_COLOR)
        for name in task.fixed_parts:
            spec = task.part(name)
            color = _FIXTURE_COLOR if spec.pose_anchor == "fixture" else _RECEPTACLE_COLOR
            be.add_part(name, task.geometry(name), task.fixed_pose(name), fixed=True,
                        friction=spec.friction, color=color)
        if placements is None:
            rng = np.random.default_rng(seed)
            items = spawn_items(task, orientations)
            placements = {pl.name: pl for pl in sample_placements(items, wc.grasp_region, rng)}
        for i, name in enumerate(task.movable_parts):
            spec = task.part(name)
            be.add_part(name, task.geometry(name), placements[name].pose, fixed=False,
                        density=spec.density * mass_scale, friction=spec.friction * friction_scale,
                        color=part_color(i))
        be.step(max(1, int(round(settle_s / be.control_dt))))
    except BaseException:
        be.close()
        raise
    return Scene(task, be, dict(placements), time.perf_counter() - t0)


def show_goal_configuration(scene: Scene) -> None:
    """Put every movable part at its goal pose *for display only* (renders, figures); the scene
    is not meant to be stepped afterwards."""
    for name in scene.task.movable_parts:
        scene.backend.reset_body_pose(name, scene.task.goal_pose(name))


def presentation_camera(task: TaskSpec):
    """A three-quarter view of the whole workcell, for renders a person looks at."""
    from dataclasses import replace

    cam = task.workcell.camera
    return replace(cam, eye=(1.05, -0.62, 0.62), target=(0.46, -0.04, 0.03), up=(0.0, 0.0, 1.0),
                   fov_y_deg=42.0)


def goal_errors(scene: Scene) -> dict[str, tuple[float, float]]:
    """(translation m, rotation rad) of each movable part from its nominal goal pose."""
    out = {}
    for name in scene.task.movable_parts:
        out[name] = scene.backend.body_pose(name).distance_to(scene.task.goal_pose(name))
    return out


__all__ = ["Scene", "build_scene", "show_goal_configuration", "presentation_camera", "goal_errors",
           "FIXTURE"]
