"""Objective gesture metrics (numpy/scipy only, so a lab can run them anywhere).

- Fréchet distance between two feature sets (FGD when the features are the autoencoder's latents of
  30-frame position windows, "raw FGD" when they are the flattened windows themselves). Computed
  exactly without forming a matrix square root of a possibly singular product: through
  ``tr sqrt(S1 S2) = ||X1c X2c^T||_* / sqrt((n1-1)(n2-1))`` when there are fewer samples than
  dimensions, and through ``sqrt(S1)`` from a symmetric eigen-decomposition otherwise.
- Beat consistency (Li et al. 2021, as used for co-speech gesture): the mean over motion beats
  (local minima of the arm speed) of ``exp(-d^2 / (2 sigma^2))``, d = distance to the nearest speech
  onset (peak of the spectral flux).
- Mean acceleration and jerk magnitudes (m/s^2, m/s^3).
- Hellinger distance between joint-speed histograms, per joint, averaged.
- Diversity: the mean pairwise Euclidean distance between window features.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import linalg
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks, stft

from embody.errors import EmbodyError

WINDOW = 30
STRIDE = 15
BEAT_SIGMA_S = 0.1


class MetricError(EmbodyError, ValueError):
    """Inputs a metric cannot be computed on (exit 2)."""


# ----------------------------------------------------------------------------------------------- FGD
def windows(x: np.ndarray, length: int = WINDOW, stride: int = STRIDE) -> np.ndarray:
    """(T, D) -> (N, length, D): every window starting at 0, stride, 2*stride, ... that fits."""
    x = np.asarray(x)
    if x.ndim != 2:
        raise MetricError(f"sequence of shape {x.shape}: expected (frames, features)")
    if x.shape[0] < length:
        return np.zeros((0, length, x.shape[1]), dtype=x.dtype)
    starts = range(0, x.shape[0] - length + 1, stride)
    return np.stack([x[s : s + length] for s in starts])


def _sqrt_psd(s: np.ndarray) -> np.ndarray:
    w, v = linalg.eigh((s + s.T) / 2)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Fréchet distance between Gaussians fitted to the rows of ``a`` (N1, D) and ``b`` (N2, D)."""
    a = np.asarray(a, dtype=np.float64).reshape(len(a), -1)
    b = np.asarray(b, dtype=np.float64).reshape(len(b), -1)
    if a.shape[1] != b.shape[1]:
        raise MetricError(f"feature sets of {a.shape[1]} and {b.shape[1]} dimensions: expected equal")
    if len(a) < 2 or len(b) < 2:
        raise MetricError(
            f"{len(a)} and {len(b)} samples: the Fréchet distance needs at least 2 in each set "
            f"(are the motions shorter than one {WINDOW}-frame window?)"
        )
    mu1, mu2 = a.mean(0), b.mean(0)
    ac, bc = a - mu1, b - mu2
    n1, n2 = len(a) - 1, len(b) - 1
    tr1 = float(np.sum(ac * ac)) / n1
    tr2 = float(np.sum(bc * bc)) / n2
    d = a.shape[1]
    if min(len(a), len(b)) < d:
        cross = linalg.svdvals(ac @ bc.T / np.sqrt(n1 * n2)).sum()
    else:
        s1 = ac.T @ ac / n1
        s2 = bc.T @ bc / n2
        r1 = _sqrt_psd(s1)
        cross = np.sqrt(np.clip(linalg.eigh(r1 @ s2 @ r1, eigvals_only=True), 0.0, None)).sum()
    diff = mu1 - mu2
    return float(max(diff @ diff + tr1 + tr2 - 2.0 * cross, 0.0))


def frechet_from_stats(mu1: np.ndarray, s1: np.ndarray, mu2: np.ndarray, s2: np.ndarray) -> float:
    """Fréchet distance of N(mu1, s1) and N(mu2, s2) (for tests and precomputed statistics)."""
    r1 = _sqrt_psd(np.asarray(s1, dtype=np.float64))
    cross = np.sqrt(
        np.clip(linalg.eigh(r1 @ np.asarray(s2, dtype=np.float64) @ r1, eigvals_only=True), 0.0, None)
    ).sum()
    diff = np.asarray(mu1, dtype=np.float64) - np.asarray(mu2, dtype=np.float64)
    return float(max(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * cross, 0.0))


# ------------------------------------------------------------------------------------- kinematics
def _check_positions(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise MetricError(f"positions of shape {p.shape}: expected (frames, joints, 3)")
    return p


def acceleration_jerk(positions: np.ndarray, fps: float) -> tuple[float, float]:
    """Mean magnitude of the 2nd and 3rd finite differences of joint positions (m/s^2, m/s^3)."""
    p = _check_positions(positions)
    if p.shape[0] < 4:
        raise MetricError(f"{p.shape[0]} frames: jerk needs at least 4")
    acc = np.diff(p, n=2, axis=0) * fps**2
    jerk = np.diff(p, n=3, axis=0) * fps**3
    return float(np.linalg.norm(acc, axis=2).mean()), float(np.linalg.norm(jerk, axis=2).mean())


def speeds(positions: np.ndarray, fps: float) -> np.ndarray:
    """(T, J, 3) -> (T-1, J) joint speeds in m/s."""
    p = _check_positions(positions)
    return np.linalg.norm(np.diff(p, axis=0), axis=2) * fps


def hellinger(p: np.ndarray, q: np.ndarray) -> float:
    """Hellinger distance of two histograms (normalised here); 0 identical, 1 disjoint."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if p.sum() <= 0 or q.sum() <= 0:
        raise MetricError("an empty histogram has no Hellinger distance")
    p, q = p / p.sum(), q / q.sum()
    # sqrt(1 - sum sqrt(pq)) written as a sum of squares: exactly 0 for identical histograms
    return float(np.sqrt(0.5 * np.sum((np.sqrt(p) - np.sqrt(q)) ** 2)))


def velocity_hellinger(
    generated_speeds: Sequence[np.ndarray], reference_speeds: Sequence[np.ndarray], n_bins: int = 50
) -> float:
    """Per-joint Hellinger distance between speed histograms of two sets of (T, J) speeds, averaged.

    The bins span 0 .. the reference's 99.9th percentile per joint (faster samples land in the last
    bin), so an outlier frame cannot stretch the bins until everything falls in the first.
    """
    g = np.concatenate([np.asarray(s) for s in generated_speeds], axis=0)
    r = np.concatenate([np.asarray(s) for s in reference_speeds], axis=0)
    if g.ndim != 2 or r.ndim != 2 or g.shape[1] != r.shape[1]:
        raise MetricError(f"speed arrays {g.shape} and {r.shape}: expected (frames, joints), equal joints")
    out = []
    for j in range(r.shape[1]):
        top = float(np.percentile(r[:, j], 99.9))
        if top <= 0:
            top = max(float(g[:, j].max()), 1e-6)
        edges = np.linspace(0.0, top, n_bins + 1)
        hg, _ = np.histogram(np.clip(g[:, j], 0, top), bins=edges)
        hr, _ = np.histogram(np.clip(r[:, j], 0, top), bins=edges)
        out.append(hellinger(hg, hr))
    return float(np.mean(out))


def diversity(features: np.ndarray, max_pairs: int = 20000, seed: int = 0) -> float:
    """Mean Euclidean distance between pairs of feature rows (all pairs, or a fixed-seed sample)."""
    f = np.asarray(features, dtype=np.float64).reshape(len(features), -1)
    n = len(f)
    if n < 2:
        raise MetricError(f"{n} window(s): diversity needs at least 2")
    if n * (n - 1) // 2 <= max_pairs:
        i, j = np.triu_indices(n, k=1)
    else:
        rng = np.random.default_rng(seed)
        i = rng.integers(0, n, max_pairs)
        j = (i + rng.integers(1, n, max_pairs)) % n
    return float(np.linalg.norm(f[i] - f[j], axis=1).mean())


# ------------------------------------------------------------------------------------------ beats
def audio_onsets(x: np.ndarray, sample_rate: float, hop_s: float = 0.01) -> np.ndarray:
    """Speech onsets in seconds: peaks of the half-wave rectified log-spectral flux."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim > 1:
        x = x.mean(axis=1)
    if x.size == 0 or not np.any(x):
        return np.zeros(0)
    hop = max(int(round(hop_s * sample_rate)), 1)
    nper = 4 * hop
    _, t, z = stft(x, fs=sample_rate, nperseg=nper, noverlap=nper - hop, boundary=None, padded=False)
    mag = np.log1p(1000.0 * np.abs(z) / (np.abs(z).max() + 1e-12))
    flux = np.maximum(np.diff(mag, axis=1), 0.0).sum(axis=0)
    if flux.size == 0 or flux.max() <= 0:
        return np.zeros(0)
    flux = flux / flux.max()
    peaks, _ = find_peaks(flux, height=flux.mean() + flux.std(), distance=max(int(0.1 / hop_s), 1))
    # flux[k] is the change from stft frame k to k+1: the onset lies at frame k+1's centre.
    return t[peaks + 1]


def motion_beats(arm_positions: np.ndarray, fps: float, smooth_frames: float = 1.0) -> np.ndarray:
    """Kinematic beats in seconds: local minima of the mean arm-joint speed (the stroke's end/pause)."""
    s = speeds(arm_positions, fps).mean(axis=1)
    if s.size < 3 or np.ptp(s) <= 1e-9:
        return np.zeros(0)
    if smooth_frames > 0:
        s = gaussian_filter1d(s, smooth_frames)
    minima, _ = find_peaks(-s, prominence=0.1 * float(np.std(s)) + 1e-9)
    # speed sample k is between frames k and k+1
    return (minima + 0.5) / fps


def beat_consistency(
    motion_beat_s: np.ndarray, audio_beat_s: np.ndarray, sigma_s: float = BEAT_SIGMA_S
) -> float:
    """Mean over motion beats of exp(-d^2/(2 sigma^2)), d = distance to the nearest audio beat.

    Returns NaN when either side has no beat (a frozen pose, silent audio): undefined, not zero.
    """
    m = np.asarray(motion_beat_s, dtype=np.float64)
    a = np.sort(np.asarray(audio_beat_s, dtype=np.float64))
    if m.size == 0 or a.size == 0:
        return float("nan")
    pos = np.clip(np.searchsorted(a, m), 1, len(a) - 1) if len(a) > 1 else np.zeros(len(m), dtype=int)
    d = np.abs(a[pos] - m)
    if len(a) > 1:
        d = np.minimum(d, np.abs(a[pos - 1] - m))
    return float(np.mean(np.exp(-(d**2) / (2.0 * sigma_s**2))))
