"""Hard joint limits on a trajectory: position, velocity and acceleration, braking-aware, causal.

A servo must never be asked to leave its range, move faster than ``max_velocity`` or change speed
faster than ``max_acceleration``, and must never be asked for a velocity it cannot shed before the
position limit. ``Limiter`` is a per-frame filter (the same code offline and online): each frame it
picks the step closest to the one that tracks the target (itself braking so it does not overshoot a
target it is catching up with), inside the interval every hard constraint allows.

With ``h = a_max dt^2`` the per-frame change of step, a joint moving by step ``s`` towards a limit
``room`` away can still stop in time iff ``s + (s - h) + (s - 2h) + ... <= room``; ``max_step`` inverts
that exactly, so the admissible interval is never empty when the previous frame was admissible.
Finite differences then satisfy ``|diff(y)| <= v_max dt``, ``|diff(y, 2)| <= a_max dt^2`` and
``lower <= y <= upper`` for every frame (the first frame is taken from rest: zero velocity before it).
Angle continuity needs no unwrapping here: the solver works on joint angles directly (no modulo
anywhere), warm-started and pulled towards the previous frame, and this limiter bounds every change.
"""

from __future__ import annotations

import numpy as np

#: Relative safety margin so rounding never lands a finite difference a hair above a limit.
MARGIN = 1e-9

def _clip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``np.clip`` without its dispatch overhead (hot path, a few microseconds per call)."""
    return np.minimum(np.maximum(x, lo), hi)



def max_step(room: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Largest step s >= 0 with s + sum_{i>=1} max(s - i h, 0) <= room (exact, elementwise).

    The left side is continuous, piecewise linear and increasing in s, equal to h k (k + 1) / 2 at
    s = k h; find the segment k and solve the linear piece ``(k + 1) s - h k (k + 1) / 2 = room``.
    """
    room = np.maximum(room, 0.0)
    k = np.floor((-1.0 + np.sqrt(1.0 + 8.0 * room / h)) * 0.5)
    s = (room + h * k * (k + 1.0) * 0.5) / (k + 1.0)
    return np.maximum(s * (1.0 - MARGIN), 0.0)


class Limiter:
    """Causal per-frame limiter for ``n`` joints; ``step(target)`` returns the admissible next position."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, max_velocity: np.ndarray,
                 max_acceleration: np.ndarray, fps: float):
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        dt = 1.0 / float(fps)
        self.vstep = np.asarray(max_velocity, dtype=np.float64) * dt * (1.0 - MARGIN)
        self.h = np.asarray(max_acceleration, dtype=np.float64) * dt * dt * (1.0 - MARGIN)
        self._h3 = np.concatenate([self.h, self.h, self.h])
        if (self.upper < self.lower).any() or (self.vstep <= 0).any() or (self.h <= 0).any():
            raise ValueError("limits: need lower <= upper and positive velocity and acceleration limits")
        self.y: np.ndarray | None = None  # last output position
        self.s = np.zeros_like(self.lower)  # last output step (position change per frame)
        self.x_prev: np.ndarray | None = None  # last target
        self.active = np.zeros_like(self.lower, dtype=bool)  # did the last step differ from the target?
        self._x = self.lower.copy()

    def reset(self) -> None:
        self.y, self.x_prev = None, None
        self.s = np.zeros_like(self.lower)

    def plan(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For the next frame: (want, lower, upper) positions. ``[lower, upper]`` is everything the hard
        constraints admit; ``want`` (inside it) is the braking-aware step towards ``target``."""
        x = _clip(np.asarray(target, dtype=np.float64), self.lower, self.upper)
        self._x = x
        if self.y is None:
            return x, x, x
        y, s_prev, h = self.y, self.s, self.h
        # Tracking step: follow the target's own motion, plus a braking approach to remove the error.
        s_tgt = x - self.x_prev
        err = x - y - s_tgt
        # One call for the three stopping bounds: the error to remove, the room to each limit.
        n = len(y)
        steps = max_step(np.concatenate([np.abs(err), self.upper - y, y - self.lower]), self._h3)
        want = s_tgt + np.sign(err) * steps[:n]
        # Hard interval: acceleration, velocity, and able to stop before either position limit.
        hi = np.minimum(np.minimum(s_prev + h, self.vstep), steps[n:2 * n])
        lo = np.maximum(np.maximum(s_prev - h, -self.vstep), -steps[2 * n:])
        # Non-empty by construction when the previous frame was admissible; guard against rounding,
        # keeping the position limits.
        lo = np.minimum(lo, hi)
        return y + _clip(want, lo, hi), y + lo, y + hi

    def commit(self, position: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """Accept the next frame's position (which must lie in the last ``plan``'s interval)."""
        y_new = _clip(np.asarray(position, dtype=np.float64), self.lower, self.upper)
        x = self._x if target is None else np.clip(target, self.lower, self.upper)
        if self.y is None:
            self.y, self.x_prev = y_new.copy(), x.copy()
            self.s = np.zeros_like(y_new)
        else:
            self.s = y_new - self.y
            self.y = y_new
            self.x_prev = x
        self.active = np.abs(y_new - x) > 1e-9
        return y_new.copy()

    def braking_position(self) -> np.ndarray:
        """The next position if every joint brakes as hard as it may from the last step (the first
        frame of the stopping path the last commit was admissible for, so always admissible)."""
        if self.y is None:
            return self._x.copy()
        b = np.sign(self.s) * np.maximum(np.abs(self.s) - self.h, 0.0)
        return _clip(self.y + b, self.lower, self.upper)

    def stopping_path(self, position: np.ndarray, max_frames: int = 32) -> np.ndarray:
        """(K, n) positions after ``position`` (reached from the last committed one) while every joint
        brakes at ``max_acceleration`` until it stands: where the robot can still be forced to go once
        ``position`` is chosen. Empty when ``position`` is at rest relative to the last frame."""
        if self.y is None:
            return np.zeros((0, len(self.lower)))
        s = np.asarray(position, dtype=np.float64) - self.y
        p = np.asarray(position, dtype=np.float64).copy()
        out = []
        for _ in range(max_frames):
            s = np.sign(s) * np.maximum(np.abs(s) - self.h, 0.0)
            if not s.any():
                break
            p = _clip(p + s, self.lower, self.upper)
            out.append(p.copy())
        return np.array(out).reshape(-1, len(self.lower))

    def braking_travel(self, position: np.ndarray, max_frames: int = 32) -> np.ndarray:
        """(n,) an upper bound on ``|p - position|`` over ``stopping_path(position, max_frames)``, in
        closed form: braking from step ``a`` covers ``sum_i max(a - i h, 0)`` (the path's clipping at
        the position limits only shortens it)."""
        if self.y is None:
            return np.zeros_like(self.lower)
        a = np.abs(np.asarray(position, dtype=np.float64) - self.y)
        k = np.minimum(np.floor(a / self.h), float(max_frames))
        return np.maximum(k * a - self.h * k * (k + 1.0) * 0.5, 0.0) + 1e-12  # + rounding of the sums

    def step(self, target: np.ndarray) -> np.ndarray:
        """``plan`` + ``commit`` of the braking-aware step: the plain per-joint limiter."""
        want, _, _ = self.plan(target)
        return self.commit(want)


def apply_limits(positions: np.ndarray, lower: np.ndarray, upper: np.ndarray, max_velocity: np.ndarray,
                 max_acceleration: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(T, n) targets -> (T, n) admissible positions and (T, n) bool "limiter changed this value"."""
    lim = Limiter(lower, upper, max_velocity, max_acceleration, fps)
    out = np.empty_like(np.asarray(positions, dtype=np.float64))
    active = np.zeros(out.shape, dtype=bool)
    for t in range(out.shape[0]):
        out[t] = lim.step(positions[t])
        active[t] = lim.active
    return out, active

