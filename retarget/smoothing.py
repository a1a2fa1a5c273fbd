"""Optional low-pass smoothing of joint trajectories, before the hard limits.

Offline (a whole file): zero-phase, a 2nd-order Butterworth run forwards and backwards
(``scipy.signal.sosfiltfilt``): no lag, and the amplitude response is squared (-6 dB at the cut-off).
Online (frames as they arrive): the same filter run once, causally, with its state kept between
chunks (``sosfilt``); its lag is the filter's group delay at low frequencies,
``sqrt(2) / (2 pi f_c)`` seconds (``causal_lag_frames``), e.g. 0.84 frames at 8 Hz and 30 fps.
Smoothing runs before the limiter, so the velocity and acceleration limits still hold exactly.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import butter, sosfilt, sosfilt_zi, sosfiltfilt

from retarget.errors import RetargetError


def _sos(cutoff_hz: float, fps: float) -> np.ndarray:
    nyquist = 0.5 * fps
    if not 0.0 < cutoff_hz < nyquist:
        raise RetargetError(
            f"smoothing: cut-off {cutoff_hz} Hz must lie between 0 and the Nyquist frequency {nyquist} Hz"
        )
    return butter(2, cutoff_hz / nyquist, output="sos")


def causal_lag_frames(cutoff_hz: float, fps: float) -> float:
    """Low-frequency group delay of the causal 2nd-order Butterworth, in frames."""
    return math.sqrt(2.0) / (2.0 * math.pi * cutoff_hz) * fps


def zero_phase(positions: np.ndarray, cutoff_hz: float, fps: float) -> np.ndarray:
    """(T, n) -> (T, n) smoothed forwards and backwards (no lag); short clips are returned unchanged."""
    x = np.asarray(positions, dtype=np.float64)
    sos = _sos(cutoff_hz, fps)
    if x.shape[0] < 16:  # sosfiltfilt's default padding needs more frames than that
        return x.copy()
    return sosfiltfilt(sos, x, axis=0)


class CausalSmoother:
    """The same filter, causal and stateful: ``step(chunk)`` for live motion arriving in pieces."""

    def __init__(self, cutoff_hz: float, fps: float, n: int):
        self.sos = _sos(cutoff_hz, fps)
        self.lag_frames = causal_lag_frames(cutoff_hz, fps)
        self.n = n
        self.zi: np.ndarray | None = None

    def step(self, chunk: np.ndarray) -> np.ndarray:
        x = np.asarray(chunk, dtype=np.float64).reshape(-1, self.n)
        if x.shape[0] == 0:
            return x.copy()
        if self.zi is None:
            # Start in steady state at the first value, so the output does not ramp up from zero.
            self.zi = sosfilt_zi(self.sos)[:, :, None] * x[0][None, None, :]
        y, self.zi = sosfilt(self.sos, x, axis=0, zi=self.zi)
        return y
