"""``embody exercise --robot R --port P --joint J``: a safe first motion on one joint, and how well it
tracked.

A slow, small sine (default 10 deg, 4 s period, 2 cycles) on one joint around its rest angle, faded in
and out so it starts and ends at rest; every other joint holds its rest pose. The trajectory is
validated in MuJoCo like any other (exit 1 if it fails, nothing moves) and streamed through the same
gate, monitor and soft start as `embody stream`. Afterwards the goal and the position read back are
compared: the lag (ticks) that best aligns them, and the max and RMS error after that lag.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np


def register(subparsers: argparse._SubParsersAction) -> None:
    from embody.commands._buses import FAULTS_HELP, PORT_HELP

    p = subparsers.add_parser("exercise", help="a slow small sine on one joint from rest; reports tracking")
    p.add_argument("--robot", required=True, help="robot name or YAML path")
    p.add_argument("--port", required=True, action="append", metavar="DEVICE|sim|BUS=DEVICE", help=PORT_HELP)
    p.add_argument("--joint", required=True, help="the joint to move")
    p.add_argument("--amplitude-deg", type=float, default=10.0, help="sine amplitude (default 10 deg)")
    p.add_argument("--period-s", type=float, default=4.0, help="sine period (default 4 s)")
    p.add_argument("--cycles", type=int, default=2, help="number of periods (default 2)")
    p.add_argument("--baud", type=int, help="baud rate (default: the robot's)")
    p.add_argument("--telemetry", metavar="T.jsonl", help="keep the stream telemetry here")
    p.add_argument("--physics", action="store_true", help="with --port sim: couple the emulator to MuJoCo")
    p.add_argument("--faults", action="append", help=FAULTS_HELP)
    p.set_defaults(func=run)


def sine_trajectory(robot, joint: str, amplitude: float, period: float, cycles: int):
    """Rest pose everywhere; ``joint`` = rest + A sin(2 pi t / T), faded in and out over one period,
    with A cut to stay 2 degrees inside the joint's limits."""
    from embody.errors import UsageError
    from embody.trajectory import Trajectory

    j = robot.joint(joint)
    room = min(j.rest - j.lower, j.upper - j.rest) - math.radians(2.0)
    if room <= 0:
        raise UsageError(f"--joint {joint}: its rest angle lies on its limits; nothing to exercise")
    amp = min(amplitude, room)
    rate = robot.rate_hz
    t = np.arange(int(round(cycles * period * rate)) + 1) / rate
    fade = np.clip(np.minimum(t, t[-1] - t) / (period / 2), 0.0, 1.0)
    fade = 0.5 - 0.5 * np.cos(math.pi * fade)
    pos = np.tile(robot.rest, (len(t), 1))
    pos[:, robot.index(joint)] = j.rest + amp * fade * np.sin(2 * math.pi * t / period)
    names = robot.joint_names
    held = [k for k, n in enumerate(names) if n in robot.standing_pose]
    for k in held:
        pos[:, k] = robot.standing_pose[names[k]]
    return Trajectory(names, pos, rate), amp


def tracking(ticks: list[dict], index: int, rate: float) -> dict:
    """Goal vs read-back position of one joint over the ticks: best lag, max and RMS error (deg)."""
    goal = np.array([t["goal"][index] for t in ticks])
    present = np.array([np.nan if t["present"] is None else t["present"][index] for t in ticks])
    best = None
    for lag in range(0, 11):  # the read in tick k reflects goals up to k - 1, and the servo lags
        err = present[lag:] - goal[: len(goal) - lag]
        err = err[np.isfinite(err)]
        if err.size and (best is None or np.sqrt(np.mean(err**2)) < best[1]):
            best = (lag, float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err))))
    if best is None:
        return {"lag_ticks": None, "rms_deg": None, "max_deg": None}
    lag, rms, worst = best
    return {"lag_ticks": lag, "lag_ms": round(1000 * lag / rate, 1),
            "rms_deg": round(math.degrees(rms), 3), "max_deg": round(math.degrees(worst), 3)}


def run(args: argparse.Namespace) -> int:
    from embody.commands._buses import check_target, parse_faults, parse_ports, start_emulators
    from embody.errors import CheckFailed, EmbodyError, UsageError
    from embody.robot import load_robot
    from embody.stream import Streamer, StreamOptions, Telemetry, Thresholds, plan_frames
    from embody.stream.sinks import sink_for
    from sim.validate import format_table, validate

    if args.port != ["sim"] and (args.physics or args.faults):
        raise UsageError("--physics and --faults only apply with --port sim")
    if not 0 < args.amplitude_deg <= 45 or not 1 <= args.period_s <= 60 or not 1 <= args.cycles <= 20:
        raise UsageError("--amplitude-deg must be in (0, 45], --period-s in [1, 60], --cycles in [1, 20]")
    robot = load_robot(args.robot)
    target = parse_ports(robot, args.port)
    faults = parse_faults(robot, args.faults)
    if args.joint not in robot.joint_names:
        raise UsageError(f"--joint {args.joint}: not a joint of {robot.name} "
                         f"({', '.join(robot.joint_names)})")
    if args.joint in robot.standing_pose:
        raise UsageError(f"--joint {args.joint}: held by {robot.name}'s standing pose (it carries the robot)")
    check_target(robot, target, args.baud)  # before the validation: a wrong port or baud fails at once
    traj, amp = sine_trajectory(robot, args.joint, math.radians(args.amplitude_deg), args.period_s,
                                args.cycles)
    report = validate(robot, traj, source=f"exercise {args.joint}")
    if not report.passed:
        print(format_table(report))
        raise CheckFailed(f"the exercise of {args.joint} fails validation; nothing moved")
    print(f"exercise: {args.joint} +-{math.degrees(amp):.1f} deg, period {args.period_s:g} s, "
          f"{args.cycles} cycle(s), {traj.duration_s:.1f} s; validated in MuJoCo", file=sys.stderr)
    rate = float(robot.rate_hz)
    sim = None
    if target.sim:
        sim, target = start_emulators(robot, args.robot, baudrate=args.baud, physics=args.physics,
                                      faults=faults)
    with tempfile.TemporaryDirectory() as tmp:
        tel_path = Path(args.telemetry) if args.telemetry else Path(tmp) / "exercise.jsonl"
        try:
            port = target.describe()
            sink = sink_for(robot, target.port, target.ports, baudrate=args.baud, rate_hz=rate)
            header = {"names": robot.joint_names, "rate_hz": rate, "robot": robot.name, "port": port,
                      "baud": sink.bus.baudrate, "exercise": {"joint": args.joint, "amplitude_deg":
                      round(math.degrees(amp), 3), "period_s": args.period_s, "cycles": args.cycles},
                      "validation": {"verdict": "passed", "unvalidated": False}}  # fmt: skip
            options = StreamOptions(rate_hz=rate, thresholds=Thresholds.from_mapping(robot.monitoring))
            streamer = Streamer.for_robot(sink, robot, options, Telemetry(tel_path, header))
            try:
                summary = streamer.run(plan_frames(traj, robot.joint_names, robot.rest, rate))
            except EmbodyError as exc:  # refused before anything moved (port, servos): keep no file
                if exc.exit_code == 2:
                    streamer.tel.discard()
                raise
        finally:
            if sim is not None:
                sim.close()
        ticks = [json.loads(line) for line in tel_path.read_text().splitlines() if '"tick"' in line[:8]]
    print(summary.human(rate))
    result = tracking(ticks, robot.index(args.joint), rate)
    if result["rms_deg"] is None:
        print(f"tracking of {args.joint}: no position was read back")
        return 1
    print(f"tracking of {args.joint}: lag {result['lag_ticks']} ticks ({result['lag_ms']:g} ms), "
          f"error after the lag rms {result['rms_deg']:.2f} deg, max {result['max_deg']:.2f} deg")
    return 0
