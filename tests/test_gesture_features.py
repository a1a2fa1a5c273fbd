"""Speech features (data2vec audio/text on the 30 fps grid), on tiny random-initialised models."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")
tokenizers = pytest.importorskip("tokenizers")
sf = pytest.importorskip("soundfile")

from embody.gesture import dataset  # noqa: E402
from embody.gesture.errors import FeatureError, ModelNotAvailable  # noqa: E402
from embody.gesture.features import (  # noqa: E402
    AudioFeatures,
    TextFeatures,
    Word,
    load_audio,
    n_frames_for,
    read_word_timings,
    silence_features,
    speech_features,
)


def _wav(path, seconds=1.0, rate=44100, channels=1, fmt=None):
    t = np.arange(int(seconds * rate)) / rate
    x = 0.3 * np.sin(2 * np.pi * 220 * t)
    data = np.stack([x] * channels, axis=1) if channels > 1 else x
    sf.write(str(path), data.astype(np.float32), rate, format=fmt)
    return path


# ------------------------------------------------------------------------------------------ audio io
def test_load_audio_resamples_and_downmixes(tmp_path):
    x, rate = load_audio(_wav(tmp_path / "s.wav", seconds=1.5, rate=44100, channels=2))
    assert rate == 16000 and x.dtype == np.float32 and x.ndim == 1
    assert abs(len(x) - 24000) <= 1
    y, _ = load_audio(_wav(tmp_path / "m.wav", seconds=1.0, rate=16000))
    assert len(y) == 16000


def test_mp3_behind_wav_name_is_decoded_not_misread(tmp_path):
    if "MP3" not in sf.available_formats():
        pytest.skip("libsndfile without MP3")
    path = _wav(tmp_path / "fake.wav", seconds=1.0, rate=44100, fmt="MP3")
    assert path.read_bytes()[:4] != b"RIFF"
    x, _ = load_audio(path)
    # decoded as MP3: about a second of a 0.3-amplitude sine, not PCM noise from misread bytes
    assert abs(len(x) - 16000) < 1600 and 0.2 < np.abs(x).max() < 0.4


@pytest.mark.parametrize("content", [b"", b"this is not audio at all\n" * 10])
def test_bad_audio_is_a_clear_error(tmp_path, content):
    path = tmp_path / "bad.wav"
    path.write_bytes(content)
    with pytest.raises(FeatureError, match="bad.wav"):
        load_audio(path)


def test_missing_audio(tmp_path):
    with pytest.raises(FeatureError, match="not found"):
        load_audio(tmp_path / "nope.wav")


# ---------------------------------------------------------------------------------------- transcripts
def test_read_tsv_space_and_multiword(tmp_path):
    p = tmp_path / "a.tsv"
    p.write_text("0.10\t0.50\thello there\n0.6 1.0 robots move\n\n1.2\t2.0\tok\n")
    words = read_word_timings(p)
    assert words == [Word(0.1, 0.5, "hello there"), Word(0.6, 1.0, "robots move"), Word(1.2, 2.0, "ok")]


def test_read_gentle_json_skips_unaligned(tmp_path):
    p = tmp_path / "g.json"
    p.write_text(
        json.dumps(
            {
                "transcript": "hi you",
                "words": [
                    {"word": "hi", "start": 0.2, "end": 0.4, "case": "success"},
                    {"word": "um", "case": "not-found-in-audio"},
                    {"word": "you", "start": 0.5, "end": 0.9, "case": "success"},
                ],
            }
        )
    )
    assert read_word_timings(p) == [Word(0.2, 0.4, "hi"), Word(0.5, 0.9, "you")]


def test_empty_transcript_is_silence(tmp_path):
    p = tmp_path / "e.tsv"
    p.write_text("")
    assert read_word_timings(p) == []


@pytest.mark.parametrize(
    "text, match",
    [
        ("0.1\tabc\thello\n", r"bad.tsv:1: expected 'start<TAB>end<TAB>text'"),
        ("0.1\t0.5\thi\n0.9\t0.3\tyou\n", r"line 2: end time 0.3 s is before start time 0.9"),
        ("-1\t0.5\thi\n", "negative"),
        ('{"words": 3}', "'words' list"),
        ('[{"no": 1}]', "Google ASR"),
        ("{not json", "invalid JSON"),
    ],
)
def test_bad_transcripts(tmp_path, text, match):
    p = tmp_path / "bad.tsv"
    p.write_text(text)
    with pytest.raises(FeatureError, match=match):
        read_word_timings(p)


def test_binary_transcript(tmp_path):
    p = _wav(tmp_path / "bad.tsv", fmt="WAV")
    with pytest.raises(FeatureError, match="bad.tsv"):
        read_word_timings(p)


# -------------------------------------------------------------------------------------- data2vec
def test_audio_features_shape_and_rate(tiny_models):
    fx = AudioFeatures(str(tiny_models[0]))
    x = np.random.default_rng(0).standard_normal(16000 * 2).astype(np.float32)
    f = fx(x)
    assert f.shape == (60, 32) and f.dtype == np.float32 and np.isfinite(f).all()
    assert fx(x, 75).shape == (75, 32)  # edge-padded to the requested grid


def test_text_features_placed_on_word_frames(tiny_models):
    fx = TextFeatures(str(tiny_models[1]))
    words = [Word(0.1, 0.5, "hello there"), Word(0.6, 1.0, "robots"), Word(1.2, 2.0, "gesturesnice")]
    f = fx(words, 90)
    speaking = np.abs(f).sum(axis=1) > 0
    expected = np.zeros(90, bool)
    expected[3:15] = expected[18:30] = expected[36:60] = True
    np.testing.assert_array_equal(speaking, expected)
    vecs, owner = fx.token_vectors(words)
    # sub-word tokens map back to their word: the unknown compound splits into several tokens of word 3
    assert owner[0] == 0 and owner.count(3) >= 2 and sorted(owner) == owner
    # frames of one single-token word share one vector
    np.testing.assert_array_equal(f[18], f[29])


def test_text_features_long_transcript_windows(tiny_models):
    fx = TextFeatures(str(tiny_models[1]))  # 36-token windows: 300 tokens need several
    words = [Word(i * 0.1, i * 0.1 + 0.1, "hello robots") for i in range(150)]
    f = fx(words, 480)
    assert f.shape == (480, 32) and np.abs(f[:450]).sum(axis=1).min() > 0 and np.abs(f[451:]).sum() == 0


def test_speech_features_align_streams(tmp_path, tiny_models):
    audio_fx, text_fx = AudioFeatures(str(tiny_models[0])), TextFeatures(str(tiny_models[1]))
    wav = _wav(tmp_path / "s.wav", seconds=1.3, rate=22050)
    tsv = tmp_path / "s.tsv"
    tsv.write_text("0.1\t0.6\thello there\n")
    sp = speech_features(wav, tsv, audio_fx, text_fx)
    assert sp.audio.shape == sp.text.shape == (n_frames_for(int(1.3 * 22050), 22050), 32) == (39, 32)
    silent = silence_features(audio_fx, text_fx, sp.n_frames)
    assert silent.audio.shape == (39, 32) and not silent.text.any()


def test_missing_model_names_id_and_fetch_command():
    with pytest.raises(
        ModelNotAvailable, match=r"facebook/data2vec-audio-base-960h.*huggingface-cli download"
    ):
        AudioFeatures("facebook/data2vec-audio-base-960h")
    with pytest.raises(ModelNotAvailable, match="not found"):
        TextFeatures("./no/such/folder")


# ---------------------------------------------------------------------------------------- data cache
def test_cache_round_trip_and_checks(tmp_path):
    r = np.random.default_rng(0)
    dataset.write_meta(tmp_path, motion_dim=5, feature_dim=4, skeleton_bvh_text="HIERARCHY\n")
    s = {k: r.standard_normal((20, 4)) for k in dataset.STREAMS}
    dataset.write_take(tmp_path, "take1", motion=r.standard_normal((20, 5)), **s)
    meta, takes = dataset.load_cache(tmp_path)
    assert meta.motion_dim == 5 and meta.skeleton_bvh == "HIERARCHY\n"
    assert takes[0].name == "take1" and takes[0].motion.shape == (20, 5)
    with pytest.raises(dataset.DataCacheError, match="different frame counts"):
        dataset.write_take(tmp_path, "bad", motion=r.standard_normal((19, 5)), **s)
    with pytest.raises(dataset.DataCacheError, match="no takes"):
        dataset.load_cache(tmp_path, split="val")
    with pytest.raises(dataset.DataCacheError, match="meta.json"):
        dataset.read_meta(tmp_path / "trn")


def test_sliding_windows_cover_take():
    assert dataset.sliding_windows(100, 500, 250) == [0]
    assert dataset.sliding_windows(1000, 500, 250) == [0, 250, 500]
    assert dataset.sliding_windows(1100, 500, 250) == [0, 250, 500, 600]  # the last one ends at T
    assert dataset.sliding_windows(501, 500, 250) == [0, 1]
    assert dataset.crop(np.ones((10, 2)), 8, 5).tolist() == [[1, 1], [1, 1], [0, 0], [0, 0], [0, 0]]


# ------------------------------------------------------------------------------ third-party samples
@pytest.mark.parametrize(
    "name, n_words, first",
    [
        ("genea2023/trn_2023_v0_000_main-agent.tsv", 164, Word(0.0, 0.2, "Yeah")),
        ("genea2023/trn_2023_v0_057_main-agent.tsv", 544, Word(1.24, 2.05, "um.")),
        ("speech/tts_24k_words_space_separated.tsv", 21, Word(0.13, 0.43, "Nice")),
        ("speech/tts_24k_gentle_alignment.json", 21, Word(0.13, 0.43, "Nice")),
        ("speech/google_asr_words.json", None, Word(0.4, 0.8, "deep")),
    ],
)
def test_real_transcripts(shared_file, name, n_words, first):
    words = read_word_timings(shared_file(*name.split("/")))
    assert words[0] == first and all(w.end >= w.start for w in words)
    if n_words is not None:
        assert len(words) == n_words


def test_real_genea_multiword_entries(shared_file):
    words = read_word_timings(shared_file("genea2023", "trn_2023_v0_057_main-agent.tsv"))
    assert any(len(w.text.split()) > 1 for w in words)


@pytest.mark.parametrize(
    "name, seconds",
    [
        ("speech/tts_24k.wav", 9.264),
        ("speech/beat_16k_62s.wav", 62.0),
        ("speech/trinity_stereo_44k.wav", 20.0),
        ("speech/beat_mp3_named_as.wav", 28.68),  # MP3 behind a .wav name: decoded by content
    ],
)
def test_real_audio(shared_file, name, seconds):
    x, rate = load_audio(shared_file(*name.split("/")))
    assert rate == 16000 and abs(len(x) / rate - seconds) < 0.05
    assert 0.05 < np.abs(x).max() < 2.0 and np.isfinite(x).all()


def test_real_speech_features_on_tiny_models(shared_file, tiny_models):
    audio_fx, text_fx = AudioFeatures(str(tiny_models[0])), TextFeatures(str(tiny_models[1]))
    sp = speech_features(
        shared_file("speech", "tts_24k.wav"),
        shared_file("speech", "tts_24k_gentle_alignment.json"),
        audio_fx,
        text_fx,
    )
    assert sp.audio.shape == sp.text.shape == (278, 32)  # 9.264 s at 30 fps
    speaking = np.abs(sp.text).sum(axis=1) > 0
    assert not speaking[:3].any() and speaking[5:12].all()  # first word "Nice" at 0.13-0.43 s


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 3000), st.integers(1, 600), st.data())
def test_windows_cover_the_take_and_never_run_past_it(n, window, data):
    hop = data.draw(st.integers(1, window))
    starts = dataset.sliding_windows(n, window, hop)
    assert starts[0] == 0 and starts == sorted(set(starts))
    covered = np.zeros(n, bool)
    for s in starts:
        assert s + window <= max(n, window)  # only a take shorter than a window is padded
        covered[s : s + window] = True
    assert covered.all()
    if n > window:
        assert starts[-1] == n - window and (np.diff(starts) <= hop).all()
