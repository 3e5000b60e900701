"""The learned arbiter behind the engine's policy interface (``policy: {name: dit, options:
{checkpoint: ...}}``). It sees what every non-privileged policy sees: the decision's
observation (world-model poses, proprioception, the booked state, the trigger), the offered
options with their feasibility, and the decision history; it is built from the task alone.

Each decision: the observation becomes the model's token streams (:mod:`arch_dit.features`,
the same code the dataset uses), one forward pass scores every offered option (infeasible ones
masked unless ``mask: false``), the best is chosen, and for a primitive with learned
parameters (PLACE's put-down pose) the parameters are regressed or, with the diffusion head,
sampled by DDIM. ``params: default`` leaves them to the primitive (the paper's defaults) and
only reports the prediction. The full score distribution and the latency go into the trace.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from arch_bt.demo.schema import PARAM_SPACES, Vocabulary, decode_place_pose, encode_observation
from arch_bt.engine.arbiter import Decision, DecisionRecord, Observation, Option
from arch_bt.engine.policies import PolicyError, PolicyInputs
from arch_dit.checkpoint import CheckpointError, LoadedArbiter, load_checkpoint
from arch_dit.features import HistoryItem, TaskGraph, build_sample, global_features

log = logging.getLogger(__name__)

_OUTCOME = {"success": 1, "failure": 0}


class DiTPolicy:
    name = "dit"

    def __init__(self, loaded: LoadedArbiter, task: Any, mask: bool = True,
                 params: str = "predicted", seed: int = 0, threads: int = 1,
                 min_param_samples: int = 5, unknown_options: str = "error"):
        if params not in ("predicted", "default"):
            raise PolicyError(f"dit: params must be 'predicted' or 'default', got {params!r}")
        if unknown_options not in ("error", "ignore"):
            raise PolicyError(f"dit: unknown_options must be 'error' or 'ignore', got "
                              f"{unknown_options!r}")
        #: a tree offering primitives the model was never trained on: refuse ("error"), or
        #: never choose them ("ignore": the tree's extra recovery options stay unused)
        self.unknown_options = unknown_options
        self.loaded, self.model = loaded, loaded.model
        self.task, self.mask, self.params_mode = task, mask, params
        self.vocab = Vocabulary(tuple(task.order), loaded.vocab.skills)
        self.graph = TaskGraph.from_task(task, self.vocab.parts)
        self.seed = seed
        self.threads = threads
        torch.set_num_threads(threads)  # process-wide: a suite worker decides on one core
        #: parameters are predicted only for skills the head saw this many examples of
        self.min_param_samples = min_param_samples
        self.param_samples = dict(loaded.train.get("param_samples") or {})
        self.latencies_ms: list[float] = []
        self._globs: dict[tuple[str, int], np.ndarray] = {}
        self._pending: np.ndarray | None = None
        self._ddim: Any = None

    @classmethod
    def from_options(cls, inputs: PolicyInputs, checkpoint: str | None = None,
                     mask: bool = True, params: str = "predicted",
                     allow_other_task: bool = False, threads: int = 1,
                     min_param_samples: int = 5, unknown_options: str = "error") -> DiTPolicy:
        if not checkpoint:
            raise PolicyError("policy dit needs options: {checkpoint: PATH}")
        try:
            loaded = load_checkpoint(checkpoint)
        except CheckpointError as e:
            raise PolicyError(str(e)) from None
        task = inputs.task
        if loaded.task != task.name and not allow_other_task:
            raise PolicyError(f"{checkpoint}: trained on task {loaded.task!r}, not "
                              f"{task.name!r} (allow_other_task: true runs it anyway)")
        # parts the checkpoint never saw are fine: the tokens are per part, without names
        # (the Hexagon-trained FMB arbiter runs the other eight pegs)
        return cls(loaded, task, mask=bool(mask), params=params, seed=inputs.seed,
                   threads=int(threads), min_param_samples=int(min_param_samples),
                   unknown_options=str(unknown_options))

    # --- the interface ------------------------------------------------------------------------
    def decide(self, observation: Observation, options: Sequence[Option],
               history: Sequence[DecisionRecord]) -> Decision:
        t0 = time.perf_counter()
        unknown = {o.skill for o in options if o.skill not in self.vocab.skills}
        if unknown and self.unknown_options == "error":
            # another option vocabulary: the tree offers primitives the model never scored
            raise PolicyError(f"{self.loaded.path}: trained on the options "
                              f"{', '.join(self.vocab.skills)}; the tree offers "
                              f"{', '.join(sorted(map(str, unknown)))} too "
                              "(unknown_options: ignore never chooses them)")
        all_options = list(options)
        options = [o for o in options if o.skill in self.vocab.skills]
        obs = encode_observation(self.vocab, observation, options)
        if history and self._pending is not None:
            last = history[-1]
            self._globs.setdefault((last.arbiter, last.index), self._pending)
        past = [HistoryItem(self.vocab.skill_index(r.skill), self.vocab.part_index(r.part),
                            _OUTCOME.get(r.outcome or "", -1), r.reason,
                            self._globs.get((r.arbiter, r.index), global_features(obs)))
                for r in history if r.skill in self.vocab.skills]
        sample = build_sample(obs, past, self.graph, len(self.vocab.skills),
                              self.model.cfg.history)
        self._pending = global_features(obs)
        b = {k: torch.as_tensor(v).unsqueeze(0) for k, v in sample.items()}
        with torch.no_grad():
            z, o = self.model.logits(b["part"], b["glob"], b["hist"], b["hist_pad"],
                                     b["offered"], b["feasible"], self.mask)
        probs = torch.softmax(z.flatten(1), 1).reshape(z.shape)[0].numpy()  # (S, N + 1)
        scores = {o.key: 0.0 for o in all_options}
        n = self.vocab.n_parts
        best, best_p = None, -1.0
        for opt in options:
            si = self.vocab.skill_index(opt.skill)
            p = float(probs[si, self.vocab.part_index(opt.part)]) if si >= 0 else 0.0
            scores[opt.key] = p
            if p > best_p:
                best, best_p = opt, p
        if best is None or not np.isfinite(best_p) or best_p <= 0.0:
            return Decision.give_up("dit: no option it was trained on is offered", scores)
        if self.mask and not any(o.feasible for o in options):
            # every option the model knows is infeasible (its mask fell back to scoring them
            # all); one it was never trained on is feasible (the FMB tree's PLACE, which the
            # Hexagon demonstrations never used, left alone by a retry limit): take that rather
            # than an option the tree refused. Said in the decision's info.
            other = next((o for o in all_options if o.feasible and o not in options), None)
            if other is not None:
                return Decision(other.key, {}, scores, "dit: no option it knows is feasible; "
                                f"the only feasible ones are new to it: {other.key}", {},
                                {"fallback": "unknown_feasible", "model_choice": best.key})
        si, pi = self.vocab.skill_index(best.skill), self.vocab.part_index(best.part)
        skill_params: dict[str, Any] = {}
        info: dict[str, Any] = {"p": round(best_p, 4)}
        if best.skill in PARAM_SPACES and pi < n and best.part in observation.parts:
            why_default = self._why_default(best, history)
            if why_default:
                info["params"] = f"primitive's default: {why_default}"
            else:
                x = self._params(b, o, si, pi)
                pose = decode_place_pose(x, observation.parts[best.part])
                info["predicted_pose"] = [round(float(v), 4) for v in (*pose.position,
                                                                       *pose.orientation)]
                if self.params_mode == "predicted":
                    skill_params["pose"] = pose
                    info["params"] = "predicted"
        ms = (time.perf_counter() - t0) * 1000.0
        self.latencies_ms.append(ms)
        info["latency_ms"] = round(ms, 2)
        return Decision(best.key, {}, scores, f"dit p={best_p:.2f}", skill_params, info)

    def _why_default(self, option: Option, history: Sequence[DecisionRecord]) -> str:
        """Why this decision leaves the parameters to the primitive ('' to predict them)."""
        if self.params_mode == "default":
            return "params: default"
        n = int(self.param_samples.get(option.skill or "", 0))
        if n < self.min_param_samples:
            return f"the head saw {n} {option.skill} examples (< {self.min_param_samples})"
        last = history[-1] if history else None
        if last is not None and last.choice == option.key and last.outcome == "failure" \
                and last.skill_params:
            return "the predicted parameters of the same option just failed"
        return ""

    def _params(self, b: dict[str, torch.Tensor], o: torch.Tensor, si: int, pi: int
                ) -> np.ndarray:
        m = self.model
        skill = torch.tensor([si])
        part = torch.tensor([pi])
        with torch.no_grad():
            if m.cfg.head == "classifier":
                x = m.params_from(o, skill, part)  # (1, P) normalised
            else:
                x = self._sample(b, skill, part)
            x = x * m.norm_params.std + m.norm_params.mean
        return x[0].numpy()

    def _sample(self, b: dict[str, torch.Tensor], skill: torch.Tensor, part: torch.Tensor
                ) -> torch.Tensor:
        """DDIM reverse diffusion with the DiT as denoiser (seeded: the same decision twice
        gives the same parameters)."""
        from diffusers import DDIMScheduler

        m = self.model
        if self._ddim is None:
            self._ddim = DDIMScheduler(num_train_timesteps=m.cfg.diffusion_steps,
                                       beta_schedule="squaredcos_cap_v2", clip_sample=False)
        sched = self._ddim
        sched.set_timesteps(m.cfg.sample_steps)
        gen = torch.Generator().manual_seed(self.seed + len(self.latencies_ms))
        x = torch.randn((1, m.cfg.param_dim), generator=gen)
        for t in sched.timesteps:
            eps = m.denoise(b["part"], b["glob"], b["hist"], b["hist_pad"], skill, part, x,
                            t.reshape(1))
            x = sched.step(eps, t, x).prev_sample
        return x
