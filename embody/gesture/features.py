"""Speech features on the 30 fps motion grid: data2vec audio and data2vec text (GENEA 2023, team SG).

Why this module exists: the gesture model is conditioned on per-frame speech features of the main
agent and of the interlocutor, and ``embody prepare`` (training cache) and ``embody generate`` must
compute them identically. Everything is on the 30 fps grid that the motion uses.

Public API (stable; ``embody.data`` relies on it):

- ``FPS = 30.0``, ``SAMPLE_RATE = 16000``, ``FEATURE_DIM = 768``.
- ``load_audio(path, rate=16000) -> (samples float32 (N,), rate)``: any WAV/FLAC/OGG/MP3 that libsndfile
  reads, any sample rate, mono or multi-channel (channels averaged). The container is detected from
  the file's content, not its name, so MP3 data behind a ``.wav`` name is decoded as MP3 and never
  misread as PCM. Not audio, empty, or all-NaN -> ``FeatureError``.
- ``n_frames_for(n_samples, rate, fps=30) -> int``: the frame count of a clip, ``round(duration * fps)``.
- ``Word(start, end, text)`` and ``read_word_timings(path) -> list[Word]``: GENEA TSV
  (``start<TAB>end<TAB>text``, no header), the same with spaces, multi-word entries (kept as one
  entry; split evenly in time when aligned), and Gentle JSON (``{"words": [{"start", "end", "word",
  "case"}]}``; words Gentle could not align are skipped), and Google Speech-to-Text JSON (a list of
  results whose first alternative has ``words`` with ``start_time``/``end_time`` like "1.300s").
  An empty file is an empty transcript.
  Malformed lines -> ``FeatureError`` naming file and line.
- ``AudioFeatures(model="facebook/data2vec-audio-base-960h", device="cpu")``: callable
  ``(samples16k, n_frames) -> (n_frames, 768) float32``: last hidden layer at 50 Hz (long clips run in
  overlapping chunks), ``scipy.signal.resample_poly(up=3, down=5)`` to 30 Hz, then cropped or
  edge-padded to ``n_frames``.
- ``TextFeatures(model="facebook/data2vec-text-base", device="cpu")``: callable
  ``(words, n_frames) -> (n_frames, 768) float32``: one data2vec vector per BPE token of the
  transcript (words joined by spaces, long transcripts in overlapping token windows), each token's
  vector repeated over its share of its word's ``[start, end)`` (a word of k tokens is split into k
  equal parts; a multi-word entry first into equal parts per word); frames without a word are zero.
- ``model`` may be a Hugging Face id (looked up in the local HF cache only, never downloaded), a
  local folder written by ``save_pretrained``, or a ready ``(model, processor)`` object for tests.
  When the weights are not on this machine: ``ModelNotAvailable`` naming the id and how to fetch it.
- ``SpeechFeatures(audio, text)`` and ``speech_features(audio_path, transcript_path, audio_fx,
  text_fx, n_frames=None)``: both streams of one speaker, aligned to the same frame count (from the
  audio's duration unless given; shorter audio is padded with silence before extraction).
  ``silence_features(audio_fx, text_fx, n_frames)`` is an absent interlocutor: data2vec audio of a
  silent waveform and zero text.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from embody.gesture.config import DEFAULT_AUDIO_MODEL, DEFAULT_TEXT_MODEL
from embody.gesture.errors import FeatureError, ModelNotAvailable

FPS = 30.0
SAMPLE_RATE = 16000
FEATURE_DIM = 768

# data2vec audio: 20 ms hop (50 Hz). Chunking keeps attention memory bounded on long clips; the
# margin gives each kept frame some context on both sides, so chunk edges do not show.
_AUDIO_CHUNK_S = 30.0
_AUDIO_MARGIN_S = 2.0


# --------------------------------------------------------------------------------------------- audio
def load_audio(path: str | os.PathLike, rate: int = SAMPLE_RATE) -> tuple[np.ndarray, int]:
    """Read any audio file libsndfile understands, downmix to mono and resample to ``rate``."""
    import soundfile as sf
    from scipy.signal import resample_poly

    path = Path(path)
    if not path.is_file():
        raise FeatureError(f"{path}: audio file not found")
    if path.stat().st_size == 0:
        raise FeatureError(f"{path}: audio file is empty (0 bytes), expected WAV audio")
    try:
        # libsndfile recognises the container from the content (RIFF/WAVE, FLAC, OGG, MPEG frames ...)
        data, file_rate = sf.read(str(path), dtype="float32", always_2d=True)
    except (RuntimeError, sf.LibsndfileError, TypeError) as exc:
        head = path.read_bytes()[:12]
        hint = ""
        if head[:3] == b"ID3" or (len(head) > 1 and head[0] == 0xFF and (head[1] & 0xE0) == 0xE0):
            hint = " (content looks like MP3, which this libsndfile cannot decode; convert it to WAV)"
        raise FeatureError(f"{path}: not readable as audio{hint}: {exc}") from None
    if data.shape[0] == 0:
        raise FeatureError(f"{path}: audio has no samples")
    mono = data.mean(axis=1)
    if not np.isfinite(mono).all():
        raise FeatureError(f"{path}: audio contains NaN or infinite samples")
    if int(file_rate) != rate:
        g = math.gcd(int(file_rate), rate)
        mono = resample_poly(mono, rate // g, int(file_rate) // g).astype(np.float32)
    return np.ascontiguousarray(mono, dtype=np.float32), rate


def n_frames_for(n_samples: int, rate: int, fps: float = FPS) -> int:
    """Frames of a clip on the motion grid: the duration times fps, rounded (65.0 s -> 1950)."""
    return int(round(n_samples / rate * fps))


def _fit_length(x: np.ndarray, n_frames: int) -> np.ndarray:
    """Crop, or pad by repeating the last frame, to exactly ``n_frames`` rows."""
    if x.shape[0] >= n_frames:
        return x[:n_frames]
    if x.shape[0] == 0:
        return np.zeros((n_frames, x.shape[1]), dtype=x.dtype)
    pad = np.repeat(x[-1:], n_frames - x.shape[0], axis=0)
    return np.concatenate([x, pad], axis=0)


# ---------------------------------------------------------------------------------------- transcripts
@dataclass(frozen=True)
class Word:
    """One timed transcript entry; ``text`` may hold several words (GENEA multi-word entries)."""

    start: float
    end: float
    text: str


_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def read_word_timings(path: str | os.PathLike) -> list[Word]:
    """Read a GENEA TSV / space-separated / Gentle JSON transcript into timed entries, sorted by start."""
    path = Path(path)
    if not path.is_file():
        raise FeatureError(f"{path}: transcript file not found")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise FeatureError(f"{path}: transcript is not UTF-8 text (is it an audio file?)") from None
    if "\x00" in text:
        raise FeatureError(f"{path}: transcript is binary, expected TSV lines 'start<TAB>end<TAB>text'")
    if text.lstrip().startswith(("{", "[")):
        words = _read_json(path, text)
    else:
        words = _read_tsv(path, text)
    return sorted(words, key=lambda w: (w.start, w.end))


def _read_tsv(path: Path, text: str) -> list[Word]:
    words = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split("\t") if "\t" in line else line.split(None, 2)
        fields = [f.strip() for f in fields]
        if len(fields) < 2 or not _NUMBER.match(fields[0]) or not _NUMBER.match(fields[1]):
            if lineno == 1 and len(fields) >= 2 and not _NUMBER.match(fields[0]):
                # tolerate one header line such as "start\tend\tword"
                if fields[0].lower() in {"start", "start_time", "starttime", "begin", "onset"}:
                    continue
            raise FeatureError(
                f"{path}:{lineno}: expected 'start<TAB>end<TAB>text' with times in seconds, got {line!r}"
            )
        start, end = float(fields[0]), float(fields[1])
        body = " ".join(fields[2:]).strip() if len(fields) > 2 else ""
        words.append(_checked(path, f"line {lineno}", start, end, body))
    return [w for w in words if w.text]


def _seconds(value: Any) -> float:
    """A time in seconds: a number, or a string such as Google ASR's "1.300s"."""
    if isinstance(value, str):
        value = value.strip().removesuffix("s")
    return float(value)


def _read_json(path: Path, text: str) -> list[Word]:
    """Gentle (``{"words": [...]}``) or Google Speech-to-Text (``[{"alternatives": [{"words": ...}]}]``)."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FeatureError(f"{path}:{exc.lineno}: invalid JSON transcript: {exc.msg}") from None
    if isinstance(doc, list):  # Google ASR: the first alternative of every result
        entries = []
        for r in doc:
            alts = r.get("alternatives") if isinstance(r, dict) else None
            if not alts or not isinstance(alts[0], dict) or not isinstance(alts[0].get("words", []), list):
                raise FeatureError(
                    f"{path}: JSON list transcript needs results with 'alternatives' (Google ASR)"
                )
            entries += alts[0].get("words", [])
        start_key, end_key = "start_time", "end_time"
    elif isinstance(doc, dict) and isinstance(doc.get("words"), list):
        entries, start_key, end_key = doc["words"], "start", "end"
    else:
        raise FeatureError(
            f"{path}: JSON transcript needs a 'words' list (Gentle) or a list of results (Google ASR)"
        )
    words = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise FeatureError(f"{path}: words[{i}] is not an object")
        if entry.get("case", "success") != "success" or start_key not in entry or end_key not in entry:
            continue  # Gentle could not align this word: it has no time, so it cannot be placed
        body = str(entry.get("word", entry.get("alignedWord", ""))).strip()
        try:
            start, end = _seconds(entry[start_key]), _seconds(entry[end_key])
        except (TypeError, ValueError):
            raise FeatureError(f"{path}: words[{i}] has non-numeric start/end") from None
        words.append(_checked(path, f"words[{i}]", start, end, body))
    return [w for w in words if w.text]


def _checked(path: Path, where: str, start: float, end: float, body: str) -> Word:
    if not (math.isfinite(start) and math.isfinite(end)):
        raise FeatureError(f"{path}: {where}: times must be finite, got {start}, {end}")
    if start < 0:
        raise FeatureError(f"{path}: {where}: start time {start} s is negative")
    if end < start:
        raise FeatureError(f"{path}: {where}: end time {end} s is before start time {start} s")
    return Word(start, end, body)


AUDIO_SLACK_S = 1.0  # a transcript may run this far past its audio (aligners round; trailing silence cut)
OVERLAP_TOLERANCE_S = 1e-3  # float artefacts such as 1.9000000000000001 are not an overlap


def check_word_timings(words: list[Word], audio_seconds: float | None, source: str) -> list[Word]:
    """Refuse timings that cannot belong to this speech: a word that ends more than ``AUDIO_SLACK_S``
    after the audio (timings of another clip?) or that starts before the previous word ends (the
    entries overlap). One check, used by ``embody generate``, ``embody perform`` and ``embody serve``."""
    if words and audio_seconds is not None and words[-1].end > audio_seconds + AUDIO_SLACK_S:
        w = words[-1]
        raise FeatureError(
            f"{source}: word {w.text!r} ends at {w.end:g} s, after the {audio_seconds:.2f} s of audio "
            "(timings of another clip?)"
        )
    for a, b in zip(words, words[1:], strict=False):
        if b.start < a.end - OVERLAP_TOLERANCE_S:
            raise FeatureError(
                f"{source}: word {b.text!r} starts at {b.start:g} s, before {a.text!r} ends at {a.end:g} s "
                "(overlapping word times)"
            )
    return words


def check_transcript_file(transcript: str | os.PathLike, audio: str | os.PathLike, label: str) -> list[Word]:
    """Read ``transcript`` and check it against the duration of ``audio`` (when libsndfile reads its
    header; otherwise only the overlap is checked and the audio reader reports the file later)."""
    import soundfile as sf

    words = read_word_timings(transcript)
    try:
        info = sf.info(str(audio))
        seconds = float(info.frames) / float(info.samplerate) if info.samplerate else None
    except Exception:  # noqa: BLE001 - libsndfile raises several types; load_audio names the problem
        seconds = None
    return check_word_timings(words, seconds, f"{transcript} ({label})")


def word_frame_spans(words: list[Word], n_frames: int, fps: float = FPS) -> list[tuple[int, int]]:
    """Frame range [a, b) of each entry: frames i with start <= i/fps < end, at least one frame."""
    spans = []
    for w in words:
        a = int(math.ceil(w.start * fps - 1e-9))
        b = int(math.ceil(w.end * fps - 1e-9))
        if b <= a:
            b = a + 1
        spans.append((min(a, n_frames), min(b, n_frames)))
    return spans


# ------------------------------------------------------------------------------------------- models
def _hub_hint(model_id: str) -> str:
    return (
        f"pretrained model '{model_id}' is not on this machine (not a local folder and not in the "
        f"Hugging Face cache; downloads are off). On a connected machine run "
        f'`huggingface-cli download {model_id}` (or `python -c "from transformers import AutoModel; '
        f"AutoModel.from_pretrained('{model_id}')\"`), then copy ~/.cache/huggingface/hub here or pass "
        f"the downloaded folder instead of the id"
    )


def _load_pretrained(model: Any, kind: str) -> tuple[Any, Any]:
    """(model, processor) from an id/folder, offline only; a ready (model, processor) passes through."""
    if isinstance(model, tuple):
        return model
    import transformers

    transformers.utils.logging.disable_progress_bar()
    name = str(model)
    local = Path(name).expanduser()
    if not local.is_absolute() and not local.is_dir():
        # a path relative to the folder holding the package (e.g. embody/assets/demo_model/...): what a
        # bundled checkpoint stores, so it is found from any working directory
        bundled = Path(__file__).resolve().parents[2] / local
        if bundled.is_dir():
            local = bundled
    source = str(local) if local.is_dir() else name
    if not local.is_dir() and name.startswith((".", "/", "~")):
        raise ModelNotAvailable(f"{name}: model folder not found")
    try:
        if kind == "audio":
            net = transformers.Data2VecAudioModel.from_pretrained(source, local_files_only=True)
            proc = None
            try:
                proc = transformers.AutoFeatureExtractor.from_pretrained(source, local_files_only=True)
            except (OSError, ValueError):
                proc = None  # plain zero-mean/unit-variance normalisation below, as the extractor does
        else:
            net = transformers.Data2VecTextModel.from_pretrained(source, local_files_only=True)
            proc = transformers.AutoTokenizer.from_pretrained(source, local_files_only=True)
    except (OSError, ValueError) as exc:
        if local.is_dir():
            raise ModelNotAvailable(f"{local}: not a data2vec {kind} model folder: {exc}") from None
        raise ModelNotAvailable(_hub_hint(name)) from None
    net.eval()
    return net, proc


class AudioFeatures:
    """data2vec audio, last hidden layer, resampled from 50 Hz to the 30 fps motion grid."""

    def __init__(self, model: Any = DEFAULT_AUDIO_MODEL, device: str = "cpu"):
        import torch

        self.model_id = model if isinstance(model, str) else getattr(model[0], "name_or_path", "custom")
        self.net, self.processor = _load_pretrained(model, "audio")
        self.device = torch.device(device)
        self.net.to(self.device)

    @property
    def dim(self) -> int:
        return int(self.net.config.hidden_size)

    def _normalise(self, x: np.ndarray) -> np.ndarray:
        if self.processor is not None and not getattr(self.processor, "do_normalize", True):
            return x
        return (x - x.mean()) / np.sqrt(x.var() + 1e-7)

    def hidden_50hz(self, samples: np.ndarray) -> np.ndarray:
        """(N,) 16 kHz samples -> (~N/320, dim) last hidden states, in overlapping 30 s chunks."""
        import torch

        x = self._normalise(np.asarray(samples, dtype=np.float32))
        hop = 320  # samples per output frame (conv strides 5 * 2**6)
        chunk = int(_AUDIO_CHUNK_S * SAMPLE_RATE)
        margin = int(_AUDIO_MARGIN_S * SAMPLE_RATE)
        n_out = max(1, len(x) // hop)
        out = np.zeros((n_out, self.dim), dtype=np.float32)
        start = 0
        with torch.no_grad():
            while start < len(x):
                a, b = max(0, start - margin), min(len(x), start + chunk + margin)
                seg = x[a:b]
                if len(seg) < 400:  # shorter than the conv front end's receptive field
                    seg = np.pad(seg, (0, 400 - len(seg)))
                h = self.net(torch.from_numpy(seg)[None].to(self.device)).last_hidden_state[0]
                h = h.float().cpu().numpy()
                first = (start - a) // hop
                count = min(chunk // hop, n_out - start // hop)
                piece = h[first : first + count]
                out[start // hop : start // hop + len(piece)] = piece
                if len(piece) < count and len(piece) > 0:  # conv edge frames: repeat the last one
                    out[start // hop + len(piece) : start // hop + count] = piece[-1]
                start += chunk
        return out

    def __call__(self, samples: np.ndarray, n_frames: int | None = None) -> np.ndarray:
        """(N,) mono 16 kHz -> (n_frames, dim) float32 on the 30 fps grid."""
        from scipy.signal import resample_poly

        samples = np.asarray(samples, dtype=np.float32)
        if samples.ndim != 1 or len(samples) == 0:
            raise FeatureError(f"audio must be a non-empty mono 1-D array, got shape {samples.shape}")
        if n_frames is None:
            n_frames = n_frames_for(len(samples), SAMPLE_RATE)
        h50 = self.hidden_50hz(samples)
        h30 = resample_poly(h50, up=3, down=5, axis=0).astype(np.float32)
        return _fit_length(h30, n_frames)


class TextFeatures:
    """data2vec text per BPE token, placed on the 30 fps grid over each token's word interval."""

    def __init__(self, model: Any = DEFAULT_TEXT_MODEL, device: str = "cpu"):
        import torch

        self.model_id = model if isinstance(model, str) else getattr(model[0], "name_or_path", "custom")
        self.net, self.tokenizer = _load_pretrained(model, "text")
        if not getattr(self.tokenizer, "is_fast", False):
            raise ModelNotAvailable(f"{self.model_id}: a fast tokenizer (tokenizer.json) is needed")
        self.device = torch.device(device)
        self.net.to(self.device)

    @property
    def dim(self) -> int:
        return int(self.net.config.hidden_size)

    def _token_window(self) -> int:
        limit = int(getattr(self.net.config, "max_position_embeddings", 514))
        # RoBERTa-style models offset positions by padding_idx + 1
        limit -= int(getattr(self.net.config, "pad_token_id", 1) or 0) + 1
        return max(8, min(510, limit - 2))

    def token_vectors(self, words: list[Word]) -> tuple[np.ndarray, list[int]]:
        """(n_tokens, dim) vectors of the joined transcript and the index of the unit each belongs to.

        Units are the whitespace-separated words of the entries, in order.
        """
        units = [u for w in words for u in w.text.split()]
        if not units:
            return np.zeros((0, self.dim), dtype=np.float32), []
        text, spans, pos = "", [], 0
        for u in units:
            if text:
                text += " "
                pos += 1
            spans.append((pos, pos + len(u)))
            text += u
            pos += len(u)
        enc = self.tokenizer(text, add_special_tokens=False, return_offsets_mapping=True)
        ids, offsets = enc["input_ids"], enc["offset_mapping"]
        owner, keep = [], []
        j = 0
        for t, (s, e) in enumerate(offsets):
            if e <= s:
                continue
            while j < len(spans) - 1 and spans[j][1] <= s:
                j += 1
            # a token that is only the separating space belongs to no word
            if text[s:e].strip() == "":
                continue
            owner.append(j)
            keep.append(t)
        vecs = self._encode(ids)
        return vecs[keep], owner

    def _encode(self, ids: list[int]) -> np.ndarray:
        """Hidden states of a token sequence of any length: half-overlapping windows, each token taken
        from the window where it is most central (so every token has context on both sides)."""
        import torch

        win, n = self._token_window(), len(ids)
        step = max(1, win // 2)
        if n <= win:
            starts = [0]
        else:
            starts = list(range(0, n - win + 1, step))
            if starts[-1] != n - win:
                starts.append(n - win)
        bos, eos = self.tokenizer.cls_token_id, self.tokenizer.sep_token_id
        out = np.zeros((n, self.dim), dtype=np.float32)
        best = np.full(n, np.inf)
        with torch.no_grad():
            for a in starts:
                b = min(n, a + win)
                seq = ([bos] if bos is not None else []) + ids[a:b] + ([eos] if eos is not None else [])
                h = self.net(torch.tensor([seq], device=self.device)).last_hidden_state[0].float().cpu()
                h = h.numpy()[(1 if bos is not None else 0) :][: b - a]
                dist = np.abs(np.arange(a, b) - (a + b - 1) / 2)
                better = dist < best[a:b]
                out[a:b][better] = h[better]
                best[a:b][better] = dist[better]
        return out

    def __call__(self, words: list[Word], n_frames: int) -> np.ndarray:
        """Timed entries -> (n_frames, dim) float32; zero where nobody speaks."""
        feats = np.zeros((n_frames, self.dim), dtype=np.float32)
        vecs, owner = self.token_vectors(words)
        if len(owner) == 0:
            return feats
        # unit (whitespace word) time spans: each entry's interval split evenly over its words
        unit_times = []
        for w in words:
            parts = w.text.split()
            for k in range(len(parts)):
                d = (w.end - w.start) / len(parts)
                unit_times.append((w.start + k * d, w.start + (k + 1) * d))
        tokens_of: dict[int, list[int]] = {}
        for t, u in enumerate(owner):
            tokens_of.setdefault(u, []).append(t)
        for u, toks in tokens_of.items():
            s, e = unit_times[u]
            d = (e - s) / len(toks)
            pieces = [Word(s + k * d, s + (k + 1) * d, "x") for k in range(len(toks))]
            for t, (a, b) in zip(toks, word_frame_spans(pieces, n_frames), strict=True):
                if a < b:
                    feats[a:b] = vecs[t]
        return feats


# ----------------------------------------------------------------------------------------- speakers
@dataclass
class SpeechFeatures:
    """One speaker's streams on the same 30 fps grid: audio (T, 768) and text (T, 768)."""

    audio: np.ndarray
    text: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.audio.shape[0])


def speech_features(
    audio_path: str | os.PathLike | tuple[np.ndarray, int],
    transcript_path: str | os.PathLike | list[Word] | None,
    audio_fx: AudioFeatures,
    text_fx: TextFeatures,
    n_frames: int | None = None,
) -> SpeechFeatures:
    """Features of one speaker; ``n_frames`` defaults to the audio's duration at 30 fps.

    Audio is a file or ``(samples, rate)``; the transcript a file, a list of ``Word`` or None (silence).
    """
    if isinstance(audio_path, tuple):
        samples, rate = _in_memory_audio(*audio_path)
        audio_path = "audio"
    else:
        samples, rate = load_audio(audio_path)
    if n_frames is None:
        n_frames = n_frames_for(len(samples), rate)
    if n_frames <= 0:
        raise FeatureError(f"{audio_path}: audio is shorter than one frame at {FPS:g} fps")
    if isinstance(transcript_path, list):
        words = transcript_path
    else:
        words = read_word_timings(transcript_path) if transcript_path is not None else []
    needed = int(math.ceil(n_frames / FPS * rate))
    if len(samples) < needed:  # a shorter stream (an interlocutor) is silent after its end
        samples = np.concatenate([samples, np.zeros(needed - len(samples), dtype=np.float32)])
    return SpeechFeatures(audio=audio_fx(samples, n_frames), text=text_fx(words, n_frames))


def _in_memory_audio(samples: np.ndarray, rate: int) -> tuple[np.ndarray, int]:
    from scipy.signal import resample_poly

    x = np.asarray(samples, dtype=np.float32)
    if x.ndim == 2:
        x = x.mean(axis=1)
    if x.ndim != 1 or len(x) == 0 or not np.isfinite(x).all() or int(rate) <= 0:
        raise FeatureError(
            f"audio: expected finite (samples,) or (samples, channels) at a positive rate, got {x.shape}"
        )
    if int(rate) != SAMPLE_RATE:
        g = math.gcd(int(rate), SAMPLE_RATE)
        x = resample_poly(x, SAMPLE_RATE // g, int(rate) // g).astype(np.float32)
    return x, SAMPLE_RATE


def silence_features(audio_fx: AudioFeatures, text_fx: TextFeatures, n_frames: int) -> SpeechFeatures:
    """An absent interlocutor: data2vec of a silent waveform of the same length, zero text."""
    n = max(400, int(round(n_frames / FPS * SAMPLE_RATE)))
    # a tiny noise floor, like a muted close-talk mic; all-zero input is degenerate after normalising
    rng = np.random.default_rng(0)
    samples = (rng.standard_normal(n) * 1e-4).astype(np.float32)
    return SpeechFeatures(audio=audio_fx(samples, n_frames), text=text_fx([], n_frames))
