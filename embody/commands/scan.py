"""``embody scan --port P [--robot R]``: find every servo on a bus, at any baud rate and protocol.

Lists id, model, firmware, baud, protocol, return delay, operating mode, voltage, temperature and
hardware errors; exit 1 when nothing answered. With ``--robot``, a table of each configured joint
against what answered: missing, wrong model, baud, protocol or mode, a hardware error, and servos the
robot lacks (extra; ``--ignore-ids`` leaves out devices such as the OP3's OpenCR); exit 1 when
anything does not match, 0 when all do. ``--json`` prints the same as one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("scan", help="find the servos on a bus (all baud rates and protocols)")
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0")
    p.add_argument("--robot", help="compare with this robot (name or YAML path); exit 1 on a mismatch")
    p.add_argument("--baud", help="baud rates to sweep, comma separated (default: 57600, 1M, 2M, 3M, 4M, "
                                  "115200, 9600; with --robot its own first)")
    p.add_argument("--protocol", choices=("1", "2", "1.0", "2.0"), help="only this protocol (default both)")
    p.add_argument("--ids", help="ids to ping, e.g. 1..20 (default 0..252)")
    p.add_argument("--ignore-ids", help="with --robot: devices to leave out of the comparison, e.g. 200 "
                                        "(the OP3's OpenCR answers on the same bus)")
    p.add_argument("--latency-ms", type=float, help="adapter latency timer to assume (default: sysfs)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    add_bus_argument(p)
    p.set_defaults(func=run)


def add_bus_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bus", help="for a robot with several buses (`buses:` in its YAML): the one on --port")


def one_bus(robot, bus: str | None):
    """The part of ``robot`` on the bus the port is: the robot itself, or for a multi-bus robot the
    named bus (``RobotSpec.on_bus``); bring-up talks to one adapter at a time."""
    from embody.errors import UsageError

    if not robot.buses:
        if bus is not None:
            raise UsageError(f"--bus {bus}: robot {robot.name} has one bus")
        return robot
    if bus not in robot.buses:
        raise UsageError(f"robot {robot.name} has {len(robot.buses)} buses: give --bus "
                         f"({', '.join(robot.buses)})" if bus is None else
                         f"--bus {bus}: not a bus of {robot.name} ({', '.join(robot.buses)})")
    return robot.on_bus(bus)


def sweep_options(args: argparse.Namespace, robot=None) -> tuple[list[int], list[float], list[int]]:
    """(bauds, protocols, ids) from --baud/--protocol/--ids; the robot's own baud and protocol first."""
    from embody.errors import UsageError
    from embody.servo.scan import PROTOCOLS, STANDARD_BAUDS

    try:
        bauds = [int(b) for b in args.baud.split(",") if b.strip()] if args.baud else list(STANDARD_BAUDS)
    except ValueError:
        raise UsageError(f"--baud {args.baud!r}: expected baud rates like 57600,1000000") from None
    if not bauds or any(b <= 0 for b in bauds):
        raise UsageError(f"--baud {args.baud!r}: expected positive baud rates")
    protocols = [float(args.protocol)] if args.protocol else list(PROTOCOLS)
    if robot is not None:
        if not args.baud and robot.bus.baudrate in bauds:
            bauds.remove(robot.bus.baudrate)
            bauds.insert(0, robot.bus.baudrate)
        protocols.sort(key=lambda p: p != robot.bus.protocol)
    ids = _parse(args.ids, "--ids") if args.ids else list(range(253))
    return bauds, protocols, ids


def _parse(text: str, option: str) -> list[int]:
    from embody.errors import UsageError
    from embody.servo.scan import parse_ids

    try:
        return parse_ids(text)
    except ValueError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _mode(f) -> str:
    from embody.servo.scan import MODES

    return "-" if f.mode is None else MODES.get(f.mode, str(f.mode))


def _cell(value, fmt: str = "{}") -> str:
    return "-" if value is None else fmt.format(value)


def servo_table(found) -> str:
    rows = [("id", "model", "firmware", "protocol", "baud", "return delay", "mode", "voltage", "temp",
             "hardware error")]
    for f in found:
        rows.append((str(f.id), f.model or f"unknown ({f.model_number})", _cell(f.firmware),
                     f"{f.protocol:.1f}", str(f.baud), _cell(f.return_delay_us, "{} us"), _mode(f),
                     _cell(f.voltage_v, "{:.1f} V"), _cell(f.temperature_c, "{} C"),
                     f.hw_error_text or "-"))  # fmt: skip
    return _format(rows)


def _format(rows) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def compare_table(rows) -> str:
    out = [("joint", "id", "expected", "found", "status")]
    for r in rows:
        found = "-" if r.found is None else f"{r.found.model or r.found.model_number} @ {r.found.baud}"
        out.append((r.joint or "-", str(r.id), r.expected_model or "-", found, r.status))
    return _format(out)


def run(args: argparse.Namespace) -> int:
    from embody.robot import load_robot
    from embody.servo.scan import compare, sweep

    robot = one_bus(load_robot(args.robot), args.bus) if args.robot else None
    bauds, protocols, ids = sweep_options(args, robot)
    quiet = args.json

    def step(protocol, baud):
        if not quiet:
            print(f"scanning {args.port}: Protocol {protocol:.1f} at {baud} baud ...", file=sys.stderr,
                  flush=True)

    found = sweep(args.port, bauds, protocols, ids, args.latency_ms, on_step=step)
    ignored = set(_parse(args.ignore_ids, "--ignore-ids")) if args.ignore_ids else set()
    rows = compare(robot, [f for f in found if f.id not in ignored]) if robot is not None else []
    ok = bool(found) and all(not r.problems for r in rows)
    if args.json:
        doc = {"port": args.port, "bauds": bauds, "protocols": protocols,
               "servos": [f.as_dict() for f in found]}  # fmt: skip
        if robot is not None:
            doc.update(robot=robot.name, rows=[r.as_dict() for r in rows], ok=ok)
        print(json.dumps(doc, indent=2))
    else:
        swept = f"{', '.join(map(str, bauds))} baud, Protocol {', '.join(f'{p:.1f}' for p in protocols)}"
        print(servo_table(found) if found else f"no servo answered on {args.port} ({swept}): check power "
              "(the bus needs its own supply, not USB) and the cable")  # fmt: skip
        if robot is not None:
            print()
            print(compare_table(rows))
            bad = sum(bool(r.problems) for r in rows)
            print(f"{robot.name}: all {len(robot.joints)} servos match" if ok else
                  f"{robot.name}: {bad} mismatch(es); `embody setup-servos --robot {robot.name} --port "
                  f"{args.port}` sets id, baud and return delay, `embody servo clear` clears hardware errors")
    return 0 if ok else 1
