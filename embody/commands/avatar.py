"""``embody avatar MOTION.bvh``: stream a motion to a VRM avatar over the VMC protocol (OSC/UDP)."""

from __future__ import annotations

import argparse
import math
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "avatar",
        help="stream a motion to a VRM avatar app over VMC (VSeeFace, Warudo, VMagicMirror, EVMC4U)",
        description=(
            "Map MOTION (BVH or motion .npz) onto the VRM humanoid and stream it over the VMC protocol "
            "(OSC over UDP), one bundle per frame, on the streamer's clock. Nothing needs to be "
            "listening: UDP never waits for the receiver."
        ),
    )
    p.add_argument("motion", metavar="MOTION", help="BVH or motion .npz (TWH/GENEA or ZEGGS skeleton)")
    p.add_argument("--host", default="127.0.0.1", help="VMC receiver host (default 127.0.0.1)")
    p.add_argument("--port", default="39539", help="VMC receiver port (default 39539, the VMC default)")
    p.add_argument("--audio", metavar="WAV", help="speech audio: drives the mouth blend shape 'A'")
    p.add_argument("--mouth-blend", default="A", help="blend shape the mouth drives (default A; VRM 1.0: aa)")
    p.add_argument(
        "--play-audio", action="store_true", help="also play --audio here from frame 0 (needs sounddevice)"
    )
    p.add_argument(
        "--skeleton",
        metavar="NAME|PATH",
        help="VRM mapping (configs/skeletons/vrm_NAME.yaml or a path); default: the one that fits",
    )
    p.add_argument(
        "--omit",
        metavar="BONES",
        default="",
        help="optional VRM bones your avatar lacks, comma-separated (e.g. upperChest,leftToes)",
    )
    p.add_argument("--rate", type=float, default=30.0, help="stream rate in Hz (default 30; resamples)")
    p.add_argument("--speed", type=float, default=1.0, help="play faster (>1) or slower (<1) than real time")
    p.add_argument("--bind-port", metavar="N", help="send from this local UDP port (default: any)")
    p.add_argument("--telemetry", metavar="T.jsonl", help="write the streamer's telemetry (JSON lines)")
    p.add_argument("--no-root-motion", action="store_true", help="keep the avatar in place (no hips travel)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from embody.avatar.errors import AvatarError
    from embody.avatar.mouth import mouth_track
    from embody.avatar.streaming import stream_avatars
    from embody.avatar.vmc import VMCSink, check_port
    from embody.avatar.vrm import load_vrm_mapping, mapping_for_skeleton, retarget_vrm
    from embody.motion import load_motion

    for name in ("rate", "speed"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise AvatarError(f"--{name} must be a positive number, got {value}")
    port = check_port(args.port, f"VMC target {args.host}")
    bind_port = None if args.bind_port is None else check_port(args.bind_port, "--bind-port")
    motion = load_motion(args.motion)
    if motion.n_frames == 0:
        raise AvatarError(f"{args.motion}: the motion has no frames")
    if not math.isclose(motion.fps, args.rate, rel_tol=1e-6):
        motion = motion.resample(args.rate)
    mapping = load_vrm_mapping(args.skeleton) if args.skeleton else mapping_for_skeleton(motion.skeleton)
    omit = [b for b in args.omit.split(",") if b.strip()]
    animation = retarget_vrm(motion, mapping.without(omit) if omit else mapping)
    mouth = None if args.audio is None else mouth_track(args.audio, args.rate)
    if args.play_audio and args.audio is None:
        raise AvatarError("--play-audio needs --audio WAV")
    on_start = _player(args.audio, args.speed) if args.play_audio else None
    sink = VMCSink(
        animation,
        args.host,
        port,
        mouth=mouth,
        mouth_blend=args.mouth_blend,
        bind_port=bind_port,
        root_motion=not args.no_root_motion,
    )
    sink.open()  # a bad target fails here, before anything is printed or streamed
    stream_rate = args.rate * args.speed
    sys.stderr.write(
        f"avatar: {animation.n_frames} frames ({animation.n_frames / args.rate:.2f} s) of {args.motion}, "
        f"{len(animation.bones)} VRM bones (mapping {animation.mapping.name}) -> VMC {args.host}:{port} "
        f"at {stream_rate:g} Hz" + (f", mouth from {args.audio}" if mouth else "") + "\n"
    )
    summary = stream_avatars(
        [sink],
        animation.n_frames,
        stream_rate,
        telemetry=args.telemetry,
        on_start=on_start,
        header={"avatar": f"{args.host}:{port}", "motion": str(args.motion)},
    )
    st = sink.stats
    sys.stderr.write(summary.human(stream_rate) + "\n")
    last = f" (last: {st.last_error})" if st.last_error else ""
    sys.stderr.write(
        f"avatar: {st.sent} bundles sent, {st.refused} refused (no receiver listening), "
        f"{st.dropped} dropped, {st.errors} send errors{last}\n"
    )
    return 0


def _player(path: str, speed: float):
    """A callable that starts playing ``path`` (the streamer calls it at frame 0's instant)."""
    from embody.avatar.errors import AvatarError
    from embody.avatar.mouth import read_mono

    try:
        import sounddevice  # type: ignore[import-not-found]
    except ImportError:
        raise AvatarError("--play-audio needs the sounddevice package (pip install sounddevice)") from None
    samples, rate = read_mono(path)
    return lambda: sounddevice.play(samples.astype("float32"), int(round(rate * speed)))
