"""Where goals go: the ``Sink`` interface behind the one scheduling loop, and the Dynamixel bus sink.

A sink receives goals that already passed the safety gate (the streamer holds the gate; nothing else
calls ``send``). Contract, so that the loop can pipeline bus traffic like the ROBOTIS controller:

* ``open() -> Reading``: connect, check, configure, torque on holding the present pose; return it.
* ``send(goal) -> float``: put the goal (rad, (n,) in the sink's joint order) on the wire and return the
  monotonic time it was handed to the OS. A bus sink may then *request* a state read here.
* ``read_present(reply_by=None) -> Reading | None``: take the reply to that request (or read now),
  waiting for it at most until the monotonic time ``reply_by`` if given (the streamer passes a moment
  just before the next deadline); None when the sink cannot report positions (e.g. an avatar).
  A sink must never put a write between a read request and its reply; the loop's order
  (read_present, then send) makes that easy.
* ``close(torque_off: bool)``: leave the hardware in the requested torque state; must not raise.

An avatar sink (VMC/OSC, issue 10) implements the same four methods.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from embody.servo import tables as T
from embody.servo.bus import (
    P1_HW_MASK,
    DynamixelBus,
    PortOpenError,
    ServoError,
    ServoMismatch,
    ServoState,
    describe_hw_error,
)
from embody.servo.profile import profile_registers
from embody.servo.units import JointCodec, ServoMap, decode, encode
from embody.stream.schedule import now

log = logging.getLogger(__name__)


@dataclass
class Reading:
    """The robot's state from one read, in the sink's joint order."""

    position: np.ndarray  # (n,) rad, NaN where a servo gave no reply
    missing: list[int] = field(default_factory=list)  # joint indices without a reply
    temperature: np.ndarray | None = None  # (n,) degrees C, NaN where missing
    velocity: np.ndarray | None = None  # (n,) rad/s
    voltage: np.ndarray | None = None  # (n,) volts at each servo
    current: np.ndarray | None = None  # (n,) amperes, NaN where the model reports load instead
    hw_errors: dict[int, str] = field(default_factory=dict)  # joint index -> what the servo reported
    corrupt: bool = False


class Sink(Protocol):
    names: tuple[str, ...]

    def open(self) -> Reading: ...

    def send(self, goal: np.ndarray) -> float: ...

    def read_present(self, reply_by: float | None = None) -> Reading | None: ...

    def close(self, torque_off: bool) -> None: ...


def codecs_for(robot) -> list[JointCodec]:
    """One codec per joint of a RobotSpec, in stream order (a coupled joint's codec has gear 1: its
    servo angle comes from :func:`servo_map`)."""
    protocol = float(robot.bus.protocol)
    return [
        JointCodec(
            name=j.name,
            servo_id=int(j.servo_id),
            table=T.table_for(j.model, protocol),
            direction=int(j.direction),
            zero_offset=float(j.zero_offset),
            lower=float(j.lower),
            upper=float(j.upper),
            gear=1.0 if j.coupled else abs(float(j.gear_ratio)),
            extended=j.mode == "extended_position",
        )
        for j in robot.joints
    ]


def servo_map(robot, codecs: list[JointCodec]) -> ServoMap:
    """The codecs with the robot's couplings: joint vector <-> ticks, both ways (limits as in ``codecs``)."""
    if not getattr(robot, "couplings", ()):
        return ServoMap.uncoupled(codecs)
    tr = robot.transmission
    return ServoMap(tuple(codecs), tr)


GAIN_ITEMS = {  # (P, I, D) position-loop gain registers by table family
    "p2": ("Position_P_Gain", "Position_I_Gain", "Position_D_Gain"),
    "mx1": ("P_Gain", "I_Gain", "D_Gain"),
}


def servo_settings(
    robot,
    codecs: list[JointCodec],
    return_delay: int = 0,
    gains: tuple[int, int, int] | None = None,
    rate_hz: float | None = None,
) -> dict[int, dict[str, int]]:
    """Registers written at start-up per servo (EEPROM with torque off, see DynamixelBus.configure).

    Position mode (``mode: extended_position``: multi-turn, Operating_Mode 4, where the position limits
    do not apply), return delay 0 (the default 500 us per servo dominates a 20-servo read), the joint
    limits through the gears/couplings as the servo's own position limits, the profile validation
    assumes (``embody.servo.profile``: Protocol 2.0 X-series a time-based profile of one tick at
    ``rate_hz`` plus Feedforward_1st_Gain from ``validation.velocity_feedforward``; Protocol 1.0
    Moving_Speed = max velocity), and the position-loop gains: ``gains`` (a one-off raw P, I, D for
    every servo), else the joint's YAML ``gains``, else the model's factory values (XM430: 800, 0, 0, as
    ROBOTIS' OP3). Drive_Mode bit 0 (reverse) stays 0: directions are applied in software.
    """
    return {sid: regs for sid, (regs, _text) in
            _settings_and_policy(robot, codecs, return_delay, gains, rate_hz).items()}


def profile_policy(robot, codecs: list[JointCodec], rate_hz: float | None = None) -> list[str]:
    """One line per distinct profile policy: "<policy> (joints ...)"; what ``embody stream`` prints."""
    by_text: dict[str, list[str]] = {}
    for codec, (_regs, text) in zip(codecs, _settings_and_policy(robot, codecs, 0, None, rate_hz).values(),
                                    strict=True):
        by_text.setdefault(text, []).append(codec.name)
    return [f"{text} ({len(names)} joint{'s' * (len(names) != 1)}: {', '.join(names)})"
            for text, names in by_text.items()]


def _settings_and_policy(
    robot, codecs, return_delay, gains, rate_hz
) -> dict[int, tuple[dict[str, int], str]]:
    rate = float(rate_hz if rate_hz is not None else robot.rate_hz)
    validation = robot.validation
    out: dict[int, tuple[dict[str, int], str]] = {}
    limits = servo_map(robot, codecs).servo_tick_limits()
    for codec, joint, (lo, hi) in zip(codecs, robot.joints, limits, strict=True):
        t = codec.table
        regs: dict[str, int] = {"Return_Delay_Time": return_delay}
        if "Operating_Mode" in t:
            regs["Operating_Mode"] = 4 if codec.extended else 3
        if codec.extended:
            pass  # the e-manual: Min/Max_Position_Limit are not used in extended-position mode
        elif "Min_Position_Limit" in t:
            regs["Min_Position_Limit"] = lo
            regs["Max_Position_Limit"] = hi
        elif "CW_Angle_Limit" in t:
            regs["CW_Angle_Limit"] = lo
            regs["CCW_Angle_Limit"] = hi
        policy = profile_registers(t, joint, rate, validation)
        regs.update(policy.registers)
        names = GAIN_ITEMS["p2"] if "Position_P_Gain" in t else GAIN_ITEMS["mx1"] if "P_Gain" in t else ()
        own = gains if gains is not None else robot.effective_gains(joint)
        for k, name in enumerate(names):
            regs[name] = int(own[k]) if own is not None else t[name].default
        out[codec.servo_id] = (regs, policy.text)
    return out


class DynamixelSink:
    """A robot's Dynamixel bus as a Sink: sync write of goals, pipelined state read after each write."""

    def __init__(
        self,
        robot,
        port: str | None = None,
        baudrate: int | None = None,
        *,
        latency_ms: float | None = None,
        retries: int = 2,
        configure: bool = True,
        torque: bool = True,
        gains: tuple[int, int, int] | None = None,
        rate_hz: float | None = None,
    ) -> None:
        self.robot = robot
        self.rate_hz = float(rate_hz if rate_hz is not None else robot.rate_hz)
        self.names = tuple(j.name for j in robot.joints)
        self.codecs = []
        for c in codecs_for(robot):
            n = c.narrowed()
            if n is not c:
                lo, hi = c.reachable()
                log.warning(
                    "joint %s (servo %d): YAML limits [%.1f, %.1f] deg cross the position-mode seam (zero "
                    "offset %.1f deg; the servo reaches [%.1f, %.1f] deg of this joint): cut to [%.1f, %.1f] "
                    "deg at runtime; fix the limits or re-zero with `embody calibrate`",
                    c.name,
                    c.servo_id,
                    math.degrees(c.lower),
                    math.degrees(c.upper),
                    math.degrees(c.zero_offset),
                    math.degrees(lo),
                    math.degrees(hi),
                    math.degrees(n.lower),
                    math.degrees(n.upper),
                )
            n.check_range()
            self.codecs.append(n)
        self.map = servo_map(robot, self.codecs)
        self.lower = np.array([c.lower for c in self.codecs])
        self.upper = np.array([c.upper for c in self.codecs])
        self.ids = [c.servo_id for c in self.codecs]
        self.bus = DynamixelBus(
            port or robot.bus.port,
            int(baudrate or robot.bus.baudrate),
            float(robot.bus.protocol),
            {c.servo_id: j.model for c, j in zip(self.codecs, robot.joints, strict=True)},
            latency_ms=latency_ms,
            retries=retries,
        )
        self._configure = configure
        self._torque = torque
        self._gains = gains
        self._index = {sid: i for i, sid in enumerate(self.ids)}
        # What the servos' own profile will do with each goal (validated: embody.servo.profile).
        self.profile_policy = profile_policy(robot, self.codecs, self.rate_hz)

    def open(self) -> Reading:
        bus = self.bus
        bus.open(probe=False)
        bus.check_models()
        if self._configure:
            bus.configure(servo_settings(self.robot, self.codecs, gains=self._gains, rate_hz=self.rate_hz))
        bus.read_mode = bus._probe_read_mode()  # noqa: SLF001 - after configure: return delay 0 first
        state = bus.read_state_retry()
        reading = self._reading(state)
        tol = 2 * max(c.table.rad_per_tick for c in self.codecs)
        for i, (c, q) in enumerate(zip(self.codecs, reading.position, strict=True)):
            if not c.lower - tol <= q <= c.upper + tol:
                raise ServoError(
                    f"joint {self.names[i]} (servo {c.servo_id}) is at {q:.3f} rad, outside its limits "
                    f"[{c.lower:.3f}, {c.upper:.3f}]: not enabling torque; move it inside by hand"
                )
        # Goal := present before torque on, or enabling torque would jump to a stale goal.
        bus.write_goals({sid: state.position[sid] for sid in self.ids})
        bus.set_torque(self._torque)
        return reading

    def send(self, goal: np.ndarray) -> float:
        self.bus.write_goals(encode(self.map, goal))
        t = now()
        self.bus.request_state()
        return t

    def read_present(self, reply_by: float | None = None) -> Reading:
        bus = self.bus
        if bus._pending is None:  # noqa: SLF001
            bus.request_state()
        state = bus.collect_state(reply_by)
        return self._reading(state)

    def _reading(self, state: ServoState) -> Reading:
        pos = decode(self.map, state.position)
        temp = np.array([state.temperature.get(i, math.nan) for i in self.ids], dtype=np.float64)
        servo_vel = np.array(
            [
                c.table.velocity_to_rad_s(state.velocity[c.servo_id])
                if c.servo_id in state.velocity else math.nan
                for c in self.codecs
            ],
            dtype=np.float64,
        )
        vel = self.map.joint_velocity(servo_vel)
        volts = np.array([state.voltage.get(i, math.nan) / 10.0 for i in self.ids], dtype=np.float64)
        amps = np.array([state.current[c.servo_id] * c.table.current_unit_ma / 1000.0
                         if c.table.current_unit_ma and c.servo_id in state.current else math.nan
                         for c in self.codecs], dtype=np.float64)
        hw: dict[int, str] = {}
        if self.bus.protocol >= 2.0:
            for sid in state.alerts:  # the status packet's Alert bit: ask the servo what happened
                try:
                    bits = self.bus.read(sid, "Hardware_Error_Status")
                except ServoError:
                    hw[self._index[sid]] = "alert flag set (Hardware_Error_Status unreadable)"
                    continue
                hw[self._index[sid]] = f"Hardware_Error_Status 0x{bits:02x} ({describe_hw_error(bits)})"
        else:
            for sid, err in state.status_errors.items():
                if err & P1_HW_MASK:
                    hw[self._index[sid]] = f"status error 0x{err:02x} ({describe_hw_error(err, 1.0)})"
        return Reading(
            position=pos,
            missing=[self._index[s] for s in state.missing],
            temperature=temp,
            velocity=vel,
            voltage=volts,
            current=amps,
            hw_errors=hw,
            corrupt=state.corrupt,
        )

    def close(self, torque_off: bool) -> None:
        bus = self.bus
        try:
            if bus.port is not None:
                bus._drain()  # noqa: SLF001
                if torque_off:
                    bus.torque_off_best_effort()
        except Exception:  # noqa: BLE001 - closing must never raise (the port may be gone)
            pass
        finally:
            bus.close()


class MultiBusSink:
    """A robot on several adapters (``buses:`` in its YAML) as one Sink: one :class:`DynamixelSink` per
    bus, driven on the same deadline.

    Each tick's goal is split by bus and every bus gets its one pipelined transfer (sync write, then the
    state request) from its own worker thread, so the buses run in parallel; the readings are merged
    back into the robot's joint order. A fault on any bus (a lost port, a servo error, a failed start)
    raises from ``open``/``send``/``read_present`` like a one-bus sink's, so the streamer's one abort
    path stops all of them: ``close`` closes every bus (torque as requested) and never raises."""

    def __init__(self, robot, ports: dict[str, str] | None = None, **kwargs) -> None:
        from concurrent.futures import ThreadPoolExecutor

        ports = ports or {}
        unknown = sorted(set(ports) - set(robot.buses))
        if unknown:
            raise ServoError(f"no bus named {', '.join(unknown)} (robot {robot.name} has "
                             f"{', '.join(robot.buses)})")
        self.robot = robot
        self.names = tuple(j.name for j in robot.joints)
        self.bus_names = [name for name in robot.buses if any(j.bus == name for j in robot.joints)]
        self.index = [np.array([i for i, j in enumerate(robot.joints) if j.bus == name], dtype=int)
                      for name in self.bus_names]
        self.sinks = [DynamixelSink(robot.on_bus(name), ports.get(name), **kwargs) for name in self.bus_names]
        self.ports = {name: sink.bus.port_name for name, sink in zip(self.bus_names, self.sinks, strict=True)}
        n = len(self.names)
        self.lower = np.empty(n)
        self.upper = np.empty(n)
        for idx, sink in zip(self.index, self.sinks, strict=True):
            self.lower[idx], self.upper[idx] = sink.lower, sink.upper
        self.profile_policy = [f"bus {name}: {line}"
                               for name, sink in zip(self.bus_names, self.sinks, strict=True)
                               for line in sink.profile_policy]
        self._pool = ThreadPoolExecutor(max_workers=len(self.sinks), thread_name_prefix="embody-bus")

    @property
    def bus(self) -> DynamixelBus:
        """The first bus (what callers that report one bus's latency look at)."""
        return self.sinks[0].bus

    def _all(self, fn) -> list:
        """``fn(k, sink)`` for every bus in parallel; the first exception (in bus order) is raised after
        every bus has finished its call, so no bus is left mid-transfer."""
        futures = [self._pool.submit(fn, k, s) for k, s in enumerate(self.sinks)]
        results, error = [], None
        for name, f in zip(self.bus_names, futures, strict=True):
            try:
                results.append(f.result())
            except (ServoError, PortOpenError, ServoMismatch) as exc:  # same kind (exit code), naming the bus
                error = error or type(exc)(f"bus {name} ({self.ports[name]}): {exc}")
                results.append(None)
            except BaseException as exc:  # noqa: BLE001 - re-raised below, after every bus returned
                error = error or exc
                results.append(None)
        if error is not None:
            raise error
        return results

    def _merge(self, readings: list[Reading]) -> Reading:
        n = len(self.names)
        out = Reading(position=np.full(n, math.nan), temperature=np.full(n, math.nan),
                      velocity=np.full(n, math.nan), voltage=np.full(n, math.nan),
                      current=np.full(n, math.nan))
        for idx, r in zip(self.index, readings, strict=True):
            out.position[idx] = r.position
            for name in ("temperature", "velocity", "voltage", "current"):
                part = getattr(r, name)
                if part is not None:
                    getattr(out, name)[idx] = part
            out.missing += [int(idx[m]) for m in r.missing]
            out.hw_errors.update({int(idx[k]): v for k, v in r.hw_errors.items()})
            out.corrupt = out.corrupt or r.corrupt
        out.missing.sort()
        return out

    def open(self) -> Reading:
        try:
            return self._merge(self._all(lambda _k, s: s.open()))
        except BaseException:
            self.close(torque_off=True)  # a bus that did start must not be left holding torque alone
            raise

    def send(self, goal: np.ndarray) -> float:
        goal = np.asarray(goal, dtype=np.float64)
        return max(self._all(lambda k, s: s.send(goal[self.index[k]])))

    def read_present(self, reply_by: float | None = None) -> Reading:
        return self._merge(self._all(lambda _k, s: s.read_present(reply_by)))

    def close(self, torque_off: bool) -> None:
        for s in self.sinks:
            s.close(torque_off)
        self._pool.shutdown(wait=False)


def sink_for(robot, port: str | None = None, ports: dict[str, str] | None = None, **kwargs):
    """The sink of a robot: a :class:`DynamixelSink` for one bus, a :class:`MultiBusSink` for ``buses:``
    (``ports`` maps bus names to devices, default the YAML's)."""
    if robot.buses:
        if port is not None:
            raise ServoError(f"robot {robot.name} has {len(robot.buses)} buses ({', '.join(robot.buses)}): "
                             "give a port per bus")
        return MultiBusSink(robot, ports, **kwargs)
    return DynamixelSink(robot, port, **kwargs)
