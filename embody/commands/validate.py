"""``embody validate TRAJ.npz --robot NAME``: replay a trajectory in MuJoCo and check it is safe to stream.

Exit 0 when every hard check passes, 1 when one fails, 2 for bad input (unknown joints, NaN, empty
file, wrong fps). Every run leaves its verdict beside the trajectory (``T.verdict.json``, see
``embody.verdict``), which `embody stream` requires. ``--render`` writes an mp4 of the replay
(``--audio`` muxes speech in, ``--avatar`` draws the source BVH beside the robot); ``--view`` opens
MuJoCo's viewer when a display exists.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from embody.robot import robot_help

    p = subparsers.add_parser("validate", help="replay a joint trajectory in MuJoCo and check it is safe")
    p.add_argument("trajectory", metavar="TRAJ.npz", help="joint trajectory (names, positions rad, fps)")
    p.add_argument("--robot", required=True, help=robot_help())
    p.add_argument("--report", metavar="R.json", help="write the JSON report here")
    p.add_argument("--render", metavar="OUT.mp4", help="render the replay to an h264 mp4 (offscreen)")
    p.add_argument("--audio", metavar="WAV", help="speech to mux into the --render video")
    p.add_argument("--avatar", metavar="BVH", help="draw this source motion beside the robot in --render")
    p.add_argument("--size", default="640x360", help="--render size WxH (default 640x360)")
    p.add_argument("--view", action="store_true", help="open MuJoCo's interactive viewer on the replay")
    p.add_argument("--gains", metavar="P,I,D", help="validate with the one-off position-loop gains that "
                   "`embody stream --gains` will write (the MJCF's kp are scaled by the P ratio)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from embody.errors import UsageError
    from embody.robot import load_robot
    from embody.trajectory import load_trajectory
    from sim.validate import format_table, validate

    if args.audio and not args.render:
        raise UsageError("--audio needs --render OUT.mp4")
    if args.avatar and not args.render and not args.view:
        raise UsageError("--avatar needs --render OUT.mp4 or --view")
    size = _size(args.size)
    from embody.robot import parse_gains_option

    spec = load_robot(args.robot).with_gains(parse_gains_option(args.gains))  # as `embody stream --gains`
    traj = load_trajectory(args.trajectory)
    if args.audio and not Path(args.audio).is_file():
        raise UsageError(f"{args.audio}: no such audio file")
    report = validate(spec, traj, source=str(args.trajectory))
    print(format_table(report))
    _record_verdict(args, spec, traj, report)
    if args.report:
        path = Path(args.report)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
        print(f"report: {path}")
    if args.render or args.view:
        from sim import render

        avatar = render.load_avatar(args.avatar, traj.fps, traj.n_frames) if args.avatar else None
        if args.view:
            render.view(report.replay, avatar=avatar)
        if args.render:
            out = render.render_video(report.replay, args.render, width=size[0], height=size[1],
                                      audio=args.audio, avatar=avatar)
            print(f"video: {out}")
    return 0 if report.passed else 1


def _record_verdict(args: argparse.Namespace, spec, traj, report) -> None:
    """Leave the verdict `embody stream` checks (embody.verdict; beside the trajectory)."""
    from embody import verdict

    try:
        path = verdict.write_verdict(args.trajectory, verdict.from_report(spec, traj, report))
    except OSError as exc:  # a read-only folder: the report stands, but stream will refuse the file
        print(f"warning: cannot write the verdict beside {args.trajectory} ({exc})", file=sys.stderr)
        return
    print(f"verdict: {path} ({'passed' if report.passed else 'FAILED'})")


def _size(text: str) -> tuple[int, int]:
    from embody.errors import UsageError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size {text!r}: expected WxH, e.g. 640x360") from None
    if w < 16 or h < 16 or w % 2 or h % 2:
        raise UsageError(f"--size {text!r}: width and height must be even and >= 16")
    return w, h
