"""``embody validate TRAJ.npz --robot NAME``: replay a trajectory in MuJoCo and check it is safe to stream.

Exit 0 when every hard check passes, 1 when one fails, 2 for bad input (unknown joints, NaN, empty
file, wrong fps). Every run leaves its verdict beside the trajectory (``T.verdict.json``, see
``embody.verdict``), which `embody stream` requires. ``--html`` writes the report as a page of plots
(``embody.report``); ``--render`` writes an mp4 of the replay (``--audio`` muxes speech in,
``--avatar`` draws the source BVH beside the robot); ``--view`` opens MuJoCo's viewer when a display
exists.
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
    p.add_argument("--transcript", metavar="TSV",
                   help="with --audio: word timings (GENEA TSV or Gentle JSON) to show under the waveform")
    p.add_argument("--size", default="1280x720", help="--render size WxH (default 1280x720)")
    p.add_argument("--look", choices=["auto", "meshes", "primitives"], default="auto",
                   help="--render the robot's visual meshes (auto: when installed, e.g. Menagerie's OP3) or "
                        "its collision primitives")
    p.add_argument("--overlay", action="store_true", help="--render the --avatar over the robot, not beside")
    p.add_argument("--view", action="store_true", help="open MuJoCo's interactive viewer on the replay")
    p.add_argument("--gains", metavar="P,I,D", help="validate with the one-off position-loop gains that "
                   "`embody stream --gains` will write (the MJCF's kp are scaled by the P ratio)")
    p.add_argument("--html", metavar="PAGE.html",
                   help="write the report as one self-contained HTML page of plots (passing or failing)")
    p.add_argument("--retarget-report", metavar="R.json",
                   help="with --html: add `embody retarget --report`'s figures to the page")
    p.add_argument("--motion", metavar="BVH",
                   help="with --retarget-report: the source motion, for the per-frame hand directions "
                        "(default: --avatar)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from embody.errors import UsageError
    from embody.robot import load_robot
    from embody.trajectory import load_trajectory
    from sim.validate import format_table, validate

    if args.audio and not args.render:
        raise UsageError("--audio needs --render OUT.mp4")
    if args.transcript and not args.audio:
        raise UsageError("--transcript needs --audio WAV")
    if args.avatar and not args.render and not args.view:
        raise UsageError("--avatar needs --render OUT.mp4 or --view")
    if (args.retarget_report or args.motion) and not args.html:
        raise UsageError("--retarget-report and --motion need --html PAGE.html")
    if args.motion and not args.retarget_report:
        raise UsageError("--motion needs --retarget-report R.json")
    size = _size(args.size)
    from embody.robot import parse_gains_option

    spec = load_robot(args.robot).with_gains(parse_gains_option(args.gains))  # as `embody stream --gains`
    traj = load_trajectory(args.trajectory)
    words = None
    if args.audio:
        from sim.render import check_audio

        check_audio(args.audio)  # before validating: a bad file is bad input, and no mp4 is started
        if args.transcript:
            from embody.gesture.features import read_word_timings

            words = [(w.start, w.end, w.text) for w in read_word_timings(args.transcript)]
    retarget_report = _read_retarget_report(args.retarget_report) if args.retarget_report else None
    report = validate(spec, traj, source=str(args.trajectory))
    print(format_table(report))
    _record_verdict(args, spec, traj, report)
    if args.html:
        from embody.report import write_page

        motion = None
        if retarget_report is not None and (args.motion or args.avatar):
            from embody.motion import load_motion

            motion = load_motion(args.motion or args.avatar)
        page = write_page(args.html, report, retarget=retarget_report, motion=motion, trajectory=traj,
                          spec=spec, title=f"embody validate {Path(args.trajectory).name}", look=args.look)
        print(f"page: {page}")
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
            from sim.validate import verdict_line

            out = render.render_video(report.replay, args.render, width=size[0], height=size[1],
                                      audio=args.audio, avatar=avatar, words=words,
                                      caption=[f"validation {verdict_line(report)}"], look=args.look,
                                      overlay=args.overlay)
            print(f"video: {out} (robot drawn with its {render.look_used(report.replay, args.look)})")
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


def _read_retarget_report(path: str) -> dict:
    from embody.errors import UsageError

    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsageError(f"{path}: no such retarget report") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: not a JSON retarget report ({exc})") from None
    if not isinstance(data, dict) or "terms" not in data:
        raise UsageError(f"{path}: not a retarget report (no 'terms'; write one with `embody retarget "
                         "--report`)")
    return data


def _size(text: str) -> tuple[int, int]:
    from embody.errors import UsageError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size {text!r}: expected WxH, e.g. 640x360") from None
    if w < 16 or h < 16 or w % 2 or h % 2:
        raise UsageError(f"--size {text!r}: width and height must be even and >= 16")
    return w, h
