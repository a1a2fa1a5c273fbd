"""Speech audio -> the avatar's mouth-open blend value ("A"), one value per stream frame.

A speech envelope, not lip-sync: the loudness of the speech band (100 Hz - 4 kHz, so rumble and hiss
do not open the mouth) per frame, on a decibel scale relative to the clip's loud frames, with a fast
attack and a slower release so the mouth snaps open on syllables and closes smoothly, as a talker's
does. Frame k covers the audio around ``k / fps`` seconds, the same clock the streamer schedules on.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf
from scipy import signal

from embody.avatar.errors import AvatarError

BAND_HZ = (100.0, 4000.0)
#: Frames quieter than this (dB re full scale, in the speech band) keep the mouth shut, so a recording
#: of room noise alone does not make the avatar chatter.
SILENCE_DBFS = -60.0


@dataclass(frozen=True)
class MouthTrack:
    """``values[k]`` in [0, 1] is the mouth opening at ``k / fps`` seconds of the audio."""

    values: np.ndarray
    fps: float

    @property
    def duration_s(self) -> float:
        return len(self.values) / self.fps

    def value_at(self, t: float) -> float:
        """Opening at stream time ``t`` (s); closed before the audio starts and after it ends."""
        k = int(round(t * self.fps))
        if k < 0 or k >= len(self.values):
            return 0.0
        return float(self.values[k])


def read_mono(path: str | Path) -> tuple[np.ndarray, int]:
    """(samples float64 in [-1, 1], sample rate); stereo is averaged. Refuses what is not audio."""
    path = Path(path)
    try:
        data, sr = sf.read(str(path), dtype="float64", always_2d=True)
    except FileNotFoundError:
        raise AvatarError(f"{path}: no such audio file") from None
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        if not path.exists():
            raise AvatarError(f"{path}: no such audio file") from None
        raise AvatarError(f"{path}: cannot read as audio ({exc}); expected a WAV/FLAC/OGG file") from None
    if data.shape[0] == 0:
        raise AvatarError(f"{path}: the audio has no samples")
    mono = data.mean(axis=1)
    if not np.all(np.isfinite(mono)):
        raise AvatarError(f"{path}: the audio has non-finite samples")
    return mono, int(sr)


def envelope(
    samples: np.ndarray,
    sample_rate: int,
    fps: float,
    *,
    floor_db: float = -25.0,
    attack_s: float = 0.02,
    release_s: float = 0.08,
) -> np.ndarray:
    """(N,) mouth openings in [0, 1] at ``fps`` for ``samples`` (mono) at ``sample_rate``.

    0 at or below ``floor_db`` under the loud frames (the 95th percentile of frame loudness), 1 at
    that level and above; ``attack_s`` / ``release_s`` are the opening / closing time constants.
    """
    if fps <= 0 or sample_rate <= 0:
        raise AvatarError(f"mouth envelope: fps {fps} and sample rate {sample_rate} must be positive")
    x = np.asarray(samples, dtype=np.float64)
    nyq = sample_rate / 2.0
    lo, hi = BAND_HZ[0], min(BAND_HZ[1], 0.9 * nyq)
    if len(x) > 64 and hi > lo:
        sos = signal.butter(4, [lo, hi], btype="bandpass", fs=sample_rate, output="sos")
        x = signal.sosfilt(sos, x)
    hop = sample_rate / fps
    n = int(np.ceil(len(x) / hop))
    power = np.concatenate([[0.0], np.cumsum(x * x)])
    centres = np.arange(n) * hop
    lo_i = np.clip(np.round(centres - hop).astype(np.int64), 0, len(x))
    hi_i = np.clip(np.round(centres + hop).astype(np.int64), 0, len(x))
    width = np.maximum(hi_i - lo_i, 1)
    rms = np.sqrt((power[hi_i] - power[lo_i]) / width)
    loud = float(np.percentile(rms, 95)) if n else 0.0
    if loud <= 1e-9:
        return np.zeros(n)
    db = 20.0 * np.log10(np.maximum(rms, 1e-12) / loud)
    target = np.clip(1.0 - db / floor_db, 0.0, 1.0)
    target[20.0 * np.log10(np.maximum(rms, 1e-12)) < SILENCE_DBFS] = 0.0
    a_up = 1.0 - np.exp(-1.0 / (attack_s * fps)) if attack_s > 0 else 1.0
    a_down = 1.0 - np.exp(-1.0 / (release_s * fps)) if release_s > 0 else 1.0
    out = np.empty(n)
    level = 0.0
    for k in range(n):
        a = a_up if target[k] > level else a_down
        level += a * (target[k] - level)
        out[k] = level
    return out


def mouth_track(path: str | Path, fps: float, **kwargs: float) -> MouthTrack:
    """The mouth track of a speech file at the stream's frame rate."""
    samples, sr = read_mono(path)
    return MouthTrack(envelope(samples, sr, fps, **kwargs), float(fps))
