"""Frame-by-frame retargeting for motion that arrives in chunks (from the GPU host).

Without look-ahead every pushed frame is answered at once (no lag without smoothing; with causal
smoothing, the filter's stated group delay). The stages are the offline ones run causally, so without
smoothing the output equals ``retarget_motion(..., optimise=False)``'s for the same frames exactly
(``tests/test_retarget.py``).

With ``lookahead=L`` frames (the live path has them: the server's chunk overlap), a frame is answered
once the L frames after it have arrived: the whole-trajectory optimisation (``retarget.optimise``) runs
over a receding horizon of every frame not yet answered, from the two frames already sent, and the
frames whose look-ahead is complete are sent. The added latency is L frames (``latency_s``);
``flush()`` answers the rest when the motion ends.
"""

from __future__ import annotations

import numpy as np

from retarget.balance import offline_only
from retarget.errors import RetargetError
from retarget.optimise import OptimiseSettings, TrajectoryOptimiser
from retarget.pipeline import FrameStepper, check_motion, motion_targets, prepare
from retarget.report import achieved


class OnlineRetargeter:
    """``push(motion_chunk) -> (k, n)`` joint positions (rad, robot joint order): without look-ahead its
    k frames, with it the frames whose look-ahead is complete (``flush()`` gives the rest)."""

    def __init__(self, spec, skeleton, skeleton_map: str | None = None, smoothing_hz: float | None = None,
                 source: str = "stream", profile: str | None = None, amplitude: float | None = None,
                 lookahead: int = 0, settings: OptimiseSettings | None = None):
        """``profile``, ``amplitude`` and ``smoothing_hz`` as in ``retarget_motion`` (smoothing causal);
        ``lookahead`` frames of delay buy the receding-horizon optimisation (0, or the robot's section
        saying ``planner: causal``: the causal limiter)."""
        if int(lookahead) < 0:
            raise RetargetError(f"{source}: look-ahead must be >= 0 frames, got {lookahead}")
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
        # a robot whose section says ``planner: causal`` (its balance does not hold the plan) plays the
        # causal limiter online too
        self.planner = self.prep.mapping.planner
        # ... and so does one whose balance needs the whole plan replayed (retarget.balance)
        self._causal_why = ("the robot's retarget.planner is causal" if self.planner == "causal"
                            else offline_only(self.prep.mapping))
        self.lookahead = int(lookahead) if self._causal_why is None else 0
        self._opt = None
        if self.lookahead:
            self._opt = TrajectoryOptimiser(self.prep, self.fps, self.prep.self_collision(), settings)
        self._goal: list[np.ndarray] = []  # per pending frame: what the optimisation tracks
        self._start: list[np.ndarray] = []  # per pending frame: its (smoothed) IK solution
        self._sent: np.ndarray | None = None  # the last (up to) two frames answered (solved joints)

    @property
    def names(self) -> list[str]:
        return self.prep.names

    @property
    def lag_frames(self) -> float:
        """Output lag behind the input, in frames: the smoothing's group delay plus the look-ahead."""
        sm = self.stepper.smoother
        return (0.0 if sm is None else sm.lag_frames) + self.lookahead

    @property
    def latency_s(self) -> float:
        """The look-ahead's added latency (seconds): a frame is answered this long after it arrives."""
        return self.lookahead / self.fps

    def describe(self) -> str:
        """One line for a terminal: how frames are planned and what it costs in latency."""
        if not self.lookahead:
            why = f" ({self._causal_why})" if self._causal_why else ""
            return f"online retargeting: causal limiter{why}, no added latency"
        return (f"online retargeting: receding-horizon optimisation over {self.lookahead} frames of "
                f"look-ahead, added latency {1000.0 * self.latency_s:.0f} ms")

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
        self.frames += chunk.n_frames
        if self.lookahead:
            return self._push_ahead(targets)
        out = np.empty((chunk.n_frames, len(self.names)))
        for t in range(chunk.n_frames):
            q = st.ideal(targets[t])
            if st.smoother is not None:
                q = st.smoother.step(q[None])[0]
            out[t] = st.limit(st.full(q), targets[t])
        return out

    def _push_ahead(self, targets: np.ndarray) -> np.ndarray:
        st = self.stepper
        for t in range(targets.shape[0]):
            q = st.ideal(targets[t])
            if st.smoother is not None:
                q = st.smoother.step(q[None])[0]
                goal = achieved(self.prep.solver, q[None])[0]
            else:
                goal = targets[t]
            self._start.append(q.copy())
            self._goal.append(goal)
        return self._answer(len(self._start) - self.lookahead)

    def flush(self) -> np.ndarray:
        """The frames still waiting for their look-ahead, planned to the motion's end (where the robot
        can stop); empty without look-ahead."""
        return self._answer(len(self._start))

    def _answer(self, ready: int) -> np.ndarray:
        if ready <= 0:
            return np.zeros((0, len(self.names)))
        q, _ = self._opt.run(np.array(self._goal), np.array(self._start), self._sent)
        q = q[:ready]
        del self._goal[:ready], self._start[:ready]
        self._sent = q[-2:] if self._sent is None or ready >= 2 else np.concatenate([self._sent[-1:], q])
        lim = self.stepper.limiter
        out = np.empty((ready, len(self.names)))
        for t in range(ready):
            out[t] = lim.step(self.stepper.full(q[t]))  # the guard: changes nothing on a feasible plan
        return out
