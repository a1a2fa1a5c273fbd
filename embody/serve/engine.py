"""Uploaded speech -> motion with one loaded ``GestureGenerator`` (the only torch importer of serve).

An ``Upload`` is the request's files written to a private temporary folder (the feature code reads
files, which also lets libsndfile detect the container from the content). ``Engine.check`` refuses
bad audio, timings and over-long speech *before* the job takes the GPU; ``Engine.generate`` and
``Engine.stream`` run inside the GPU worker.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from embody.serve.limits import Limits, RequestError, TooLarge

FILE_FIELDS = ("audio", "transcript", "interlocutor_audio", "interlocutor_transcript")


@dataclass
class Upload:
    folder: Path
    files: dict[str, Path] = field(default_factory=dict)
    duration_s: float = 0.0

    def path(self, name: str) -> Path | None:
        return self.files.get(name)

    def close(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self) -> Upload:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def new_upload() -> Upload:
    return Upload(Path(tempfile.mkdtemp(prefix="embody-serve-")))


@dataclass(frozen=True)
class SampleOptions:
    seed: int = 0
    guidance_scale: float | None = None
    sampler: str | None = None
    steps: int | None = None

    @classmethod
    def parse(cls, query: dict[str, Any]) -> SampleOptions:
        def get(key: str, kind):
            value = query.get(key)
            if value is None or value == "":
                return None
            try:
                return kind(value)
            except (TypeError, ValueError):
                raise RequestError(f"option {key}={value!r}: expected {kind.__name__}") from None

        sampler = get("sampler", str)
        if sampler is not None and sampler not in ("ddpm", "ddim"):
            raise RequestError(f"option sampler={sampler!r}: expected ddpm or ddim")
        steps = get("steps", int)
        if steps is not None and steps < 1:
            raise RequestError(f"option steps={steps}: expected >= 1")
        scale = get("guidance_scale", float)
        if scale is not None and not np.isfinite(scale):
            raise RequestError("option guidance_scale: expected a finite number")
        return cls(seed=get("seed", int) or 0, guidance_scale=scale, sampler=sampler, steps=steps)

    def kwargs(self) -> dict[str, Any]:
        return {"seed": self.seed, "guidance_scale": self.guidance_scale, "sampler": self.sampler,
                "steps": self.steps}  # fmt: skip


class JobCancelled(Exception):
    """A job stopped because nobody waits for its result any more."""


class Engine:
    def __init__(self, checkpoint: str | Path, device: str | None = None, audio_model: Any = None,
                 text_model: Any = None, limits: Limits | None = None, stream_chunk_frames: int = 90,
                 stream_overlap: int = 20):  # fmt: skip
        from embody.gesture.generate import GestureGenerator

        self.gen = GestureGenerator(checkpoint, device, audio_model, text_model)
        self.limits = limits or Limits()
        self.checkpoint = Path(checkpoint)
        self.chunk_frames = int(stream_chunk_frames)
        self.overlap = int(stream_overlap)
        if self.overlap < 0 or self.chunk_frames <= 2 * self.overlap:
            from embody.serve.limits import ServeError

            raise ServeError(
                f"--stream-chunk {self.chunk_frames} must exceed twice --stream-overlap {self.overlap}"
            )
        self._reference = None

    def warm(self) -> None:
        """Load the feature models and skeleton now: a missing model fails at start, not per request."""
        _ = self.gen.audio_fx, self.gen.text_fx
        self.reference()

    def reference(self):
        if self._reference is None:
            from embody.motion import read_bvh

            text = self.gen.ckpt.get("skeleton_bvh")
            if not text:
                from embody.serve.limits import ServeError

                raise ServeError(f"{self.checkpoint}: the checkpoint has no training skeleton; it cannot "
                                 "produce motion (train on a cache made by `embody prepare`)")
            with tempfile.TemporaryDirectory() as tmp:
                p = Path(tmp) / "skeleton.bvh"
                p.write_text(text)
                self._reference = read_bvh(p)
        return self._reference

    def info(self) -> dict[str, Any]:
        g = self.gen
        sk = self.reference().skeleton
        return {
            "model": g.cfg.name,
            "checkpoint": self.checkpoint.name,
            "step": g.ckpt.get("step"),
            "fps": g.fps,
            "device": str(g.device),
            "motion_dim": g.cfg.motion_dim,
            "skeleton": {"joints": list(sk.names), "n_joints": sk.n_joints},
            "sampler": g.cfg.diffusion.sampler,
            "diffusion_steps": g.cfg.diffusion.steps,
            "stream": {"chunk_frames": self.chunk_frames, "overlap": self.overlap},
            "limits": {"max_upload_bytes": self.limits.max_upload_bytes,
                       "max_speech_s": self.limits.max_speech_s, "queue_size": self.limits.queue_size},
        }  # fmt: skip

    # ------------------------------------------------------------------------------------ checks
    def check(self, up: Upload) -> None:
        """Cheap checks before the GPU: files present, audio readable and within the duration limit,
        timings parseable. Raises ``RequestError`` (400) / ``TooLarge`` (413)."""
        import soundfile as sf

        from embody.gesture.errors import FeatureError
        from embody.gesture.features import check_word_timings, read_word_timings

        for name in ("audio", "transcript"):
            if up.path(name) is None:
                raise RequestError(f"missing multipart file field {name!r} (fields: audio, transcript, "
                                   "optional interlocutor_audio, interlocutor_transcript)")
        if up.path("interlocutor_transcript") is not None and up.path("interlocutor_audio") is None:
            raise RequestError("interlocutor_transcript needs interlocutor_audio")
        for name in ("audio", "interlocutor_audio"):
            p = up.path(name)
            if p is None:
                continue
            if p.stat().st_size == 0:
                raise RequestError(f"{name}: empty file, expected audio (WAV, FLAC, OGG)")
            try:
                info = sf.info(str(p))
            except Exception as exc:  # noqa: BLE001 - libsndfile raises several types
                raise RequestError(f"{name}: not readable as audio ({_clean(str(exc), up)})") from None
            duration = float(info.frames) / float(info.samplerate or 1)
            if name == "audio":
                up.duration_s = duration
                if duration > self.limits.max_speech_s:
                    raise TooLarge(f"audio: {duration:.1f} s of speech; this server takes at most "
                                   f"{self.limits.max_speech_s:g} s per request (split the utterance)")
                if duration < self.limits.min_speech_s:
                    raise RequestError(f"audio: {duration * 1000:.1f} ms of speech is shorter than one frame")
        for name in ("transcript", "interlocutor_transcript"):
            p = up.path(name)
            if p is None:
                continue
            try:
                words = read_word_timings(p)
            except FeatureError as exc:
                msg = _clean(str(exc), up)
                raise RequestError(msg if msg.startswith(name) else f"{name}: {msg}") from None
            try:  # the one transcript check (embody.gesture.features), as generate and perform
                check_word_timings(words, up.duration_s if name == "transcript" else None, name)
            except FeatureError as exc:
                raise RequestError(str(exc)) from None

    # ------------------------------------------------------------------------------- generation
    def _speech(self, up: Upload):
        from embody.gesture.errors import FeatureError

        try:
            return self.gen.speech(up.path("audio"), up.path("transcript"), up.path("interlocutor_audio"),
                                   up.path("interlocutor_transcript"))  # fmt: skip
        except FeatureError as exc:
            raise RequestError(_clean(str(exc), up)) from None

    def _checked_options(self, opts: SampleOptions) -> None:
        from embody.gesture.errors import GestureError

        try:
            self.gen._sampling(opts.guidance_scale, opts.sampler, opts.steps)  # noqa: SLF001
        except GestureError as exc:
            raise RequestError(str(exc)) from None

    def generate(self, up: Upload, opts: SampleOptions, cancel: threading.Event | None = None):
        """The whole motion (``embody.motion.Motion``), as ``embody generate`` makes it. Setting
        ``cancel`` (its client went away) stops the sampling at the next denoiser call (JobCancelled)."""
        self._checked_options(opts)
        main, other = self._speech(up)
        with self._cancellable(cancel):
            return self.gen.to_motion(self.gen.sample(main, other, **opts.kwargs()))

    @contextlib.contextmanager
    def _cancellable(self, cancel: threading.Event | None):
        """While inside, every forward call of the denoiser first checks ``cancel`` (a torch forward
        pre-hook: the sampler itself has no cancellation point). One job runs at a time (GpuWorker)."""
        if cancel is None:
            yield
            return

        def check(_module, _inputs):
            if cancel.is_set():
                raise JobCancelled("the client went away; generation stopped")

        partner = getattr(self.gen, "partner", None)  # "separate" guidance: a second generator's denoiser
        models = [self.gen.model] + ([partner.model] if partner is not None else [])
        handles = [m.register_forward_pre_hook(check) for m in models]
        try:
            yield
        finally:
            for h in handles:
                h.remove()

    def stream(self, up: Upload, opts: SampleOptions) -> Iterator[tuple[int, Any]]:
        """``(start_frame, Motion chunk)`` as each window is denoised; the chunks join into one motion.

        Each chunk is cut from the motion of all features so far (the root's position and heading
        integrate over the whole prefix), so the chunks equal one conversion of the whole.
        """
        from embody.motion import FeatureSpec, features_to_motion

        self._checked_options(opts)
        main, other = self._speech(up)
        ref = self.reference()
        spec_d = self.gen.ckpt.get("motion_features") or {}
        spec = FeatureSpec(tuple(spec_d["joints"]), tuple(spec_d.get("translation_joints", ())))
        done: list[np.ndarray] = []
        start = 0
        for feats in self.gen.sample_chunks(main, other, self.chunk_frames, self.overlap, **opts.kwargs()):
            done.append(feats)
            whole = features_to_motion(np.concatenate(done), spec, ref.skeleton, self.gen.fps, reference=ref)
            chunk = whole.slice(start, whole.n_frames)
            yield start, chunk
            start = whole.n_frames

    def n_frames(self, up: Upload) -> int:
        from embody.gesture.features import FPS

        return int(round(up.duration_s * FPS))


def _clean(message: str, up: Upload) -> str:
    """Messages name the request's field, not the server's temporary path."""
    return message.replace(str(up.folder) + "/", "")


# -------------------------------------------------------------------------------- wire formats
def motion_bytes(motion, fmt: str) -> bytes:
    """``bvh`` text or the motion ``.npz`` (embody.motion/1)."""
    from embody.motion import save_motion

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"motion.{fmt}"
        save_motion(motion, p)
        return p.read_bytes()


def chunk_bytes(start: int, chunk) -> bytes:
    """One streamed chunk: an ``.npz`` of ``start`` and the chunk's per-frame arrays."""
    arrays = {"start": np.int64(start), "root_translation": chunk.root_translation,
              "rotations": chunk.rotations}  # fmt: skip
    if chunk.translations is not None:
        arrays["translations"] = chunk.translations
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()
