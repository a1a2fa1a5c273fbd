"""Model configuration: plain dataclasses read from ``configs/model/*.yaml`` and saved in checkpoints.

Why plain data: a checkpoint stores ``to_dict()`` of its config, so a checkpoint alone rebuilds the
exact network; unknown keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from embody.gesture.errors import ConfigError
from embody.yamlconf import Problems, Section, read_yaml_mapping

# The speech feature models, named once: the feature extractors, the model config, the training cache
# and `embody prepare` all default to these (the 768-d data2vec base models; docs/model.md)
DEFAULT_AUDIO_MODEL = "facebook/data2vec-audio-base-960h"
DEFAULT_TEXT_MODEL = "facebook/data2vec-text-base"


@dataclass
class FeatureConfig:
    audio_model: str = DEFAULT_AUDIO_MODEL
    text_model: str = DEFAULT_TEXT_MODEL
    dim: int = 768  # data2vec hidden size
    fps: float = 30.0


@dataclass
class CSMPConfig:
    width: int = 768
    layers: int = 6
    heads: int = 8
    context: int = 500  # frames (16.7 s at 30 fps)
    embed_dim: int = 512  # per-frame output
    mlp_ratio: int = 4
    # "concat": [text, audio] -> 1536-d input (the paper's wording, default); "sum": text + audio ->
    # 768-d (the public GestCLIP code)
    combine: str = "concat"
    temperature_init: float = 0.07
    # windows: training uses hop ``train_hop`` (paper 250; the public code effectively 500); inference
    # blends windows every ``infer_hop`` frames with a raised-cosine cross-fade (no seams)
    train_hop: int = 250
    infer_hop: int = 250
    agents: list[str] = field(default_factory=lambda: ["main", "interlocutor"])
    batch_size: int = 64
    lr: float = 5e-6
    weight_decay: float = 1e-6
    warmup_steps: int = 0
    max_steps: int = 20000
    grad_clip: float = 1.0


@dataclass
class DenoiserConfig:
    residual_channels: int = 256
    embedding_dim: int = 512  # diffusion-step embedding
    residual_blocks: int = 15
    tisa_layers_per_block: int = 3
    heads: int = 8
    ff_dim: int = 1024
    dropout: float = 0.1
    dilation_cycle: list[int] = field(default_factory=lambda: [0, 1, 2])
    norm: str = "t5"  # "t5" (RMS, weight only; LDA gesture configs) or "ln" (LayerNorm; dance)
    pre_ln: bool = False  # LDA uses post-LN
    # false = the unconditional model (LDA-U) that "separate" guidance mixes with a conditional one
    conditional: bool = True
    tisa_kernels: int = 21
    seq_len: int = 150  # sets the fixed per-head decay: max field of view = seq_len // 2
    min_fov: int = 5


@dataclass
class DiffusionConfig:
    steps: int = 100
    beta_start: float = 0.0074
    beta_end: float = 0.78
    # classifier-free guidance. "dropout": one model, conditioning replaced by a learned null vector
    # with probability ``p_uncond`` while training (the paper); "separate": the public LDA code's
    # form, a conditional model mixed at sampling with a separately trained unconditional one
    # (denoiser.conditional: false); "none": the conditional model alone.
    guidance: str = "dropout"
    p_uncond: float = 0.1
    # eps = eps_c + scale * (eps_c - eps_u): scale 0 is the conditional model, 1 doubles the push
    guidance_scale: float = 1.0
    sampler: str = "ddpm"  # "ddpm" (all steps, the paper) or "ddim" (k steps, faster)
    # clip each step's predicted clean sample to +-clip_x0 (standardised units); 0 = off (LDA/paper).
    # A guard for briefly trained models, whose samples otherwise blow up under large betas.
    clip_x0: float = 0.0
    ddim_steps: int = 20
    # what the denoiser's output is: "eps", the noise (LDA/the paper, DiffWave's L_simple), or "x0",
    # the clean motion itself (MDM, Tevet et al. 2023). Samplers and guidance always see eps; an x0
    # model's output is converted, eps = (x_t - sqrt(abar) x0_hat) / sqrt(1 - abar). Why offer x0: a
    # briefly trained eps model leaves per-frame residual noise in its samples (jitter), an x0 model
    # regresses the smooth conditional mean directly.
    prediction: str = "eps"


@dataclass
class TrainConfig:
    window: int = 150
    batch_size: int = 80
    lr: float = 6e-4
    warmup_steps: int = 3000
    decay_gamma: float = 0.99995  # StepLR factor ...
    decay_every: int = 10  # ... every this many steps (x0.61 per 100 k steps)
    grad_clip: float = 25.0
    max_steps: int = 387400  # the paper (387.4k steps)
    save_every: int = 2000
    log_every: int = 50
    seed: int = 553335
    # LDA's time-stretch augmentation: with this probability a window is cut from 1 +- range times its
    # length and linearly resampled (speech and motion alike); root-delta channels scale with it
    time_stretch_p: float = 0.1
    time_stretch_range: float = 0.1
    # x0 models only: + weight * MSE of the frame-to-frame differences of the predicted clean motion
    # (MDM's velocity loss). Per-frame jitter is doubled in the differences while smooth error is not,
    # so this trains the denoiser to remove high-frequency noise first; 0 = off (the paper)
    velocity_loss_weight: float = 0.0
    # the validation batch (when the cache has a val split): at most this many windows, with noise
    # drawn from this seed, fixed across saves so val_loss is comparable (the project's choice)
    val_windows: int = 256
    val_seed: int = 12345


@dataclass
class GenerateConfig:
    # long inputs are denoised in overlapping chunks of this many frames (each step's noise
    # prediction cross-faded over ``chunk_overlap`` frames) so memory stays bounded; 0 = one pass
    chunk_frames: int = 1800
    chunk_overlap: int = 150


@dataclass
class ModelConfig:
    name: str = "model"
    motion_dim: int = 74  # the motion feature vector's size; replaced by the data's at training time
    features: FeatureConfig = field(default_factory=FeatureConfig)
    csmp: CSMPConfig = field(default_factory=CSMPConfig)
    denoiser: DenoiserConfig = field(default_factory=DenoiserConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    generate: GenerateConfig = field(default_factory=GenerateConfig)

    @property
    def conditioning_dim(self) -> int:
        """CSMP(main agent) + CSMP(interlocutor), per frame."""
        return 2 * self.csmp.embed_dim

    @property
    def denoiser_cond_dim(self) -> int:
        """What the denoiser is built with: 0 for an unconditional model."""
        return self.conditioning_dim if self.denoiser.conditional else 0

    @property
    def csmp_input_dim(self) -> int:
        return 2 * self.features.dim if self.csmp.combine == "concat" else self.features.dim

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def validate(self, source: str = "config") -> ModelConfig:
        c = self
        checks = [
            (c.csmp.combine in ("concat", "sum"), "csmp.combine must be 'concat' or 'sum'"),
            (c.csmp.width % c.csmp.heads == 0, "csmp.width must be a multiple of csmp.heads"),
            (c.denoiser.residual_channels % c.denoiser.heads == 0, "denoiser.residual_channels % heads != 0"),
            (c.denoiser.norm in ("t5", "ln"), "denoiser.norm must be 't5' or 'ln'"),
            (
                c.diffusion.guidance in ("dropout", "separate", "none"),
                "diffusion.guidance must be 'dropout', 'separate' or 'none'",
            ),
            (c.diffusion.sampler in ("ddpm", "ddim"), "diffusion.sampler must be 'ddpm' or 'ddim'"),
            (c.diffusion.prediction in ("eps", "x0"), "diffusion.prediction must be 'eps' or 'x0'"),
            (0 <= c.diffusion.p_uncond < 1, "diffusion.p_uncond must be in [0, 1)"),
            (0 < c.diffusion.beta_start <= c.diffusion.beta_end < 1, "need 0 < beta_start <= beta_end < 1"),
            (c.diffusion.steps >= 1, "diffusion.steps must be >= 1"),
            (c.diffusion.clip_x0 >= 0, "diffusion.clip_x0 must be >= 0 (0 = off)"),
            (1 <= c.diffusion.ddim_steps <= c.diffusion.steps, "need 1 <= diffusion.ddim_steps <= steps"),
            (c.motion_dim >= 1, "motion_dim must be >= 1"),
            (0 < c.csmp.train_hop <= c.csmp.context, "csmp.train_hop must be in (0, context]"),
            (0 < c.csmp.infer_hop <= c.csmp.context, "csmp.infer_hop must be in (0, context]"),
            (c.train.window >= 2, "train.window must be >= 2"),
            (0 <= c.train.time_stretch_p <= 1, "train.time_stretch_p must be in [0, 1]"),
            (0 <= c.train.time_stretch_range < 1, "train.time_stretch_range must be in [0, 1)"),
            (c.train.velocity_loss_weight >= 0, "train.velocity_loss_weight must be >= 0"),
            (c.train.val_windows >= 1, "train.val_windows must be >= 1"),
            (
                c.train.velocity_loss_weight == 0 or c.diffusion.prediction == "x0",
                "train.velocity_loss_weight needs diffusion.prediction: x0",
            ),
            (
                all(d >= 0 for d in c.denoiser.dilation_cycle) and c.denoiser.dilation_cycle,
                "bad dilation_cycle",
            ),
            (
                set(c.csmp.agents) <= {"main", "interlocutor"} and c.csmp.agents,
                "csmp.agents: main/interlocutor",
            ),
            (
                c.generate.chunk_frames == 0 or c.generate.chunk_frames > 2 * c.generate.chunk_overlap,
                "generate.chunk_frames must exceed twice chunk_overlap",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f"{source}: {message}")
        return self


# Allowed ranges of the numeric settings, by key path: (low, high, low end open). Checked by the
# shared section reader (embody.yamlconf), which also refuses unknown keys with their key path.
RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    "motion_dim": (1, None, False),
    "features.dim": (1, None, False),
    "features.fps": (0, None, True),
    **{
        f"csmp.{k}": (1, None, False)
        for k in ("width", "layers", "heads", "context", "embed_dim", "mlp_ratio", "train_hop", "infer_hop",
                  "batch_size", "max_steps")
    },
    "csmp.temperature_init": (0, None, True),
    "csmp.lr": (0, None, True),
    "csmp.weight_decay": (0, None, False),
    "csmp.warmup_steps": (0, None, False),
    "csmp.grad_clip": (0, None, False),
    **{
        f"denoiser.{k}": (1, None, False)
        for k in ("residual_channels", "embedding_dim", "residual_blocks", "tisa_layers_per_block", "heads",
                  "ff_dim", "tisa_kernels", "seq_len", "min_fov")
    },
    "denoiser.dropout": (0, 1, False),
    "diffusion.steps": (1, None, False),
    "diffusion.guidance_scale": (0, None, False),
    "diffusion.ddim_steps": (1, None, False),
    **{
        f"train.{k}": (1, None, False)
        for k in ("window", "batch_size", "max_steps", "save_every", "log_every", "decay_every",
                  "val_windows")
    },
    "train.lr": (0, None, True),
    "train.warmup_steps": (0, None, False),
    "train.decay_gamma": (0, 1, True),
    "train.grad_clip": (0, None, False),
    "generate.chunk_frames": (0, None, False),
    "generate.chunk_overlap": (0, None, False),
}


def _build(cls: type, sec: Section) -> Any:
    """The dataclass ``cls`` from a checked section: each field read with the accessor of its type."""
    kwargs = {}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        if not sec.has(f.name):
            sec.raw(f.name)  # known, left at its default
            continue
        if dataclasses.is_dataclass(default):
            kwargs[f.name] = _build(type(default), sec.section(f.name))
            continue
        lo, hi, lo_open = RANGES.get(sec.key(f.name), (None, None, False))
        if isinstance(default, bool):
            value = sec.boolean(f.name, default)
        elif isinstance(default, int):
            lo_i, hi_i = (None if v is None else int(v) for v in (lo, hi))
            value = sec.integer(f.name, default, lo=lo_i, hi=hi_i)
        elif isinstance(default, float):
            value = sec.number(f.name, default, lo=lo, hi=hi, lo_open=lo_open)
        elif isinstance(default, str):
            value = sec.string(f.name, default)
        else:
            value = sec.sequence(f.name, default)
        kwargs[f.name] = value
    sec.finish()
    return cls(**kwargs)


def config_from_dict(data: dict[str, Any], source: str = "config") -> ModelConfig:
    """A checked config from a mapping (a YAML file's, or a checkpoint's saved ``to_dict()``)."""
    problems = Problems(source, ConfigError)
    cfg = _build(ModelConfig, Section(problems, data))
    problems.raise_if_any()
    return cfg.validate(source)


def load_config(path: str | os.PathLike) -> ModelConfig:
    """Read and check a model YAML."""
    path = Path(path)
    return config_from_dict(read_yaml_mapping(path, ConfigError, "model config"), str(path))
