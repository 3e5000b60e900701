"""Headless renders of a task's workcell for people to look at (``arch task render``)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path


from arch_bt.backends.scene import build_scene, presentation_camera, show_goal_configuration
from arch_bt.imageio import hstack, write_png
from arch_bt.tasks import TaskSpec

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderReport:
    path: Path
    build_seconds: float
    render_seconds: float
    size: tuple[int, int]


def render_task(task: TaskSpec, out: str | Path, seed: int = 0, height: int = 480) -> RenderReport:
    """Write one PNG with three panels: the workcell with parts at their seeded initial poses,
    the same view with every part at its goal pose, and the workcell RGB-D camera's view."""
    scene = build_scene(task, seed=seed)
    try:
        t0 = time.perf_counter()
        be = scene.backend
        cam = presentation_camera(task)
        w = int(round(height * 4 / 3))
        initial = be.render(cam, width=w, height=height).rgb
        overhead = be.render(width=height, height=height).rgb
        show_goal_configuration(scene)
        goal = be.render(cam, width=w, height=height).rgb
        img = hstack([initial, goal, overhead])
        path = write_png(out, img)
        dt = time.perf_counter() - t0
    finally:
        scene.close()
    log.info("rendered %s to %s (build %.2f s, render %.2f s)", task.name, path,
             scene.build_seconds, dt)
    return RenderReport(path, scene.build_seconds, dt, (img.shape[1], img.shape[0]))


__all__ = ["render_task", "RenderReport"]
