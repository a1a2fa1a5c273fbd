"""CSMP: contrastive speech-and-motion pre-training (a CLIP for speech features and motion).

Why: the denoiser is conditioned on a representation of speech that has been trained to agree with
motion. Two transformer encoders of the same shape (width 768, 6 pre-LN layers, 8 heads, sinusoidal
positions, 500-frame context, per-frame 512-d projections): one over the 30 Hz text+audio data2vec
features, one over motion feature vectors (continuous input, no token embedding). Training
mean-pools each window's per-frame embeddings, L2-normalises and applies the symmetric CLIP loss
with a learnable temperature (init 0.07).

Inference (``embed_speech``) gives (T, 512) per frame for any T: 500-frame windows every
``infer_hop`` frames, cross-faded with raised-cosine weights so there are no seams at window edges
(the public code used non-overlapping windows whose positions restart every 500 frames).

``combine_speech`` builds the encoder input: "concat" = [text, audio] (1536-d; the paper's wording,
default) or "sum" = text + audio (768-d; the public GestCLIP code).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from embody.gesture.config import CSMPConfig
from embody.gesture.dataset import sliding_windows


def combine_speech(audio: torch.Tensor | np.ndarray, text: torch.Tensor | np.ndarray, mode: str):
    """Per-frame encoder input from the two data2vec streams (same leading shape)."""
    if isinstance(audio, np.ndarray):
        return np.concatenate([text, audio], axis=-1) if mode == "concat" else text + audio
    return torch.cat([text, audio], dim=-1) if mode == "concat" else text + audio


def sinusoidal_positions(length: int, dim: int, device=None) -> torch.Tensor:
    """Transformer-XL style [sin, cos] positions (length, dim), base 10000."""
    inv = 1.0 / (10000 ** (torch.arange(0, dim, 2, device=device, dtype=torch.float32) / dim))
    pos = torch.arange(length, device=device, dtype=torch.float32)[:, None] * inv[None, :]
    return torch.cat([torch.sin(pos), torch.cos(pos)], dim=-1)[:, :dim]


class QuickGELU(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.sigmoid(1.702 * x)


class Block(nn.Module):
    """Pre-LN transformer block: LN -> MHA -> residual; LN -> MLP (QuickGELU) -> residual."""

    def __init__(self, width: int, heads: int, mlp_ratio: int = 4):
        super().__init__()
        self.ln1 = nn.LayerNorm(width)
        self.attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.ln2 = nn.LayerNorm(width)
        self.fc = nn.Linear(width, mlp_ratio * width)
        self.act = QuickGELU()
        self.proj = nn.Linear(mlp_ratio * width, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.ln1(x)
        x = x + self.attn(h, h, h, need_weights=False)[0]
        return x + self.proj(self.act(self.fc(self.ln2(x))))


class Encoder(nn.Module):
    """Continuous per-frame input -> (B, T, embed_dim), bidirectional attention, T <= context."""

    def __init__(self, in_dim: int, cfg: CSMPConfig):
        super().__init__()
        w = cfg.width
        self.context = cfg.context
        self.input = nn.Linear(in_dim, w)
        self.blocks = nn.ModuleList(Block(w, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.layers))
        self.out_proj = nn.Parameter(torch.randn(w, cfg.embed_dim) * w**-0.5)
        self.register_buffer("positions", sinusoidal_positions(cfg.context, w), persistent=False)
        # CLIP's initialisation
        attn_std, proj_std, fc_std = w**-0.5, w**-0.5 * (2 * cfg.layers) ** -0.5, (2 * w) ** -0.5
        for b in self.blocks:
            nn.init.normal_(b.attn.in_proj_weight, std=attn_std)
            nn.init.normal_(b.attn.out_proj.weight, std=proj_std)
            nn.init.normal_(b.fc.weight, std=fc_std)
            nn.init.normal_(b.proj.weight, std=proj_std)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        t = x.shape[1]
        if t > self.context:
            raise ValueError(f"CSMP window of {t} frames exceeds the context of {self.context}")
        h = self.input(x) + self.positions[:t].to(x.dtype)
        for b in self.blocks:
            h = b(h)
        return h @ self.out_proj.to(h.dtype)


class CSMP(nn.Module):
    def __init__(self, cfg: CSMPConfig, speech_dim: int, motion_dim: int):
        super().__init__()
        self.cfg = cfg
        self.speech = Encoder(speech_dim, cfg)
        self.motion = Encoder(motion_dim, cfg)
        self.logit_scale = nn.Parameter(torch.tensor(math.log(1.0 / cfg.temperature_init)))

    def loss(self, speech: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
        """Symmetric CLIP loss over the batch of windows (B, T, *)."""
        s = F.normalize(self.speech(speech).float().mean(1), dim=-1)
        m = F.normalize(self.motion(motion).float().mean(1), dim=-1)
        logits = self.logit_scale.exp() * m @ s.t()
        labels = torch.arange(len(s), device=s.device)
        return 0.5 * (F.cross_entropy(logits, labels) + F.cross_entropy(logits.t(), labels))

    @torch.no_grad()
    def embed_speech(self, x: torch.Tensor, hop: int | None = None, batch: int = 16) -> torch.Tensor:
        """(T, speech_dim) -> (T, embed_dim), any T (see module docstring)."""
        return windowed(self.speech, x, self.cfg.context, hop or self.cfg.infer_hop, batch)

    @torch.no_grad()
    def embed_motion(self, x: torch.Tensor, hop: int | None = None, batch: int = 16) -> torch.Tensor:
        return windowed(self.motion, x, self.cfg.context, hop or self.cfg.infer_hop, batch)


def crossfade_weights(context: int, hop: int) -> torch.Tensor:
    """Per-frame window weights: raised cosine when windows overlap (smooth hand-over), flat otherwise."""
    if hop >= context:
        return torch.ones(context)
    i = torch.arange(context, dtype=torch.float32)
    return torch.sin(math.pi * (i + 0.5) / context) ** 2


def windowed(encoder: nn.Module, x: torch.Tensor, context: int, hop: int, batch: int = 16) -> torch.Tensor:
    """Run a fixed-context encoder over a sequence of any length with cross-faded windows."""
    t = x.shape[0]
    starts = sliding_windows(t, context, hop)
    total = starts[-1] + context
    padded = torch.zeros((total, x.shape[1]), dtype=x.dtype, device=x.device)
    padded[:t] = x
    weights = crossfade_weights(context, hop).to(x.device)
    out, norm = None, torch.zeros(total, device=x.device)
    for k in range(0, len(starts), batch):
        group = starts[k : k + batch]
        windows = torch.stack([padded[s : s + context] for s in group])
        emb = encoder(windows).float()
        if out is None:
            out = torch.zeros((total, emb.shape[-1]), device=x.device)
        for s, e in zip(group, emb, strict=True):
            out[s : s + context] += weights[:, None] * e
            norm[s : s + context] += weights
    return (out / norm[:, None])[:t]
