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

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree

from perception.models import ModelCloud


@dataclass(frozen=True)
class RefineConfig:
    iterations: int = 30
    lr: float = 0.02  # per unit of the scaled twist
    truncate_m: float = 0.004
    max_observed: int = 400
    max_model: int = 1500
    facing_cos: float = -0.2  # keep model samples with n . to_camera > this at the start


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
    xi = torch.zeros(6, dtype=dt, requires_grad=True)
    opt = torch.optim.Adam([xi], lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.iterations)
    tree = cKDTree(M_np - c)
    obs_c = obs_np - c

    def nearest(x: np.ndarray) -> torch.Tensor:
        """Nearest model sample of each observed point under twist x: query the tree with the
        observed points moved by the inverse transform (cheaper than moving the model)."""
        R, t = (a.numpy() for a in se3_exp(torch.as_tensor(_scaled(x, scale), dtype=dt)))
        _, j = tree.query((obs_c - t) @ R)  # R^T (p - t), row-wise
        return torch.as_tensor(j)

    with torch.no_grad():
        loss0 = float(one_way_chamfer(obs, mod, cfg.truncate_m, nearest(np.zeros(6))))
    best = (loss0, np.zeros(6))
    for _ in range(cfg.iterations):
        j = nearest(xi.detach().numpy())
        R, t = se3_exp(torch.cat([xi[:3], xi[3:] * scale]))
        loss = one_way_chamfer(obs, mod @ R.T + t, cfg.truncate_m, j)
        if loss.item() < best[0]:
            best = (loss.item(), xi.detach().numpy().copy())
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        x = torch.as_tensor(best[1], dtype=dt)
        R, t = se3_exp(torch.cat([x[:3], x[3:] * scale]))
        R, t = R.numpy(), t.numpy()
    # world pose: p -> R (p - c) + t + c applied after T0
    D = np.eye(4)
    D[:3, :3] = R
    D[:3, 3] = t + c - R @ c
    return RefineResult(D @ T0, loss0, best[0], cfg.iterations)


__all__ = ["RefineConfig", "RefineResult", "chamfer_refine", "se3_exp", "one_way_chamfer"]
