"""Dynamixel bus driver over the official dynamixel-sdk: named registers, group reads, bounded retries.

Every byte goes through the SDK's packet handlers (framing, byte stuffing, CRC/checksum); this module
decides *which* packets to send and what their replies mean, and names the servo in every failure.
Registers are addressed by name through ``embody.servo.tables`` (``"Goal_Position"``), as in LeRobot's
motors bus.

The state read is split into :meth:`DynamixelBus.request_state` (Tx) and
:meth:`DynamixelBus.collect_state` (Rx) so the streamer can pipeline it the way the ROBOTIS controller
does: Rx -> compute -> sync write -> next read Tx. While a read is pending the SDK's ``port.is_using``
flag stays set, so an accidental write in between fails (``COMM_PORT_BUSY``) instead of colliding with
the replies; :meth:`write_goals` refuses it explicitly too.

Read modes, best first: ``fast`` (Fast Sync Read 0x8A, one status packet for all servos), ``sync``
(Sync Read, one status packet per servo), ``bulk`` (Bulk Read, servos with different layouts or
Protocol 1.0 MX), ``single`` (one Read per servo: AX-12A and other Protocol 1.0 models without bulk
read). :meth:`open` probes them in that order.

Set-up transfers (ping, named register read/write, reboot, and state reads outside the 30 Hz clock)
wait at least ``Latency.setup_reply_ms`` for a reply (the emulator's pty: its answer comes when the
kernel schedules it) and are retried; before a retry the driver waits for the bus to go quiet and
discards what arrives, so a late answer to the abandoned try is never taken for the retry's answer (a
status packet carries no sequence number: a stale one would pass, with another register's value).
"""

from __future__ import annotations

import contextlib
import logging
import termios
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import serial
from dynamixel_sdk import (
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    PacketHandler,
)
from dynamixel_sdk import port_handler as _sdk_port

from embody.errors import EmbodyError, SafeAbort
from embody.servo import tables as T
from embody.servo.latency import Latency, detect_latency
from embody.servo.port import PolledPortHandler

log = logging.getLogger(__name__)

BROADCAST = 0xFE
P2_ID, P2_ERROR, P2_PARAM = 4, 8, 9  # index of id, error byte and first data byte in a P2.0 status packet
P1_ID, P1_ERROR, P1_PARAM = 2, 4, 5

HW_ERROR_BITS = {
    T.HW_INPUT_VOLTAGE: "input voltage",
    T.HW_OVERHEATING: "overheating",
    T.HW_MOTOR_ENCODER: "motor encoder",
    T.HW_ELECTRICAL_SHOCK: "electrical shock",
    T.HW_OVERLOAD: "overload",
}
P1_ERROR_BITS = {
    T.P1_ERR_INPUT_VOLTAGE: "input voltage",
    T.P1_ERR_ANGLE_LIMIT: "angle limit",
    T.P1_ERR_OVERHEATING: "overheating",
    T.P1_ERR_RANGE: "range",
    T.P1_ERR_CHECKSUM: "checksum",
    T.P1_ERR_OVERLOAD: "overload",
    T.P1_ERR_INSTRUCTION: "instruction",
}
P1_HW_MASK = T.P1_ERR_INPUT_VOLTAGE | T.P1_ERR_OVERHEATING | T.P1_ERR_OVERLOAD


class PortOpenError(EmbodyError):
    """The serial device cannot be opened at the requested baud (exit 2)."""


class ServoMismatch(EmbodyError):
    """A configured servo is absent or is another model (exit 2): nothing was moved."""


class ServoError(SafeAbort):
    """A bus transfer failed after its retries; the message names the servo id (exit 1)."""


class PortLost(ServoError):
    """The serial device went away (unplugged adapter, emulator gone)."""


def describe_hw_error(bits: int, protocol: float = 2.0) -> str:
    table = HW_ERROR_BITS if protocol >= 2.0 else P1_ERROR_BITS
    names = [name for bit, name in table.items() if bits & bit]
    return ", ".join(names) or f"0x{bits:02x}"


def _signed(value: int, size: int) -> int:
    bits = 8 * size
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


def _le(value: int, size: int) -> list[int]:
    value &= (1 << (8 * size)) - 1
    return [(value >> (8 * k)) & 0xFF for k in range(size)]


@dataclass
class ServoState:
    """One read of every servo: raw register values by servo id, and what went wrong."""

    position: dict[int, int] = field(default_factory=dict)
    velocity: dict[int, int] = field(default_factory=dict)
    current: dict[int, int] = field(default_factory=dict)  # Present_Current (or Present_Load), raw
    temperature: dict[int, int] = field(default_factory=dict)  # degrees C
    voltage: dict[int, int] = field(default_factory=dict)  # 0.1 V
    status_errors: dict[int, int] = field(default_factory=dict)  # non-zero status error bytes
    missing: list[int] = field(default_factory=list)  # ids with no valid reply this read
    corrupt: bool = False  # a reply failed its CRC/checksum or was malformed
    mode: str = ""

    @property
    def alerts(self) -> list[int]:
        """Servo ids whose status packet flagged a hardware problem."""
        return sorted(i for i, e in self.status_errors.items() if e & T.ERR_ALERT)


@dataclass(frozen=True)
class _Block:
    """The contiguous register span a state read covers, and where each value sits in it."""

    address: int
    length: int
    fields: tuple[tuple[str, int, int, bool], ...]  # (field, offset, size, signed)


_STATE_ITEMS = (
    ("position", ("Present_Position",)),
    ("velocity", ("Present_Velocity", "Present_Speed")),
    ("current", ("Present_Current", "Present_Load")),
    ("temperature", ("Present_Temperature",)),
    ("voltage", ("Present_Input_Voltage", "Present_Voltage")),
)


def _state_block(table: T.ControlTable) -> _Block:
    found = []
    for key, names in _STATE_ITEMS:
        item = next((table[n] for n in names if n in table), None)
        if item is not None:
            found.append((key, item))
    start = min(it.address for _, it in found)
    end = max(it.address + it.size for _, it in found)
    return _Block(start, end - start, tuple((k, it.address - start, it.size, it.signed) for k, it in found))


def _p1_sign_magnitude(raw: int) -> int:
    """Protocol 1.0 speed/load: bits 0..9 magnitude, bit 10 direction."""
    return -(raw & 0x3FF) if raw & 0x400 else raw & 0x3FF


class DynamixelBus:
    """One serial bus of Dynamixel servos (ids -> model names), spoken to through dynamixel-sdk.

    ``retries`` bounds every set-up transfer (ping, register read/write): each failed try is followed
    by a drain (see the module docstring) and another try; the last failure names the servo. Streaming
    reads are retried inside a tick only while there is time before the next deadline (the next tick is
    the retry; the streamer's monitor bounds how many may fail).
    """

    def __init__(
        self,
        port: str,
        baudrate: int,
        protocol: float,
        models: dict[int, str],
        *,
        latency_ms: float | None = None,
        retries: int = 2,
    ) -> None:
        self.port_name = port
        self.baudrate = int(baudrate)
        self.protocol = float(protocol)
        if self.protocol not in (1.0, 2.0):
            raise EmbodyError(f"{port}: protocol must be 1.0 or 2.0, got {protocol}")
        self.ids = sorted(models)
        self.tables = {i: T.table_for(models[i], self.protocol) for i in self.ids}
        self.retries = int(retries)
        self._latency_override = latency_ms
        self.latency: Latency | None = None
        self.port: PolledPortHandler | None = None
        self.ph = PacketHandler(self.protocol)
        self.read_mode = ""
        self._degraded = 0  # ticks left reading with plain sync read after a fast read failed
        self._pending: str | None = None
        self._blocks = {i: _state_block(t) for i, t in self.tables.items()}
        self.stats = {
            "reads": 0, "failed_reads": 0, "retries": 0, "corrupt": 0, "writes": 0, "setup_retries": 0,
        }

    # ---- port ------------------------------------------------------------------------------
    def open(self, probe: bool = True) -> Latency:
        """Open the port, match the latency, optionally pick the best read mode; returns the latency used."""
        self.latency = detect_latency(self.port_name, self._latency_override)
        if self.latency.warning:
            log.warning(self.latency.warning)
        # Keep the SDK's own global in step for any SDK path that reads it.
        _sdk_port.LATENCY_TIMER = self.latency.ms
        port = PolledPortHandler(self.port_name, self.latency.ms)
        port.baudrate = self.baudrate
        try:
            ok = port.setBaudRate(self.baudrate)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortOpenError(f"{self.port_name}: cannot open serial port ({exc})") from None
        if not ok:
            raise PortOpenError(
                f"{self.port_name}: baud rate {self.baudrate} is not one dynamixel-sdk supports "
                "(9600..4000000, e.g. 57600, 1000000, 2000000)"
            )
        if self.latency.source == "sysfs":
            with contextlib.suppress(Exception):
                port.ser.set_low_latency_mode(True)
        self.port = port
        if probe:
            self.read_mode = self._probe_read_mode()
        return self.latency

    def close(self) -> None:
        if self.port is not None and self.port.is_open:
            with contextlib.suppress(Exception):
                self.port.closePort()
        self.port = None

    def __enter__(self) -> DynamixelBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _require_port(self) -> PolledPortHandler:
        if self.port is None:
            raise ServoError(f"{self.port_name}: bus is not open")
        return self.port

    def _io(self, fn, *args):
        """Call an SDK function, turning a vanished device into PortLost."""
        port = self._require_port()
        try:
            return fn(port, *args)
        except (serial.SerialException, OSError, termios.error) as exc:
            port.is_using = False  # the SDK leaves it set when a transfer raises
            raise PortLost(f"{self.port_name}: serial port lost ({exc})") from None

    def _result(self, result: int, error: int, servo_id: int, what: str) -> str | None:
        if result != COMM_SUCCESS:
            return f"servo {servo_id}: {what}: {self.ph.getTxRxResult(result).split('] ')[-1]}"
        if error and (self.protocol < 2.0 or error & ~T.ERR_ALERT):
            return f"servo {servo_id}: {what}: {self.ph.getRxPacketError(error).split('] ')[-1]}"
        return None

    # ---- set-up transfers ----------------------------------------------------------------------
    def _setup_floor_ms(self) -> float:
        return self.latency.setup_reply_ms if self.latency is not None else 0.0

    @contextlib.contextmanager
    def _setup_transfer(self):
        """While inside: no reply timeout is shorter than the set-up floor (see the module docstring)."""
        port = self._require_port()
        port.reply_floor_ms = self._setup_floor_ms()
        try:
            yield port
        finally:
            port.reply_floor_ms = 0.0

    def _setup_try(self, fn, *args):
        """One set-up transfer through the SDK, with the set-up reply floor."""
        with self._setup_transfer():
            return self._io(fn, *args)

    def _before_retry(self, drain: bool) -> None:
        """A try failed. Unless the servo did answer (``drain`` False: an error status), wait until the
        bus is quiet for one reply timeout, discarding what comes (a late status packet to the failed
        try), so the retry reads only its own reply."""
        self.stats["setup_retries"] += 1
        if not drain:
            return
        port = self._require_port()
        quiet_ms = max(self._setup_floor_ms(), port.tx_time_per_byte * 11 + 2 * port.latency_ms + 2.0)
        deadline = time.monotonic() + 4 * quiet_ms / 1000.0  # a babbling bus cannot hold set-up forever
        try:
            port.setPacketTimeoutMillis(quiet_ms)
            while time.monotonic() < deadline:
                if port.readPort(4096):
                    port.setPacketTimeoutMillis(quiet_ms)  # something came: quiet again from now
                elif port.isPacketTimeout():
                    return
        except (serial.SerialException, OSError, termios.error) as exc:
            port.is_using = False
            raise PortLost(f"{self.port_name}: serial port lost ({exc})") from None

    # ---- ping / scan / models ----------------------------------------------------------------
    def ping(self, servo_id: int) -> int | None:
        """Model number of ``servo_id``, or None if it does not answer (after the retries)."""
        for attempt in range(self.retries + 1):
            if attempt:
                self._before_retry(drain=True)
            model, result, _err = self._setup_try(self.ph.ping, servo_id)
            if result == COMM_SUCCESS:
                return int(model)
        return None

    def scan(self, ids: Iterable[int] = range(253)) -> dict[int, int]:
        """Ping each id once: {id: model number} of those that answer. Most ids are absent, so this
        keeps the SDK's own reply timeout (no set-up floor): a pty scan of 253 ids stays seconds."""
        found = {}
        for servo_id in ids:
            model, result, _err = self._io(self.ph.ping, servo_id)
            if result == COMM_SUCCESS:
                found[servo_id] = int(model)
        return found

    def check_models(self) -> None:
        """Every configured id answers, with the configured model; else ServoMismatch naming them.

        First one ping per servo: when none answers the bus is at another baud rate, unpowered or not
        this robot's, and one line saying so (and to run `embody scan`) beats a retried ping per id."""
        first = {}
        for servo_id in self.ids:
            model, result, _err = self._setup_try(self.ph.ping, servo_id)
            if result == COMM_SUCCESS:
                first[servo_id] = int(model)
        if len(first) < len(self.ids):
            self._before_retry(drain=True)  # once: a late reply must not pass for a retry's
        if self.ids and not first:
            raise ServoMismatch(
                f"{self.port_name}: no servo answers at {self.baudrate} baud (Protocol {self.protocol:.1f}): "
                f"wrong baud rate, bus unpowered or another bus? Run `embody scan --port {self.port_name}`"
            )
        problems = []
        for servo_id in self.ids:
            table = self.tables[servo_id]
            if first.get(servo_id) == table.model_number:
                continue  # answered the first ping with its model
            number = None
            for _ in range(self.retries + 1):  # a late stale status packet can pass for a ping reply
                number = self.ping(servo_id)
                if number is None or number == table.model_number:
                    break
            if number is None:
                problems.append(f"servo {servo_id} ({table.model}) does not answer")
            elif number != table.model_number:
                try:
                    seen = f"{T.model_from_number(number)[0]} (model {number})"
                except KeyError:
                    seen = f"unknown model {number}"
                problems.append(
                    f"servo {servo_id} is {seen}, configured {table.model} ({table.model_number})"
                )
        if problems:
            raise ServoMismatch(f"{self.port_name}: " + "; ".join(problems))

    # ---- named registers ---------------------------------------------------------------------
    def read(self, servo_id: int, name: str) -> int:
        """Read one register by name (signed where the table says so), with bounded retries."""
        item = self.tables[servo_id][name]
        failure, answered = "", True
        for attempt in range(self.retries + 1):
            if attempt:
                self._before_retry(drain=not answered)
            data, result, error = self._setup_try(self.ph.readTxRx, servo_id, item.address, item.size)
            failure = self._result(result, error, servo_id, f"read {name}")
            answered = result == COMM_SUCCESS and len(data) == item.size  # a short one is another's
            if failure is None and answered:
                value = int.from_bytes(bytes(data), "little")
                return _signed(value, item.size) if item.signed else value
        raise ServoError(f"{self.port_name}: {failure or f'servo {servo_id}: read {name}: short reply'}")

    def write(self, servo_id: int, name: str, value: int) -> None:
        """Write one register by name and check the servo's status packet (bounded retries)."""
        table = self.tables[servo_id]
        item = table[name]
        if not item.writable:
            raise EmbodyError(f"servo {servo_id}: {name} is read-only")
        failure, result = "", COMM_SUCCESS
        for attempt in range(self.retries + 1):
            if attempt:
                self._before_retry(drain=result != COMM_SUCCESS)
            result, error = self._setup_try(
                self.ph.writeTxRx, servo_id, item.address, item.size, _le(int(value), item.size)
            )
            failure = self._result(result, error, servo_id, f"write {name}={value}")
            if failure is None:
                return
        raise ServoError(f"{self.port_name}: {failure}")

    def write_if_different(self, servo_id: int, name: str, value: int) -> bool:
        """EEPROM has limited write cycles: write only when the value changes. True if written."""
        if self.read(servo_id, name) == int(value):
            return False
        self.write(servo_id, name, value)
        return True

    def configure(self, settings: dict[int, dict[str, int]]) -> list[str]:
        """Write named registers per servo: torque off first (EEPROM is locked while torque is on), then
        EEPROM items only where they differ (limited write cycles), then RAM items. Returns what changed."""
        changed = []
        for servo_id, items in settings.items():
            table = self.tables[servo_id]
            unknown = [n for n in items if n not in table]
            if unknown:
                raise EmbodyError(f"servo {servo_id} ({table.model}) has no register(s) {', '.join(unknown)}")
            self.write(servo_id, "Torque_Enable", 0)
            ordered = sorted(items.items(), key=lambda kv: (not table[kv[0]].eeprom, table[kv[0]].address))
            for name, value in ordered:
                if self.write_if_different(servo_id, name, value):
                    changed.append(f"servo {servo_id} {name}={value}")
        return changed

    def set_torque(self, on: bool, ids: Iterable[int] | None = None) -> None:
        for servo_id in self.ids if ids is None else ids:
            self.write(servo_id, "Torque_Enable", 1 if on else 0)

    def torque_off_best_effort(self) -> list[int]:
        """Torque off every servo that still answers; returns the ids that did not (never raises)."""
        failed = []
        self._drain()
        for servo_id in self.ids:
            try:
                self.write(servo_id, "Torque_Enable", 0)
            except ServoError:
                failed.append(servo_id)
        return failed

    def read_hardware_errors(self, ids: Iterable[int] | None = None) -> dict[int, int]:
        """Non-zero Hardware_Error_Status (P2.0) by id; P1.0 servos report errors in every status byte."""
        out = {}
        for servo_id in self.ids if ids is None else ids:
            if "Hardware_Error_Status" in self.tables[servo_id]:
                bits = self.read(servo_id, "Hardware_Error_Status")
                if bits:
                    out[servo_id] = bits
        return out

    def read_raw(self, servo_id: int, name: str) -> tuple[int | None, int]:
        """(value or None, status error byte) of one register, without treating the error byte as a
        failure: a Protocol 1.0 servo in overload still answers, with its error bits set (bring-up)."""
        table = self.tables[servo_id]
        if name not in table:
            return None, 0
        item = table[name]
        for attempt in range(self.retries + 1):
            if attempt:
                self._before_retry(drain=True)
            data, result, error = self._setup_try(self.ph.readTxRx, servo_id, item.address, item.size)
            if result == COMM_SUCCESS and len(data) == item.size:
                value = int.from_bytes(bytes(data), "little")
                return (_signed(value, item.size) if item.signed else value), int(error)
        return None, 0

    def read_hardware_errors_best_effort(self, ids: Iterable[int] | None = None) -> dict[int, int]:
        """Like :meth:`read_hardware_errors`, skipping servos that do not answer (never raises)."""
        out = {}
        for servo_id in self.ids if ids is None else ids:
            if "Hardware_Error_Status" in self.tables[servo_id]:
                bits, _ = self.read_raw(servo_id, "Hardware_Error_Status")
                if bits:
                    out[servo_id] = bits
        return out

    def wait_for(self, ids: Iterable[int], timeout_s: float = 3.0) -> list[int]:
        """Ping until every id answers again (after a reboot) or ``timeout_s``; returns the silent ones."""
        left = list(ids)
        deadline = time.monotonic() + timeout_s
        while left and time.monotonic() < deadline:
            left = [i for i in left if self.ping(i) is None]
        return left

    def reboot(self, servo_id: int) -> None:
        """Clear a latched hardware error (P2.0 only); the servo comes back with torque off."""
        result, error = self._setup_try(self.ph.reboot, servo_id)
        failure = self._result(result, error, servo_id, "reboot")
        if failure:
            raise ServoError(f"{self.port_name}: {failure}")

    # ---- goals -------------------------------------------------------------------------------
    def write_goals(self, ticks: dict[int, int]) -> None:
        """Sync write Goal_Position to all servos in one broadcast packet (no status replies)."""
        if self._pending is not None:
            raise ServoError(f"{self.port_name}: write between a read request and its reply (pipelining bug)")
        items = {
            (self.tables[i]["Goal_Position"].address, self.tables[i]["Goal_Position"].size) for i in ticks
        }
        if len(items) != 1:
            raise EmbodyError(
                f"{self.port_name}: servos disagree on the Goal_Position address: {sorted(items)}"
            )
        address, size = items.pop()
        param: list[int] = []
        for servo_id, value in ticks.items():
            param.append(servo_id)
            param.extend(_le(int(value), size))
        result = self._io(self.ph.syncWriteTxOnly, address, size, param, len(param))
        self.stats["writes"] += 1
        if result != COMM_SUCCESS:
            raise ServoError(f"{self.port_name}: sync write of goals failed: {self.ph.getTxRxResult(result)}")

    # ---- state reads (pipelined) -------------------------------------------------------------
    def _mode_now(self) -> str:
        if self.read_mode == "fast" and self._degraded > 0:
            return "sync"
        return self.read_mode

    def _shared_block(self) -> _Block | None:
        blocks = set(self._blocks.values())
        return blocks.pop() if len(blocks) == 1 else None

    def request_state(self, mode: str | None = None) -> None:
        """Send the state read request (Tx only); :meth:`collect_state` takes the replies."""
        mode = mode or self._mode_now()
        if self._pending is not None:
            self._drain()
        port = self._require_port()
        port.is_using = False  # no transfer is in flight: a previous exception may have left it set
        if mode in ("fast", "sync"):
            block = self._shared_block()
            assert block is not None
            result = self._io(
                self.ph.syncReadTx, block.address, block.length, list(self.ids), len(self.ids), mode == "fast"
            )
        elif mode == "bulk":
            param: list[int] = []
            for servo_id in self.ids:
                b = self._blocks[servo_id]
                if self.protocol >= 2.0:
                    param += [servo_id, b.address & 0xFF, b.address >> 8, b.length & 0xFF, b.length >> 8]
                else:
                    param += [b.length, servo_id, b.address]
            if self.protocol >= 2.0:
                result = self._io(self.ph.bulkReadTx, param, len(param), False)
            else:
                result = self._io(self.ph.bulkReadTx, param, len(param))
        elif mode == "single":
            result = COMM_SUCCESS  # nothing to pipeline: collect_state reads each servo in turn
        else:
            raise EmbodyError(f"unknown read mode {mode!r}")
        if result != COMM_SUCCESS:
            port.is_using = False
            raise ServoError(f"{self.port_name}: state read request failed: {self.ph.getTxRxResult(result)}")
        self._pending = mode

    def _drain(self) -> None:
        """Collect and discard a pending read so the port is free (abort paths)."""
        if self._pending is not None:
            with contextlib.suppress(ServoError):
                self.collect_state()
            self._pending = None

    def _decode(self, state: ServoState, servo_id: int, data: list[int] | bytes) -> None:
        block = self._blocks[servo_id]
        for key, offset, size, signed in block.fields:
            raw = int.from_bytes(bytes(data[offset : offset + size]), "little")
            if signed:
                raw = _signed(raw, size)
            elif self.protocol < 2.0 and key in ("velocity", "current"):
                raw = _p1_sign_magnitude(raw)
            getattr(state, key)[servo_id] = raw

    def collect_state(self, reply_by: float | None = None) -> ServoState:
        """Take the replies to the pending request. Never raises for missing/corrupt replies: they are
        reported in the returned state (ids in ``missing``); raises only PortLost.

        ``reply_by`` (monotonic seconds): while a read comes back incomplete and there is still time for
        another one before that instant, the request is sent again (at most ``retries`` times). The
        streamer passes a moment just before its next deadline, so retries never delay a goal. Without
        it (set-up, abort paths) the wait is a set-up transfer's (at least ``Latency.setup_reply_ms``).
        """
        port = self._require_port()
        if reply_by is None:
            with self._setup_transfer():
                # the floor counts from when the request was sent, as the SDK's own timeout does
                port.packet_timeout = max(port.packet_timeout, port.reply_floor_ms)
                return self._collect_once()
        # A reply that is merely late (a busy host, a descheduled emulator) still counts: wait for it
        # up to half the time left when that leaves room for one more request, else all of it; and
        # never less than the SDK's own timeout for the request, counted from when it was sent, even
        # past ``reply_by``: until then its replies may be on the wire, and a goal written over them
        # would collide (half duplex). So a tick that starts late (its request went out late) does not
        # report servos as silent that were given no time to answer.
        left = reply_by - time.monotonic()
        wait = 0.5 * left if left >= 2.0 * self._read_time_s() else left
        wait = max(wait, port.remaining_s())
        port.setPacketTimeoutMillis(max(0.0, wait) * 1000.0)
        state = self._collect_once()
        tries = 0
        while state.missing and tries < self.retries:
            if reply_by - time.monotonic() < self._read_time_s():
                break
            tries += 1
            self.stats["retries"] += 1
            self.request_state()
            state = self._collect_once()
        return state

    def _read_time_s(self) -> float:
        """The SDK's own timeout for one state read: wire time of all replies + 2 x latency + 2 ms."""
        port = self._require_port()
        block = max(b.length for b in self._blocks.values())
        return (port.tx_time_per_byte * (11 + block) * len(self.ids) + 2 * port.latency_ms + 2.0) / 1000.0

    def _collect_once(self) -> ServoState:
        mode = self._pending
        if mode is None:
            raise ServoError(f"{self.port_name}: collect_state without a request")
        self._pending = None
        state = ServoState(mode=mode)
        try:
            if mode == "fast":
                self._collect_fast(state)
            elif mode == "single":
                self._collect_single(state)
            else:
                self._collect_each(state)
        finally:
            if self.port is not None:
                self.port.is_using = False
        state.missing = [i for i in self.ids if i not in state.position]
        self.stats["reads"] += 1
        if state.missing:
            self.stats["failed_reads"] += 1
            if mode == "fast":
                self._degraded = 10  # find out who is missing with per-servo status packets
        elif self._degraded > 0 and mode == "sync":
            self._degraded -= 1
        if state.corrupt:
            self.stats["corrupt"] += 1
        return state

    def _collect_fast(self, state: ServoState) -> None:
        pkt, result = self._io(self.ph.rxPacket, True)
        if result != COMM_SUCCESS:
            state.corrupt = result != COMM_RX_TIMEOUT
            return
        pkt = self.ph.removeStuffing(list(pkt))  # the SDK skips unstuffing for fast replies
        block = self._shared_block()
        assert block is not None
        chunk = block.length + 4  # error, id, data, crc
        params = pkt[P2_ERROR : P2_ERROR + chunk * len(self.ids)]
        if pkt[P2_ID] != BROADCAST or len(params) != chunk * len(self.ids):
            state.corrupt = True
            return
        seen = {}
        for k in range(len(self.ids)):
            part = params[k * chunk : (k + 1) * chunk]
            err, servo_id = part[0], part[1]
            if servo_id not in self._blocks or servo_id in seen:
                state.corrupt = True
                return
            seen[servo_id] = (err, part[2 : 2 + block.length])
        for servo_id, (err, data) in seen.items():
            if err:
                state.status_errors[servo_id] = err
            self._decode(state, servo_id, data)

    def _collect_each(self, state: ServoState) -> None:
        """Sync/bulk read: one status packet per servo, in any order; missing ones time out together."""
        id_i, err_i, par_i = (
            (P2_ID, P2_ERROR, P2_PARAM) if self.protocol >= 2.0 else (P1_ID, P1_ERROR, P1_PARAM)
        )
        wanted = set(self.ids)
        while wanted:
            if self.protocol >= 2.0:
                pkt, result = self._io(self.ph.rxPacket, False)
            else:
                pkt, result = self._io(self.ph.rxPacket)
            if result == COMM_RX_TIMEOUT:
                return
            if result != COMM_SUCCESS:
                state.corrupt = True
                if self._require_port().remaining_s() <= 0 and not self.port.getBytesAvailable():
                    return
                continue
            servo_id = pkt[id_i]
            if servo_id not in wanted:
                continue
            length = self._blocks[servo_id].length
            data = pkt[par_i : par_i + length]
            if len(data) != length:
                state.corrupt = True
                continue
            wanted.discard(servo_id)
            err = pkt[err_i]
            if err:
                state.status_errors[servo_id] = err
            self._decode(state, servo_id, data)

    def _collect_single(self, state: ServoState) -> None:
        for servo_id in self.ids:
            b = self._blocks[servo_id]
            data, result, error = self._io(self.ph.readTxRx, servo_id, b.address, b.length)
            if result == COMM_SUCCESS and len(data) == b.length:
                if error:
                    state.status_errors[servo_id] = error
                self._decode(state, servo_id, data)
            elif result != COMM_RX_TIMEOUT:
                state.corrupt = True

    def read_state(self, mode: str | None = None) -> ServoState:
        """Request and collect in one go (set-up, soft start, abort paths)."""
        self.request_state(mode)
        return self.collect_state()

    def read_state_retry(self) -> ServoState:
        """A complete state read, retried up to ``retries`` times; ServoError naming the missing ids."""
        state = ServoState()
        for _ in range(self.retries + 1):
            state = self.read_state()
            if not state.missing:
                return state
        raise ServoError(
            f"{self.port_name}: no state reply from servo(s) {', '.join(map(str, state.missing))} "
            f"after {self.retries + 1} tries"
        )

    def _probe_read_mode(self) -> str:
        """The best read mode every configured servo answers (see the module docstring)."""
        shared = self._shared_block() is not None
        if self.protocol >= 2.0:
            candidates = (["fast", "sync"] if shared else []) + ["bulk"]
        else:
            bulk = all(t.bulk_read for t in self.tables.values())
            candidates = (["bulk"] if bulk else []) + ["single"]
        last = None
        for mode in candidates:
            for _ in range(self.retries + 1):
                last = self.read_state(mode)
                if not last.missing:
                    log.info("%s: read mode %s", self.port_name, mode)
                    return mode
        missing = last.missing if last else self.ids
        raise ServoError(
            f"{self.port_name}: servo(s) {', '.join(map(str, missing))} do not answer state reads "
            f"(tried {', '.join(candidates)})"
        )


def check_bus(robot, port: str, baudrate: int | None = None) -> None:
    """Open ``port`` and check every servo of ``robot`` answers with its model, then close it: the
    check a command makes before a slow step (generation, validation), so a wrong port, baud rate or
    unpowered bus fails at once (exit 2). A robot on several buses is left to its sink's own checks."""
    if getattr(robot, "buses", None):
        return
    bus = DynamixelBus(port, int(baudrate or robot.bus.baudrate), float(robot.bus.protocol),
                       {j.servo_id: j.model for j in robot.joints})  # fmt: skip
    try:
        bus.open(probe=False)
        bus.check_models()
    finally:
        bus.close()
