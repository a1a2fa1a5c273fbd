"""Audio cleaning of the GENEA 2023 close-talk recordings, as the paper describes (§4).

Two defects matter for a model that hears both speakers:
- a DC offset. The anonymised (PII) stretches are exactly zero, so a plain mean would be biased by
  them and subtracting it would turn those stretches into a constant: the mean is taken over the
  non-zero samples and subtracted from them only; zeros stay exactly zero.
- cross-talk: each close-talk mic also picks up the other speaker. Outside the speech intervals of the
  speaker's own transcript the signal is muted, with raised-cosine ramps (200 ms by default) just
  outside each interval so that muting introduces no click of its own.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from embody.errors import EmbodyError

RAMP_S = 0.2
_WAV_SUBTYPES = ("PCM_16", "PCM_24", "PCM_32", "PCM_U8", "FLOAT", "DOUBLE")


class AudioCleaningError(EmbodyError, ValueError):
    """Audio that cannot be cleaned (exit 2); names the file."""


def remove_dc(x: np.ndarray) -> np.ndarray:
    """Subtract the mean of the non-zero samples from the non-zero samples (per channel); zeros stay 0."""
    x = np.asarray(x, dtype=np.float64)
    out = x.copy()
    cols = out.reshape(out.shape[0], -1) if out.ndim > 1 else out[:, None]
    for c in range(cols.shape[1]):
        nz = cols[:, c] != 0.0
        if nz.any():
            cols[nz, c] -= cols[nz, c].mean()
    return cols.reshape(out.shape) if out.ndim > 1 else cols[:, 0]


def speech_gain(
    n_samples: int, sample_rate: float, intervals: Iterable[tuple[float, float]], ramp_s: float = RAMP_S
) -> np.ndarray:
    """Gain envelope (n_samples,): 1 inside the speech intervals, 0 far from them, raised-cosine ramps.

    Each interval [start, end) gets a ramp of ``ramp_s`` before ``start`` and after ``end`` (outside the
    interval, so speech is never attenuated). Where ramps of neighbouring intervals overlap the gain is
    their maximum, so it never dips to zero between words closer than two ramps.
    """
    if sample_rate <= 0:
        raise AudioCleaningError(f"sample rate {sample_rate}: expected > 0")
    gain = np.zeros(n_samples, dtype=np.float64)
    ramp = max(int(round(ramp_s * sample_rate)), 0)
    # Half-sample offsets make the ramp exactly `ramp` samples with values strictly between 0 and 1.
    up = 0.5 - 0.5 * np.cos(np.pi * (np.arange(ramp) + 0.5) / ramp) if ramp else np.zeros(0)
    for start, end in intervals:
        s = int(round(start * sample_rate))
        e = int(round(end * sample_rate))
        if e <= s or e <= 0 or s >= n_samples + ramp:
            continue
        lo, hi = max(s, 0), min(e, n_samples)
        gain[lo:hi] = 1.0
        # ramp up over [s - ramp, s)
        a = s - ramp
        idx = np.arange(max(a, 0), min(s, n_samples))
        if idx.size:
            gain[idx] = np.maximum(gain[idx], up[idx - a])
        # ramp down over [e, e + ramp)
        idx = np.arange(max(e, 0), min(e + ramp, n_samples))
        if idx.size:
            gain[idx] = np.maximum(gain[idx], up[::-1][idx - e])
    return gain


def clean_audio(
    x: np.ndarray, sample_rate: float, intervals: Iterable[tuple[float, float]], ramp_s: float = RAMP_S
) -> np.ndarray:
    """DC removal over the non-zero samples, then cross-talk muting outside ``intervals``."""
    y = remove_dc(x)
    g = speech_gain(y.shape[0], sample_rate, intervals, ramp_s)
    return y * (g[:, None] if y.ndim > 1 else g)


def clean_wav_file(
    src: Path, dst: Path, intervals: Iterable[tuple[float, float]], ramp_s: float = RAMP_S
) -> dict:
    """Clean one WAV and write it with the same sample rate, channels and sample format.

    Returns a small summary for the manifest (sample rate, duration, DC removed, fraction muted).
    """
    import soundfile as sf

    src, dst = Path(src), Path(dst)
    try:
        info = sf.info(str(src))
        # Integer PCM is read as integers so that anonymised zeros are exact and a round trip is lossless.
        dtype = {"PCM_16": "int16", "PCM_24": "int32", "PCM_32": "int32"}.get(info.subtype, "float64")
        data, sr = sf.read(str(src), dtype=dtype, always_2d=False)
    except RuntimeError as exc:  # libsndfile's error for unreadable / non-WAV data
        raise AudioCleaningError(f"{src}: not a readable WAV file ({exc})") from None
    if data.shape[0] == 0:
        raise AudioCleaningError(f"{src}: no audio samples")
    x = data.astype(np.float64)
    nz = x != 0.0
    dc = float(x[nz].mean()) if nz.any() else 0.0
    intervals = list(intervals)
    y = clean_audio(x, sr, intervals, ramp_s)
    if np.issubdtype(data.dtype, np.integer):
        info_i = np.iinfo(data.dtype)
        out = np.clip(np.rint(y), info_i.min, info_i.max).astype(data.dtype)
    else:
        out = y
    # Keep the sample format; anything that is not plain PCM/float WAV (e.g. MP3 data behind a .wav
    # name) is written as 16-bit PCM WAV, so every cleaned file is a WAV its name promises.
    subtype = info.subtype if info.format == "WAV" and info.subtype in _WAV_SUBTYPES else "PCM_16"
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(dst.name + ".part")
    sf.write(str(tmp), out, sr, subtype=subtype, format="WAV")
    tmp.replace(dst)
    g = speech_gain(x.shape[0], sr, intervals, ramp_s)
    return {
        "sample_rate": int(sr),
        "duration_s": round(x.shape[0] / sr, 4),
        "dc_removed": dc,
        "muted_fraction": round(float(np.mean(g == 0.0)), 4),
        "zero_fraction": round(float(np.mean(~nz)), 4),
        "channels": int(info.channels),
        "written_as": subtype,
    }
