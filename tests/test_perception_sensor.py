"""The sensor model: noise statistics, dropouts, flying pixels, masks, configuration checks."""

from __future__ import annotations

import numpy as np
import pytest

from perception.errors import PerceptionConfigError
from perception.sensor import DepthNoise, MaskNoise, SensorConfig, apply_depth_noise, instance_masks


@pytest.mark.parametrize("z", [0.5, 1.0, 1.5])
def test_axial_noise_has_the_configured_sigma_at_every_distance(z):
    cfg = DepthNoise(sigma_base_m=0.0005, sigma_quad_m_per_m2=0.002, z0_m=0.3, dropout_rate=0.0,
                     flying_pixel_rate=0.0)
    depth = np.full((200, 200), z, np.float32)
    out = apply_depth_noise(depth, cfg, np.random.default_rng(0))
    err = (out - depth).ravel()
    expected = 0.0005 + 0.002 * (z - 0.3) ** 2
    assert abs(err.mean()) < 0.05 * expected  # unbiased
    assert err.std() == pytest.approx(expected, rel=0.03)


def test_noise_grows_with_distance():
    cfg = DepthNoise()
    assert cfg.sigma(np.array(1.5)) > cfg.sigma(np.array(1.0)) > cfg.sigma(np.array(0.3))


def test_dropouts_remove_the_configured_fraction():
    cfg = DepthNoise(sigma_base_m=0.0, sigma_quad_m_per_m2=0.0, dropout_rate=0.1,
                     flying_pixel_rate=0.0)
    out = apply_depth_noise(np.ones((300, 300), np.float32), cfg, np.random.default_rng(1))
    assert np.mean(~np.isfinite(out)) == pytest.approx(0.1, abs=0.01)


def test_flying_pixels_lie_between_the_two_sides_of_an_edge_and_only_there():
    depth = np.full((50, 50), 1.0, np.float32)
    depth[:, 25:] = 0.9  # a step 10 cm nearer
    cfg = DepthNoise(sigma_base_m=0.0, sigma_quad_m_per_m2=0.0, dropout_rate=0.0,
                     flying_pixel_rate=1.0, edge_jump_m=0.005)
    out = apply_depth_noise(depth, cfg, np.random.default_rng(2))
    changed = np.argwhere(np.abs(out - depth) > 1e-6)
    assert len(changed) > 0
    assert set(changed[:, 1]) == {25}  # the near pixel at the edge
    vals = out[:, 25]
    assert np.all((vals >= 0.9 - 1e-6) & (vals <= 1.0 + 1e-6))


def test_inf_background_stays_inf_and_noise_is_seeded():
    depth = np.full((20, 20), np.inf, np.float32)
    depth[5:15, 5:15] = 1.0
    a = apply_depth_noise(depth, DepthNoise(dropout_rate=0.0), np.random.default_rng(3))
    b = apply_depth_noise(depth, DepthNoise(dropout_rate=0.0), np.random.default_rng(3))
    assert np.all(~np.isfinite(a[~np.isfinite(depth)]))
    assert np.array_equal(a, b)


def test_masks_are_eroded_and_label_noise_touches_only_boundaries():
    seg = np.full((40, 40), -1, np.int32)
    seg[10:30, 10:30] = 4
    exact = instance_masks(seg, {4: "peg"}, MaskNoise(0, 0.0), np.random.default_rng(0))["peg"]
    assert exact.sum() == 400
    eroded = instance_masks(seg, {4: "peg"}, MaskNoise(2, 0.0), np.random.default_rng(0))["peg"]
    assert eroded.sum() == 16 * 16 and not eroded[10:12].any()
    noisy = instance_masks(seg, {4: "peg"}, MaskNoise(0, 1.0), np.random.default_rng(0))["peg"]
    diff = noisy ^ exact
    assert diff.any()
    assert not diff[12:28, 12:28].any()  # interior untouched


@pytest.mark.parametrize("make, field", [
    (lambda: DepthNoise(sigma_base_m=-0.001), "depth.sigma_base_m"),
    (lambda: DepthNoise(dropout_rate=1.5), "depth.dropout_rate"),
    (lambda: DepthNoise(edge_jump_m=0.0), "depth.edge_jump_m"),
    (lambda: MaskNoise(erosion_px=-1), "masks.erosion_px"),
    (lambda: MaskNoise(erosion_px=1.5), "masks.erosion_px"),
    (lambda: SensorConfig(seed="3"), "seed"),
])
def test_bad_configuration_names_the_field(make, field):
    with pytest.raises(PerceptionConfigError, match=field.replace(".", r"\.")):
        make()
