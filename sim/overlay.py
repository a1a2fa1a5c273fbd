"""The video's bottom strip: the speech waveform with a moving playhead, the word being spoken under it,
and a caption (validation verdict, the stream's telemetry) below.

Drawn with Pillow on a static background made once (the waveform's per-column envelope and the caption),
so a frame costs a copy, one line and one word of text.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BACKGROUND = (32, 36, 42)
WAVE_PLAYED, WAVE_AHEAD = (110, 190, 255), (85, 100, 120)
PLAYHEAD, WORD, CAPTION = (255, 255, 255), (255, 214, 120), (210, 214, 220)


@dataclass
class Word:
    start: float
    end: float
    text: str


@dataclass
class Speech:
    """Mono samples, their rate, and the words with their times (seconds)."""

    samples: np.ndarray
    rate: int
    words: list[Word] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return len(self.samples) / float(self.rate)


def load_speech(audio: str | Path, words: list[tuple[float, float, str]] | None = None) -> Speech:
    """The audio file (any libsndfile format; channels averaged) and optional (start, end, text) words."""
    import soundfile as sf

    data, rate = sf.read(str(audio), dtype="float32", always_2d=True)
    return Speech(data.mean(axis=1), int(rate), [Word(float(a), float(b), str(t)) for a, b, t in words or []])


def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


class Strip:
    """``frame(t)`` -> (height, width, 3) uint8 strip at ``t`` seconds of a ``duration``-second video."""

    def __init__(self, width: int, height: int, duration: float, speech: Speech | None = None,
                 caption: list[str] | None = None):
        from PIL import Image, ImageDraw

        self.width, self.height, self.duration = width, height, max(duration, 1e-6)
        self.speech = speech
        scale = height / 144.0
        self.margin = int(round(16 * scale))
        self.wave_top, self.wave_h = int(round(8 * scale)), int(round(56 * scale))
        self.word_y = self.wave_top + self.wave_h + int(round(4 * scale))
        self.word_font = _font(max(int(round(24 * scale)), 8))
        self.caption_font = _font(max(int(round(15 * scale)), 7))
        base = Image.new("RGB", (width, height), BACKGROUND)
        draw = ImageDraw.Draw(base)
        lines = [ln for ln in (caption or []) if ln][:2]
        line_h = int(round(19 * scale))
        for i, line in enumerate(lines):
            y = height - self.margin // 2 - line_h * (len(lines) - i)
            draw.text((self.margin, y), line, fill=CAPTION, font=self.caption_font)
        self._ahead = np.asarray(base).copy()
        self._played = self._ahead.copy()
        if speech is not None and len(speech.samples):
            self._draw_wave(self._ahead, WAVE_AHEAD)
            self._draw_wave(self._played, WAVE_PLAYED)

    def x_of(self, t: float) -> int:
        span = self.width - 2 * self.margin
        return self.margin + int(round(np.clip(t / self.duration, 0.0, 1.0) * (span - 1)))

    def _draw_wave(self, img: np.ndarray, color: tuple[int, int, int]) -> None:
        """Per pixel column: the peak |sample| over its slice of the speech (the video's time axis)."""
        s = self.speech
        span = self.width - 2 * self.margin
        edges = np.round(np.linspace(0, self.duration, span + 1) * s.rate).astype(int)
        peak = np.abs(s.samples).max() or 1.0
        mid = self.wave_top + self.wave_h // 2
        for c in range(span):
            a, b = min(edges[c], len(s.samples)), min(max(edges[c + 1], edges[c] + 1), len(s.samples))
            if a >= b:
                continue
            h = int(np.abs(s.samples[a:b]).max() / peak * (self.wave_h // 2))
            img[mid - h : mid + h + 1, self.margin + c] = color

    def word_at(self, t: float) -> Word | None:
        if self.speech is None:
            return None
        for w in self.speech.words:
            if w.start <= t < w.end:
                return w
        return None

    def frame(self, t: float) -> np.ndarray:
        from PIL import Image, ImageDraw

        x = self.x_of(t)
        img = self._ahead.copy()
        img[:, : x + 1] = self._played[:, : x + 1]
        if self.speech is not None:
            img[self.wave_top : self.wave_top + self.wave_h, max(x - 1, 0) : x + 1] = PLAYHEAD
        word = self.word_at(t)
        if word is None:
            return img
        pil = Image.fromarray(img)
        draw = ImageDraw.Draw(pil)
        w = draw.textlength(word.text, font=self.word_font)
        left = int(np.clip(x - w / 2, self.margin, self.width - self.margin - w))
        draw.text((left, self.word_y), word.text, fill=WORD, font=self.word_font)
        return np.asarray(pil)
