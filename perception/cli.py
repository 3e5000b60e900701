"""``arch perceive TASK --seed N --out poses.png``: render, estimate every part, draw."""

from __future__ import annotations

import logging
from pathlib import Path

from arch_bt.backends.scene import build_scene
from arch_bt.imageio import hstack, write_png
from arch_bt.tasks import load_task
from perception.draw import draw_estimates
from perception.models import model_from_geometry
from perception.estimator import PoseEstimator
from perception.sensor import Sensor, SensorConfig
from perception.symmetry import pose_error

log = logging.getLogger(__name__)


def perceive(task_file: Path, seed: int, out: Path, ideal: bool = False) -> int:
    task = load_task(task_file)
    models = {n: model_from_geometry(task.geometry(n)) for n in task.movable_parts}
    est = PoseEstimator(models)
    scene = build_scene(task, seed=seed)
    try:
        cfg = SensorConfig.ideal(seed) if ideal else SensorConfig.structured_light(seed)
        obs = Sensor(cfg).capture(scene.backend)
        results = [est.estimate(obs, n) for n in task.movable_parts]
        print(f"{task.name} seed {seed}: {len(results)} parts "
              f"({'ideal' if ideal else 'structured-light noise'})")
        for e in results:
            truth = scene.backend.body_pose(e.name)
            if e.pose is None:
                print(f"  {e.name:14s} not estimated: {', '.join(e.reasons)}")
                continue
            t, r = pose_error(e.pose, truth, models[e.name])
            flag = "POOR " + ",".join(e.reasons) if e.poor else "ok"
            print(f"  {e.name:14s} {flag:22s} fitness {e.fitness:.2f} residual "
                  f"{e.residual_m * 1e3:.2f} mm  |  vs truth {t * 1e3:5.2f} mm {r * 57.2958:5.2f} deg"
                  f"  ({e.seconds:.2f} s)")
        overlay = draw_estimates(obs.rgb, obs.intrinsics, obs.world_from_camera, results, models)
        path = write_png(out, hstack([obs.rgb, overlay, _zoom(overlay, obs, task.movable_parts)]))
    finally:
        scene.close()
    print(f"wrote {path}: camera image | estimated poses (axes x red, y green, z blue; white "
          f"outline = model at the estimate, red + cross = flagged poor) | the same, zoomed")
    return 0


def _zoom(img, obs, names, pad: int = 16):
    """The overlay cropped around the parts and enlarged to the image height (nearest)."""
    import numpy as np

    m = np.zeros(obs.depth.shape, bool)
    for n in names:
        if n in obs.masks:
            m |= obs.masks[n]
    if not m.any():
        return img
    rows, cols = np.nonzero(m)
    H, W = m.shape
    r0, r1 = max(0, rows.min() - pad), min(H, rows.max() + pad)
    c0, c1 = max(0, cols.min() - pad), min(W, cols.max() + pad)
    crop = img[r0:r1, c0:c1]
    k = max(1, H // max(1, crop.shape[0]))
    return np.kron(crop, np.ones((k, k, 1), dtype=np.uint8))
