"""The limiter's hard guarantees (position, velocity, acceleration, braking) on arbitrary targets."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.limits import Limiter, apply_limits, max_step

TOL = 1e-9


def _check(y, lower, upper, vmax, amax, fps):
    assert (y >= lower - 1e-12).all() and (y <= upper + 1e-12).all()
    v = np.diff(y, axis=0) * fps
    assert (np.abs(v) <= vmax * (1 + TOL) + 1e-12).all()
    # the first frame starts from rest
    v_full = np.vstack([np.zeros((1, y.shape[1])), v])
    a = np.diff(v_full, axis=0) * fps
    assert (np.abs(a) <= amax * (1 + TOL) + 1e-9).all()


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 4),
    frames=st.integers(1, 120),
    scale=st.floats(0.01, 20.0),
    vmax=st.floats(0.1, 10.0),
    amax=st.floats(0.5, 200.0),
    fps=st.sampled_from([25.0, 30.0, 60.0]),
)
def test_limiter_never_exceeds_any_limit(seed, n, frames, scale, vmax, amax, fps):
    rng = np.random.default_rng(seed)
    lower = -rng.uniform(0.1, 3.0, n)
    upper = rng.uniform(0.1, 3.0, n)
    targets = rng.normal(0.0, scale, (frames, n))  # far outside the limits, and jumping around
    y, _ = apply_limits(targets, lower, upper, np.full(n, vmax), np.full(n, amax), fps)
    _check(y, lower, upper, vmax, amax, fps)


def test_braking_stops_at_the_limit_without_overshoot():
    # Moving at full speed towards the upper limit: it must slow down in time and stop exactly there.
    fps, vmax, amax = 30.0, 3.0, 20.0
    targets = np.linspace(-1.0, 5.0, 200)[:, None]
    y, _ = apply_limits(targets, np.array([-1.0]), np.array([1.0]), np.array([vmax]), np.array([amax]), fps)
    assert y.max() <= 1.0
    assert abs(y[-1, 0] - 1.0) < 1e-6
    _check(y, -1.0, 1.0, vmax, amax, fps)


def test_tracks_a_reachable_target_exactly_and_settles_on_a_step():
    fps = 30.0
    t = np.arange(90) / fps
    slow = 0.3 * (1 - np.cos(2 * np.pi * 0.5 * t))[:, None]  # starts at rest; 0.94 rad/s, 3 rad/s^2 peak
    y, active = apply_limits(slow, np.array([-1.0]), np.array([1.0]), np.array([3.0]), np.array([20.0]), fps)
    assert np.allclose(y, slow)
    assert not active.any()
    step = np.where(t < 0.5, 0.0, 0.8)[:, None]
    y, _ = apply_limits(step, np.array([-1.0]), np.array([1.0]), np.array([3.0]), np.array([20.0]), fps)
    assert y.max() <= 0.8 + 1e-9  # braking-aware: no overshoot of a target it is catching up with
    assert abs(y[-1, 0] - 0.8) < 1e-9


def test_max_step_is_the_exact_stopping_bound():
    h = np.full(1000, 0.01)
    room = np.linspace(0.0, 2.0, 1000)
    s = max_step(room, h)
    # simulate: step s, then decelerate by h per frame until stopped; total travel must fit in room
    travel = s.copy()
    v = s.copy()
    while (v > 0).any():
        v = np.maximum(v - h, 0.0)
        travel += v
    assert (travel <= room + 1e-12).all()
    # and a slightly larger step would not fit
    s2 = s * 1.001 + 1e-9
    travel2, v2 = s2.copy(), s2.copy()
    while (v2 > 0).any():
        v2 = np.maximum(v2 - h, 0.0)
        travel2 += v2
    assert (travel2[room > 0.05] > room[room > 0.05]).all()


def test_limiter_plan_interval_contains_want_and_commit_tracks_state():
    lim = Limiter(np.array([-1.0]), np.array([1.0]), np.array([2.0]), np.array([10.0]), 30.0)
    lim.commit(lim.plan(np.array([0.0]))[0])
    want, lo, hi = lim.plan(np.array([0.9]))
    assert lo[0] <= want[0] <= hi[0]
    assert hi[0] - 0.0 <= 10.0 / 900 + 1e-12  # from rest: one frame of acceleration
