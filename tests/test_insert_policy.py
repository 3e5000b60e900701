"""Loading an INSERT policy: one zip holds the weights and their observation normalizer; every
way a checkpoint can be wrong gives an error that names the file."""

from __future__ import annotations

import zipfile

import gymnasium as gym
import numpy as np
import pytest

from skills.insert.observation import OBS_DIM
from skills.insert.policy import NORMALIZER_MEMBER, InsertPolicy, PolicyLoadError, save_policy
from skills.insert.skill import DEFAULT_CHECKPOINT


class _Spaces(gym.Env):
    observation_space = gym.spaces.Box(-50.0, 50.0, (OBS_DIM,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(OBS_DIM, np.float32), {}

    def step(self, action):
        return np.zeros(OBS_DIM, np.float32), 0.0, True, False, {}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", _Spaces(), seed=0, n_steps=8, batch_size=8,
                policy_kwargs=dict(net_arch=[8]), device="cpu")
    path = tmp_path_factory.mktemp("ckpt") / "tiny.zip"
    mean = np.linspace(-1, 1, OBS_DIM)
    var = np.full(OBS_DIM, 4.0)
    save_policy(model, mean, var, path, meta={"steps": 0})
    return path


def test_the_normalizer_travels_inside_the_checkpoint(checkpoint):
    pol = InsertPolicy.load(checkpoint)
    assert np.allclose(pol.mean, np.linspace(-1, 1, OBS_DIM))
    assert np.allclose(pol.std, 2.0, atol=1e-6)
    obs = np.linspace(-1, 1, OBS_DIM)
    assert np.allclose(pol.normalize(obs), 0.0, atol=1e-6)
    assert np.allclose(pol.normalize(obs + 200.0), 10.0)  # clipped like in training


def test_inference_is_deterministic(checkpoint):
    pol = InsertPolicy.load(checkpoint)
    obs = np.random.default_rng(0).normal(size=OBS_DIM)
    a, b = pol.act(obs), pol.act(obs)
    assert a.shape == (6,) and np.array_equal(a, b)


def test_a_missing_checkpoint_names_the_file(tmp_path):
    missing = tmp_path / "nope.zip"
    with pytest.raises(PolicyLoadError, match="not found.*nope.zip"):
        InsertPolicy.load(missing)


def test_a_corrupt_checkpoint_names_the_file(tmp_path):
    bad = tmp_path / "corrupt.zip"
    bad.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(PolicyLoadError, match="corrupt.zip.*corrupt"):
        InsertPolicy.load(bad)


def test_a_truncated_checkpoint_names_the_file(checkpoint, tmp_path):
    cut = tmp_path / "cut.zip"
    cut.write_bytes(checkpoint.read_bytes()[:2000])
    with pytest.raises(PolicyLoadError, match="cut.zip"):
        InsertPolicy.load(cut)


def test_a_zip_without_the_normalizer_is_not_an_insert_policy(tmp_path):
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("data", "{}")
    with pytest.raises(PolicyLoadError, match=f"other.zip.*{NORMALIZER_MEMBER}"):
        InsertPolicy.load(other)


def test_a_damaged_model_inside_a_valid_zip_names_the_file(checkpoint, tmp_path):
    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(checkpoint) as src, zipfile.ZipFile(broken, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, b"not a torch file" if name.endswith(".pth") else data)
    with pytest.raises(PolicyLoadError, match="broken.zip.*could not load"):
        InsertPolicy.load(broken)


def test_the_shipped_checkpoint_loads_and_acts():
    pol = InsertPolicy.load(DEFAULT_CHECKPOINT)
    a = pol.act(np.zeros(OBS_DIM))
    assert a.shape == (6,) and np.all(np.isfinite(a))


def _tiny_model():
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", _Spaces(), seed=0, n_steps=8, batch_size=8,
               policy_kwargs=dict(net_arch=[8]), device="cpu")


def test_a_residual_checkpoint_carries_its_base_parameters(tmp_path):
    from dataclasses import asdict

    from skills.insert.scripted import SpiralConfig

    params = {**asdict(SpiralConfig()), "pitch": 0.0015}
    path = save_policy(_tiny_model(), np.zeros(OBS_DIM), np.ones(OBS_DIM), tmp_path / "r.zip",
                       meta={"base": "spiral", "base_params": params})
    pol = InsertPolicy.load(path)
    assert pol.base == "spiral" and pol.base_params["pitch"] == 0.0015


def test_a_residual_checkpoint_without_its_base_parameters_is_refused(tmp_path):
    path = save_policy(_tiny_model(), np.zeros(OBS_DIM), np.ones(OBS_DIM), tmp_path / "old.zip",
                       meta={"base": "spiral"})
    with pytest.raises(PolicyLoadError, match="old.zip.*without its base_params"):
        InsertPolicy.load(path)


def test_unknown_base_parameters_name_the_file_and_the_parameter(tmp_path):
    path = save_policy(_tiny_model(), np.zeros(OBS_DIM), np.ones(OBS_DIM), tmp_path / "odd.zip",
                       meta={"base": "spiral", "base_params": {"pitchh": 0.001}})
    with pytest.raises(PolicyLoadError, match="odd.zip.*pitchh"):
        InsertPolicy.load(path)


def test_a_checkpoint_runs_with_the_controller_it_was_trained_with(tmp_path):
    from dataclasses import asdict

    from skills.insert.controller import ControllerConfig
    from skills.insert.scripted import SpiralConfig
    from skills.insert.skill import InsertSkill

    trained = asdict(ControllerConfig(max_linear_xy=0.004))
    path = save_policy(_tiny_model(), np.zeros(OBS_DIM), np.ones(OBS_DIM), tmp_path / "c.zip",
                       meta={"base": "spiral", "base_params": asdict(SpiralConfig()),
                             "controller": trained})
    skill = InsertSkill(checkpoint=path)
    assert skill.controller_config == ControllerConfig(max_linear_xy=0.004)
    # an explicit controller still overrides it
    assert InsertSkill(checkpoint=path, controller=ControllerConfig()).controller_config == ControllerConfig()


def test_a_bad_recorded_controller_names_the_file(tmp_path):
    from dataclasses import asdict

    from skills.insert.scripted import SpiralConfig

    path = save_policy(_tiny_model(), np.zeros(OBS_DIM), np.ones(OBS_DIM), tmp_path / "bad.zip",
                       meta={"base": "spiral", "base_params": asdict(SpiralConfig()),
                             "controller": {"max_linear_xyz": 0.01}})
    with pytest.raises(PolicyLoadError, match="bad.zip.*controller.*max_linear_xyz"):
        InsertPolicy.load(path)
