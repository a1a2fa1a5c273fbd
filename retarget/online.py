"""Frame-by-frame retargeting for motion that arrives in chunks (from the GPU host).

Every pushed frame is answered at once (no lag without smoothing; with causal smoothing, the filter's
stated group delay). The stages are the offline ones run causally, so without smoothing the output
equals ``retarget_motion``'s for the same frames exactly (``tests/test_retarget_online.py``).
"""

from __future__ import annotations

import numpy as np

from retarget.errors import RetargetError
from retarget.pipeline import FrameStepper, check_motion, motion_targets, prepare


class OnlineRetargeter:
    """``push(motion_chunk) -> (k, n)`` joint positions (rad, robot joint order) for its k frames."""

    def __init__(self, spec, skeleton, skeleton_map: str | None = None, smoothing_hz: float | None = None,
                 source: str = "stream", profile: str | None = None, amplitude: float | None = None):
        """``profile``, ``amplitude`` and ``smoothing_hz`` as in ``retarget_motion`` (smoothing causal)."""
        self.spec = spec
        self.source = source
        self.prep = prepare(spec, skeleton, skeleton_map, source, profile, amplitude)
        self.fps = float(spec.rate_hz)
        self._joint_names = list(skeleton.names)
        if smoothing_hz is None:
            smoothing_hz = self.prep.mapping.smoothing_hz
        self.stepper = FrameStepper(self.prep, self.fps, smoothing_hz)
        self.frames = 0
        self.playback = {**self.prep.mapping.playback(), "smoothing_hz": smoothing_hz or None}

    @property
    def names(self) -> list[str]:
        return self.prep.names

    @property
    def lag_frames(self) -> float:
        """Output lag behind the input, in frames (0 without smoothing)."""
        sm = self.stepper.smoother
        return 0.0 if sm is None else sm.lag_frames

    def push(self, chunk) -> np.ndarray:
        """Retarget the next frames (a ``Motion`` on the same skeleton, at the robot's rate)."""
        if abs(chunk.fps - self.fps) > 1e-6:
            raise RetargetError(
                f"{self.source}: chunk at {chunk.fps:g} fps; online retargeting needs the robot's "
                f"{self.fps:g} Hz (resample the whole motion offline instead)"
            )
        if chunk.n_frames == 0:
            return np.zeros((0, len(self.names)))
        if list(chunk.skeleton.names) != self._joint_names:
            raise RetargetError(f"{self.source}: chunk skeleton differs from the one this retargeter was "
                                f"built for ({len(chunk.skeleton.names)} vs {len(self._joint_names)} joints)")
        check_motion(chunk, f"{self.source} (frames from {self.frames})")
        targets = motion_targets(self.prep, chunk)
        st = self.stepper
        out = np.empty((chunk.n_frames, len(self.names)))
        for t in range(chunk.n_frames):
            q = st.ideal(targets[t])
            if st.smoother is not None:
                q = st.smoother.step(q[None])[0]
            out[t] = st.limit(st.full(q), targets[t])
        self.frames += chunk.n_frames
        return out
