"""``embody demo [--out DIR]``: the embedded default, end to end on this computer (see embody/demo/run.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="bundled speech -> demo model -> OP3 -> validation -> simulated servos with physics -> mp4",
        description=(
            "Run the whole chain with no robot, no GPU and no network: the bundled speech and the bundled "
            "demo checkpoint (trained on a synthetic corpus with random-feature speech encoders: it shows "
            "the machinery, not human-likeness) -> motion -> OP3 trajectory -> MuJoCo validation -> 30 Hz "
            "stream to emulated servos with physics -> video and a report page. Exit 1 if validation fails "
            "(nothing streamed)."
        ),
    )
    p.add_argument("--out", type=Path, default=Path("demo"), help="output folder (default: demo)")
    p.add_argument(
        "--seconds", type=float, help="use only the first SECONDS of the bundled speech (quick runs, tests)"
    )
    p.add_argument("--seed", type=int, default=0, help="sampling seed (same seed, same motion)")
    p.add_argument(
        "--amplitude",
        type=float,
        default=None,
        help="share of the motion's size the robot plays (default: op3.yaml's retarget.profiles.generated)",
    )
    p.add_argument("--look", choices=["auto", "meshes", "primitives"], default="auto",
                   help="the robot in the video: its meshes (Menagerie's, when installed; `auto` then uses "
                        "them) or its collision primitives (default auto)")
    p.add_argument("--overlay", action="store_true",
                   help="draw the source skeleton over the robot instead of beside it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import logging

    from embody.demo.run import run_demo

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s", stream=sys.stderr)
    if args.out.exists() and not args.out.is_dir():
        from embody.errors import UsageError

        raise UsageError(f"{args.out}: --out must be a folder, and this is a file")
    say = lambda s: print(s, flush=True)  # noqa: E731
    run_demo(args.out, seconds=args.seconds, say=say, seed=args.seed, amplitude=args.amplitude,
             look=args.look, overlay=args.overlay)
    return 0
