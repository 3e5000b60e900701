"""Train the INSERT policy with PPO: ``python -m skills.insert.train --seed 0 --steps 400000``.

Vector envs are DummyVecEnv (fastest on 2 cores, ../shared/STACK.md), observations are
normalized by VecNormalize during training and the running statistics are written into the
checkpoint as the policy's own normalizer (see :mod:`skills.insert.policy`). Periodic evaluation
on held-out seeds gives the learning curve; the best and the final policy are both exported.
TensorBoard logs go to ``runs/`` (git-ignored).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

log = logging.getLogger("skills.insert.train")


def evaluate(model_or_policy, config, seeds, act) -> dict:
    """Run ``act(obs)`` deterministically on ``InsertEnv(config)`` for the given seeds."""
    from skills.insert.env import InsertEnv

    env = InsertEnv(config)
    try:
        out = []
        for s in seeds:
            obs, _ = env.reset(seed=int(s))
            while True:
                obs, _, term, trunc, info = env.step(act(obs))
                if term or trunc:
                    break
            out.append(info)
    finally:
        env.close()
    ok = [i["success"] for i in out]
    reasons: dict[str, int] = {}
    for i in out:
        if not i["success"]:
            reasons[i["reason"]] = reasons.get(i["reason"], 0) + 1
    return {"n": len(ok), "success_rate": float(np.mean(ok)), "failures": reasons}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=400_000, help="policy steps in total")
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--task", default="tasks/fmb.yaml")
    ap.add_argument("--part", default="hexagon")
    ap.add_argument("--out", default="checkpoints/insert", help="where the shipped policy goes")
    ap.add_argument("--name", default="insert_hexagon")
    ap.add_argument("--runs", default="runs/insert", help="TensorBoard logs and checkpoints")
    ap.add_argument("--eval-every", type=int, default=40_000)
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--base", default="spiral", choices=["spiral", "servo"], help="base controller of the residual")
    ap.add_argument("--lr", type=float, default=1e-4, help="PPO learning rate")
    ap.add_argument("--log-std-init", type=float, default=-2.5,
                    help="initial log std of the residual (small: start close to the base)")
    ap.add_argument("--n-steps", type=int, default=512, help="rollout length per env per update")
    ap.add_argument("--no-progress-bar", dest="progress_bar", action="store_false")
    ap.add_argument("--fixed-receptacle", dest="movable_receptacle", action="store_false",
                    help="a receptacle that is a movable part (a leg under its foot) stands fixed "
                         "at its assembled pose, as the shipped policies were trained; default: "
                         "a body in its own socket, as at run time")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    from skills.insert.controller import base_params
    from skills.insert.env import InsertEnvConfig, make_env
    from skills.insert.policy import InsertPolicy, save_policy

    torch.set_num_threads(args.threads)
    cfg = InsertEnvConfig(task=args.task, part=args.part, base=args.base,
                          movable_receptacle=args.movable_receptacle)
    run_dir = Path(args.runs) / f"{args.name}_seed{args.seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    venv = DummyVecEnv([make_env(cfg, seed=args.seed * 1000 + i) for i in range(args.envs)])
    venv = VecMonitor(venv, info_keywords=("is_success",))
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=0.99)
    venv.seed(args.seed)
    model = PPO(
        "MlpPolicy", venv, seed=args.seed, n_steps=args.n_steps, batch_size=256, n_epochs=5,
        learning_rate=args.lr, gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
        max_grad_norm=0.5, policy_kwargs=dict(net_arch=[64, 64], log_std_init=args.log_std_init),
        tensorboard_log=str(run_dir), verbose=0, device="cpu",
    )
    eval_seeds = list(range(10_000, 10_000 + args.eval_episodes))
    curve: list[dict] = []
    best = {"success_rate": -1.0}
    t0 = time.perf_counter()

    def export(path: Path, extra: dict) -> None:
        save_policy(model, venv.obs_rms.mean, venv.obs_rms.var, path,
                    meta={**extra, "base": cfg.base, "base_params": base_params(cfg.base),
                          "controller": asdict(cfg.controller)})

    class Progress(BaseCallback):
        """Progress line, periodic evaluation (learning curve) and checkpoints."""

        _after_eval = staticmethod(lambda: None)

        def __init__(self) -> None:
            super().__init__()
            self._next_eval = args.eval_every
            self._next_log = 0

        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n >= self._next_log:
                el = time.perf_counter() - t0
                rate = n / max(el, 1e-9)
                eta = (args.steps - n) / max(rate, 1e-9)
                log.info("progress %6.1f%%  %d/%d steps  %.0f steps/s  elapsed %.0fs  eta %.0fs",
                         100 * n / args.steps, n, args.steps, rate, el, eta)
                self._next_log = n + 5000
            if n >= self._next_eval:
                self._next_eval += args.eval_every
                self._evaluate(n)
            return True

        def _evaluate(self, n: int) -> None:
            path = run_dir / f"ckpt_{n:08d}.zip"
            export(path, {"steps": n})
            pol = InsertPolicy.load(path)
            res = evaluate(None, cfg, eval_seeds, pol.act)
            res.update(steps=n, wall_s=round(time.perf_counter() - t0, 1))
            curve.append(res)
            if n > 0:  # before learn() the model has no logger yet
                self.logger.record("eval/success_rate", res["success_rate"])
            log.info("eval at %d steps: %.0f%% inserted (%s)", n, 100 * res["success_rate"], res["failures"])
            if res["success_rate"] >= best["success_rate"]:
                best.clear()
                best.update(res)
                export(out_dir / f"{args.name}.zip", {"steps": n})
            (run_dir / "curve.json").write_text(json.dumps(curve, indent=1))
            self._after_eval()

    def write_sidecar(final: bool) -> None:
        sidecar = {
            "command": "python -m skills.insert.train " + " ".join(sys.argv[1:] if argv is None else argv),
            "seed": args.seed, "steps_planned": args.steps, "steps": int(model.num_timesteps),
            "finished": final, "wall_time_s": round(time.perf_counter() - t0, 1),
            "envs": args.envs, "policy_rate_hz": 125.0 / cfg.action_repeat,
            "env_config": json.loads(json.dumps(asdict(cfg))),
            "base_params": base_params(cfg.base),
            "selected": {"steps": best.get("steps"), "success_rate": best.get("success_rate"),
                         "eval_seeds": [eval_seeds[0], eval_seeds[-1]],
                         "note": "the shipped zip is the evaluation-best checkpoint"},
            "learning_curve": curve,
        }
        (out_dir / f"{args.name}.json").write_text(json.dumps(sidecar, indent=1))

    Progress._after_eval = staticmethod(lambda: write_sidecar(False))
    progress = Progress()
    progress.init_callback(model)
    progress._evaluate(0)  # the curve starts where the residual does: (almost) the base alone
    model.learn(total_timesteps=args.steps, callback=progress, tb_log_name="ppo",
                progress_bar=args.progress_bar)
    cb_final = Progress()
    cb_final.init_callback(model)
    cb_final._evaluate(model.num_timesteps)
    wall = time.perf_counter() - t0
    write_sidecar(True)
    venv.close()
    log.info("done in %.0f s; best %.0f%% at %d steps", wall, 100 * best["success_rate"], best["steps"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
