"""Known-answer tests of the objective metrics (embody.data.metrics)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import linalg

from embody.data import metrics as M


def _reference_fd(a, b):
    """The textbook formula with scipy's sqrtm, for comparison."""
    mu1, mu2 = a.mean(0), b.mean(0)
    s1, s2 = np.atleast_2d(np.cov(a, rowvar=False)), np.atleast_2d(np.cov(b, rowvar=False))
    covmean = linalg.sqrtm(s1 @ s2).real
    return float((mu1 - mu2) @ (mu1 - mu2) + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def test_identical_sets_give_frechet_zero():
    x = np.random.default_rng(0).normal(size=(200, 8))
    assert M.frechet_distance(x, x) == pytest.approx(0.0, abs=1e-8)
    # fewer samples than dimensions (the raw-space case) goes through the low-rank identity
    y = np.random.default_rng(1).normal(size=(20, 300))
    assert M.frechet_distance(y, y) == pytest.approx(0.0, abs=1e-7)


def test_frechet_known_answer_for_shifted_gaussians():
    # identical covariances, means apart by v: the distance is |v|^2 exactly
    x = np.random.default_rng(2).normal(size=(500, 4))
    v = np.array([3.0, 0.0, -4.0, 0.0])
    assert M.frechet_distance(x, x + v) == pytest.approx(25.0, rel=1e-9)
    # scaling by k: tr(S) + k^2 tr(S) - 2k tr(S) = (1-k)^2 tr(S)
    s = np.trace(np.cov(x, rowvar=False))
    assert M.frechet_distance(x, 3.0 * x) == pytest.approx(4.0 * s + 4.0 * (x.mean(0) @ x.mean(0)), rel=1e-9)


def test_frechet_from_stats_matches_closed_form():
    mu1, mu2 = np.zeros(2), np.array([1.0, 2.0])
    s1, s2 = np.diag([1.0, 4.0]), np.diag([4.0, 1.0])
    # diagonal: sum (sqrt(a)-sqrt(b))^2 = (1-2)^2 + (2-1)^2 = 2; plus |mu|^2 = 5
    assert M.frechet_from_stats(mu1, s1, mu2, s2) == pytest.approx(7.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(20, 60), st.integers(20, 60), st.integers(1, 12), st.integers(0, 10_000))
def test_frechet_agrees_with_scipy_sqrtm(n1, n2, d, seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n1, d))
    b = rng.normal(size=(n2, d)) * rng.uniform(0.5, 2.0) + rng.normal(size=d)
    assert M.frechet_distance(a, b) == pytest.approx(_reference_fd(a, b), rel=1e-6, abs=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 15), st.integers(3, 15), st.integers(16, 40), st.integers(0, 10_000))
def test_low_rank_branch_agrees_with_covariance_branch(n1, n2, d, seed):
    # fewer samples than dimensions: singular covariances, where sqrtm(S1 S2) is ill-conditioned
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n1, d))
    b = rng.normal(size=(n2, d)) * 1.7 + 0.3
    full = M.frechet_from_stats(a.mean(0), np.cov(a, rowvar=False), b.mean(0), np.cov(b, rowvar=False))
    assert M.frechet_distance(a, b) == pytest.approx(full, rel=1e-7, abs=1e-7)


def test_frechet_bad_inputs_name_the_problem():
    with pytest.raises(M.MetricError, match="dimensions"):
        M.frechet_distance(np.zeros((5, 3)), np.zeros((5, 4)))
    with pytest.raises(M.MetricError, match="at least 2"):
        M.frechet_distance(np.zeros((1, 3)), np.zeros((5, 3)))


def test_windows_are_30_frames_with_stride_15():
    x = np.arange(100)[:, None].astype(float)
    w = M.windows(x)
    assert w.shape == (5, 30, 1)  # starts 0, 15, 30, 45, 60 (75 + 30 > 100)
    assert [int(s[0, 0]) for s in w] == [0, 15, 30, 45, 60]
    assert M.windows(x[:29]).shape == (0, 30, 1)


def test_frozen_pose_has_zero_jerk_and_acceleration():
    p = np.tile(np.random.default_rng(3).normal(size=(1, 10, 3)), (60, 1, 1))
    acc, jerk = M.acceleration_jerk(p, 30.0)
    assert acc == 0.0 and jerk == 0.0


def test_constant_velocity_has_zero_acceleration_and_known_speed():
    t = np.arange(60) / 30.0
    p = np.zeros((60, 1, 3))
    p[:, 0, 0] = 2.0 * t
    acc, jerk = M.acceleration_jerk(p, 30.0)
    assert acc == pytest.approx(0.0, abs=1e-9) and jerk == pytest.approx(0.0, abs=1e-6)
    assert np.allclose(M.speeds(p, 30.0), 2.0)
    # constant acceleration 3 m/s^2: acc 3, jerk 0
    p[:, 0, 0] = 1.5 * t**2
    acc, jerk = M.acceleration_jerk(p, 30.0)
    assert acc == pytest.approx(3.0) and jerk == pytest.approx(0.0, abs=1e-6)


def test_hellinger_identical_is_zero_and_disjoint_is_one():
    rng = np.random.default_rng(4)
    s = [np.abs(rng.normal(size=(300, 5)))]
    assert M.velocity_hellinger(s, s) == 0.0
    assert M.hellinger(np.array([1, 0]), np.array([0, 1])) == pytest.approx(1.0)
    slow = [s[0] * 0.5]
    assert 0.0 < M.velocity_hellinger(slow, s) < 1.0


def test_diversity_of_frozen_windows_is_zero_and_scales():
    f = np.ones((10, 6))
    assert M.diversity(f) == 0.0
    g = np.random.default_rng(5).normal(size=(40, 6))
    assert M.diversity(2 * g) == pytest.approx(2 * M.diversity(g))


def _beat_scene(shift_frames: int = 0):
    """Clicks at irregular beat times; a wrist whose speed is zero exactly at those times."""
    fps, sr = 30.0, 16000
    rng = np.random.default_rng(6)
    beats = np.cumsum(rng.uniform(0.45, 0.8, size=20)) + 0.5
    dur = beats[-1] + 1.0
    audio = np.zeros(int(dur * sr))
    for b in beats:
        k = int(b * sr)
        audio[k : k + 400] = rng.normal(size=400) * np.hanning(400)[::-1]
    t = np.arange(int(dur * fps)) / fps
    phase = np.interp(t, np.concatenate([[0.0], beats, [dur]]), np.arange(len(beats) + 2, dtype=float))
    p = np.zeros((len(t), 1, 3))
    p[:, 0, 0] = 0.3 * np.cos(np.pi * phase)  # speed ~ |sin(pi*phase)| = 0 at every beat
    p = np.roll(p, shift_frames, axis=0)
    return audio, sr, p, fps, beats


def test_onsets_find_the_clicks():
    audio, sr, _, _, beats = _beat_scene()
    on = M.audio_onsets(audio, sr)
    assert len(on) == len(beats)
    assert np.max(np.abs(on - beats)) < 0.02


def test_beat_consistency_drops_for_a_time_shifted_copy():
    audio, sr, p, fps, _ = _beat_scene()
    onsets = M.audio_onsets(audio, sr)
    aligned = M.beat_consistency(M.motion_beats(p, fps), onsets)
    _, _, shifted, _, _ = _beat_scene(shift_frames=7)
    off = M.beat_consistency(M.motion_beats(shifted, fps), onsets)
    assert aligned > 0.9
    assert off < aligned - 0.3


def test_beat_consistency_undefined_without_beats():
    assert np.isnan(M.beat_consistency(np.zeros(0), np.array([1.0])))
    frozen = np.zeros((90, 2, 3))
    assert M.motion_beats(frozen, 30.0).size == 0
    assert M.audio_onsets(np.zeros(16000), 16000).size == 0
    assert M.beat_consistency(np.array([1.0, 2.0]), np.array([1.0, 2.0])) == pytest.approx(1.0)
