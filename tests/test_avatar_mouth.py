"""Speech envelope -> mouth blend value: opens on speech, shuts in silence, follows the stream clock."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
from conftest import shared_path

from embody.avatar.errors import AvatarError
from embody.avatar.mouth import MouthTrack, envelope, mouth_track

SR = 16000


def _burst(sr: int = SR) -> np.ndarray:
    """1 s silence, 0.5 s of a voiced-like 220 Hz tone with harmonics, 1 s silence."""
    t = np.arange(int(0.5 * sr)) / sr
    tone = sum(np.sin(2 * np.pi * 220 * h * t) / h for h in range(1, 6)) * 0.3
    return np.concatenate([np.zeros(sr), tone, np.zeros(sr)])


def test_mouth_opens_on_sound_and_shuts_in_silence():
    v = envelope(_burst(), SR, 30.0)
    assert len(v) == 75 and v.min() >= 0.0 and v.max() <= 1.0
    assert v[:28].max() < 0.05  # before the burst (1 s = frame 30; the window reaches 1 frame ahead)
    assert v[36:44].min() > 0.9  # inside it
    assert v[60:].max() < 0.05  # 0.5 s after it the mouth is shut again
    assert v[46] > v[50] > v[54]  # closing smoothly, not snapping shut


def test_silence_and_noise_alone_keep_the_mouth_shut():
    assert not envelope(np.zeros(SR), SR, 30.0).any()
    rng = np.random.default_rng(0)
    assert not envelope(rng.normal(0, 1e-4, SR), SR, 30.0).any()  # -80 dBFS hiss


def test_stereo_file_at_any_rate_gives_one_value_per_stream_frame(tmp_path):
    path = tmp_path / "speech.wav"
    sig = _burst(44100)
    sf.write(path, np.stack([sig, sig], axis=1), 44100)
    track = mouth_track(path, 30.0)
    assert len(track.values) == 75 and track.fps == 30.0
    assert track.value_at(40 / 30) > 0.9 and track.value_at(-1.0) == 0.0 and track.value_at(99.0) == 0.0


def test_real_speech_moves_the_mouth():
    track = mouth_track(shared_path("genea2023", "welcome.wav"), 30.0)
    v = track.values
    assert abs(track.duration_s - 7.33) < 0.05
    assert v.max() > 0.9 and (v < 0.2).mean() > 0.05  # opens fully and closes between phrases
    assert np.abs(np.diff(v)).mean() > 0.02  # it moves with the syllables


def test_value_at_rounds_to_the_nearest_frame():
    track = MouthTrack(np.array([0.0, 0.5, 1.0]), 10.0)
    assert track.value_at(0.049) == 0.0 and track.value_at(0.051) == 0.5 and track.value_at(0.2) == 1.0


def test_bad_audio_files_are_one_line_errors(tmp_path):
    bvh = shared_path("genea2023", "welcome.bvh")
    with pytest.raises(AvatarError, match="welcome.bvh: cannot read as audio"):
        mouth_track(bvh, 30.0)
    with pytest.raises(AvatarError, match="no such audio file"):
        mouth_track(tmp_path / "missing.wav", 30.0)
    empty = tmp_path / "empty.wav"
    sf.write(empty, np.zeros(0), SR)
    with pytest.raises(AvatarError, match="no samples"):
        mouth_track(empty, 30.0)
