"""The paper's refinement: minimise the one-way Chamfer distance from the observed points to the
posed model over a twist xi in se(3), with torch autograd and the exponential map.

    L(xi) = mean_j  min( min_i || p*_j - T(xi) p_i ||^2 , tau^2 )

``p*_j`` observed points (the masked cloud), ``p_i`` model samples, ``T(xi) = exp(xi^) T0`` a left
perturbation of the initial pose. One-way (observed -> model) because the camera sees only part
of the model; truncated at ``tau`` so that flying pixels and mask bleed pull with a bounded force.
The twist is expressed in a frame at the observed centroid with axes of the world, so that a
rotation step does not swing the part about a far-away origin (better conditioned), and the
translation part is scaled by the part's size so that one learning rate fits both.

Cost: a dense (N, M) nearest-neighbour search per iteration (forward only), so the clouds are kept small: observed points
voxel-downsampled, and only the model samples that face the camera at the initial pose (a
refinement moves the pose by a few degrees, never enough to turn unseen faces towards the camera).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree

from perception.models import ModelCloud


@dataclass(frozen=True)
class RefineConfig:
    iterations: int = 30  # at most
    lr: float = 0.02  # per unit of the scaled twist
    truncate_m: float = 0.004
    max_observed: int = 400
    max_model: int = 1500
    facing_cos: float = -0.2  # keep model samples with n . to_camera > this at the start
    # early stop: the best loss improved by less than `stop_rel` (relative) over the last
    # `stop_window` iterations and the twist moved less than `stop_step` (rad, or part radii)
    # meanwhile (an ICP-polished seed is usually settled after 10-15 iterations)
    stop_rel: float = 0.01
    stop_window: int = 5
    stop_step: float = 0.002
    threads: int = 1  # torch intra-op threads while refining (tiny tensors: 1 is fastest)


def hat(w: torch.Tensor) -> torch.Tensor:
    """(3,) -> (3,3) skew matrix."""
    z = torch.zeros((), dtype=w.dtype)
    return torch.stack([torch.stack([z, -w[2], w[1]]), torch.stack([w[2], z, -w[0]]),
                        torch.stack([-w[1], w[0], z])])


def se3_exp(xi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Twist (6,) = (omega, v) -> (R (3,3), t (3,)) of exp(xi^) (closed form, differentiable at 0)."""
    w, v = xi[:3], xi[3:]
    th2 = (w * w).sum() + 1e-12
    th = th2.sqrt()
    K = hat(w)
    K2 = K @ K
    A = torch.sin(th) / th
    B = (1 - torch.cos(th)) / th2
    C = (th - torch.sin(th)) / (th2 * th)
    eye = torch.eye(3, dtype=xi.dtype)
    R = eye + A * K + B * K2
    V = eye + B * K + C * K2
    return R, V @ v


def one_way_chamfer(obs: torch.Tensor, model_w: torch.Tensor, tau: float,
                    nearest: torch.Tensor | None = None) -> torch.Tensor:
    """Mean truncated squared distance from each observed point (N,3) to the model (M,3).

    ``nearest`` (N,) may give each observed point's nearest model index (found outside autograd,
    by a KD-tree); the distance is then computed differentiably for that pair only: the same value
    and the same (sub)gradient as differentiating ``cdist(...).min()``, without an (N, M)
    backward pass (~100x cheaper)."""
    if nearest is None:
        with torch.no_grad():
            nearest = torch.cdist(obs, model_w).argmin(dim=1)  # (N,)
    d2 = (obs - model_w[nearest]).pow(2).sum(dim=1)  # (N,)
    return d2.clamp(max=tau * tau).mean()


def _scaled(x: np.ndarray, scale: float) -> np.ndarray:
    return np.concatenate([x[:3], x[3:] * scale])


def _subsample(a: np.ndarray, n: int) -> np.ndarray:
    return a if len(a) <= n else a[np.linspace(0, len(a) - 1, n).astype(int)]


@dataclass(frozen=True)
class RefineResult:
    T_wm: np.ndarray  # (4,4)
    loss_start: float
    loss_end: float
    iterations: int


def _adam(obs: torch.Tensor, mod: torch.Tensor, scale: float, nearest, loss0: float,
          cfg: RefineConfig) -> tuple[tuple[float, np.ndarray], list[float], int]:
    """Adam on the twist (written out: torch.optim's per-step bookkeeping costs more than this
    6-parameter problem, and its first use imports torch._dynamo, ~2 s) with a cosine learning
    rate and an early stop. Returns ((best loss, best twist), best-loss history, iterations)."""
    b1, b2, eps = 0.9, 0.999, 1e-8
    xi = torch.zeros(6, dtype=obs.dtype, requires_grad=True)
    m = torch.zeros(6, dtype=obs.dtype)
    v = torch.zeros(6, dtype=obs.dtype)
    best = (loss0, np.zeros(6))
    history = [loss0]
    path = [np.zeros(6)]
    it = 0
    for it in range(1, cfg.iterations + 1):
        j = nearest(xi.detach().numpy())
        R, t = se3_exp(torch.cat([xi[:3], xi[3:] * scale]))
        # only the matched samples are moved: the same loss and gradient as moving all of them
        d2 = (obs - (mod[j] @ R.T + t)).pow(2).sum(dim=1)
        loss = d2.clamp(max=cfg.truncate_m**2).mean()
        lv = loss.item()
        if lv < best[0]:
            best = (lv, xi.detach().numpy().copy())
        history.append(best[0])
        path.append(xi.detach().numpy().copy())
        w = cfg.stop_window
        if (len(history) > w and history[-w - 1] - best[0] < cfg.stop_rel * history[-w - 1]
                and np.abs(path[-1] - path[-w - 1]).max() < cfg.stop_step):
            break
        (g,) = torch.autograd.grad(loss, xi)
        lr = cfg.lr * 0.5 * (1 + math.cos(math.pi * (it - 1) / cfg.iterations))
        with torch.no_grad():
            m.mul_(b1).add_(g, alpha=1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            mh = m / (1 - b1**it)
            vh = v / (1 - b2**it)
            xi -= lr * mh / (vh.sqrt() + eps)
    return best, history, it


def chamfer_refine(points_w: np.ndarray, model: ModelCloud, T0: np.ndarray, camera: np.ndarray,
                   cfg: RefineConfig = RefineConfig()) -> RefineResult:
    """Refine the part pose ``T0`` (part -> world) against observed world points (N,3)."""
    obs_np = _subsample(points_w, cfg.max_observed)
    P = model.points @ T0[:3, :3].T + T0[:3, 3]
    N = model.normals @ T0[:3, :3].T
    ray = camera - P
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    keep = np.einsum("ij,ij->i", N, ray) > cfg.facing_cos
    M_np = _subsample(P[keep] if keep.sum() >= 50 else P, cfg.max_model)
    c = obs_np.mean(axis=0)
    scale = max(model.diameter / 2, 1e-3)  # translation unit: the part's radius
    dt = torch.float64
    obs = torch.as_tensor(obs_np - c, dtype=dt)  # (N,3) centred
    mod = torch.as_tensor(M_np - c, dtype=dt)  # (M,3) posed at T0, centred
    tree = cKDTree(M_np - c)
    obs_c = obs_np - c

    def nearest(x: np.ndarray) -> torch.Tensor:
        """Nearest model sample of each observed point under twist x: query the tree with the
        observed points moved by the inverse transform (cheaper than moving the model)."""
        R, t = (a.numpy() for a in se3_exp(torch.as_tensor(_scaled(x, scale), dtype=dt)))
        _, j = tree.query((obs_c - t) @ R)  # R^T (p - t), row-wise
        return torch.as_tensor(j)

    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        with torch.no_grad():
            loss0 = float(one_way_chamfer(obs, mod, cfg.truncate_m, nearest(np.zeros(6))))
        best, history, it = _adam(obs, mod, scale, nearest, loss0, cfg)
    finally:
        torch.set_num_threads(threads)
    with torch.no_grad():
        x = torch.as_tensor(best[1], dtype=dt)
        R, t = se3_exp(torch.cat([x[:3], x[3:] * scale]))
        R, t = R.numpy(), t.numpy()
    # world pose: p -> R (p - c) + t + c applied after T0
    D = np.eye(4)
    D[:3, :3] = R
    D[:3, 3] = t + c - R @ c
    return RefineResult(D @ T0, loss0, best[0], it)


__all__ = ["RefineConfig", "RefineResult", "chamfer_refine", "se3_exp", "one_way_chamfer"]
