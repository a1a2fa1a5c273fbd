"""``embody servo status|torque-off|reboot|clear --robot R --port P [--ids ...]``: after a fault abort.

``status`` reads each servo's torque, temperature, supply voltage, load/current and hardware error
bits (exit 1 when one is silent or reports an error); ``torque-off`` relaxes the robot (support it
first); ``reboot`` restarts the servos (Protocol 2.0: torque comes back off, a latched hardware error
is cleared); ``clear`` reboots only the servos that report a hardware error and reads them again
(exit 1 when an error stays: the cause is still there); ``power-on`` asks the OP3's OpenCR (id 200) to
switch the servos' power on, as ROBOTIS' op3_manager does at start-up, then pings them.
"""

from __future__ import annotations

import argparse

ACTIONS = ("status", "torque-off", "reboot", "clear", "power-on")
#: The OP3's OpenCR (its OP3 firmware) sits on the servo bus as this id and switches the servos' power
#: with this register: ROBOTIS' op3_manager writes 1 there, up to 5 tries, then waits 100 ms.
OPENCR_ID = 200
OPENCR_DXL_POWER = 24


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("servo", help="read servo status, relax, reboot or clear hardware errors")
    p.add_argument("action", choices=ACTIONS)
    p.add_argument("--robot", required=True, help="robot name or YAML path (ids, models, bus)")
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=int, help="baud rate (default: the robot's)")
    p.add_argument("--ids", help="only these servo ids, e.g. 1..6 or 3,5 (default: all of the robot's)")
    p.add_argument("--latency-ms", type=float, help="adapter latency timer to assume (default: sysfs)")
    from embody.commands.scan import add_bus_argument

    add_bus_argument(p)
    p.add_argument("--controller-id", type=int, default=OPENCR_ID,
                   help=f"power-on: the OpenCR's id on the bus (default {OPENCR_ID})")
    p.set_defaults(func=run)


def _bus(args, robot, ids):
    from embody.servo.bus import DynamixelBus

    models = {j.servo_id: j.model for j in robot.joints if j.servo_id in ids}
    bus = DynamixelBus(args.port, args.baud or robot.bus.baudrate, robot.bus.protocol, models,
                       latency_ms=args.latency_ms)  # fmt: skip
    bus.open(probe=False)
    return bus


def _ids(args, robot) -> list[int]:
    from embody.errors import UsageError
    from embody.servo.scan import parse_ids

    known = [j.servo_id for j in robot.joints]
    if not args.ids:
        return known
    try:
        ids = parse_ids(args.ids)
    except ValueError as exc:
        raise UsageError(f"--ids: {exc}") from None
    unknown = sorted(set(ids) - set(known))
    if unknown:
        raise UsageError(f"--ids: {robot.name} has no servo id(s) {unknown} (its ids: {sorted(known)})")
    return ids


def _status(bus, robot, ids) -> tuple[list[tuple[str, ...]], int]:
    from embody.servo.bus import describe_hw_error

    rows = [("id", "joint", "torque", "temp", "voltage", "load/current", "hardware error")]
    bad = 0
    names = {j.servo_id: j.name for j in robot.joints}
    for sid in ids:
        if bus.ping(sid) is None:
            rows.append((str(sid), names[sid], "-", "-", "-", "-", "does not answer"))
            bad += 1
            continue
        table = bus.tables[sid]
        torque, err = bus.read_raw(sid, "Torque_Enable")
        temp = bus.read_raw(sid, "Present_Temperature")[0]
        volts = bus.read_raw(sid, "Present_Input_Voltage")[0]
        if volts is None:
            volts = bus.read_raw(sid, "Present_Voltage")[0]
        if "Present_Current" in table:
            raw = bus.read_raw(sid, "Present_Current")[0]
            load = "-" if raw is None else f"{raw * (table.current_unit_ma or 1):.0f} mA"
        else:
            raw = bus.read_raw(sid, "Present_Load")[0]
            load = "-" if raw is None else _load(raw, bus.protocol)
        if bus.protocol >= 2.0:
            bits = bus.read_raw(sid, "Hardware_Error_Status")[0] or 0
        else:
            bits = err & 0x7F
        bad += bool(bits)
        rows.append((str(sid), names[sid], {0: "off", 1: "on"}.get(torque, "-"),
                     "-" if temp is None else f"{temp} C", "-" if volts is None else f"{volts / 10:.1f} V",
                     load, describe_hw_error(bits, bus.protocol) if bits else "-"))  # fmt: skip
    return rows, bad


def _load(raw: int, protocol: float) -> str:
    if protocol < 2.0:  # bits 0..9 magnitude in 0.1 %, bit 10 direction
        raw = -(raw & 0x3FF) if raw & 0x400 else raw & 0x3FF
    return f"{raw / 10:.1f} %"


def run(args: argparse.Namespace) -> int:
    from embody.commands.scan import _format, one_bus
    from embody.errors import UsageError
    from embody.robot import load_robot
    from embody.servo.bus import ServoError

    robot = one_bus(load_robot(args.robot), args.bus)
    ids = _ids(args, robot)
    bus = _bus(args, robot, ids)
    try:
        if args.action == "status":
            rows, bad = _status(bus, robot, ids)
            print(_format(rows))
            if bad:
                print(f"{bad} servo(s) silent or reporting an error: see docs/hardware.md, "
                      "'After an abort'")
            return 1 if bad else 0
        if args.action == "torque-off":
            failed = bus.torque_off_best_effort()
            print(f"torque off: {len(ids) - len(failed)} of {len(ids)} servos"
                  + (f"; no answer from {', '.join(map(str, failed))}" if failed else ""))
            return 1 if failed else 0
        if args.action == "power-on":
            return _power_on(bus, args.controller_id, ids)
        if bus.protocol < 2.0:
            raise UsageError("Protocol 1.0 servos have no reboot instruction: switch the bus power off "
                             "and on to clear their errors")
        targets = ids if args.action == "reboot" else sorted(bus.read_hardware_errors_best_effort(ids))
        if not targets:
            print("no servo reports a hardware error: nothing to clear")
            return 0
        failed = []
        for sid in targets:
            try:
                bus.reboot(sid)
            except ServoError as exc:
                failed.append(f"{sid} ({str(exc).split(': ', 1)[-1]})")
        bus.wait_for(targets)
        left = bus.read_hardware_errors_best_effort(targets)
        print(f"rebooted {len(targets) - len(failed)} servo(s): {', '.join(map(str, targets))}; "
              "torque is off")
        for sid, bits in sorted(left.items()):
            print(f"servo {sid} still reports {_hw(bits)}: the cause is still there (see docs/hardware.md)")
        if failed:
            print(f"reboot failed for {', '.join(failed)}")
        return 1 if failed or left else 0
    finally:
        bus.close()


def _power_on(bus, controller: int, ids: list[int]) -> int:
    """Write 1 to the OpenCR's Dynamixel-power register, then wait for the servos to answer."""
    import time

    from dynamixel_sdk import COMM_SUCCESS

    result = error = None
    for _ in range(5):
        result, error = bus._setup_try(bus.ph.write1ByteTxRx, controller, OPENCR_DXL_POWER, 1)  # noqa: SLF001
        if result == COMM_SUCCESS:
            break
    if result != COMM_SUCCESS or error:
        why = bus.ph.getTxRxResult(result) if result != COMM_SUCCESS else bus.ph.getRxPacketError(error)
        print(f"power-on: the OpenCR (id {controller}) did not accept it ({why.split('] ')[-1]}); is it on, "
              "with the OP3 firmware, at this baud rate?")
        return 1
    time.sleep(0.1)
    silent = bus.wait_for(ids)
    print(f"power-on: servo power on; {len(ids) - len(silent)} of {len(ids)} servos answer"
          + (f" (silent: {', '.join(map(str, silent))})" if silent else ""))
    return 1 if silent else 0


def _hw(bits: int) -> str:
    from embody.servo.bus import describe_hw_error

    return describe_hw_error(bits)
