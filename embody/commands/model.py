"""``embody train``, ``embody model-info`` and ``embody generate``: the gesture model's commands.

torch and transformers are imported inside ``run_*`` only, so ``embody --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from embody.errors import EmbodyError, UsageError


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train CSMP, the gesture denoiser, or the FGD feature extractor")
    p.add_argument("kind", choices=["csmp", "gesture", "fgd"], help="what to train")
    p.add_argument("--config", required=True, type=Path, help="model config YAML (configs/model/*.yaml)")
    p.add_argument("--data", type=Path, help="training cache written by `embody prepare`")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="csmp/gesture: check the config and print the step count and learning-rate plan; no data read",
    )
    p.add_argument("--out", type=Path, default=Path("runs"), help="output folder (default: runs)")
    p.add_argument("--max-steps", type=int, help="stop after this many optimiser steps (default: config)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    p.add_argument("--csmp", type=Path, help="gesture: the CSMP checkpoint (default: OUT/csmp.pt)")
    p.add_argument("--device", help="cpu, cuda, cuda:1 ... (default: cuda when available)")
    p.add_argument(
        "--exclude",
        type=Path,
        help="fgd: takes to leave out, one stem per line (e.g. the exclude.txt `embody prepare` wrote)",
    )
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bar (the loss log is still written)"
    )
    p.set_defaults(func=run_train)

    p = subparsers.add_parser(
        "model-info", help="structure and parameter counts of a model config or checkpoint"
    )
    p.add_argument("source", help="model config YAML or checkpoint (.pt), or 'demo' for the bundled one")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run_model_info)

    p = subparsers.add_parser("generate", help="speech (WAV + word timings) -> gesture motion BVH")
    p.add_argument("speech", type=Path, help="the main agent's speech audio (WAV, any rate)")
    p.add_argument("--transcript", type=Path, help="word timings: GENEA TSV, space-separated, or Gentle JSON")
    p.add_argument("--interlocutor-audio", type=Path, help="the interlocutor's audio (default: silence)")
    p.add_argument("--interlocutor-transcript", type=Path, help="the interlocutor's word timings")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--checkpoint", help="gesture checkpoint (embody train gesture), or 'demo' for the bundled one"
    )
    src.add_argument("--server", help="URL of an `embody serve` GPU host")
    p.add_argument(
        "--unconditional-checkpoint",
        type=Path,
        help="'separate' guidance: the unconditional model to mix with",
    )
    p.add_argument("-o", "--output", required=True, type=Path, help="output BVH")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (same seed, same motion)")
    p.add_argument("--guidance-scale", type=float, help="classifier-free guidance; 0 = conditional model")
    p.add_argument("--sampler", choices=["ddpm", "ddim"], help="ddpm (all steps, paper) or ddim (k steps)")
    p.add_argument("--steps", type=int, help="ddim: number of steps")
    p.add_argument(
        "--clip-x0", type=float, help="clip predicted clean motion to +-LIMIT std (0 = off, the paper)"
    )
    p.add_argument("--device", help="cpu, cuda ... (default: cuda when available)")
    p.add_argument(
        "--audio-model", help="data2vec audio: a local folder or HF id (default: the checkpoint's)"
    )
    p.add_argument("--text-model", help="data2vec text: a local folder or HF id (default: the checkpoint's)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar of the denoising steps")
    p.set_defaults(func=run_generate)


# -------------------------------------------------------------------------------------------- train
def run_train(args: argparse.Namespace) -> int:
    if args.max_steps is not None and args.max_steps < 1:
        raise UsageError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.dry_run and args.kind == "fgd":
        raise UsageError("--dry-run is for `embody train csmp` and `embody train gesture`")
    if args.kind == "fgd":
        try:
            from embody.gesture.fgd import train_fgd
        except ImportError as exc:
            raise EmbodyError(
                f"embody train fgd: the FGD trainer (embody.gesture.fgd) is not available: {exc}"
            ) from None
        if args.data is None:
            raise UsageError("embody train fgd needs --data DIR")
        path = train_fgd(args.config, args.data, args.out, args.max_steps, exclude=args.exclude)
        print(f"wrote {path}")
        return 0
    if args.dry_run:
        return _dry_run(args)
    if args.data is None:
        raise UsageError(f"embody train {args.kind} needs --data DIR (a cache from `embody prepare`)")
    if args.exclude is not None:
        raise UsageError(
            f"--exclude is for `embody train fgd`; {args.kind} trains on a cache, which already "
            "leaves the excluded takes out"
        )
    from embody.gesture.config import load_config

    cfg = load_config(args.config)
    from embody.gesture import train

    kwargs = dict(
        max_steps=args.max_steps, resume=args.resume, device=args.device, progress=not args.no_progress
    )
    if args.kind == "csmp":
        path = train.train_csmp(cfg, args.data, args.out, **kwargs)
    else:
        path = train.train_gesture(cfg, args.data, args.out, csmp_checkpoint=args.csmp, **kwargs)
    print(f"wrote {path}")
    return 0


def _dry_run(args: argparse.Namespace) -> int:
    from embody.gesture.config import load_config
    from embody.gesture.train import lr_plan

    plan = lr_plan(load_config(args.config), args.kind, args.max_steps)
    print(
        f"{args.kind}: {plan['max_steps']} steps, lr {plan['lr']:.3g} after {plan['warmup_steps']} warm-up "
        f"steps; lr at the last step (step {plan['max_steps']}) {plan['lr_last_step']:.4g} "
        f"({plan['last_to_base']:.3f} x lr)"
    )
    return 0


# --------------------------------------------------------------------------------------- model-info
def model_info(source: Path) -> dict:
    """Structure and parameter counts, counted on torch's meta device (no weights allocated)."""
    import torch

    from embody.gesture.checkpoint import checkpoint_config, load_checkpoint
    from embody.gesture.config import load_config
    from embody.gesture.csmp import CSMP
    from embody.gesture.denoiser import Denoiser

    extra = {}
    if source.suffix in (".yaml", ".yml"):
        cfg = load_config(source)
    else:
        ckpt = load_checkpoint(source)
        cfg = checkpoint_config(ckpt, str(source))
        extra = {"kind": ckpt.get("kind"), "step": ckpt.get("step")}
    with torch.device("meta"):
        den = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.denoiser_cond_dim, cfg.diffusion.steps)
        csmp = CSMP(cfg.csmp, cfg.csmp_input_dim, cfg.motion_dim)

    def count(m) -> int:
        return sum(p.numel() for p in m.parameters())

    return {
        "name": cfg.name,
        "csmp_parameters": count(csmp),
        "csmp_speech_encoder_parameters": count(csmp.speech),
        "csmp_motion_encoder_parameters": count(csmp.motion),
        "denoiser_parameters": count(den),
        "residual_blocks": cfg.denoiser.residual_blocks,
        "tisa_layers_per_block": cfg.denoiser.tisa_layers_per_block,
        "residual_channels": cfg.denoiser.residual_channels,
        "heads": cfg.denoiser.heads,
        "norm": cfg.denoiser.norm,
        "conditioning_dim": cfg.denoiser_cond_dim,
        "motion_dim": cfg.motion_dim,
        "diffusion_steps": cfg.diffusion.steps,
        "beta_schedule": [cfg.diffusion.beta_start, cfg.diffusion.beta_end],
        "guidance": cfg.diffusion.guidance,
        "guidance_scale": cfg.diffusion.guidance_scale,
        "sampler": cfg.diffusion.sampler,
        "prediction": cfg.diffusion.prediction,
        "csmp_width": cfg.csmp.width,
        "csmp_layers": cfg.csmp.layers,
        "csmp_heads": cfg.csmp.heads,
        "csmp_context": cfg.csmp.context,
        "csmp_embed_dim": cfg.csmp.embed_dim,
        "csmp_combine": cfg.csmp.combine,
        "csmp_input_dim": cfg.csmp_input_dim,
        "train_window": cfg.train.window,
        **extra,
    }


def run_model_info(args: argparse.Namespace) -> int:
    from embody.demo.assets import resolve_checkpoint

    info = model_info(resolve_checkpoint(args.source))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    den, csmp = info["denoiser_parameters"] / 1e6, info["csmp_parameters"] / 1e6
    print(
        f"{info['name']}: denoiser {den:.2f} M parameters ({info['residual_blocks']} residual blocks x "
        f"{info['tisa_layers_per_block']} TISA layers, {info['residual_channels']} channels), "
        f"CSMP {csmp:.2f} M ({info['csmp_layers']} layers x {info['csmp_width']}, "
        f"{info['csmp_combine']} input)"
    )
    print(
        f"  conditioning {info['conditioning_dim']}-d, motion {info['motion_dim']}-d, "
        f"{info['diffusion_steps']} diffusion steps, guidance {info['guidance']} "
        f"(scale {info['guidance_scale']})"
    )
    return 0


# ----------------------------------------------------------------------------------------- generate
def run_generate(args: argparse.Namespace) -> int:
    for flag, value in (("speech", args.speech), ("--transcript", args.transcript)):
        if value is not None and not value.is_file():
            raise UsageError(f"{value}: {flag} file not found")
    if args.transcript is None:
        raise UsageError("embody generate needs --transcript T.tsv (word timings of the speech)")
    if args.interlocutor_transcript is not None and args.interlocutor_audio is None:
        raise UsageError("--interlocutor-transcript needs --interlocutor-audio")
    if args.output.suffix.lower() != ".bvh":
        raise UsageError(f"{args.output}: the output must be a .bvh file")
    if args.steps is not None and args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    if args.clip_x0 is not None and args.clip_x0 < 0:
        raise UsageError(f"--clip-x0 must be >= 0 (0 = off), got {args.clip_x0}")
    from embody.gesture.features import check_transcript_file

    check_transcript_file(args.transcript, args.speech, "--transcript")
    if args.interlocutor_transcript is not None:
        check_transcript_file(
            args.interlocutor_transcript, args.interlocutor_audio, "--interlocutor-transcript"
        )
    opts = dict(seed=args.seed, guidance_scale=args.guidance_scale, sampler=args.sampler, steps=args.steps)
    if args.server:
        try:
            from embody.serve import remote_generate  # type: ignore[attr-defined]
        except ImportError:
            raise EmbodyError("--server: this installation has no `embody serve` client") from None
        path = remote_generate(
            args.server, args.speech, args.transcript, args.output,
            interlocutor_audio=args.interlocutor_audio, interlocutor_transcript=args.interlocutor_transcript,
            **opts,
        )  # fmt: skip
    else:
        from embody.demo.assets import resolve_checkpoint
        from embody.gesture.generate import GestureGenerator

        checkpoint = resolve_checkpoint(args.checkpoint)
        gen = GestureGenerator(checkpoint, args.device, args.audio_model, args.text_model)
        if args.clip_x0 is not None:
            gen.clip_x0 = args.clip_x0
        if args.unconditional_checkpoint is not None:
            gen.set_unconditional(GestureGenerator(args.unconditional_checkpoint, args.device))
        path = gen.generate_bvh(
            args.speech, args.transcript, args.output,
            interlocutor_audio=args.interlocutor_audio, interlocutor_transcript=args.interlocutor_transcript,
            progress=not args.no_progress and sys.stderr.isatty(), **opts,
        )  # fmt: skip
    print(f"wrote {path}", file=sys.stderr)
    return 0
