"""The trained INSERT policy: checkpoint loading and deterministic CPU inference.

A checkpoint is one SB3 PPO zip. The policy's observation normalizer (the running mean and
variance from training) is stored *inside* that zip as ``insert_normalizer.json`` so the weights
and their normalizer can never be separated; SB3 ignores the extra member when loading.
Inference: ``residual = pi((obs - mean) / sqrt(var + eps))`` clipped to [-10, 10] like training,
mean action (deterministic).
"""

from __future__ import annotations

import json
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arch_bt.errors import InputError
from skills.insert.observation import OBS_DIM

log = logging.getLogger(__name__)

NORMALIZER_MEMBER = "insert_normalizer.json"
CLIP_OBS = 10.0
EPS = 1e-8


class PolicyLoadError(InputError):
    """A policy checkpoint is missing, unreadable or not an INSERT policy."""


def save_policy(model, mean: np.ndarray, var: np.ndarray, path: str | Path, meta: dict | None = None) -> Path:
    """Write ``model`` (SB3) and its normalizer into one zip at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(path))
    norm = {"obs_dim": OBS_DIM, "mean": np.asarray(mean, float).tolist(),
            "var": np.asarray(var, float).tolist(), "clip": CLIP_OBS, "meta": meta or {}}
    with zipfile.ZipFile(path, "a") as z:
        z.writestr(NORMALIZER_MEMBER, json.dumps(norm))
    return path


@dataclass
class InsertPolicy:
    """Deterministic INSERT policy: ``act(obs (OBS_DIM,)) -> residual action (6,)``."""

    path: Path
    model: object  # stable_baselines3.PPO
    mean: np.ndarray  # (OBS_DIM,)
    std: np.ndarray  # (OBS_DIM,)
    meta: dict
    residual: bool = True  # its output is added to the base controller's action
    base: str = "servo"  # which base (skills.insert.controller.make_base)
    base_params: dict | None = None  # its parameters, as trained
    # the twist controller it was trained with (a ControllerConfig, validated at load: its speed
    # limits scale every action); None for checkpoints from before it was recorded: they run
    # with the current defaults
    controller: object | None = None

    @staticmethod
    def load(path: str | Path) -> "InsertPolicy":
        path = Path(path)
        if not path.is_file():
            raise PolicyLoadError(f"INSERT policy checkpoint not found: {path}")
        try:
            with zipfile.ZipFile(path) as z:
                names = z.namelist()
                if NORMALIZER_MEMBER not in names:
                    if "data" not in names or "policy.pth" not in names:
                        # a cut file: zipfile finds the directory of the torch archive embedded
                        # in it, not the checkpoint's own
                        raise PolicyLoadError(
                            f"{path}: truncated or corrupt INSERT policy checkpoint (its zip "
                            f"directory lacks the members data, policy.pth, {NORMALIZER_MEMBER}; "
                            f"{path.stat().st_size} bytes)")
                    raise PolicyLoadError(f"{path}: not an INSERT policy checkpoint "
                                          f"(no {NORMALIZER_MEMBER}; an SB3 model without the "
                                          "observation normalizer it was trained with)")
                norm = json.loads(z.read(NORMALIZER_MEMBER))
        except zipfile.BadZipFile as e:
            raise PolicyLoadError(f"{path}: corrupt INSERT policy checkpoint (not a zip: {e})") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise PolicyLoadError(f"{path}: corrupt normalizer {NORMALIZER_MEMBER}: {e}") from None
        mean, var = np.asarray(norm.get("mean", []), float), np.asarray(norm.get("var", []), float)
        if mean.shape != (OBS_DIM,) or var.shape != (OBS_DIM,):
            raise PolicyLoadError(f"{path}: normalizer has shape {mean.shape}/{var.shape}, "
                                  f"expected ({OBS_DIM},)")
        import torch
        from stable_baselines3 import PPO

        torch.set_num_threads(1)
        try:
            model = PPO.load(str(path), device="cpu")
        except Exception as e:  # noqa: BLE001 - SB3 raises many kinds for a damaged file
            raise PolicyLoadError(f"{path}: could not load the PPO model: {type(e).__name__}: {e}") from None
        shape = model.observation_space.shape
        if shape != (OBS_DIM,) or model.action_space.shape != (6,):
            raise PolicyLoadError(f"{path}: policy spaces {shape}->{model.action_space.shape}, "
                                  f"expected ({OBS_DIM},)->(6,)")
        meta = dict(norm.get("meta", {}))
        base = str(meta.get("base", "servo"))
        if base != "servo" and not isinstance(meta.get("base_params"), dict):
            raise PolicyLoadError(f"{path}: residual policy on base {base!r} without its base_params "
                                  f"(re-train it: the base's defaults may have changed since)")
        try:
            from skills.insert.controller import make_base

            make_base(base, 0.016, meta.get("base_params"))
        except ValueError as e:
            raise PolicyLoadError(f"{path}: {e}") from None
        controller = meta.get("controller")
        if controller is not None:
            from skills.insert.controller import ControllerConfig

            try:
                controller = ControllerConfig(**controller)
            except (TypeError, ValueError) as e:
                raise PolicyLoadError(f"{path}: recorded controller configuration: {e}") from None
        else:
            log.warning("%s records no controller configuration: it runs with the current "
                        "ControllerConfig defaults, which may not be what it was trained with", path)
        return InsertPolicy(path, model, mean, np.sqrt(var + EPS), meta, base=base,
                            base_params=meta.get("base_params"), controller=controller)

    def controller_config(self):
        """The :class:`~skills.insert.controller.ControllerConfig` it was trained with."""
        from skills.insert.controller import ControllerConfig

        return self.controller if self.controller is not None else ControllerConfig()

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((np.asarray(obs, float) - self.mean) / self.std, -CLIP_OBS, CLIP_OBS).astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        a, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return np.asarray(a, float)
