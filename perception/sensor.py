"""The RGB-D sensor model: a rendered image degraded the way a structured-light camera degrades.

Why a model at all: pybullet's depth is exact to float precision, so an estimator tuned on it
says nothing about a real camera. The model adds, in this order (all seeded):

- **axial noise** growing with distance, ``sigma_z = a + b (z - z0)^2`` (the usual fit for
  structured-light and active-stereo sensors; a = 0.3 mm, b = 1 mm/m^2 by default, which is
  between a Zivid 2 (the paper's camera, ~0.1-0.3 mm at 1 m) and a RealSense D415);
- **flying pixels** at depth discontinuities: a pixel next to a jump larger than
  ``edge_jump_m`` is, with probability ``flying_pixel_rate``, replaced by a random blend of the
  near and the far depth (the mixed returns every depth camera produces at silhouettes);
- **dropouts**: pixels with no return (``inf``), uniformly at ``dropout_rate``.

Instance masks come from the renderer's segmentation, degraded to stand in for a learned
segmenter's predicted masks: ``erosion_px`` of binary erosion (predicted masks are usually
conservative at the boundary) and ``boundary_flip_rate``: each pixel within one pixel of a mask
boundary takes the label of a random 4-neighbour with that probability.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from arch_bt.backend import CameraImage
from perception.errors import PerceptionConfigError


def _check(name: str, value: float, lo: float, hi: float = math.inf, lo_open=False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PerceptionConfigError(f"{name}: expected a finite number, got {value!r}")
    if value < lo or (lo_open and value == lo) or value > hi:
        lo_b = "(" if lo_open else "["
        raise PerceptionConfigError(f"{name}: {value} is out of range {lo_b}{lo}, {hi}]")


@dataclass(frozen=True)
class DepthNoise:
    """Depth degradation; metres. All zeros = exact depth."""

    sigma_base_m: float = 0.0003
    sigma_quad_m_per_m2: float = 0.001
    z0_m: float = 0.3
    dropout_rate: float = 0.01
    flying_pixel_rate: float = 0.5
    edge_jump_m: float = 0.005

    def __post_init__(self) -> None:
        _check("depth.sigma_base_m", self.sigma_base_m, 0.0, 0.05)
        _check("depth.sigma_quad_m_per_m2", self.sigma_quad_m_per_m2, 0.0, 0.1)
        _check("depth.z0_m", self.z0_m, 0.0, 10.0)
        _check("depth.dropout_rate", self.dropout_rate, 0.0, 0.9)
        _check("depth.flying_pixel_rate", self.flying_pixel_rate, 0.0, 1.0)
        _check("depth.edge_jump_m", self.edge_jump_m, 0.0, 1.0, lo_open=True)

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Axial standard deviation (m) at depth z (m)."""
        return self.sigma_base_m + self.sigma_quad_m_per_m2 * (np.asarray(z) - self.z0_m) ** 2


@dataclass(frozen=True)
class MaskNoise:
    """Degradation of the instance masks (standing in for predicted masks)."""

    erosion_px: int = 1
    boundary_flip_rate: float = 0.05

    def __post_init__(self) -> None:
        if isinstance(self.erosion_px, bool) or not isinstance(self.erosion_px, int):
            raise PerceptionConfigError(f"masks.erosion_px: expected an int, got {self.erosion_px!r}")
        if not 0 <= self.erosion_px <= 10:
            raise PerceptionConfigError(f"masks.erosion_px: {self.erosion_px} is out of range [0, 10]")
        _check("masks.boundary_flip_rate", self.boundary_flip_rate, 0.0, 1.0)


@dataclass(frozen=True)
class SensorConfig:
    """What the sensor degrades; ``depth=None`` keeps the rendered depth exact."""

    depth: DepthNoise | None = field(default_factory=DepthNoise)
    masks: MaskNoise = field(default_factory=MaskNoise)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.depth is not None and not isinstance(self.depth, DepthNoise):
            raise PerceptionConfigError(f"depth: expected DepthNoise or None, got {self.depth!r}")
        if not isinstance(self.masks, MaskNoise):
            raise PerceptionConfigError(f"masks: expected MaskNoise, got {self.masks!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise PerceptionConfigError(f"seed: expected an int, got {self.seed!r}")

    @staticmethod
    def ideal(seed: int = 0) -> "SensorConfig":
        """Exact depth and exact masks (the renderer's own output)."""
        return SensorConfig(depth=None, masks=MaskNoise(0, 0.0), seed=seed)

    @staticmethod
    def structured_light(seed: int = 0) -> "SensorConfig":
        """The default noisy sensor (see the module docstring)."""
        return SensorConfig(seed=seed)


@dataclass(frozen=True, eq=False)
class Observation:
    """One degraded RGB-D frame with per-part masks."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres along the optical axis; inf = no return
    masks: dict[str, np.ndarray]  # body name -> (H, W) bool
    intrinsics: np.ndarray  # (3, 3)
    world_from_camera: np.ndarray  # (4, 4); camera x right, y down, z forward

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape  # type: ignore[return-value]


def apply_depth_noise(depth: np.ndarray, cfg: DepthNoise, rng: np.random.Generator) -> np.ndarray:
    """(H, W) metric depth -> degraded copy (float32). ``inf`` stays ``inf``."""
    z = np.asarray(depth, dtype=np.float64).copy()
    valid = np.isfinite(z)
    zf = np.where(valid, z, 0.0)
    # flying pixels: blend of the two sides of a jump, decided on the clean depth
    big = np.where(valid, z, 1e3)
    jump = np.zeros(z.shape, bool)
    other = np.zeros_like(zf)
    pad = np.pad(big, 1, mode="edge")  # no wrap-around at the image border
    for nb in (pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]):
        edge = (np.abs(nb - big) > cfg.edge_jump_m) & valid & (nb < 1e3) & (nb > big)
        take = edge & ~jump  # a near pixel mixed with its far neighbour
        other[take] = nb[take]
        jump |= edge
    fly = jump & (rng.random(z.shape) < cfg.flying_pixel_rate)
    w = rng.random(z.shape)
    z[fly] = (w * zf + (1.0 - w) * other)[fly]
    # axial noise after the blend (a flying pixel is also noisy)
    noise = rng.standard_normal(z.shape) * cfg.sigma(zf)
    z[valid] += noise[valid]
    z[rng.random(z.shape) < cfg.dropout_rate] = np.inf
    return z.astype(np.float32)


def _erode(mask: np.ndarray, px: int) -> np.ndarray:
    m = mask.copy()
    for _ in range(px):
        inner = m.copy()
        inner[1:, :] &= m[:-1, :]
        inner[:-1, :] &= m[1:, :]
        inner[:, 1:] &= m[:, :-1]
        inner[:, :-1] &= m[:, 1:]
        inner[0, :] = inner[-1, :] = inner[:, 0] = inner[:, -1] = False
        m = inner
    return m


def noisy_labels(seg: np.ndarray, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Each pixel on a label boundary takes a random 4-neighbour's label with probability rate."""
    s = np.asarray(seg)
    if rate <= 0:
        return s.copy()
    pad = np.pad(s, 1, mode="edge")
    nbs = np.stack([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])  # (4, H, W)
    boundary = np.any(nbs != s[None], axis=0)
    flip = boundary & (rng.random(s.shape) < rate)
    pick = rng.integers(0, 4, size=s.shape)
    chosen = np.take_along_axis(nbs, pick[None], axis=0)[0]
    out = s.copy()
    out[flip] = chosen[flip]
    return out


def instance_masks(seg: np.ndarray, labels: dict[int, str], cfg: MaskNoise,
                   rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Body name -> (H, W) bool mask from a segmentation image, degraded by ``cfg``."""
    s = noisy_labels(seg, cfg.boundary_flip_rate, rng)
    out: dict[str, np.ndarray] = {}
    for uid, name in labels.items():
        m = s == uid
        if cfg.erosion_px:
            m = _erode(m, cfg.erosion_px)
        out[name] = m
    return out


class Sensor:
    """Renders the workcell camera through a backend and degrades the frame. Seeded: the n-th
    capture of a sensor built with the same config is the same for the same scene."""

    def __init__(self, config: SensorConfig | None = None):
        self.config = config if config is not None else SensorConfig()
        self._rng = np.random.default_rng(self.config.seed)

    def degrade(self, img: CameraImage) -> Observation:
        depth = img.depth.astype(np.float32)
        if self.config.depth is not None:
            depth = apply_depth_noise(depth, self.config.depth, self._rng)
        masks = instance_masks(img.segmentation, img.labels, self.config.masks, self._rng)
        return Observation(img.rgb, depth, masks, np.asarray(img.intrinsics, float),
                           np.asarray(img.world_from_camera, float))

    def capture(self, backend) -> Observation:
        """Render the backend's workcell camera and degrade the frame."""
        return self.degrade(backend.render())


__all__ = ["DepthNoise", "MaskNoise", "SensorConfig", "Observation", "Sensor",
           "apply_depth_noise", "instance_masks", "noisy_labels"]
