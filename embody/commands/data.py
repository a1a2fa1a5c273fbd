"""``embody prepare`` (dataset cleaning + feature cache) and ``embody evaluate`` (objective metrics)."""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "prepare",
        help="clean a GENEA 2023 download and build the training feature cache",
        description=(
            "Clean the GENEA 2023 dataset (audio DC removal and cross-talk muting, mocap pop detection) "
            "and write the data2vec feature cache. Resumable: rerun to continue or to pick up edits of "
            "OUT_DIR/exclude.txt."
        ),
    )
    p.add_argument("dataset", choices=["genea2023"], help="dataset layout of SRC_DIR")
    p.add_argument("src", metavar="SRC_DIR", help="the downloaded dataset (holds trn/, val/, tst/)")
    p.add_argument("out", metavar="OUT_DIR", help="where cleaned audio, reports and the cache go")
    p.add_argument("--no-features", action="store_true", help="cleaning only (no feature models needed)")
    p.add_argument("--workers", type=int, default=None, help="parallel cleaning processes (default: cores)")
    p.add_argument("--audio-model", default=None, help="data2vec audio: HF id (local cache) or folder")
    p.add_argument("--text-model", default=None, help="data2vec text: HF id (local cache) or folder")
    p.add_argument("--device", default="cpu", help="torch device for feature extraction (cpu, cuda)")
    p.add_argument("--no-mirror", action="store_true", help="do not add mirrored copies of trn takes")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run_prepare)

    e = subparsers.add_parser(
        "evaluate",
        help="objective metrics of generated motion against reference motion (FGD, beats, jerk, ...)",
        description=(
            "Compare the BVH files in GENERATED_DIR with those in REFERENCE_DIR (a folder of BVHs, or a "
            "GENEA split folder): FGD (latent, with --fgd-checkpoint, and raw), beat consistency "
            "against the speech (WAV of the same name), acceleration and jerk, velocity-histogram "
            "Hellinger distance and diversity."
        ),
    )
    e.add_argument("generated", metavar="GENERATED_DIR")
    e.add_argument("reference", metavar="REFERENCE_DIR")
    e.add_argument("--json", action="store_true", help="print the metrics as JSON instead of a table")
    e.add_argument(
        "--fgd-checkpoint", default=None, help="FGD autoencoder from `embody train fgd` (latent-space FGD)"
    )
    e.add_argument(
        "--audio-dir", default=None, help="folder with the speech WAVs (default: search both dirs)"
    )
    e.add_argument(
        "--guidance",
        metavar="SCALES",
        help="sweep: e.g. 0,0.5,1,1.5,2,3; samples REFERENCE_DIR's speech with --checkpoint at each scale "
        "into GENERATED_DIR and writes sweep.md, sweep.png and sweep.json there",
    )
    e.add_argument("--checkpoint", help="--guidance: the gesture checkpoint, or 'demo' for the bundled one")
    e.add_argument("--seed", type=int, default=0, help="--guidance: sampling seed (the same for every scale)")
    e.add_argument("--device", help="--guidance: cpu, cuda ... (default: cuda when available)")
    e.set_defaults(func=run_evaluate)


def run_prepare(args: argparse.Namespace) -> int:
    from embody.data.prepare import PrepareOptions, prepare_genea2023
    from embody.errors import UsageError

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected at least 1")
    opts = PrepareOptions(
        features=not args.no_features,
        workers=args.workers,
        progress=not args.quiet and sys.stderr.isatty(),
        device=args.device,
        mirror=not args.no_mirror,
    )
    if args.audio_model:
        opts.audio_model = args.audio_model
    if args.text_model:
        opts.text_model = args.text_model
    result = prepare_genea2023(args.src, args.out, opts)
    print(result.summary())
    for s in result.skipped:
        print(f"skipped: {s['item']}: {s['reason']}")
    if result.flagged:
        print(
            f"flagged takes (see {result.out / 'review.html'}, then edit {result.out / 'exclude.txt'}): "
            f"{', '.join(sorted(result.flagged))}"
        )
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from embody.data.evaluate import evaluate_dirs, format_table
    from embody.errors import UsageError

    if args.guidance is not None or args.checkpoint is not None:
        if args.guidance is None or args.checkpoint is None:
            raise UsageError("a guidance sweep needs both --guidance SCALES and --checkpoint C")
        return _run_sweep(args)

    report = evaluate_dirs(
        args.generated, args.reference, fgd_checkpoint=args.fgd_checkpoint, audio_dir=args.audio_dir
    )
    if args.json:
        json.dump(report, sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(format_table(report))
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    from embody.data.sweep import format_sweep, guidance_sweep, parse_scales
    from embody.demo.assets import resolve_checkpoint
    from embody.gesture.generate import GestureGenerator

    scales = parse_scales(args.guidance)
    gen = GestureGenerator(resolve_checkpoint(args.checkpoint), args.device)
    result = guidance_sweep(
        gen, args.reference, args.generated, scales, seed=args.seed, fgd_checkpoint=args.fgd_checkpoint,
        progress=sys.stderr.isatty(),
    )  # fmt: skip
    if args.json:
        json.dump({k: v for k, v in result.items() if k != "reports"}, sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(format_sweep(result))
        print(f"wrote {args.generated}/sweep.md, sweep.png and sweep.json", file=sys.stderr)
    return 0
