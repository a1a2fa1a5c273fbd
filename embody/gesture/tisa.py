"""Translation-invariant self-attention (TISA) transformer layers, as used inside LDA's residual blocks.

Why TISA: the denoiser must run on sequences of any length (a whole utterance in one pass), so it has
no absolute positions at all. Attention gets a learned score ``P_h(j - i)`` that depends only on the
offset (Wennberg & Henter 2021) minus a fixed per-head linear decay, which keeps each layer local
(at most about +-37 frames for a 150-frame training window) whatever the inference length.

Score, for offset d = j - i and head h, with K kernels (re-implemented from the formula)::

    P_h(d) = log( sum_k |a_kh| * sigmoid( sign(a_kh) * (d - mu_kh) / s_kh ) + eps + |b_h| ) - m_h * |d|

a, mu, s, b are learned (init a ~ N(0, 0.01^2), mu ~ N(0, 15^2), s = 5, b = 1); m_h are fixed slopes,
geometric from ln(1e8)/(min_fov/2) to ln(1e8)/(max_fov/2) with max_fov = seq_len // 2.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class T5Norm(nn.Module):
    """RMS norm with a weight only (no bias, no mean subtraction), as T5 and LDA's gesture configs."""

    def __init__(self, dim: int, eps: float = 1e-6):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(dim))
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        var = x.float().pow(2).mean(-1, keepdim=True)
        return (x.float() * torch.rsqrt(var + self.eps)).type_as(x) * self.weight


def make_norm(kind: str, dim: int) -> nn.Module:
    return T5Norm(dim) if kind == "t5" else nn.LayerNorm(dim)


def decay_slopes(heads: int, min_fov: int, max_fov: int) -> torch.Tensor:
    """Fixed per-head slopes m_h: the attention weight falls to 1e-8 at offset fov/2."""
    lo = -math.log(1e-8) / (min_fov / 2)
    hi = -math.log(1e-8) / (max(max_fov, min_fov) / 2)
    if heads == 1:
        return torch.tensor([lo])
    return torch.exp(torch.linspace(math.log(lo), math.log(hi), heads))


class TisaScore(nn.Module):
    """The learned, offset-only positional score, materialised as (H, T, T) for a length T."""

    def __init__(
        self, heads: int, kernels: int = 21, seq_len: int = 150, min_fov: int = 5, dropout: float = 0.1
    ):
        super().__init__()
        self.amplitude = nn.Parameter(torch.randn(kernels, heads) * 0.01)
        self.offset = nn.Parameter(torch.randn(kernels, heads) * 15.0)
        self.sharpness = nn.Parameter(torch.full((kernels, heads), 5.0))
        self.bias = nn.Parameter(torch.ones(heads))
        self.register_buffer("slopes", decay_slopes(heads, min_fov, seq_len // 2), persistent=True)
        self.dropout = nn.Dropout(dropout)
        self.eps = 1e-6

    def by_offset(self, length: int) -> torch.Tensor:
        """(H, 2T-1) scores for offsets -(T-1) .. T-1 (O(K*H*T) memory, not O(K*H*T^2))."""
        d = torch.arange(-(length - 1), length, device=self.amplitude.device, dtype=torch.float32)
        a = self.amplitude.float()[..., None]
        z = torch.sign(a) * (d - self.offset.float()[..., None]) / self.sharpness.float()[..., None]
        terms = self.dropout(a.abs() * torch.sigmoid(z))  # (K, H, D)
        score = torch.log(terms.sum(0) + self.eps + self.bias.float().abs()[:, None])
        return score - self.slopes[:, None] * d.abs()

    def forward(self, length: int) -> torch.Tensor:
        scores = self.by_offset(length)
        i = torch.arange(length, device=scores.device)
        index = i[None, :] - i[:, None] + (length - 1)  # index[i, j] = (j - i) shifted to >= 0
        return scores[:, index]  # (H, T, T), Toeplitz in (i, j)


class GatedAttention(nn.Module):
    """Multi-head attention with the TISA score; a GLU gate replaces the output projection."""

    def __init__(self, dim: int, heads: int, dropout: float, kernels: int, seq_len: int, min_fov: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=False)
        self.score = TisaScore(heads, kernels, seq_len, min_fov, dropout)
        self.attn_dropout = nn.Dropout(dropout)
        self.glu = nn.Linear(dim, 2 * dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, c = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        logits = (q @ k.transpose(-1, -2)) / math.sqrt(c // self.heads)
        logits = logits + self.score(t).to(logits.dtype)
        weights = self.attn_dropout(torch.softmax(logits.float(), dim=-1).to(v.dtype))
        y = (weights @ v).transpose(1, 2).reshape(b, t, c)
        a, g = self.glu(y).chunk(2, dim=-1)
        return a * torch.sigmoid(g)


class FeedForward(nn.Module):
    """Conformer-like FF: an MLP (dilation 0) or two dilated kernel-3 convolutions (dilation > 0)."""

    def __init__(self, dim: int, ff_dim: int, dilation: int, dropout: float):
        super().__init__()
        self.dilation = dilation
        if dilation == 0:
            self.fc1 = nn.Linear(dim, ff_dim, bias=False)
            self.fc2 = nn.Linear(ff_dim, dim, bias=False)
        else:
            self.fc1 = nn.Conv1d(dim, ff_dim, 3, dilation=dilation, padding=dilation, bias=False)
            self.fc2 = nn.Conv1d(ff_dim, dim, 3, dilation=dilation, padding=dilation, bias=False)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.dilation == 0:
            return self.fc2(self.dropout(F.relu(self.fc1(x))))
        y = self.fc2(self.dropout(F.relu(self.fc1(x.transpose(1, 2)))))
        return y.transpose(1, 2)


class TisaLayer(nn.Module):
    """One transformer layer: gated TISA attention then the FF, post-LN by default (as LDA)."""

    def __init__(
        self,
        dim: int,
        heads: int,
        ff_dim: int,
        dilation: int,
        dropout: float = 0.1,
        norm: str = "t5",
        pre_ln: bool = False,
        kernels: int = 21,
        seq_len: int = 150,
        min_fov: int = 5,
    ):
        super().__init__()
        self.attn = GatedAttention(dim, heads, dropout, kernels, seq_len, min_fov)
        self.ff = FeedForward(dim, ff_dim, dilation, dropout)
        self.norm1, self.norm2 = make_norm(norm, dim), make_norm(norm, dim)
        self.dropout = nn.Dropout(dropout)
        self.pre_ln = pre_ln

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.pre_ln:
            x = x + self.dropout(self.attn(self.norm1(x)))
            return x + self.dropout(self.ff(self.norm2(x)))
        x = self.norm1(x + self.dropout(self.attn(x)))
        return self.norm2(x + self.dropout(self.ff(x)))


class TisaTransformer(nn.Module):
    """in_proj C->C, a stack of TISA layers sharing one dilation, out_proj C->2C (for the gated unit)."""

    def __init__(self, dim: int, layers: int, dilation: int, **layer_kwargs):
        super().__init__()
        self.in_proj = nn.Linear(dim, dim)
        self.layers = nn.ModuleList(TisaLayer(dim, dilation=dilation, **layer_kwargs) for _ in range(layers))
        self.out_proj = nn.Linear(dim, 2 * dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.in_proj(x)
        for layer in self.layers:
            x = layer(x)
        return self.out_proj(x)
