"""``embody info``, ``embody convert`` and ``embody fk``: look at and convert motion files."""

from __future__ import annotations

import argparse
import json
import zipfile
from pathlib import Path

import numpy as np


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info",
        help="frames, fps, joints, root of a BVH, motion or trajectory .npz",
        description="Describe a motion (.bvh, motion .npz) or robot trajectory (.npz) file.",
    )
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=run_info)

    p = subparsers.add_parser(
        "convert",
        help="convert BVH <-> motion .npz (lossless round trip)",
        description="Convert a motion between .bvh and the motion .npz format (see docs/motion.md).",
    )
    p.add_argument("input", type=Path, metavar="IN")
    p.add_argument("output", type=Path, metavar="OUT")
    p.set_defaults(func=run_convert)

    p = subparsers.add_parser(
        "fk",
        help="forward kinematics: joint positions (metres) of a BVH, as .npz",
        description="Write names (J,), parents (J,), positions (T, J, 3) in metres (Y up) and fps.",
    )
    p.add_argument("input", type=Path, metavar="IN.bvh")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.npz")
    p.set_defaults(func=run_fk)


def _npz_keys(path: Path) -> set[str]:
    from embody.motion import MotionFormatError

    try:
        with np.load(path, allow_pickle=False) as data:
            return set(data.files)
    except (zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise MotionFormatError(f"{path}: not a readable .npz archive ({exc})") from None


def describe(path: Path) -> dict:
    """The ``info`` record of a motion or trajectory file."""
    from embody.motion import load_motion

    if path.suffix.lower() == ".npz" and path.is_file():
        keys = _npz_keys(path)
        if "rotations" not in keys and {"names", "positions"} <= keys:
            from embody.trajectory import load_trajectory

            traj = load_trajectory(path)
            return {
                "file": str(path),
                "kind": "trajectory",
                "frames": traj.n_frames,
                "fps": traj.fps,
                "duration_s": traj.duration_s,
                "joints": len(traj.names),
                "root": None,
                "joint_names": list(traj.names),
            }
    motion = load_motion(path)
    sk = motion.skeleton
    return {
        "file": str(path),
        "kind": "bvh" if path.suffix.lower() == ".bvh" else "motion",
        "frames": motion.n_frames,
        "fps": motion.fps,
        "duration_s": motion.duration_s,
        "joints": sk.n_joints,
        "root": sk.names[0],
        "end_sites": len(sk.end_sites),
        "channels": sk.n_channels,
        "metres_per_unit": sk.scale,
    }


def run_info(args: argparse.Namespace) -> int:
    info = describe(args.file)
    if args.json:
        print(json.dumps(info))
    else:
        for key, value in info.items():
            if key == "joint_names":
                continue
            print(f"{key}: {round(value, 6) if isinstance(value, float) else value}")
    return 0


def run_convert(args: argparse.Namespace) -> int:
    from embody.motion import MotionFormatError, load_motion, save_motion

    for p in (args.input, args.output):
        if p.suffix.lower() not in (".bvh", ".npz"):
            raise MotionFormatError(
                f"{p}: unsupported motion file type {p.suffix or '(none)'!r}; expected .bvh or .npz"
            )
    motion = load_motion(args.input)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    save_motion(motion, args.output)
    print(f"wrote {args.output} ({motion.n_frames} frames, {motion.fps:g} fps, {motion.n_joints} joints)")
    return 0


def run_fk(args: argparse.Namespace) -> int:
    from embody.motion import MotionFormatError, forward_kinematics, load_motion

    if args.output.suffix.lower() != ".npz":
        raise MotionFormatError(f"{args.output}: output must be a .npz file")
    motion = load_motion(args.input)
    positions, _ = forward_kinematics(motion)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    with open(args.output, "wb") as fh:
        np.savez(
            fh,
            names=np.array(motion.skeleton.names, dtype=str),
            parents=motion.skeleton.parents.astype(np.int64),
            positions=positions,
            fps=np.float64(motion.fps),
        )
    print(f"wrote {args.output} (positions {positions.shape[0]} x {positions.shape[1]} x 3, metres)")
    return 0
