"""Find servos on a bus: sweep baud rates and protocols, ping, read what a lab needs to know.

Dynamixel Wizard's scan, through dynamixel-sdk: Protocol 2.0 uses one broadcast ping per baud rate
(every servo answers in id order), Protocol 1.0 pings each id. Each servo found is then asked for its
firmware, return delay, operating mode, supply voltage, temperature and hardware error bits (named
registers of ``embody.servo.tables``). :func:`compare` sets the result against a robot description.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

from dynamixel_sdk import COMM_SUCCESS

from embody.servo import tables as T
from embody.servo.bus import DynamixelBus, PortOpenError, ServoError, describe_hw_error

#: Swept when no --baud is given: the factory rate first, then the fast ones robots use.
STANDARD_BAUDS = (57600, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 115200, 9600)
PROTOCOLS = (2.0, 1.0)
MODES = {0: "current", 1: "velocity", 3: "position", 4: "extended position", 5: "current-based position",
         16: "PWM"}
POSITION_MODE = 3


@dataclass
class FoundServo:
    """One servo that answered a ping, and what it said about itself (None: unreadable / no register)."""

    id: int
    protocol: float
    baud: int
    model_number: int
    model: str | None
    firmware: int | None = None
    return_delay_us: int | None = None
    mode: int | None = None
    voltage_v: float | None = None
    temperature_c: int | None = None
    hw_error: int | None = None  # raw bits (P2.0 Hardware_Error_Status, P1.0 status error byte)
    hw_error_text: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def _table(model_number: int, protocol: float) -> T.ControlTable | None:
    try:
        model, _ = T.model_from_number(model_number)
        table = T.table_for(model, protocol)
    except KeyError:
        return None
    return table if table.model_number == model_number else None


def _describe(bus: DynamixelBus, found: FoundServo) -> None:
    table = _table(found.model_number, found.protocol)
    if table is None:
        return
    bus.tables[found.id] = table
    found.model = table.model
    found.firmware, err = bus.read_raw(found.id, "Firmware_Version")
    rdt, _ = bus.read_raw(found.id, "Return_Delay_Time")
    found.return_delay_us = None if rdt is None else 2 * rdt
    found.mode, _ = bus.read_raw(found.id, "Operating_Mode")
    volts = bus.read_raw(found.id, "Present_Input_Voltage")[0]
    if volts is None:
        volts = bus.read_raw(found.id, "Present_Voltage")[0]
    found.voltage_v = None if volts is None else volts / 10.0
    found.temperature_c, _ = bus.read_raw(found.id, "Present_Temperature")
    if found.protocol >= 2.0:
        found.hw_error, _ = bus.read_raw(found.id, "Hardware_Error_Status")
    else:
        found.hw_error = err & 0x7F
    if found.hw_error:
        found.hw_error_text = describe_hw_error(found.hw_error, found.protocol)


def probe(port: str, baud: int, protocol: float, ids: Iterable[int] = range(253),
          latency_ms: float | None = None) -> list[FoundServo]:
    """Every servo answering at this baud rate and protocol, described; [] when none does."""
    wanted = set(ids)
    bus = DynamixelBus(port, baud, protocol, {}, latency_ms=latency_ms)
    bus.open(probe=False)
    try:
        if protocol >= 2.0:
            with bus._setup_transfer():  # noqa: SLF001 - the SDK's broadcast ping waits its own timeout
                data, result = bus._io(bus.ph.broadcastPing)  # noqa: SLF001
            numbers = {i: int(v[0]) for i, v in data.items() if i in wanted} if result == COMM_SUCCESS else {}
            # A reply lost in the chain of answers: where some servos did answer at this baud rate, ask
            # the silent ones of a short explicit id list once more, singly (253 ids would take seconds).
            if numbers and len(wanted) <= 32:
                for i in sorted(wanted - set(numbers)):
                    number = bus.ping(i)
                    if number is not None:
                        numbers[i] = number
        else:
            numbers = bus.scan(sorted(wanted))
        found = [FoundServo(i, protocol, int(baud), n, None) for i, n in sorted(numbers.items())]
        for f in found:
            with contextlib.suppress(ServoError):
                _describe(bus, f)
        return found
    finally:
        bus.close()


def sweep(port: str, bauds: Sequence[int] = STANDARD_BAUDS, protocols: Sequence[float] = PROTOCOLS,
          ids: Iterable[int] = range(253), latency_ms: float | None = None,
          on_step=None, first_only: bool = False) -> list[FoundServo]:
    """:func:`probe` at every (protocol, baud); bauds the SDK cannot set are skipped. ``first_only``:
    stop at the first (protocol, baud) where any servo answers (setting up one servo at a time)."""
    out: list[FoundServo] = []
    ids = list(ids)
    for protocol in protocols:
        for baud in bauds:
            if on_step is not None:
                on_step(protocol, baud)
            try:
                out += probe(port, baud, protocol, ids, latency_ms)
                if first_only and out:
                    return out
            except PortOpenError as exc:
                if "not one dynamixel-sdk supports" in str(exc):
                    continue
                raise
    return sorted(out, key=lambda f: (f.id, -f.protocol, f.baud))


@dataclass
class Row:
    """One line of the comparison with a robot: a configured joint, or a servo the robot lacks."""

    joint: str | None
    id: int
    expected_model: str | None
    found: FoundServo | None
    problems: list[str] = field(default_factory=list)

    @property
    def status(self) -> str:
        return "ok" if not self.problems else "; ".join(self.problems)

    def as_dict(self) -> dict:
        return {"joint": self.joint, "id": self.id, "expected_model": self.expected_model,
                "found": None if self.found is None else self.found.as_dict(), "status": self.status,
                "problems": self.problems}  # fmt: skip


def compare(robot, found: list[FoundServo]) -> list[Row]:
    """Each joint of ``robot`` against what the sweep found: missing, wrong model, baud, protocol or
    mode, a hardware error; then the servos the robot does not list (extra)."""
    by_id: dict[int, list[FoundServo]] = {}
    for f in found:
        by_id.setdefault(f.id, []).append(f)
    rows = []
    baud, protocol = int(robot.bus.baudrate), float(robot.bus.protocol)
    for j in robot.joints:
        model = T.canonical_model(j.model)
        seen = by_id.get(j.servo_id, [])
        right = [f for f in seen if f.baud == baud and f.protocol == protocol] or seen
        f = right[0] if right else None
        row = Row(j.name, j.servo_id, model, f)
        if f is None:
            row.problems.append("missing")
        else:
            if model not in T.models_with_number(f.model_number):  # models may share a number
                row.problems.append(f"wrong model: {f.model or 'unknown'} (model {f.model_number})")
            if f.protocol != protocol:
                row.problems.append(f"wrong protocol: {f.protocol:.1f}, the robot's bus is {protocol:.1f}")
            if f.baud != baud:
                row.problems.append(f"wrong baud: {f.baud}, the robot's bus is {baud}")
            if f.mode is not None and f.mode != POSITION_MODE:
                row.problems.append(f"wrong mode: {MODES.get(f.mode, f.mode)} (stream sets position mode)")
            if f.hw_error:
                row.problems.append(f"hardware error: {f.hw_error_text}")
        for other in seen:
            if other is not f:
                row.problems.append(f"id {j.servo_id} also answers at {other.baud} baud, "
                                    f"Protocol {other.protocol:.1f}")
        rows.append(row)
    known = {j.servo_id for j in robot.joints}
    for f in found:
        if f.id not in known:
            rows.append(Row(None, f.id, None, f, ["extra: not in the robot description"]))
    return rows


def parse_ids(text: str) -> list[int]:
    """``"1..20"``, ``"1,3,5"`` or ``"1..6,11"`` -> sorted ids (0..252)."""
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        a, sep, b = part.partition("..")
        try:
            lo, hi = int(a), int(b) if sep else int(a)
        except ValueError:
            raise ValueError(f"expected ids like 1..20 or 1,3,5, got {part!r}") from None
        if not 0 <= lo <= hi <= 252:
            raise ValueError(f"ids must lie in 0..252, got {part!r}")
        out.update(range(lo, hi + 1))
    if not out:
        raise ValueError("no ids given")
    return sorted(out)
