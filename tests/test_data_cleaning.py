"""Audio and mocap cleaning checked numerically (embody.data.audio_cleaning / mocap_cleaning)."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
from hypothesis import given, settings
from hypothesis import strategies as st

from embody.data import audio_cleaning as A
from embody.data import mocap_cleaning as C

SR = 16000


def _speech_with_dc(seconds=3.0, dc=0.05, zero=(1.0, 1.5)):
    rng = np.random.default_rng(0)
    x = 0.1 * rng.normal(size=int(seconds * SR)) + dc
    x[int(zero[0] * SR) : int(zero[1] * SR)] = 0.0  # anonymised stretch
    return x


def test_dc_removed_from_nonzero_samples_and_zeros_stay_zero():
    x = _speech_with_dc()
    y = A.remove_dc(x)
    nz = x != 0
    assert abs(y[nz].mean()) < 1e-12
    assert np.all(y[~nz] == 0.0)
    assert np.allclose(y[nz], x[nz] - x[nz].mean())


def test_all_zero_audio_stays_zero():
    assert np.all(A.remove_dc(np.zeros(100)) == 0.0)


def test_gain_is_one_in_speech_zero_far_away_and_ramps_200ms():
    n = 4 * SR
    g = A.speech_gain(n, SR, [(1.0, 2.0)])
    assert np.all(g[SR : 2 * SR] == 1.0)
    ramp = int(0.2 * SR)
    up = g[SR - ramp : SR]
    down = g[2 * SR : 2 * SR + ramp]
    assert np.all((up > 0) & (up < 1)) and np.all(np.diff(up) > 0)
    assert np.all((down > 0) & (down < 1)) and np.all(np.diff(down) < 0)
    assert np.all(g[: SR - ramp] == 0.0) and np.all(g[2 * SR + ramp :] == 0.0)
    # exactly 200 ms of partial gain on each side
    assert np.count_nonzero((g > 0) & (g < 1)) == 2 * ramp


def test_close_words_do_not_dip_to_silence_between_them():
    g = A.speech_gain(3 * SR, SR, [(1.0, 1.2), (1.3, 1.5)])  # 100 ms gap < two ramps
    assert g[int(1.2 * SR) : int(1.3 * SR)].min() > 0.3


def test_intervals_at_the_file_edges_are_clipped():
    g = A.speech_gain(SR, SR, [(0.0, 0.1), (0.95, 2.0)])
    assert g[0] == 1.0 and g[-1] == 1.0 and g.shape == (SR,)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 3), st.floats(0.01, 1)), max_size=6))
def test_gain_stays_in_unit_range_and_speech_is_untouched(spans):
    intervals = [(s, s + d) for s, d in spans]
    g = A.speech_gain(4 * SR, SR, intervals)
    assert g.min() >= 0.0 and g.max() <= 1.0
    for s, e in intervals:
        a, b = int(round(s * SR)), min(int(round(e * SR)), 4 * SR)
        assert np.all(g[a:b] == 1.0)


def test_clean_wav_file_round_trip(tmp_path):
    x = _speech_with_dc()
    src = tmp_path / "in.wav"
    sf.write(src, x, SR, subtype="PCM_16")
    dst = tmp_path / "out" / "in.wav"
    summary = A.clean_wav_file(src, dst, [(0.5, 1.2), (2.0, 2.5)])
    raw, _ = sf.read(src, dtype="int16")
    out, sr = sf.read(dst, dtype="int16")
    info = sf.info(str(dst))
    assert sr == SR and info.subtype == "PCM_16" and out.shape == raw.shape
    assert np.all(out[raw == 0] == 0)  # anonymised zeros stay exactly zero
    ramp = int(0.2 * SR)
    assert np.all(out[: int(0.5 * SR) - ramp] == 0)  # muted before the first word's ramp
    assert np.all(out[int(1.2 * SR) + ramp : int(2.0 * SR) - ramp] == 0)
    assert np.all(out[int(2.5 * SR) + ramp :] == 0)
    speech = np.zeros(len(raw), bool)
    speech[int(0.5 * SR) : int(1.0 * SR)] = True  # speech, not anonymised
    speech[int(2.0 * SR) : int(2.5 * SR)] = True
    nz = speech & (raw != 0)
    dc = raw[raw != 0].astype(float).mean()  # the DC of the whole file's non-zero samples
    assert np.max(np.abs(out[nz] - (raw[nz] - dc))) <= 0.5 + 1e-9  # removed there, to the nearest LSB
    assert abs(out[nz].astype(float).mean()) < 0.05 * abs(raw[nz].astype(float).mean())
    assert summary["sample_rate"] == SR and summary["dc_removed"] == pytest.approx(0.05 * 32767, rel=0.05)


def test_clean_wav_file_rejects_non_wav(tmp_path):
    bad = tmp_path / "take.wav"
    bad.write_bytes(b"ID3 this is not audio")
    with pytest.raises(A.AudioCleaningError, match="take.wav: not a readable WAV"):
        A.clean_wav_file(bad, tmp_path / "o.wav", [])


# ------------------------------------------------------------------------------------------ mocap
def _gesturing(frames=300, fps=30.0):
    """Smooth wrist/hip trajectories with realistic speeds (< 1.5 m/s)."""
    t = np.arange(frames) / fps
    names = ["b_root", "b_l_wrist", "b_r_wrist", "b_head"]
    p = np.zeros((frames, 4, 3))
    p[:, 0] = [0.0, 0.92, 0.0]
    p[:, 0, 0] += 0.02 * np.sin(0.5 * t)
    p[:, 1] = np.stack([0.3 + 0.15 * np.sin(2.1 * t), 1.1 + 0.1 * np.sin(3.3 * t), 0.2 + 0.0 * t], 1)
    p[:, 2] = np.stack([-0.3 + 0.12 * np.sin(1.7 * t + 1), 1.0 + 0.15 * np.cos(2.9 * t), 0.25 + 0 * t], 1)
    p[:, 3] = [0.0, 1.6, 0.0]
    return p, names, fps


def test_smooth_gestures_flag_nothing():
    p, names, fps = _gesturing()
    assert C.flag_pops(p, names, fps) == {}


def test_planted_wrist_pop_is_flagged_at_its_frame():
    p, names, fps = _gesturing()
    k = 137
    p[k, 1] += [0.12, -0.08, 0.05]  # left wrist jumps 15 cm for one frame and back
    flags = C.flag_pops(p, names, fps)
    assert list(flags) == ["b_l_wrist"]
    assert flags["b_l_wrist"][0] == k
    assert set(flags["b_l_wrist"]) <= {k, k + 1}
    assert C.flagged_frames(flags) == flags["b_l_wrist"]


def test_still_pose_with_sensor_noise_flags_nothing():
    p, names, fps = _gesturing()
    p[:] = p[:1]
    p += np.random.default_rng(1).normal(scale=1e-4, size=p.shape)
    assert C.flag_pops(p, names, fps) == {}


def test_hampel_marks_the_single_outlier():
    x = np.ones(50)
    x[20] = 9.0
    assert np.flatnonzero(C.hampel_outliers(x)).tolist() == [20]


def test_missing_joint_named():
    p, names, fps = _gesturing()
    with pytest.raises(C.MocapCleaningError, match="b_l_wrist"):
        C.flag_pops(p[:, [0, 2, 3]], ["b_root", "b_r_wrist", "b_head"], fps)


def test_stereo_wav_is_cleaned_per_channel(tmp_path, shared_file):
    src = shared_file("speech", "trinity_stereo_44k.wav")
    dst = tmp_path / "o.wav"
    summary = A.clean_wav_file(src, dst, [(1.0, 3.0)])
    raw, sr = sf.read(src, dtype="int16")
    out, _ = sf.read(dst, dtype="int16")
    assert out.shape == raw.shape and out.shape[1] == 2 and summary["channels"] == 2
    assert not out[: sr // 2].any() and not out[4 * sr :].any()
    for c in range(2):
        keep = raw[sr + 100 : 3 * sr - 100, c] != 0
        dc = raw[raw[:, c] != 0, c].astype(float).mean()
        seg = out[sr + 100 : 3 * sr - 100, c][keep] - (raw[sr + 100 : 3 * sr - 100, c][keep] - dc)
        assert np.max(np.abs(seg)) <= 0.5 + 1e-9


def test_mp3_behind_a_wav_name_is_written_as_pcm_wav(tmp_path, shared_file):
    src = shared_file("speech", "beat_mp3_named_as.wav")
    dst = tmp_path / "o.wav"
    summary = A.clean_wav_file(src, dst, [(0.5, 2.0)])
    info = sf.info(str(dst))
    assert info.format == "WAV" and info.subtype == "PCM_16" and summary["written_as"] == "PCM_16"
    out, sr = sf.read(dst)
    assert not out[: int(0.25 * sr)].any() and np.abs(out[int(0.6 * sr) : int(1.9 * sr)]).max() > 0.01


_smooth = st.tuples(
    st.lists(st.floats(0.0, 0.1), min_size=3, max_size=3),  # amplitudes (m) per axis
    st.lists(st.floats(0.1, 1.2), min_size=3, max_size=3),  # frequencies (Hz)
    st.lists(st.floats(0.0, 6.3), min_size=3, max_size=3),  # phases
)


def _wrist_path(params, frames=120):
    amps, freqs, phases = params
    scale = min(1.0, 1.0 / max(sum(2 * np.pi * f * a for a, f in zip(amps, freqs, strict=True)), 1e-9))
    t = np.arange(frames) / 30.0
    p = np.zeros((frames, 3, 3))
    p[:, 0] = [0.0, 0.92, 0.0]
    p[:, 2] = [-0.3, 1.0, 0.2]
    for ax in range(3):  # speed at most 1 m/s: a brisk but smooth gesture
        p[:, 1, ax] = scale * amps[ax] * np.sin(2 * np.pi * freqs[ax] * t + phases[ax])
    return p, ["b_root", "b_l_wrist", "b_r_wrist"]


@settings(max_examples=40, deadline=None)
@given(_smooth)
def test_smooth_motion_is_never_flagged(params):
    p, names = _wrist_path(params)
    assert C.flag_pops(p, names, 30.0) == {}


@settings(max_examples=40, deadline=None)
@given(_smooth, st.integers(4, 115), st.floats(0.2, 0.4), st.floats(0.0, 6.3))
def test_any_one_frame_pop_is_flagged_at_its_frame(params, k, size, angle):
    p, names = _wrist_path(params)
    p[k, 1] += size * np.array([np.cos(angle), np.sin(angle), 0.3])
    flags = C.flag_pops(p, names, 30.0)
    assert list(flags) == ["b_l_wrist"] and flags["b_l_wrist"][0] == k
    assert set(flags["b_l_wrist"]) <= {k, k + 1}


def test_fast_smooth_beat_stroke_is_not_a_pop():
    # a minimum-jerk stroke of 0.6 m in 8 frames (peak ~4.5 m/s), like the corpus's beat flicks
    p, names, fps = _gesturing()
    s = np.clip((np.arange(len(p)) - 100) / 8.0, 0, 1)
    p[:, 1, 0] += 0.6 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    assert C.flag_pops(p, names, fps) == {}


def test_hampel_flags_spikes_not_dips():
    x = np.ones(50)
    x[20] = 9.0
    x[30] = -7.0  # a dip (a wrist slowing to rest) is ordinary motion
    assert np.flatnonzero(C.hampel_outliers(x)).tolist() == [20]


def test_take_ends_are_not_judged():
    # a speed that rises at the very end cannot be told from a stroke's start without the next frames
    x = np.ones(50)
    x[-1] = 9.0
    x[0] = 9.0
    med, threshold = C.hampel_threshold(x)
    k = C.HampelSettings().half_window
    assert np.isnan(threshold[:k]).all() and np.isnan(threshold[-k:]).all()
    assert np.isfinite(threshold[k:-k]).all() and not C.hampel_outliers(x).any()


def _wrist_speed_profile(speeds, fps=30.0):
    """Positions of a left wrist moving along x with the given per-frame speeds (m/s)."""
    x = np.concatenate([[0.0], np.cumsum(np.asarray(speeds) / fps)])
    p = np.zeros((len(x), 3, 3))
    p[:, 0] = [0.0, 0.92, 0.0]
    p[:, 1, 0] = x
    p[:, 2] = [-0.3, 1.0, 0.2]
    return p, ["b_root", "b_l_wrist", "b_r_wrist"]


@pytest.mark.parametrize(
    "tail",
    [
        [0.62, 0.8, 0.94, 1.94, 2.96, 3.79, 4.21, 4.29, 3.56, 2.37],  # twh_sample1 cut at 300
        [0.5, 0.9, 1.6, 2.5, 3.4, 4.3],  # accelerating into the cut
    ],
)
def test_a_stroke_cut_at_the_take_end_is_not_a_pop(tail):
    p, names = _wrist_speed_profile([0.6] * 40 + tail)
    assert C.flag_pops(p, names, 30.0) == {}


def test_two_frame_pop_is_flagged():
    p, names, fps = _gesturing()
    k = 151
    p[k : k + 2, 1] += [0.10, 0.06, -0.04]  # displaced for two frames, then back
    flags = C.flag_pops(p, names, fps)
    assert list(flags) == ["b_l_wrist"] and flags["b_l_wrist"] == [k, k + 2]


@pytest.mark.parametrize(
    "name", ["twh_sample1.bvh", "twh_sample2.bvh", "welcome.bvh", "text2motion_happy.bvh"]
)
def test_clean_samples_and_every_cut_of_them_flag_nothing(shared_file, name):
    from embody.motion import forward_kinematics, read_bvh

    motion = read_bvh(shared_file("genea2023", name))
    pos, _ = forward_kinematics(motion)
    names = motion.skeleton.names
    for start in range(0, motion.n_frames - 60, 50):
        for end in range(start + 60, motion.n_frames + 1, 29):
            assert C.flag_pops(pos[start:end], names, motion.fps) == {}, (name, start, end)
