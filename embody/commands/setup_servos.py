"""``embody setup-servos --robot R --port P``: give a box of new servos the ids, baud and return delay
of the robot YAML, one servo at a time (LeRobot's setup-motors).

For each joint (or only ``--joint J``): connect that one servo alone to the adapter, press Enter; the
bus is swept (every baud rate, both protocols, the robot's first; it stops at the first baud rate
where a servo answers) for the single servo that answers, its model is checked
against the YAML, and after a confirmation (``--yes`` skips it) torque goes off and Return_Delay_Time
0, ID and Baud_Rate are written, in that order (the servo stops hearing the old baud rate last). It is
then pinged at its new id and baud. Exit 1 when a servo could not be set up, 0 when all were.
"""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("setup-servos", help="set new servos' id, baud and return delay, one at a time")
    p.add_argument("--robot", required=True, help="robot name or YAML path (ids, models, bus)")
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0")
    p.add_argument("--joint", action="append", help="only this joint (repeatable; default: all, in order)")
    p.add_argument("--baud", help="baud rates to look for the servo at (default: all standard ones)")
    p.add_argument("--latency-ms", type=float, help="adapter latency timer to assume (default: sysfs)")
    p.add_argument("--yes", action="store_true", help="no questions: the right servo is connected (scripts)")
    from embody.commands.scan import add_bus_argument

    add_bus_argument(p)
    p.set_defaults(func=run)


def _ask(prompt: str) -> str:
    try:
        return input(prompt).strip().lower()
    except EOFError:
        return "q"


def _find_one(args, robot):
    """The one servo on the bus; (servo, None) or (None, why not)."""
    from embody.commands.scan import sweep_options
    from embody.servo.scan import sweep

    opts = argparse.Namespace(baud=args.baud, protocol=None, ids=None)
    bauds, protocols, ids = sweep_options(opts, robot)
    found = sweep(args.port, bauds, protocols, ids, args.latency_ms, first_only=True)
    if not found:
        return None, "no servo answers (check the cable and that the bus has power)"
    if len(found) > 1:
        seen = ", ".join(f"id {f.id} at {f.baud}" for f in found)
        return None, f"more than one servo answers ({seen}): connect only the one to set up"
    return found[0], None


def setup_one(args, robot, joint) -> str | None:
    """Set up the servo for ``joint``; None when done, else why not."""
    from embody.servo import tables as T
    from embody.servo.bus import DynamixelBus

    found, why = _find_one(args, robot)
    if found is None:
        return why
    model = T.canonical_model(joint.model)
    if model not in T.models_with_number(found.model_number):
        seen = found.model or f"model {found.model_number}"
        return f"the connected servo is {seen}, {joint.name} needs {model}"
    if found.protocol != robot.bus.protocol:
        return (f"the servo speaks Protocol {found.protocol:.1f}, the bus {robot.bus.protocol:.1f}: switch "
                "its firmware protocol with Dynamixel Wizard first")
    baud = int(robot.bus.baudrate)
    plan = f"id {found.id} -> {joint.servo_id}, {found.baud} -> {baud} baud, return delay -> 0"
    if not args.yes and _ask(f"{joint.name}: {found.model} found; set {plan}? [y/N] ") not in ("y", "yes"):
        return "skipped"
    bus = DynamixelBus(args.port, found.baud, found.protocol, {found.id: model}, latency_ms=args.latency_ms)
    bus.open(probe=False)
    try:
        bus.write(found.id, "Torque_Enable", 0)  # EEPROM is locked while torque is on
        bus.write_if_different(found.id, "Return_Delay_Time", 0)
        if found.id != joint.servo_id:
            bus.write(found.id, "ID", joint.servo_id)
        bus.tables[joint.servo_id] = bus.tables[found.id]
        value = T.baud_value(baud, robot.bus.protocol)
        if found.baud != baud:
            bus.write(joint.servo_id, "Baud_Rate", value)
    finally:
        bus.close()
    check = DynamixelBus(args.port, baud, robot.bus.protocol, {joint.servo_id: model},
                         latency_ms=args.latency_ms)
    check.open(probe=False)
    try:
        if check.ping(joint.servo_id) is None:
            return f"the servo does not answer at id {joint.servo_id}, {baud} baud after the change"
        rdt = check.read(joint.servo_id, "Return_Delay_Time")
    finally:
        check.close()
    print(f"{joint.name}: servo {joint.servo_id} set ({model}, {baud} baud, return delay {2 * rdt} us)")
    return None


def run(args: argparse.Namespace) -> int:
    from embody.commands.scan import one_bus
    from embody.errors import UsageError
    from embody.robot import load_robot
    from embody.servo.bus import ServoError

    robot = one_bus(load_robot(args.robot), args.bus)
    joints = robot.joints
    if args.joint:
        unknown = [j for j in args.joint if j not in robot.joint_names]
        if unknown:
            raise UsageError(f"--joint {', '.join(unknown)}: not a joint of {robot.name} "
                             f"({', '.join(robot.joint_names)})")
        joints = [robot.joint(j) for j in args.joint]
    if not args.yes and not sys.stdin.isatty():
        raise UsageError("setup-servos asks before each servo: run it in a terminal, or add --yes")
    failed = []
    for joint in joints:
        if not args.yes:
            answer = _ask(f"connect ONLY the servo for {joint.name} (id {joint.servo_id}, {joint.model}) to "
                          f"{args.port}, power the bus, then press Enter (s: skip, q: quit) ")
            if answer == "q":
                failed.append(f"{joint.name}: not done (quit)")
                break
            if answer == "s":
                failed.append(f"{joint.name}: skipped")
                continue
        try:
            why = setup_one(args, robot, joint)
        except ServoError as exc:
            why = str(exc)
        if why:
            print(f"{joint.name}: not set up: {why}")
            failed.append(f"{joint.name}: {why}")
    if failed:
        print(f"{len(failed)} of {len(joints)} servo(s) not set up; run again with --joint for those")
        return 1
    print(f"all {len(joints)} servo(s) set up; check the whole bus: embody scan --robot {robot.name} "
          f"--port {args.port}")
    return 0
