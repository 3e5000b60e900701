"""Overlay of estimated poses on the camera image (axes + projected model outline), as the
paper's pose figure: red, green, blue = the part's x, y, z axes. Poor estimates are outlined in
red with a cross at the origin. Pure numpy drawing (no text)."""

from __future__ import annotations

import numpy as np

from perception.cloud import project
from perception.estimator import PoseEstimate
from perception.models import ModelCloud


def _line(img: np.ndarray, p0, p1, color, width: int = 2) -> None:
    H, W, _ = img.shape
    n = int(max(abs(p1[0] - p0[0]), abs(p1[1] - p0[1]))) + 1
    for s in np.linspace(0.0, 1.0, max(n, 2)):
        x, y = p0[0] + s * (p1[0] - p0[0]), p0[1] + s * (p1[1] - p0[1])
        xi, yi = int(round(x)), int(round(y))
        img[max(0, yi - width // 2):min(H, yi + width // 2 + 1),
            max(0, xi - width // 2):min(W, xi + width // 2 + 1)] = color


def draw_estimates(rgb: np.ndarray, K: np.ndarray, world_from_camera: np.ndarray,
                   estimates: list[PoseEstimate], models: dict[str, ModelCloud],
                   axis_m: float = 0.03) -> np.ndarray:
    img = np.array(rgb, dtype=np.uint8, copy=True)
    H, W, _ = img.shape
    for e in estimates:
        if e.pose is None:
            continue
        m = models[e.name]
        uv, z = project(e.pose.transform_points(m.points), K, world_from_camera)
        ok = (z > 0) & np.all(np.isfinite(uv), axis=1)
        cols, rows = np.round(uv[ok]).astype(int).T
        inside = (cols >= 0) & (cols < W) & (rows >= 0) & (rows < H)
        sil = np.zeros((H, W), bool)
        sil[rows[inside], cols[inside]] = True
        for _ in range(1):  # close the gaps between samples
            d = sil.copy()
            d[1:] |= sil[:-1]
            d[:-1] |= sil[1:]
            d[:, 1:] |= sil[:, :-1]
            d[:, :-1] |= sil[:, 1:]
            sil = d
        inner = sil.copy()
        inner[1:] &= sil[:-1]
        inner[:-1] &= sil[1:]
        inner[:, 1:] &= sil[:, :-1]
        inner[:, :-1] &= sil[:, 1:]
        img[sil & ~inner] = (255, 40, 40) if e.poor else (255, 255, 255)
        o = e.pose.p
        R = e.pose.rotation
        pts = np.array([o, o + axis_m * R[:, 0], o + axis_m * R[:, 1], o + axis_m * R[:, 2]])
        puv, _ = project(pts, K, world_from_camera)
        for k, color in ((1, (230, 0, 0)), (2, (0, 200, 0)), (3, (0, 60, 255))):
            _line(img, puv[0], puv[k], color)
        if e.poor:
            c = puv[0]
            _line(img, c - 6, c + 6, (255, 0, 0))
            _line(img, (c[0] - 6, c[1] + 6), (c[0] + 6, c[1] - 6), (255, 0, 0))
    return img


__all__ = ["draw_estimates"]
