"""Word-by-word espeak-ng synthesis: timings must match the audio that was written."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import soundfile as sf

from embody.data.tts import SpeechSynthesisError, split_words, synthesize, write_word_timings

needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng not installed")


def test_split_words_keeps_following_punctuation():
    expected = [("Hello", ","), ("world", "."), ("It's", ""), ("big", "!")]
    assert split_words("Hello, world. It's big!") == expected


@needs_espeak
def test_timings_mark_the_voiced_audio(tmp_path):
    words = synthesize("Look over there, it is huge.", tmp_path / "s.wav")
    audio, sr = sf.read(tmp_path / "s.wav")
    assert [w.text for w in words] == ["Look", "over", "there", "it", "is", "huge"]
    env = np.abs(audio)
    for w in words:
        inside = env[int(w.start * sr) : int(w.end * sr)]
        assert inside.max() > 0.05  # speech inside every word
    for a, b in zip(words, words[1:], strict=False):
        gap = env[int(a.end * sr) + 2 : int(b.start * sr) - 2]
        assert gap.size == 0 or gap.max() == 0.0  # exact silence between words
    # the comma pause is longer than a plain word gap
    assert words[3].start - words[2].end > words[1].start - words[0].end
    tsv = write_word_timings(words, tmp_path / "s.tsv").read_text().splitlines()
    assert tsv[0].split("\t") == [f"{words[0].start:.4f}", f"{words[0].end:.4f}", "Look"]


@needs_espeak
def test_nothing_to_say_is_an_error(tmp_path):
    with pytest.raises(SpeechSynthesisError, match="no words"):
        synthesize("...", tmp_path / "s.wav")
