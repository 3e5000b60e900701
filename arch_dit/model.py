"""The arbiter's Diffusion Transformer: DiT blocks with adaLN-Zero conditioning (Peebles & Xie's
reference design: every block's shift/scale/gate come from the conditioning vector, the gate
layers start at zero so each block starts as the identity), a robomimic-style low-dimensional
encoder (per-key normalisation, one MLP per modality) and two heads:

* option scores: one logit per (skill, part) option, from the part's output token and a skill
  embedding (the "no part" column uses a learned token), masked to the offered options and,
  unless switched off, to the feasible ones before the softmax;
* continuous parameters of the chosen option: ``head="classifier"`` regresses them (MSE);
  ``head="diffusion"`` denoises them with the same transformer (a noisy parameter token, the
  diffusion timestep added to the conditioning; DDPM training, DDIM sampling).

Sizes follow the seed's hyper-parameter table: hidden 128, 4 blocks, 4 heads, MLP ratio 4,
dropout 0.1.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

from arch_bt.demo.schema import PARAM_DIM


@dataclass(frozen=True)
class DiTConfig:
    n_skills: int
    f_part: int
    f_glob: int
    f_hist: int
    history: int = 4
    hidden: int = 128
    depth: int = 4
    heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.1
    head: str = "classifier"  # "classifier" | "diffusion"
    param_dim: int = PARAM_DIM
    diffusion_steps: int = 128  # DDPM training steps
    sample_steps: int = 10  # DDIM steps at run time

    def to_dict(self) -> dict:
        return asdict(self)


#: named size presets (DiT's convention)
PRESETS = {"seed": dict(hidden=128, depth=4, heads=4, mlp_ratio=4.0, dropout=0.1),
           "tiny": dict(hidden=32, depth=1, heads=2, mlp_ratio=2.0, dropout=0.0)}


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)


class TimestepEmbedder(nn.Module):
    """Sinusoidal frequency embedding of the diffusion step, then an MLP (as in DiT)."""

    def __init__(self, hidden: int, freq: int = 64):
        super().__init__()
        self.freq = freq
        self.mlp = nn.Sequential(nn.Linear(freq, hidden), nn.SiLU(), nn.Linear(hidden, hidden))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.freq // 2
        f = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
        a = t.float()[:, None] * f[None]  # (B, half)
        return self.mlp(torch.cat([torch.cos(a), torch.sin(a)], -1))  # (B, hidden)


class DiTBlock(nn.Module):
    def __init__(self, hidden: int, heads: int, mlp_ratio: float, dropout: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.attn = nn.MultiheadAttention(hidden, heads, dropout=dropout, batch_first=True)
        self.norm2 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        m = int(hidden * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(hidden, m), nn.GELU(approximate="tanh"),
                                 nn.Dropout(dropout), nn.Linear(m, hidden), nn.Dropout(dropout))
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 6 * hidden))
        nn.init.zeros_(self.ada[1].weight)  # adaLN-Zero: the block starts as the identity
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
        # x (B, L, D), c (B, D), pad (B, L) True = ignore
        s1, sc1, g1, s2, sc2, g2 = self.ada(c).chunk(6, dim=-1)  # 6 x (B, D)
        h = modulate(self.norm1(x), s1, sc1)  # (B, L, D)
        a, _ = self.attn(h, h, h, key_padding_mask=pad, need_weights=False)  # (B, L, D)
        x = x + g1.unsqueeze(1) * a  # (B, L, D)
        x = x + g2.unsqueeze(1) * self.mlp(modulate(self.norm2(x), s2, sc2))  # (B, L, D)
        return x


class FinalLayer(nn.Module):
    def __init__(self, hidden: int):
        super().__init__()
        self.norm = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 2 * hidden))
        nn.init.zeros_(self.ada[1].weight)
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale = self.ada(c).chunk(2, dim=-1)  # (B, D) each
        return modulate(self.norm(x), shift, scale)  # (B, L, D)


def mlp(i: int, h: int, o: int, dropout: float = 0.0) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.SiLU(), nn.Dropout(dropout), nn.Linear(h, o))


class Normalizer(nn.Module):
    """Per-feature mean and std of one input key, fitted on the training set and saved with the
    weights (buffers)."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def fit(self, x: torch.Tensor) -> None:  # x (M, dim)
        self.mean.copy_(x.mean(0))
        self.std.copy_(x.std(0).clamp(min=1e-2) if x.shape[0] > 1 else torch.ones_like(x[0]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class ArbiterDiT(nn.Module):
    def __init__(self, cfg: DiTConfig):
        super().__init__()
        self.cfg = cfg
        D = cfg.hidden
        self.norm_part, self.norm_glob = Normalizer(cfg.f_part), Normalizer(cfg.f_glob)
        self.norm_hist, self.norm_params = Normalizer(cfg.f_hist), Normalizer(cfg.param_dim)
        self.enc_part = mlp(cfg.f_part, D, D, cfg.dropout)
        self.enc_glob = mlp(cfg.f_glob, D, D, cfg.dropout)
        self.enc_hist = mlp(cfg.f_hist, D, D, cfg.dropout)
        self.type_emb = nn.Parameter(torch.zeros(4, D))  # part, history, none, parameter token
        self.none_token = nn.Parameter(torch.zeros(D))
        self.hist_pos = nn.Parameter(torch.zeros(max(cfg.history, 1), D))
        nn.init.normal_(self.type_emb, std=0.02)
        nn.init.normal_(self.none_token, std=0.02)
        nn.init.normal_(self.hist_pos, std=0.02)
        self.blocks = nn.ModuleList(DiTBlock(D, cfg.heads, cfg.mlp_ratio, cfg.dropout)
                                    for _ in range(cfg.depth))
        self.final = FinalLayer(D)
        self.skill_emb = nn.Embedding(cfg.n_skills, D)
        self.option_head = mlp(2 * D, D, 1)
        self.param_head = mlp(2 * D, D, cfg.param_dim)
        if cfg.head == "diffusion":
            self.t_emb = TimestepEmbedder(D)
            self.enc_noisy = mlp(cfg.param_dim, D, D)
            self.eps_head = nn.Linear(D, cfg.param_dim)

    # --- the trunk ----------------------------------------------------------------------------
    def _trunk(self, part: torch.Tensor, glob: torch.Tensor, hist: torch.Tensor,
               hist_pad: torch.Tensor, extra: torch.Tensor | None = None,
               t: torch.Tensor | None = None) -> torch.Tensor:
        # part (B, N, Fp), glob (B, Fg), hist (B, H, Fh), hist_pad (B, H), extra (B, D) | None
        B, N, _ = part.shape
        H = hist.shape[1]
        tp = self.enc_part(self.norm_part(part)) + self.type_emb[0]  # (B, N, D)
        th = self.enc_hist(self.norm_hist(hist)) + self.type_emb[1] + self.hist_pos[:H]  # (B, H, D)
        tn = (self.none_token + self.type_emb[2]).expand(B, 1, -1)  # (B, 1, D)
        toks = [tp, th, tn]
        pad = [torch.zeros(B, N, dtype=torch.bool), hist_pad, torch.zeros(B, 1, dtype=torch.bool)]
        if extra is not None:
            toks.append((extra + self.type_emb[3]).unsqueeze(1))  # (B, 1, D)
            pad.append(torch.zeros(B, 1, dtype=torch.bool))
        x = torch.cat(toks, 1)  # (B, L, D), L = N + H + 1 (+ 1)
        m = torch.cat(pad, 1)  # (B, L)
        c = self.enc_glob(self.norm_glob(glob))  # (B, D)
        if t is not None:
            c = c + self.t_emb(t)  # (B, D)
        for blk in self.blocks:
            x = blk(x, c, m)  # (B, L, D)
        return self.final(x, c)  # (B, L, D)

    @staticmethod
    def _option_tokens(x: torch.Tensor, N: int, H: int) -> torch.Tensor:
        # the part tokens then the none token: (B, N + 1, D)
        return torch.cat([x[:, :N], x[:, N + H:N + H + 1]], 1)

    def logits(self, part, glob, hist, hist_pad, offered, feasible, use_mask: bool = True):
        """(B, S, N + 1) option logits, -inf where not offered (or infeasible, masked)."""
        B, N, _ = part.shape
        H = hist.shape[1]
        x = self._trunk(part, glob, hist, hist_pad)  # (B, L, D)
        o = self._option_tokens(x, N, H)  # (B, N + 1, D)
        S = self.cfg.n_skills
        sk = self.skill_emb.weight  # (S, D)
        pair = torch.cat([o.unsqueeze(1).expand(B, S, N + 1, -1),
                          sk[None, :, None, :].expand(B, S, N + 1, -1)], -1)  # (B, S, N+1, 2D)
        z = self.option_head(pair).squeeze(-1)  # (B, S, N + 1)
        allowed = offered & feasible if use_mask else offered  # (B, S, N + 1)
        # where masking leaves nothing (every offered option infeasible), fall back to offered
        empty = ~allowed.flatten(1).any(1)  # (B,)
        allowed = torch.where(empty[:, None, None], offered, allowed)
        return z.masked_fill(~allowed, float("-inf")), o

    def params_from(self, o: torch.Tensor, skill: torch.Tensor, part: torch.Tensor
                    ) -> torch.Tensor:
        """Regressed (normalised) parameters for the chosen option: (B, P)."""
        B = o.shape[0]
        h = o[torch.arange(B), part]  # (B, D)
        return self.param_head(torch.cat([h, self.skill_emb(skill)], -1))  # (B, P)

    def denoise(self, part, glob, hist, hist_pad, skill, chosen, x_t, t) -> torch.Tensor:
        """Predicted noise (B, P) of the normalised parameters ``x_t`` at diffusion step t."""
        B, N, _ = part.shape
        ctx = torch.cat([self.enc_part(self.norm_part(part)),
                         self.none_token.expand(B, 1, -1)], 1)[torch.arange(B), chosen]  # (B, D)
        extra = self.enc_noisy(x_t) + self.skill_emb(skill) + ctx  # (B, D)
        x = self._trunk(part, glob, hist, hist_pad, extra=extra, t=t)  # (B, L, D)
        return self.eps_head(x[:, -1])  # (B, P)
