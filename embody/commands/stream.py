"""``embody stream TRAJ.npz --robot NAME --port DEVICE|sim``: play a trajectory on servos at 30 Hz.

Only a trajectory `embody validate` passed for this robot and these settings is played (its verdict,
``embody.verdict``); ``--unvalidated`` overrides that after a confirmation on a real port, and the
telemetry header records it. The verdict and the port are checked before anything is sent.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time


def register(subparsers: argparse._SubParsersAction) -> None:
    from embody.commands._buses import FAULTS_HELP, PORT_HELP
    from embody.robot import robot_help

    p = subparsers.add_parser(
        "stream", help="stream a joint trajectory to Dynamixel servos (or the emulator)"
    )
    p.add_argument("trajectory", metavar="TRAJ.npz", help="trajectory file (names, positions rad, fps)")
    p.add_argument("--robot", required=True, help=robot_help())
    p.add_argument("--port", required=True, action="append", metavar="DEVICE|sim|BUS=DEVICE", help=PORT_HELP)
    p.add_argument("--baud", type=int, default=None, help="baud rate (default: the robot's)")
    p.add_argument("--telemetry", metavar="T.jsonl", default=None, help="write per-tick telemetry here")
    p.add_argument("--physics", action="store_true", help="with --port sim: couple the emulator to MuJoCo")
    p.add_argument("--faults", action="append", default=None, help=FAULTS_HELP)
    p.add_argument("--rate", type=float, default=None, help="tick rate in Hz (default: the robot's rate_hz)")
    p.add_argument("--no-soft-start", action="store_true", help="skip the ramp from the present pose")
    p.add_argument("--no-ramp", action="store_true", help="no ramp to rest after the last frame")
    p.add_argument(
        "--ramp-speed",
        type=float,
        default=0.25,
        help="soft start / ramp peak speed as a fraction of max velocity (default 0.25)",
    )
    p.add_argument(
        "--torque-at-exit",
        choices=("keep", "off"),
        default="keep",
        help="keep: servos hold the last goal; off: torque off at exit (default keep)",
    )
    p.add_argument(
        "--start-at",
        type=float,
        default=None,
        help="wall-clock time (Unix seconds, shared with the audio player) of frame 0",
    )
    p.add_argument(
        "--latency-offset-ms",
        type=float,
        default=0.0,
        help="send each goal this much before its frame time (servo lag), default 0",
    )
    p.add_argument("--audio", default=None, help="play this WAV on the same clock (needs sounddevice)")
    p.add_argument(
        "--latency-ms",
        type=float,
        default=None,
        help="adapter latency timer to assume (default: read from sysfs)",
    )
    p.add_argument("--no-configure", action="store_true", help="do not write servo registers at start-up")
    p.add_argument(
        "--realtime",
        type=int,
        nargs="?",
        const=50,
        default=None,
        metavar="PRIORITY",
        help="run the loop under SCHED_FIFO (default priority 50) with locked memory, if permitted",
    )
    p.add_argument(
        "--gains",
        default=None,
        metavar="P,I,D",
        help="position-loop gains, raw register values (default: the model's factory values)",
    )
    p.add_argument(
        "--torque-off",
        action="store_true",
        help="dry run on hardware: goals go to the bus but torque stays off (no tracking check)",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="play the trajectory at this fraction of its speed (e.g. 0.25 for a first run)",
    )
    p.add_argument(
        "--unvalidated",
        action="store_true",
        help="stream without a passing `embody validate` verdict (asks to confirm on a real port)",
    )
    p.add_argument("--yes", action="store_true", help="with --unvalidated: do not ask (scripts)")
    p.set_defaults(func=run)


def _validation(args: argparse.Namespace, robot, traj, gains, rate: float, target) -> dict:
    """The verdict check before anything moves; returns what the telemetry header records."""
    from embody import verdict
    from embody.errors import SafeAbort, UsageError

    run_settings = verdict.settings(gains, rate)
    try:
        found = verdict.check_verdict(args.trajectory, robot, traj, run_settings)
        return {"verdict": "passed", "validated_at": found.validated_at, "unvalidated": False,
                "settings": run_settings}
    except verdict.VerdictError as exc:
        if not args.unvalidated:
            raise
        reason = str(exc)
    where = target.text()
    if target.sim:
        confirmed = "not needed (--port sim)"
    elif args.yes:
        confirmed = "--yes"
    elif not sys.stdin.isatty():
        raise UsageError(
            f"--unvalidated on {where} asks for confirmation: run it in a terminal, or add --yes"
        )
    else:
        print(f"warning: {reason}", file=sys.stderr)
        answer = input(f"stream it to {where} anyway, through the safety gate only? [type yes] ")
        if answer.strip().lower() != "yes":
            raise SafeAbort("not confirmed: nothing was streamed")
        confirmed = "typed yes"
    print(f"warning: streaming UNVALIDATED ({reason.split(': ', 1)[-1].split(';')[0]})", file=sys.stderr)
    return {"verdict": None, "unvalidated": True, "reason": reason, "confirmed": confirmed,
            "settings": run_settings}


def _audio_hook(path: str):
    from embody.errors import EmbodyError

    try:
        import sounddevice  # type: ignore[import-not-found]
    except (ImportError, OSError) as exc:  # OSError: the package is there but PortAudio is not
        raise EmbodyError(f"--audio needs the sounddevice package and PortAudio ({exc})") from None
    import soundfile

    try:
        data, rate = soundfile.read(path, dtype="float32")
    except (RuntimeError, OSError) as exc:
        raise EmbodyError(f"{path}: cannot read audio ({exc})") from None
    channels = 1 if data.ndim == 1 else data.shape[1]
    try:
        sounddevice.check_output_settings(samplerate=rate, channels=channels)
    except Exception as exc:  # noqa: BLE001 - sounddevice.PortAudioError and ValueError
        raise EmbodyError(f"--audio {path}: no usable output device ({exc})") from None
    return lambda: sounddevice.play(data, rate)


def run(args: argparse.Namespace) -> int:
    from embody.commands._buses import parse_faults, parse_ports, start_emulators
    from embody.errors import EmbodyError, SafeAbort, UsageError
    from embody.robot import load_robot
    from embody.stream import Streamer, StreamOptions, Telemetry, Thresholds, plan_frames
    from embody.stream.sinks import sink_for
    from embody.trajectory import load_trajectory

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s", stream=sys.stderr)
    if args.port != ["sim"] and (args.physics or args.faults):
        raise UsageError("--physics and --faults only apply with --port sim")
    if not 0 < args.ramp_speed <= 1:
        raise UsageError(f"--ramp-speed must be in (0, 1], got {args.ramp_speed}")
    if args.realtime is not None and not 1 <= args.realtime <= 99:
        raise UsageError(f"--realtime priority must be 1..99, got {args.realtime}")
    robot = load_robot(args.robot)
    target = parse_ports(robot, args.port)
    faults = parse_faults(robot, args.faults)
    traj = load_trajectory(args.trajectory)
    rate = float(args.rate or robot.rate_hz)
    if not rate > 0:
        raise UsageError(f"--rate must be positive, got {rate}")
    from embody.robot import parse_gains_option

    robot = robot.with_gains(parse_gains_option(args.gains))  # validation must use the same override
    gains = robot.gains_override
    if not 0 < args.speed <= 1:
        raise UsageError(f"--speed must be in (0, 1], got {args.speed}")
    validated = traj  # the file's content, as `embody validate` saw it (before --speed)
    if args.speed != 1.0:
        from embody.trajectory import Trajectory

        traj = Trajectory(traj.names, traj.positions, traj.fps * args.speed)
    frames = plan_frames(traj, robot.joint_names, robot.rest, rate)
    on_start = _audio_hook(args.audio) if args.audio else None
    start_at = args.start_at
    if start_at is not None and start_at < time.time() - 3600:
        raise UsageError(f"--start-at {start_at} is more than an hour in the past (Unix seconds expected)")
    validation = _validation(args, robot, validated, gains, rate, target)

    # A real-time stream gets a real-time emulator (it stands in for servo hardware, which answers
    # whatever the host is doing), one priority below: the emulator asks for it for its own server thread.
    sim_rt = max(1, args.realtime - 1) if args.realtime is not None else False
    sim = None
    if target.sim:
        sim, target = start_emulators(robot, args.robot, baudrate=args.baud, physics=args.physics,
                                      faults=faults, realtime=sim_rt)
    try:
        port = target.describe()
        sink = sink_for(
            robot,
            target.port,
            target.ports,
            baudrate=args.baud,
            latency_ms=args.latency_ms,
            configure=not args.no_configure,
            torque=not args.torque_off,
            gains=gains,
            rate_hz=rate,
        )
        if args.no_configure:
            print("profile: not configured (--no-configure): the servos keep their own registers",
                  file=sys.stderr)
        else:
            for line in sink.profile_policy:
                print(f"profile: {line}", file=sys.stderr)
        thresholds = Thresholds.from_mapping(robot.monitoring)
        if args.torque_off:  # the servos do not follow, so tracking error means nothing
            import dataclasses
            import math

            thresholds = dataclasses.replace(thresholds, max_tracking_error=math.inf)
        header = {"names": list(robot.joint_names), "rate_hz": rate, "robot": robot.name, "port": port,
                  "baud": sink.bus.baudrate, "torque_off": args.torque_off, "speed": args.speed,
                  "gains": {j.name: robot.effective_gains(j) or "factory" for j in robot.joints},
                  "validation": validation}
        options = StreamOptions(
            rate_hz=rate,
            soft_start=not args.no_soft_start,
            end_ramp=not args.no_ramp,
            ramp_speed=args.ramp_speed,
            torque_off_at_exit=args.torque_at_exit == "off",
            start_at=start_at,
            latency_offset=args.latency_offset_ms / 1000.0,
            on_start=on_start,
            thresholds=thresholds,
        )
        streamer = Streamer.for_robot(sink, robot, options, Telemetry(args.telemetry, header))
        if args.realtime is not None:  # after the emulator started: it must not inherit the priority
            from embody.stream.realtime import request_realtime

            granted, line = request_realtime(args.realtime)
            if granted and sim is not None and sim.realtime:
                line += "; emulator real-time too"
            print(f"scheduling: {line}", file=sys.stderr)
        try:
            summary = streamer.run(frames)
        except SafeAbort:
            print(streamer.tel.summary.human(rate), file=sys.stderr)
            raise
        except EmbodyError as exc:  # bad port or configuration (exit 2): nothing moved, nothing to keep
            if exc.exit_code == 2:
                streamer.tel.discard()
            raise
        print(summary.human(rate))
        if sink.bus.latency is not None and sink.bus.latency.warning:
            print(f"note: {sink.bus.latency.warning}", file=sys.stderr)
        return 0
    finally:
        if sim is not None:
            sim.close()
