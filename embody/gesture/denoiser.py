"""The LDA-style residual denoiser: predicts the noise in a motion sequence given speech conditioning.

Why this shape (DiffWave/LDA): a stack of residual blocks, each adding the diffusion-step embedding and
a projection of the per-frame conditioning *before* its TISA transformer, then a WaveNet gated unit
and residual/skip outputs. No absolute positions anywhere, so any sequence length can be denoised.
The last output convolution starts at zero, so the untrained model predicts zero noise.

Tensors are (batch, frames, channels) throughout.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from embody.gesture.config import DenoiserConfig
from embody.gesture.tisa import TisaTransformer


class Conv1x1(nn.Module):
    """A per-frame linear map as a kernel-1 Conv1d on (B, T, C) tensors, Kaiming-normal initialised."""

    def __init__(self, c_in: int, c_out: int, zero: bool = False):
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, 1)
        if zero:
            nn.init.zeros_(self.conv.weight)
        else:
            nn.init.kaiming_normal_(self.conv.weight)
        nn.init.zeros_(self.conv.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x.transpose(1, 2)).transpose(1, 2)


class StepEmbedding(nn.Module):
    """DiffWave step embedding: a fixed sin/cos table over steps (float steps interpolate), then an MLP."""

    def __init__(self, max_steps: int, dim: int):
        super().__init__()
        steps = torch.arange(max_steps, dtype=torch.float32)[:, None]
        freqs = 10.0 ** (torch.arange(64, dtype=torch.float32)[None, :] * 4.0 / 63.0)
        table = torch.cat([torch.sin(steps * freqs), torch.cos(steps * freqs)], dim=1)
        self.register_buffer("table", table, persistent=False)
        self.fc1 = nn.Linear(128, dim)
        self.fc2 = nn.Linear(dim, dim)

    def lookup(self, t: torch.Tensor) -> torch.Tensor:
        if not torch.is_floating_point(t):
            return self.table[t]
        lo = torch.floor(t).long().clamp(0, len(self.table) - 1)
        hi = torch.ceil(t).long().clamp(0, len(self.table) - 1)
        frac = (t - lo.float())[:, None]
        return self.table[lo] + (self.table[hi] - self.table[lo]) * frac

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return F.silu(self.fc2(F.silu(self.fc1(self.lookup(t)))))


class ResidualBlock(nn.Module):
    def __init__(self, cfg: DenoiserConfig, cond_dim: int, dilation: int):
        super().__init__()
        c = cfg.residual_channels
        self.step_proj = nn.Linear(cfg.embedding_dim, c)
        self.cond_proj = nn.Linear(cond_dim, c) if cond_dim > 0 else None
        self.transformer = TisaTransformer(
            c,
            cfg.tisa_layers_per_block,
            dilation,
            heads=cfg.heads,
            ff_dim=cfg.ff_dim,
            dropout=cfg.dropout,
            norm=cfg.norm,
            pre_ln=cfg.pre_ln,
            kernels=cfg.tisa_kernels,
            seq_len=cfg.seq_len,
            min_fov=cfg.min_fov,
        )
        self.out = Conv1x1(c, 2 * c)

    def forward(
        self, x: torch.Tensor, step: torch.Tensor, cond: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        y = x + self.step_proj(step)[:, None, :]
        if self.cond_proj is not None and cond is not None:
            y = y + self.cond_proj(cond)
        gate, filt = self.transformer(y).chunk(2, dim=-1)
        y = torch.sigmoid(gate) * torch.tanh(filt)
        residual, skip = self.out(y).chunk(2, dim=-1)
        return (x + residual) / math.sqrt(2.0), skip


class Denoiser(nn.Module):
    """eps_hat = Denoiser(x_t, t, cond). ``cond`` (B, T, cond_dim) is standardised conditioning.

    ``drop`` (B,) bool replaces the conditioning of those samples by a learned null vector (classifier-free
    guidance); ``cond=None`` is the unconditional model for the whole batch.
    """

    def __init__(self, cfg: DenoiserConfig, motion_dim: int, cond_dim: int, diffusion_steps: int):
        super().__init__()
        c = cfg.residual_channels
        self.cond_dim = cond_dim
        self.input = Conv1x1(motion_dim, c)
        self.step = StepEmbedding(diffusion_steps, cfg.embedding_dim)
        cycle = cfg.dilation_cycle
        self.blocks = nn.ModuleList(
            ResidualBlock(cfg, cond_dim, cycle[i % len(cycle)]) for i in range(cfg.residual_blocks)
        )
        self.skip_proj = Conv1x1(c, c)
        self.output = Conv1x1(c, motion_dim, zero=True)
        self.null_cond = nn.Parameter(torch.zeros(cond_dim)) if cond_dim > 0 else None

    def conditioning(
        self, cond: torch.Tensor | None, drop: torch.Tensor | None, like: torch.Tensor
    ) -> torch.Tensor | None:
        if self.null_cond is None:
            return None
        null = self.null_cond.to(like.dtype).expand(like.shape[0], like.shape[1], -1)
        if cond is None:
            return null
        if drop is None:
            return cond
        return torch.where(drop[:, None, None], null, cond)

    def forward(
        self,
        x: torch.Tensor,
        t: torch.Tensor,
        cond: torch.Tensor | None = None,
        drop: torch.Tensor | None = None,
    ) -> torch.Tensor:
        c = self.conditioning(cond, drop, x)
        h = F.relu(self.input(x))
        step = self.step(t)
        skips = 0.0
        for block in self.blocks:
            h, skip = block(h, step, c)
            skips = skips + skip
        h = skips / math.sqrt(len(self.blocks))
        return self.output(F.relu(self.skip_proj(h)))
