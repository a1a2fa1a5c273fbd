"""Speech in, motion out: features -> CSMP conditioning -> guided diffusion sampling -> BVH.

Why a class: ``embody serve`` keeps one ``GestureGenerator`` (model and data2vec weights loaded once)
and calls it per request; ``embody generate`` is one call of it.

Any length of speech: the output has exactly the speech's frame count at 30 fps. Long inputs are
denoised in overlapping chunks (``generate.chunk_frames``), so memory does not grow with T^2. With
no interlocutor, the interlocutor stream is silence (data2vec of a silent waveform, zero text).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from embody.gesture.checkpoint import Normaliser, checkpoint_config, load_checkpoint
from embody.gesture.conditioning import load_csmp, speech_conditioning
from embody.gesture.csmp import combine_speech
from embody.gesture.denoiser import Denoiser
from embody.gesture.diffusion import GaussianDiffusion, chunked, clip_denoised, guided, mix_experts
from embody.gesture.errors import CheckpointError, GestureError
from embody.gesture.features import (
    AudioFeatures,
    SpeechFeatures,
    TextFeatures,
    silence_features,
    speech_features,
)


@dataclass
class Sample:
    features: np.ndarray  # (T, motion_dim) de-standardised motion feature vectors
    fps: float


class GestureGenerator:
    """A loaded gesture checkpoint. ``audio_model``/``text_model`` override the data2vec sources."""

    def __init__(
        self,
        checkpoint: str | os.PathLike | dict[str, Any],
        device: str | None = None,
        audio_model: Any = None,
        text_model: Any = None,
    ):
        ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint, "gesture")
        self.source = "checkpoint" if isinstance(checkpoint, dict) else str(checkpoint)
        self.ckpt = ckpt
        self.cfg = checkpoint_config(ckpt, self.source)
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        cfg = self.cfg
        self.model = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.denoiser_cond_dim, cfg.diffusion.steps)
        try:
            self.model.load_state_dict(ckpt["model"])
        except RuntimeError as exc:
            raise CheckpointError(f"{self.source}: weights do not fit its config: {str(exc)[:200]}") from None
        self.model.to(self.device).eval()
        if not ckpt.get("csmp"):
            raise CheckpointError(f"{self.source}: gesture checkpoint lacks its CSMP encoder")
        self.csmp, self.csmp_norms = load_csmp(ckpt["csmp"], self.device)
        self.combine = ckpt["csmp"]["config"]["csmp"]["combine"]
        self.norms = {k: Normaliser.from_dict(v) for k, v in ckpt["normalisers"].items()}
        self.diffusion = GaussianDiffusion(
            cfg.diffusion.steps, cfg.diffusion.beta_start, cfg.diffusion.beta_end
        )
        feats = ckpt.get("features") or {}
        self._audio_src = audio_model or feats.get("audio_model") or cfg.features.audio_model
        self._text_src = text_model or feats.get("text_model") or cfg.features.text_model
        self._audio_fx: AudioFeatures | None = None
        self._text_fx: TextFeatures | None = None
        self.fps = float(feats.get("fps", cfg.features.fps))
        self.partner: GestureGenerator | None = None
        self.clip_x0 = float(cfg.diffusion.clip_x0)  # 0 = the paper's unclipped sampler

    def set_unconditional(self, other: GestureGenerator) -> None:
        """The unconditional model that "separate" guidance mixes with this one (public LDA form)."""
        if other.cfg.denoiser.conditional:
            raise CheckpointError(
                f"{other.source}: not an unconditional model (denoiser.conditional is true)"
            )
        if not self.cfg.denoiser.conditional:
            raise CheckpointError(f"{self.source}: the main checkpoint must be the conditional model")
        if other.cfg.motion_dim != self.cfg.motion_dim or not np.allclose(
            other.norms["motion"].mean, self.norms["motion"].mean, atol=1e-5
        ):
            raise CheckpointError(f"{other.source}: trained on other motion data than {self.source}")
        self.partner = other

    # ------------------------------------------------------------------------------------ features
    @property
    def audio_fx(self) -> AudioFeatures:
        if self._audio_fx is None:
            self._audio_fx = AudioFeatures(self._audio_src, device=str(self.device))
        return self._audio_fx

    @property
    def text_fx(self) -> TextFeatures:
        if self._text_fx is None:
            self._text_fx = TextFeatures(self._text_src, device=str(self.device))
        return self._text_fx

    def speech(
        self,
        audio: str | os.PathLike | tuple[np.ndarray, int],
        transcript: str | os.PathLike | list | None,
        interlocutor_audio: str | os.PathLike | tuple[np.ndarray, int] | None = None,
        interlocutor_transcript: str | os.PathLike | list | None = None,
    ) -> tuple[SpeechFeatures, SpeechFeatures]:
        main = speech_features(audio, transcript, self.audio_fx, self.text_fx)
        if interlocutor_audio is None:
            if interlocutor_transcript is not None:
                raise GestureError("--interlocutor-transcript needs --interlocutor-audio")
            other = silence_features(self.audio_fx, self.text_fx, main.n_frames)
        else:
            other = speech_features(
                interlocutor_audio, interlocutor_transcript, self.audio_fx, self.text_fx, main.n_frames
            )
        dim = self.cfg.features.dim
        if main.audio.shape[1] != dim:
            raise GestureError(
                f"feature models give {main.audio.shape[1]}-d vectors, the checkpoint expects {dim}"
            )
        return main, other

    # -------------------------------------------------------------------------------------- sample
    def conditioning(self, main: SpeechFeatures, other: SpeechFeatures) -> torch.Tensor:
        c = speech_conditioning(
            self.csmp,
            self.csmp_norms,
            combine_speech(main.audio, main.text, self.combine),
            combine_speech(other.audio, other.text, self.combine),
            self.device,
        )
        return torch.from_numpy(self.norms["cond"].encode(c))[None].to(self.device)

    def _sampling(self, guidance_scale: float | None, sampler: str | None, steps: int | None):
        """Checked (scale, sampler, k) for this model."""
        cfg = self.cfg.diffusion
        scale = cfg.guidance_scale if guidance_scale is None else guidance_scale
        if not self.cfg.denoiser.conditional:
            raise GestureError(f"{self.source}: an unconditional model; use it as --unconditional-checkpoint")
        if cfg.guidance == "none":
            scale = 0.0  # a purely conditional model has no trained null conditioning
        if cfg.guidance == "separate" and self.partner is None and scale != 0:
            raise GestureError(
                f"{self.source}: 'separate' guidance needs the unconditional model "
                "(--unconditional-checkpoint) or guidance scale 0"
            )
        sampler = sampler or cfg.sampler
        if sampler not in ("ddpm", "ddim"):
            raise GestureError(f"sampler must be 'ddpm' or 'ddim', got {sampler!r}")
        k = steps or cfg.ddim_steps
        if sampler == "ddim" and not 1 <= k <= self.diffusion.steps:
            raise GestureError(f"--steps must be in 1..{self.diffusion.steps}, got {k}")
        return scale, sampler, k

    def _eps_fn(self, cond: torch.Tensor, scale: float):
        g = self.cfg.generate
        as_eps = self.diffusion.as_eps_model
        net = as_eps(chunked(self.model, g.chunk_frames, g.chunk_overlap), self.cfg.diffusion.prediction)
        if self.cfg.diffusion.guidance == "separate" and scale != 0:
            assert self.partner is not None
            partner = self.partner
            base = as_eps(
                chunked(partner.model, g.chunk_frames, g.chunk_overlap), partner.cfg.diffusion.prediction
            )
            # eps_u + (1 + s)(eps_c - eps_u) = eps_c + s (eps_c - eps_u): the same scale convention
            fn = mix_experts(
                lambda x, t: base(x, t, None, None), [lambda x, t: net(x, t, cond, None)], [1 + scale]
            )
        else:
            fn = guided(net, cond, scale)
        return clip_denoised(self.diffusion, fn, self.clip_x0)

    def _autocast(self):
        if self.device.type == "cuda":
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return _nullcontext()

    @torch.no_grad()
    def sample(
        self,
        main: SpeechFeatures,
        other: SpeechFeatures,
        seed: int = 0,
        guidance_scale: float | None = None,
        sampler: str | None = None,
        steps: int | None = None,
        progress: bool = False,
    ) -> Sample:
        """Sample motion for the speech; ``progress`` shows a bar of the denoising steps on stderr."""
        from tqdm import tqdm

        scale, sampler, k = self._sampling(guidance_scale, sampler, steps)
        cond = self.conditioning(main, other)
        eps_fn = self._eps_fn(cond, scale)
        gen = torch.Generator().manual_seed(int(seed))
        n = main.n_frames
        total = len(self.diffusion.ddim_timesteps(k)) if sampler == "ddim" else self.diffusion.steps
        desc = f"generate {n} frames ({n / self.fps:.1f} s of speech)"
        with self._autocast(), tqdm(total=total, desc=desc, unit="step", disable=not progress) as bar:

            def advance(done: int, _total: int) -> None:
                bar.update(done - bar.n)

            x = self.diffusion.sample(
                eps_fn, (1, n, self.cfg.motion_dim), gen, self.device, sampler, k, progress=advance
            )
        feats = self.norms["motion"].decode(x[0].float().cpu().numpy())
        return Sample(features=feats, fps=self.fps)

    @torch.no_grad()
    def sample_chunks(
        self,
        main: SpeechFeatures,
        other: SpeechFeatures,
        chunk_frames: int = 90,
        overlap: int = 20,
        seed: int = 0,
        guidance_scale: float | None = None,
        sampler: str | None = None,
        steps: int | None = None,
    ):
        """Like ``sample``, but each ``chunk_frames`` window is denoised to the end before the next one
        starts, and its motion features (de-standardised, (k, motion_dim)) are yielded at once, so a
        stream can start after the first window instead of the whole utterance (``embody serve``).

        Seamless joins: window i+1 begins ``overlap`` frames before window i ends, with those frames
        pinned to window i's result while denoising (``GaussianDiffusion.sample(known=...)``), and
        the overlap is cross-faded from window i's frames to window i+1's. The last ``overlap``
        frames of a window are held back until the next one exists; the chunks concatenate to
        exactly ``main.n_frames`` frames.
        """
        if overlap < 0 or chunk_frames <= 2 * overlap:
            raise GestureError(
                f"stream chunks: need 0 <= overlap < chunk frames / 2, got {chunk_frames}, {overlap}"
            )
        scale, sampler, k = self._sampling(guidance_scale, sampler, steps)
        cond = self.conditioning(main, other)
        gen = torch.Generator().manual_seed(int(seed))
        total, dim = main.n_frames, self.cfg.motion_dim
        decode = self.norms["motion"].decode
        tail: torch.Tensor | None = None  # (1, overlap, dim) held back, in the model's space
        start = 0
        while True:
            s = 0 if tail is None else start - tail.shape[1]
            end = min(total, s + chunk_frames)
            n = end - s
            known = None
            if tail is not None:
                x0 = torch.zeros((1, n, dim), device=self.device)
                x0[:, : tail.shape[1]] = tail
                mask = torch.zeros(n, dtype=torch.bool, device=self.device)
                mask[: tail.shape[1]] = True
                known = (x0, mask)
            eps_fn = self._eps_fn(cond[:, s:end], scale)
            with self._autocast():
                x = self.diffusion.sample(eps_fn, (1, n, dim), gen, self.device, sampler, k, known=known)
            x = x.float()
            if tail is not None:
                m = tail.shape[1]
                w = torch.linspace(0.0, 1.0, m + 2, device=x.device)[1:-1].view(1, m, 1)
                w = torch.sin(w * torch.pi / 2) ** 2  # 0 -> 1: from the held frames to the new window
                x[:, :m] = (1 - w) * tail + w * x[:, :m]
            last = end >= total
            keep = n if last else n - overlap
            yield decode(x[0, :keep].cpu().numpy())
            if last:
                return
            tail = x[:, keep:]
            start = end

    # ---------------------------------------------------------------------------------------- BVH
    def to_motion(self, sample: Sample):
        """Motion feature vectors -> ``embody.motion.Motion`` on the training skeleton."""
        from embody.motion import read_bvh
        from embody.motion.features import FeatureSpec, features_to_motion

        text = self.ckpt.get("skeleton_bvh")
        spec_d = self.ckpt.get("motion_features") or {}
        if not text or not spec_d.get("joints"):
            raise CheckpointError(
                f"{self.source}: checkpoint has no training skeleton / motion feature settings, so its "
                "output cannot be written as BVH (train on a cache made by `embody prepare`)"
            )
        with tempfile.TemporaryDirectory() as tmp:
            ref_path = Path(tmp) / "skeleton.bvh"
            ref_path.write_text(text)
            reference = read_bvh(ref_path)
        spec = FeatureSpec(tuple(spec_d["joints"]), tuple(spec_d.get("translation_joints", ())))
        return features_to_motion(sample.features, spec, reference.skeleton, sample.fps, reference=reference)

    def generate_motion(
        self,
        audio: str | os.PathLike | tuple[np.ndarray, int],
        transcript: str | os.PathLike | list | None,
        interlocutor_audio: str | os.PathLike | tuple[np.ndarray, int] | None = None,
        interlocutor_transcript: str | os.PathLike | list | None = None,
        **sample_kwargs,
    ):
        """Speech (files, or ``(samples, rate)`` and lists of ``Word``) -> ``embody.motion.Motion``."""
        main, other = self.speech(audio, transcript, interlocutor_audio, interlocutor_transcript)
        return self.to_motion(self.sample(main, other, **sample_kwargs))

    def generate_bvh(
        self,
        audio: str | os.PathLike,
        transcript: str | os.PathLike | None,
        out: str | os.PathLike,
        interlocutor_audio: str | os.PathLike | None = None,
        interlocutor_transcript: str | os.PathLike | None = None,
        **sample_kwargs,
    ) -> Path:
        from embody.motion import write_bvh

        motion = self.generate_motion(
            audio, transcript, interlocutor_audio, interlocutor_transcript, **sample_kwargs
        )
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_bvh(motion, out)
        return out


class _nullcontext:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False
