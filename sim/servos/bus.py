"""A bus of simulated servos: decodes instruction packets and produces the status packets, in order.

This is transport-free (bytes in, timed replies out) so tests can drive it directly; the pty server
(``sim.servos.server``) puts it behind a pseudo-terminal. Each :class:`Reply` carries the servo's
Return Delay Time; the server turns that into wire timing when asked to.

Behaviour that real servos show and this reproduces:
* several servos answer a sync/bulk read one after another in the order of the request's id list;
  a broadcast ping is answered in ascending id order;
* Status Return Level: 0 answers only Ping, 1 also Read, 2 everything; broadcast (0xFE) instructions
  other than Ping and the group reads get no status;
* Protocol 2.0 errors: Instruction (unknown instruction, Action with nothing registered), CRC (status
  from the addressed servo), Data Range, Data Length, Access (read-only, undefined address, EEPROM
  with torque on); the Alert bit (0x80) while Hardware Error Status is non-zero;
* Protocol 1.0: its error bits (instruction, checksum, range, angle limit, overload, overheating,
  input voltage); bulk read only on MX servos.
* Fast Sync/Bulk Read: one status packet from id 0xFE, ``ERR ID DATA CRC`` per servo, the last CRC
  over the whole packet and the middle ones a running CRC; no byte stuffing (the SDK does not remove it
  for fast replies). A servo missing from the chain truncates the packet, as a broken daisy chain would.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from embody.servo import tables as T
from embody.servo.tables import (
    ACTION,
    BULK_READ,
    BULK_WRITE,
    CLEAR,
    FACTORY_RESET,
    FAST_BULK_READ,
    FAST_SYNC_READ,
    PING,
    READ,
    REBOOT,
    REG_WRITE,
    SYNC_READ,
    SYNC_WRITE,
    WRITE,
)
from sim.servos import packets as P
from sim.servos.faults import Fault, FaultSet
from sim.servos.servo import ERR_P1_ANGLE_LIMIT, SimServo

CLEAR_MAGIC = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])


class BusConfigError(ValueError):
    """Servos that cannot share one bus (duplicate ids, unknown model)."""


@dataclass
class Reply:
    """Bytes one servo (or, for fast reads, the chain) puts on the wire, after ``delay`` seconds."""

    servo_id: int
    data: bytes
    delay: float = 0.0  # return delay time
    late: float = 0.0  # injected extra delay
    chain: tuple[int, ...] = ()  # fast reads: every servo whose segment is in the packet


@dataclass
class Received:
    t: float
    id: int
    instruction: int
    params: bytes
    ok: bool


class Bus:
    """Servos on one wire, one protocol."""

    def __init__(self, servos: Iterable[tuple[int, str]], protocol: float = 2.0,
                 clock: Callable[[], float] = time.monotonic, faults: list[Fault] | None = None,
                 initial_angles: dict[int, float] | None = None) -> None:
        self.protocol = float(protocol)
        if self.protocol not in (1.0, 2.0):
            raise BusConfigError(f"protocol must be 1.0 or 2.0, got {protocol}")
        self.clock = clock
        self.t_start = clock()
        self.servos: dict[int, SimServo] = {}
        for dxl_id, model in servos:
            if not 0 <= int(dxl_id) <= P.MAX_ID:
                raise BusConfigError(f"servo id {dxl_id} outside 0..252")
            if int(dxl_id) in self.servos:
                raise BusConfigError(f"servo id {dxl_id} appears twice on the bus")
            try:
                angle = (initial_angles or {}).get(int(dxl_id), 0.0)
                self.servos[int(dxl_id)] = SimServo.create(int(dxl_id), model, self.protocol, self.t_start,
                                                           angle)
            except KeyError as exc:
                raise BusConfigError(f"servo {dxl_id}: {exc.args[0]}") from None
        self.faults = FaultSet(faults)
        self.received: deque[Received] = deque(maxlen=200_000)
        self.supply_v = 12.0
        self.vanished = False
        self.on_vanish: Callable[[], None] | None = None
        self.physics = None  # sim.servos.physics.Physics when coupled
        self._advanced = self.t_start
        self.shadowed: list[SimServo] = []
        self.line_baud: int | None = None  # set by a strict-baud server: servos at another baud are deaf

    # --- time and timed faults ---------------------------------------------------------------------
    def rel(self, t: float) -> float:
        return t - self.t_start

    def tick(self, now: float | None = None, catch_up: bool = True) -> None:
        """Fire due instantaneous faults and step the physics; the server calls this between packets.
        ``catch_up`` also advances every servo's model to ``now`` (a packet skips that: the servos it
        addresses advance themselves, and the rest can wait until its replies are out)."""
        now = self.clock() if now is None else now
        for f in self.faults.due_events(self.rel(now)):
            if f.kind == "hwerror":
                for s in self._targets(f):
                    s.raise_hardware_error(now, int(f.value or 0))
            elif f.kind == "voltage":
                self.set_supply_voltage(float(f.value or 0.0), now)
            elif f.kind == "vanish":
                self.vanished = True
                if self.on_vanish is not None:
                    self.on_vanish()
        if self.physics is not None:
            self.physics.sync(self, now)
        if catch_up and now - self._advanced > 0.004:
            # keep every servo's model close to now, so a packet never pays for a long lazy catch-up
            for s in self.servos.values():
                s.advance(now)
            self._advanced = now

    def next_tick(self, now: float) -> float | None:
        """When :meth:`tick` next has work without a packet arriving (a timed fault, the physics, a
        moving servo to catch up), or None: the server may then sleep until the host writes."""
        t = self.faults.next_event_time()
        due = None if t is None else self.t_start + t
        if self.physics is not None or not all(s.at_rest() for s in self.servos.values()):
            due = now + 0.004 if due is None else min(due, now + 0.004)
        return due

    def _targets(self, f: Fault) -> list[SimServo]:
        return [s for s in self.servos.values() if f.ids is None or s.id in f.ids]

    def set_supply_voltage(self, volts: float, now: float | None = None) -> None:
        now = self.clock() if now is None else now
        self.supply_v = volts
        for s in self.servos.values():
            s.advance(now)
            s.supply_v = volts

    def _rekey(self) -> None:
        """Servos whose ID register changed (write, factory reset) answer to the new id."""
        if all(k == s.id for k, s in self.servos.items()):
            return
        new: dict[int, SimServo] = {}
        for s in self.servos.values():
            if s.id in new:
                self.shadowed.append(s)  # two servos sharing an id: the first keeps the wire
            else:
                new[s.id] = s
        self.servos = new

    def present(self, dxl_id: int, t: float) -> SimServo | None:
        """The servo with this id if it is on the bus and not silenced by a fault."""
        s = self.servos.get(dxl_id)
        if s is None or (self.faults.faults and self.faults.silent(dxl_id, self.rel(t))):
            return None
        if self.line_baud is not None and not self._hears(s):
            return None
        return s

    def _hears(self, s: SimServo) -> bool:
        """Whether the servo's Baud_Rate matches the line's (within the UART's 3 % tolerance)."""
        try:
            baud = T.baud_rate(s.get("Baud_Rate"), s.table.protocol)
        except KeyError:
            return False
        return abs(baud - self.line_baud) <= 0.03 * self.line_baud

    # --- entry point -------------------------------------------------------------------------------
    def handle(self, pkt: P.Packet, now: float | None = None) -> list[Reply]:
        now = self.clock() if now is None else now
        self.tick(now, catch_up=False)
        self.received.append(Received(now, pkt.id, pkt.instruction, pkt.params, pkt.ok))
        replies = self._handle2(pkt, now) if self.protocol >= 2.0 else self._handle1(pkt, now)
        self._rekey()
        out = [self._faulted(r, now) for r in replies]
        return [r for r in out if r is not None]

    def _faulted(self, r: Reply, now: float) -> Reply | None:
        """The reply as the faults shape it; None when a ``drop`` fault loses it."""
        if not self.faults.faults:
            return r
        t = self.rel(now)
        ids = r.chain or (r.servo_id,)
        if self.faults.drop(ids, t):
            return None

        def window(kind: str):
            # a fault on any servo of a fast-read chain shapes the whole packet
            return next((f for i in ids if (f := self.faults.window(kind, i, t)) is not None), None)

        lates = [float(f.value or 0.0) for i in ids if (f := self.faults.window("late", i, t)) is not None]
        if lates:
            r.late = max(lates)
        data = bytearray(r.data)
        if window("crc") is not None:
            data[-1] ^= 0x5A
        f = window("length")
        if f is not None:
            idx = 5 if self.protocol >= 2.0 else 3
            n = (data[idx] | (data[idx + 1] << 8)) if self.protocol >= 2.0 else data[idx]
            n = max(0, n + int(f.value or 1))
            if self.protocol >= 2.0:
                data[idx], data[idx + 1] = n & 0xFF, (n >> 8) & 0xFF
            else:
                data[idx] = n & 0xFF
        f = self.faults.window("garbage", None, t)
        if f is not None:
            data = bytearray(os.urandom(int(f.value or 8)).replace(b"\xff", b"\x00")) + data
        r.data = bytes(data)
        return r

    # --- Protocol 2.0 ------------------------------------------------------------------------------
    def _status2(self, s: SimServo, err: int, params: bytes = b"", reply_id: int | None = None,
                 alert: bool | None = None) -> Reply:
        if s.hardware_error if alert is None else alert:
            err |= T.ERR_ALERT
        rid = s.id if reply_id is None else reply_id
        return Reply(rid, P.status2(rid, err, params), s.return_delay_s())

    def _ping2(self, s: SimServo) -> Reply:
        number = s.get("Model_Number")
        return self._status2(s, 0, bytes([number & 0xFF, number >> 8, s.get("Firmware_Version")]))

    def _answers(self, s: SimServo, instruction: int) -> bool:
        level = s.status_return_level()
        if instruction == PING:
            return True
        if instruction in (READ, SYNC_READ, FAST_SYNC_READ, BULK_READ, FAST_BULK_READ):
            return level >= 1
        return level >= 2

    def _handle2(self, pkt: P.Packet, now: float) -> list[Reply]:
        inst, prm = pkt.instruction, pkt.params
        if pkt.id == P.BROADCAST_ID:
            return self._broadcast2(pkt, now)
        s = self.present(pkt.id, now)
        if s is None:
            return []
        s.note_rx(now)
        if not pkt.ok:
            return [self._status2(s, T.ERR_CRC)] if self._answers(s, inst) and s.status_return_level() >= 2 \
                else []
        if inst == PING:
            return [self._ping2(s)]
        if inst in (SYNC_READ, SYNC_WRITE, FAST_SYNC_READ, BULK_READ, BULK_WRITE, FAST_BULK_READ):
            return []  # group instructions need the broadcast id; a servo ignores them otherwise
        if inst == READ:
            if len(prm) != 4:
                err, data = T.ERR_DATA_LENGTH, b""
            else:
                err, data = s.read(now, prm[0] | prm[1] << 8, prm[2] | prm[3] << 8)
            return [self._status2(s, err, data)] if self._answers(s, inst) else []
        rid = s.id  # the status goes out under the id the instruction was sent to (ID write, reset)
        alert = bool(s.hardware_error)  # ... and reports the state it arrived in (a reboot replies first)
        err = self._execute2(s, inst, prm, now, unicast=True)
        if err is None:
            return []
        return [self._status2(s, err, reply_id=rid, alert=alert)] if self._answers(s, inst) else []

    def _execute2(self, s: SimServo, inst: int, prm: bytes, now: float, unicast: bool) -> int | None:
        """Run a single-servo instruction; the status error, or None for no reply at all."""
        if inst in (WRITE, REG_WRITE):
            if len(prm) < 3:
                return T.ERR_DATA_LENGTH
            addr, data = prm[0] | prm[1] << 8, prm[2:]
            if inst == WRITE:
                return s.write(now, addr, data, WRITE)
            err = s.check_write(addr, data)
            if not err:
                s.registered = (addr, bytes(data))
                s.set("Registered_Instruction", 1)
            return err
        if inst == ACTION:
            if s.registered is None:
                return T.ERR_INSTRUCTION
            addr, data = s.registered
            s.registered = None
            s.set("Registered_Instruction", 0)
            return s.write(now, addr, data, ACTION)
        if inst == FACTORY_RESET:
            mode = prm[0] if prm else 0xFF
            if mode not in (0x01, 0x02, 0xFF):
                return T.ERR_DATA_RANGE
            if not unicast and mode == 0xFF:
                return None  # broadcast reset-all is ignored (firmware 42+)
            s.advance(now)
            s.factory_reset(mode)
            return 0
        if inst == REBOOT:
            s.reboot(now)
            return 0
        if inst == CLEAR:
            if bytes(prm) != CLEAR_MAGIC:
                return T.ERR_DATA_RANGE
            s.advance(now)
            if s.get("Moving"):
                return T.ERR_RESULT_FAIL
            # reset the multi-turn count: keep the angle within one turn
            import math
            turn = 2 * math.pi
            s.angle = math.remainder(s.angle, turn)
            s._hold_here()  # noqa: SLF001
            s.advance(now + 1e-9)
            return 0
        return T.ERR_INSTRUCTION

    def _broadcast2(self, pkt: P.Packet, now: float) -> list[Reply]:
        inst, prm = pkt.instruction, pkt.params
        if not pkt.ok:
            return []
        on_bus: list[SimServo] = []
        if inst in (PING, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, CLEAR):
            on_bus = [s for i, s in sorted(self.servos.items()) if self.present(i, now) is not None]
            for s in on_bus:
                s.note_rx(now)
        if inst == PING:
            return [self._ping2(s) for s in on_bus]
        if inst in (WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, CLEAR):
            for s in on_bus:
                if inst == ACTION and s.registered is None:
                    continue
                self._execute2(s, inst, prm, now, unicast=False)
            return []
        if inst in (SYNC_READ, FAST_SYNC_READ):
            if len(prm) < 5:
                return []
            addr, length = prm[0] | prm[1] << 8, prm[2] | prm[3] << 8
            requests = [(i, addr, length) for i in prm[4:]]
            return self._group_read(requests, now, fast=inst == FAST_SYNC_READ, instruction=inst)
        if inst in (BULK_READ, FAST_BULK_READ):
            if len(prm) < 5 or len(prm) % 5:
                return []
            requests = [(prm[k], prm[k + 1] | prm[k + 2] << 8, prm[k + 3] | prm[k + 4] << 8)
                        for k in range(0, len(prm), 5)]
            return self._group_read(requests, now, fast=inst == FAST_BULK_READ, instruction=inst)
        if inst == SYNC_WRITE:
            if len(prm) < 4:
                return []
            addr, length = prm[0] | prm[1] << 8, prm[2] | prm[3] << 8
            body = prm[4:]
            if length == 0 or len(body) % (length + 1):
                return []  # malformed: the firmware cannot find its slice, nobody acts
            for k in range(0, len(body), length + 1):
                s = self.present(body[k], now)
                if s is not None:
                    s.note_rx(now)
                    s.write(now, addr, body[k + 1: k + 1 + length], SYNC_WRITE)
            return []
        if inst == BULK_WRITE:
            k = 0
            while k + 5 <= len(prm):
                dxl_id, addr, length = prm[k], prm[k + 1] | prm[k + 2] << 8, prm[k + 3] | prm[k + 4] << 8
                data = prm[k + 5: k + 5 + length]
                if len(data) != length:
                    break
                s = self.present(dxl_id, now)
                if s is not None:
                    s.note_rx(now)
                    s.write(now, addr, data, BULK_WRITE)
                k += 5 + length
            return []
        return []

    def _group_read(self, requests: list[tuple[int, int, int]], now: float, fast: bool,
                    instruction: int) -> list[Reply]:
        if not fast:
            out = []
            for dxl_id, addr, length in requests:
                s = self.present(dxl_id, now)
                if s is None:
                    continue  # a missing servo: the next one still answers after its turn
                s.note_rx(now)
                if not self._answers(s, instruction):
                    continue
                err, data = s.read(now, addr, length)
                out.append(self._status2(s, err, data))
            return out
        # Fast read: one packet, built by the chain. Stops at the first servo that does not answer.
        segments = []
        first = None
        for dxl_id, addr, length in requests:
            s = self.present(dxl_id, now)
            if s is None or not self._answers(s, instruction):
                break
            s.note_rx(now)
            err, data = s.read(now, addr, length)
            if err:
                data = bytes(length)
            if s.hardware_error:
                err |= T.ERR_ALERT
            segments.append((s, err, data))
            first = first or s
        if not segments:
            return []
        n_total = sum(len(d) + 4 for _, _, d in segments)
        length_field = n_total + 1
        expected_total = sum(length + 4 for _, _, length in requests) + 1
        complete = len(segments) == len(requests)
        head = P.HEADER2 + bytes([P.BROADCAST_ID, expected_total & 0xFF, expected_total >> 8, P.STATUS])
        if complete:
            head = P.HEADER2 + bytes([P.BROADCAST_ID, length_field & 0xFF, length_field >> 8, P.STATUS])
        out = bytearray(head)
        c = P.crc16(head)
        for s, err, data in segments:
            seg = bytes([err, s.id]) + data
            c = P.crc16(seg, c)  # running CRC over everything so far
            out += seg
            out += bytes([c & 0xFF, c >> 8])
            c = P.crc16(out[-2:], c)
        if not complete:
            out = out[:-2]  # the chain broke: no final CRC ever comes
        chain = tuple(s.id for s, _, _ in segments)
        return [Reply(first.id, bytes(out), first.return_delay_s(), chain=chain)]

    # --- Protocol 1.0 ------------------------------------------------------------------------------
    def _status1(self, s: SimServo, err: int, params: bytes = b"") -> Reply:
        return Reply(s.id, P.packet1(s.id, err | s.p1_error_bits(), params), s.return_delay_s())

    @staticmethod
    def _p1_error(err: int) -> int:
        if err == 0:
            return 0
        if err == ERR_P1_ANGLE_LIMIT:
            return T.P1_ERR_ANGLE_LIMIT
        if err == T.ERR_INSTRUCTION:
            return T.P1_ERR_INSTRUCTION
        return T.P1_ERR_RANGE

    def _handle1(self, pkt: P.Packet, now: float) -> list[Reply]:
        inst, prm = pkt.instruction, pkt.params
        if pkt.id == P.BROADCAST_ID:
            if not pkt.ok:
                return []
            if inst == SYNC_WRITE:
                if len(prm) < 2 or prm[1] == 0 or len(prm[2:]) % (prm[1] + 1):
                    return []
                addr, length, body = prm[0], prm[1], prm[2:]
                for k in range(0, len(body), length + 1):
                    s = self.present(body[k], now)
                    if s is not None:
                        s.note_rx(now)
                        s.write(now, addr, body[k + 1: k + 1 + length], SYNC_WRITE)
                return []
            if inst == BULK_READ:  # MX only: 0x00, then [LEN, ID, ADDR] per servo
                if len(prm) < 4 or (len(prm) - 1) % 3:
                    return []
                out = []
                for k in range(1, len(prm), 3):
                    length, dxl_id, addr = prm[k], prm[k + 1], prm[k + 2]
                    s = self.present(dxl_id, now)
                    if s is None or not s.table.bulk_read or s.status_return_level() < 1:
                        continue
                    s.note_rx(now)
                    err, data = s.read(now, addr, length)
                    out.append(self._status1(s, self._p1_error(err), data if not err else b""))
                return out
            for s in [s for i, s in sorted(self.servos.items()) if self.present(i, now) is not None]:
                s.note_rx(now)
                if inst in (WRITE, REG_WRITE, ACTION, FACTORY_RESET):
                    self._execute1(s, inst, prm, now)
            return []
        s = self.present(pkt.id, now)
        if s is None:
            return []
        s.note_rx(now)
        level = s.status_return_level()
        if not pkt.ok:
            return [self._status1(s, T.P1_ERR_CHECKSUM)] if level >= 2 else []
        if inst == PING:
            return [self._status1(s, 0)]
        if inst == READ:
            if len(prm) != 2:
                return [self._status1(s, T.P1_ERR_INSTRUCTION)] if level >= 1 else []
            err, data = s.read(now, prm[0], prm[1])
            return [self._status1(s, self._p1_error(err), data)] if level >= 1 else []
        rid = s.id
        err = self._execute1(s, inst, prm, now)
        if level < 2:
            return []
        return [Reply(rid, P.packet1(rid, err | s.p1_error_bits()), s.return_delay_s())]

    def _execute1(self, s: SimServo, inst: int, prm: bytes, now: float) -> int:
        if inst in (WRITE, REG_WRITE):
            if len(prm) < 2:
                return T.P1_ERR_INSTRUCTION
            if inst == WRITE:
                return self._p1_error(s.write(now, prm[0], prm[1:], WRITE))
            err = s.check_write(prm[0], prm[1:])
            if not err:
                s.registered = (prm[0], bytes(prm[1:]))
            return self._p1_error(err)
        if inst == ACTION:
            if s.registered is None:
                return T.P1_ERR_INSTRUCTION
            addr, data = s.registered
            s.registered = None
            return self._p1_error(s.write(now, addr, data, ACTION))
        if inst == FACTORY_RESET:
            s.advance(now)
            s.factory_reset(0xFF)
            return 0
        if inst == REBOOT and s.table.reboot:
            s.reboot(now)
            return 0
        return T.P1_ERR_INSTRUCTION
