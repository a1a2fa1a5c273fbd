"""``embody retarget IN.bvh --robot NAME -o TRAJ.npz [--report R.json]``: human motion -> robot joints."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from embody.robot import robot_help

    p = subparsers.add_parser("retarget", help="retarget a human motion (BVH or npz) to a robot trajectory")
    p.add_argument("input", metavar="IN", help="motion file (.bvh or motion .npz)")
    p.add_argument("--robot", required=True, metavar="NAME|PATH",
                   help=robot_help())
    p.add_argument("-o", "--output", required=True, metavar="TRAJ.npz", help="trajectory file to write")
    p.add_argument("--report", metavar="R.json", help="write the quality report (JSON) here")
    p.add_argument("--skeleton", metavar="NAME|PATH",
                   help="skeleton mapping in configs/skeletons/ (default: the robot's, usually twh)")
    p.add_argument("--smooth", type=float, metavar="HZ",
                   help="low-pass the joint trajectories at HZ before the limits")
    p.add_argument("--causal", action="store_true",
                   help="causal smoothing, as the online path does (default zero-phase; lag is reported)")
    p.add_argument("--profile", metavar="NAME",
                   help="playback profile of the robot's retarget.profiles, e.g. 'generated' for model "
                        "output (default: the retarget section as written, for human mocap)")
    p.add_argument("--amplitude", type=float, metavar="A",
                   help="play this share (0, 1] of the motion's rotations from the rest pose "
                        "(default: the robot's or the profile's amplitude)")
    p.add_argument("--html", metavar="PAGE.html",
                   help="write the report as a self-contained HTML page of plots (hand directions over time)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from embody.errors import UsageError
    from embody.motion import load_motion
    from embody.robot import load_robot
    from embody.trajectory import save_trajectory
    from retarget import describe_playback, playback_settings, retarget_motion

    if args.smooth is not None and not args.smooth > 0:
        raise UsageError(f"retarget: --smooth must be a positive frequency in Hz, got {args.smooth}")
    if args.causal and args.smooth is None:
        raise UsageError("retarget: --causal needs --smooth HZ")
    if args.amplitude is not None and not 0 < args.amplitude <= 1:
        raise UsageError(f"retarget: --amplitude must be in (0, 1], got {args.amplitude}")
    spec = load_robot(args.robot)
    playback_settings(spec, args.profile, args.amplitude)  # a bad profile fails before the motion is read
    motion = load_motion(args.input)
    traj, report = retarget_motion(motion, spec, skeleton_map=args.skeleton, smoothing_hz=args.smooth,
                                   online_smoothing=args.causal, source=str(args.input),
                                   profile=args.profile, amplitude=args.amplitude)
    for note in report["notes"]:
        sys.stderr.write(f"note: {note}\n")
    save_trajectory(traj, args.output)
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(report, indent=2) + "\n")
    if args.html:
        from embody.report import write_page

        page = write_page(args.html, retarget=report, motion=motion, trajectory=traj, spec=spec,
                          title=f"embody retarget {Path(args.input).name}")
        print(f"page: {page}")
    print(f"wrote {args.output}: {traj.n_frames} frames at {traj.fps:g} Hz, {len(traj.names)} joints "
          f"({len(report['solved_joints'])} retargeted) for {spec.name}")
    print(f"  played with {describe_playback(report['playback'])}")
    for name, term in report["terms"].items():
        after = term["after_limits"]
        parts = [f"{m.replace('_deg', '')} {v['mean']:.1f}" + (" deg" if m.endswith("_deg") else "")
                 for m, v in after.items()]
        print(f"  {name:<14} {term['kind']:<11} w={term['weight']:<5g} " + ", ".join(parts) + " (mean)")
    lim = report["limits"]
    print(f"  limiter active on {100 * lim['frames_limiter_active']:.0f}% of frames; peak velocity "
          f"{100 * lim['max_velocity_ratio']:.0f}% and acceleration "
          f"{100 * lim['max_acceleration_ratio']:.0f}% of the servo limits")
    return 0
