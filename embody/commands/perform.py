"""``embody perform SPEECH.wav --transcript T.tsv --robot NAME``: speech -> gestures on the robot."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from embody.robot import robot_help

    p = subparsers.add_parser(
        "perform", help="the whole chain: generate -> retarget -> validate -> stream with the speech"
    )
    p.add_argument("speech", type=Path, help="the speech audio (WAV)")
    p.add_argument("--transcript", type=Path, required=True, help="word timings (GENEA TSV or Gentle JSON)")
    p.add_argument("--robot", required=True, help=robot_help())
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="gesture checkpoint (.pt), or 'demo'")
    src.add_argument("--server", help="URL of an `embody serve` host, e.g. http://gpu-host:8765")
    p.add_argument("--token-file", type=Path,
                   help="bearer token for --server (default: $EMBODY_SERVER_TOKEN)")
    p.add_argument("--live", action="store_true",
                   help="stream motion chunk by chunk from --server (retarget + validate per chunk)")
    p.add_argument("--port", default="sim", help="serial device, or 'sim' for the emulator (default sim)")
    p.add_argument("--baud", type=int, help="baud rate (default: the robot's)")
    p.add_argument("--physics", action="store_true", help="with --port sim: couple the emulator to MuJoCo")
    p.add_argument("--render", type=Path, help="also write the validation replay as mp4 (with the speech)")
    p.add_argument("--html", type=Path, metavar="PAGE.html",
                   help="also write the validation and retarget reports as a self-contained page of plots")
    p.add_argument("--avatar", metavar="HOST:PORT", help="also drive a VMC avatar on the same clock")
    p.add_argument("--no-audio", action="store_true", help="do not play the speech")
    p.add_argument("--interlocutor-audio", type=Path, help="the interlocutor's audio (default: silence)")
    p.add_argument("--interlocutor-transcript", type=Path, help="the interlocutor's word timings")
    p.add_argument("--motion-out", type=Path, help="write the generated motion (.bvh or .npz)")
    p.add_argument("--trajectory-out", type=Path, help="write the robot trajectory (.npz)")
    p.add_argument("--report", type=Path, help="write the validation report (JSON)")
    p.add_argument("--telemetry", type=Path, help="write the stream telemetry (JSONL)")
    p.add_argument("--profile", metavar="NAME",
                   help="retarget playback profile of the robot (default: 'generated' where the robot "
                        "defines it; 'none': the retarget section as written)")
    p.add_argument("--amplitude", type=float, metavar="A",
                   help="play this share (0, 1] of the motion's size (default: the profile's)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed")
    p.add_argument("--guidance-scale", type=float, help="classifier-free guidance; 0 = conditional model")
    p.add_argument("--sampler", choices=["ddpm", "ddim"], help="ddpm (all steps) or ddim (k steps)")
    p.add_argument("--steps", type=int, help="ddim: number of steps")
    p.add_argument("--device", help="with --checkpoint: cpu, cuda ... (default: cuda when available)")
    p.add_argument("--audio-model", help="with --checkpoint: data2vec audio folder or HF id")
    p.add_argument("--text-model", help="with --checkpoint: data2vec text folder or HF id")
    p.set_defaults(func=run)


def _check_bus(args: argparse.Namespace) -> None:
    """Open the port and ping the robot's servos before minutes of generation (exit 2 when the port
    cannot be opened or the servos are not there; `embody stream` checks again when it starts)."""
    from embody.robot import load_robot
    from embody.servo.bus import check_bus

    check_bus(load_robot(args.robot), args.port, args.baud)


def run(args: argparse.Namespace) -> int:
    from embody.errors import UsageError
    from embody.perform import PerformOptions, perform

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s", stream=sys.stderr)
    if args.steps is not None and args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    if args.interlocutor_transcript is not None and args.interlocutor_audio is None:
        raise UsageError("--interlocutor-transcript needs --interlocutor-audio")
    token = None
    if args.token_file is not None:
        if not args.token_file.is_file():
            raise UsageError(f"{args.token_file}: --token-file not found")
        token = args.token_file.read_text().strip()
    if args.checkpoint is not None and args.live:
        raise UsageError("--live streams from a server: use --server URL (`embody serve` a checkpoint)")
    if args.port not in (None, "sim"):
        _check_bus(args)
    opts = PerformOptions(
        robot=args.robot, checkpoint=args.checkpoint, server=args.server, token=token, port=args.port,
        baud=args.baud, physics=args.physics, live=args.live, render=args.render, html=args.html,
        avatar=args.avatar,
        play_audio=not args.no_audio, motion_out=args.motion_out, trajectory_out=args.trajectory_out,
        report_out=args.report, telemetry=args.telemetry,
        sample={"seed": args.seed, "guidance_scale": args.guidance_scale, "sampler": args.sampler,
                "steps": args.steps},
        device=args.device, audio_model=args.audio_model, text_model=args.text_model,
        interlocutor_audio=args.interlocutor_audio, interlocutor_transcript=args.interlocutor_transcript,
        profile=args.profile, amplitude=args.amplitude,
        progress=lambda text: print(text, file=sys.stderr, flush=True),
    )  # fmt: skip
    perform(args.speech, args.transcript, opts)
    return 0
