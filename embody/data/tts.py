"""Speech synthesised word by word with espeak-ng, so every word's timing is known exactly.

The demo and the synthetic co-speech corpus need speech with word timings and no licence strings
attached. espeak-ng cannot report word times for a whole sentence, so each word is synthesised on its
own, trimmed of espeak's padding, and joined with pauses that follow the punctuation (short between
words, longer at commas, longest at sentence ends). The timings written are therefore exact, in the
GENEA TSV layout (``start<TAB>end<TAB>word``, seconds).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

from embody.errors import EmbodyError

ESPEAK_RATE = 22050
_PAUSES = {"": 0.07, ",": 0.22, ";": 0.25, ":": 0.25, ".": 0.45, "?": 0.45, "!": 0.45}


class SpeechSynthesisError(EmbodyError):
    """espeak-ng is missing or failed."""


@dataclass(frozen=True)
class TimedWord:
    start: float
    end: float
    text: str


def _espeak() -> str:
    exe = shutil.which("espeak-ng") or shutil.which("espeak")
    if exe is None:
        raise SpeechSynthesisError(
            "espeak-ng not found: install it (Debian/Ubuntu: apt-get install espeak-ng) to synthesise speech"
        )
    return exe


def _synth_word(exe: str, word: str, voice: str, rate_wpm: int, pitch: int, workdir: Path) -> np.ndarray:
    out = workdir / "w.wav"
    proc = subprocess.run(
        [exe, "-v", voice, "-s", str(rate_wpm), "-p", str(pitch), "-w", str(out), word],
        capture_output=True,
        text=True,
        timeout=30,
    )
    if proc.returncode != 0 or not out.exists():
        raise SpeechSynthesisError(f"espeak-ng failed on {word!r}: {proc.stderr.strip() or proc.returncode}")
    audio, sr = sf.read(out, dtype="float32")
    if sr != ESPEAK_RATE:
        raise SpeechSynthesisError(f"espeak-ng wrote {sr} Hz, expected {ESPEAK_RATE}")
    loud = np.flatnonzero(np.abs(audio) > 0.01)
    if loud.size == 0:
        return np.zeros(0, dtype=np.float32)
    return audio[loud[0] : loud[-1] + 1]


def split_words(text: str) -> list[tuple[str, str]]:
    """Words with the punctuation that follows each (``[("Hello", ","), ("world", ".")]``)."""
    return [(m.group(1), m.group(2)[:1]) for m in re.finditer(r"([\w'-]+)([,.;:?!]*)", text)]


def synthesize(
    text: str,
    wav_path: str | Path,
    *,
    voice: str = "en-us",
    rate_wpm: int = 160,
    pitch: int = 50,
    lead_in_s: float = 0.3,
    tail_s: float = 0.4,
) -> list[TimedWord]:
    """Speak ``text`` into ``wav_path`` (mono 16-bit, 22.05 kHz) and return each word's exact timing."""
    exe = _espeak()
    pieces: list[np.ndarray] = [np.zeros(int(lead_in_s * ESPEAK_RATE), dtype=np.float32)]
    words: list[TimedWord] = []
    t = lead_in_s
    with tempfile.TemporaryDirectory() as tmp:
        for word, punct in split_words(text):
            audio = _synth_word(exe, word, voice, rate_wpm, pitch, Path(tmp))
            dur = audio.size / ESPEAK_RATE
            words.append(TimedWord(round(t, 4), round(t + dur, 4), word))
            pause = np.zeros(int(_PAUSES.get(punct, 0.07) * ESPEAK_RATE), dtype=np.float32)
            pieces += [audio, pause]
            t += dur + pause.size / ESPEAK_RATE
    if not words:
        raise SpeechSynthesisError(f"no words to speak in {text!r}")
    pieces.append(np.zeros(int(tail_s * ESPEAK_RATE), dtype=np.float32))
    wav_path = Path(wav_path)
    wav_path.parent.mkdir(parents=True, exist_ok=True)
    sf.write(wav_path, np.concatenate(pieces), ESPEAK_RATE, subtype="PCM_16")
    return words


def write_word_timings(words: list[TimedWord], tsv_path: str | Path) -> Path:
    """GENEA 2023 transcript layout: ``start<TAB>end<TAB>text`` in seconds, no header."""
    tsv_path = Path(tsv_path)
    tsv_path.write_text("".join(f"{w.start:.4f}\t{w.end:.4f}\t{w.text}\n" for w in words))
    return tsv_path
