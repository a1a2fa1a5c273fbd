"""``embody calibrate --robot NAME [--port DEVICE|sim]``: zero offsets and directions -> calibration file.

1. All servos torque off; you place the robot in its zero pose (the MJCF's zero: arms straight out to
   the sides for the OP3) and press Enter. The servo angles read now are the zero offsets.
2. Each joint (or those in ``--joints``) moves by a few degrees, one at a time, and you say whether it
   turned in the model's positive direction; "n" flips that joint's direction.
3. The file is written (default: next to the robot YAML); point the YAML at it with ``calibration:``.

``--yes`` answers every prompt with the default (pose in place, directions as configured), for scripts
and for the emulator; ``--flip`` flips the named joints without asking.
"""

from __future__ import annotations

import argparse
import math


def register(subparsers: argparse._SubParsersAction) -> None:
    from embody.commands._buses import PORT_HELP
    from embody.robot import robot_help

    p = subparsers.add_parser(
        "calibrate", help="record zero offsets and check directions -> calibration file"
    )
    p.add_argument("--robot", required=True, help=robot_help())
    p.add_argument("--port", action="append", default=None, metavar="DEVICE|sim|BUS=DEVICE",
                   help=PORT_HELP + " (default: the YAML's)")
    p.add_argument("--baud", type=int, default=None, help="baud rate (default: the robot's)")
    p.add_argument(
        "-o", "--output", default=None, help="calibration file (default: <robot>.calibration.yaml)"
    )
    p.add_argument("--joints", default=None, help="comma-separated joints to direction-check (default: all)")
    p.add_argument("--move-deg", type=float, default=5.0, help="size of the guided move (default 5 deg)")
    p.add_argument("--no-directions", action="store_true", help="record zero offsets only")
    p.add_argument("--flip", default="", help="comma-separated joints whose direction to flip, no prompt")
    p.add_argument("--yes", action="store_true", help="do not prompt: accept the pose and the directions")
    p.set_defaults(func=run)


def _ask(question: str, yes: bool) -> bool:
    if yes:
        return True
    try:
        answer = input(f"{question} [Y/n] ").strip().lower()
    except EOFError:
        from embody.errors import UsageError

        raise UsageError("no answer on stdin (use --yes to run without prompts)") from None
    return answer in ("", "y", "yes")


def run(args: argparse.Namespace) -> int:
    import contextlib
    from pathlib import Path

    from embody.commands._buses import parse_ports, start_emulators
    from embody.errors import CheckFailed, UsageError
    from embody.robot import load_robot
    from embody.servo.calibration import (
        Calibration,
        check_offsets,
        guided_move,
        now_note,
        record_zero_offsets,
        write_calibration,
    )
    from embody.stream.sinks import codecs_for

    robot = load_robot(args.robot)
    names = robot.joint_names
    flips = {n.strip() for n in args.flip.split(",") if n.strip()}
    chosen = [n.strip() for n in args.joints.split(",")] if args.joints else list(names)
    unknown = sorted((flips | set(chosen)) - set(names))
    if unknown:
        raise UsageError(f"unknown joint(s) {', '.join(unknown)} (robot {robot.name} has {', '.join(names)})")
    if not 0 < args.move_deg <= 20:
        raise UsageError(f"--move-deg must be in (0, 20], got {args.move_deg}")
    out = Path(args.output) if args.output else robot.path.with_name(f"{robot.name}.calibration.yaml")

    target = parse_ports(robot, args.port)
    sim = None
    if target.sim:
        sim, target = start_emulators(robot, args.robot, baudrate=args.baud)
    try:
        from embody.servo.bus import DynamixelBus

        # One bus per adapter: (the part of the robot on it, its port); a one-bus robot has one.
        parts = ([(robot.on_bus(name), dev) for name, dev in target.ports.items()] if target.ports
                 else [(robot, target.port)])
        port = target.text()
        with contextlib.ExitStack() as stack:
            on_bus = {}  # joint name -> (its bus, its codec)
            for part, dev in parts:
                codecs_part = codecs_for(part)
                bus = stack.enter_context(DynamixelBus(
                    dev,
                    int(args.baud or part.bus.baudrate),
                    float(part.bus.protocol),
                    {c.servo_id: j.model for c, j in zip(codecs_part, part.joints, strict=True)},
                ))
                bus.open()
                bus.check_models()
                bus.set_torque(False)
                on_bus.update({c.name: (bus, c) for c in codecs_part})
            codecs = [on_bus[n][1] for n in names]
            print(f"{len(codecs)} servos answer on {port}; torque is off.")
            if not _ask("Place the robot in its zero pose (see docs/hardware.md). Ready?", args.yes):
                raise CheckFailed("calibration cancelled: robot not in its zero pose")
            offsets = {}
            for part, _dev in parts:
                offsets.update(record_zero_offsets(on_bus[part.joints[0].name][0],
                                                   [on_bus[j.name][1] for j in part.joints]))
            offsets = {n: offsets[n] for n in names}
            check_offsets(robot, offsets)  # before any guided move: a wrong pose is not worth moving for
            directions = {c.name: c.direction for c in codecs}
            for name in flips:
                directions[name] = -directions[name]
            if not args.no_directions:
                import dataclasses

                coupled = {j.name for j in robot.joints if j.coupled}
                for c in codecs:
                    if c.name not in chosen or c.name in flips:
                        continue
                    if c.name in coupled:  # one servo of a differential moves both joints: no one-joint move
                        print(f"{c.name}: coupled joint, direction not checked (the coupling matrix sets it)")
                        continue
                    codec = dataclasses.replace(c, zero_offset=offsets[c.name], direction=directions[c.name])
                    moved = guided_move(on_bus[c.name][0], codec, math.radians(args.move_deg))
                    ok = _ask(
                        f"{c.name} (servo {c.servo_id}) turned {math.degrees(moved):+.1f} deg: in the "
                        "model's positive direction?",
                        args.yes,
                    )
                    if not ok:
                        directions[c.name] = -directions[c.name]
        cal = Calibration(robot.name, offsets, directions, now_note(port))
        write_calibration(cal, out)
    finally:
        if sim is not None:
            sim.close()
    print(f"wrote {out}: zero offsets and directions of {len(offsets)} joints")
    print(f"point {robot.path.name} at it with:  calibration: {out.name}")
    return 0
