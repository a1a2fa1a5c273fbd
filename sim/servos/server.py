"""The simulated bus behind a pseudo-terminal, so dynamixel-sdk opens it like a USB adapter.

:class:`SimulatedBus` owns a pty pair and a server thread. The slave is put into raw mode at once (an
unopened pty would echo) and its descriptor is kept open, so clients can connect, disconnect and
reconnect without the master seeing EIO. The thread reads the master, parses instruction packets,
hands them to :class:`~sim.servos.bus.Bus` and writes the status packets back.

Wire timing (``wire_timing=True``): a pty moves bytes at memory speed, so the server holds each reply
back until the moment its last byte would arrive on a real half-duplex bus at ``baudrate`` with 8N1
framing (10 bits per byte): the instruction occupies the wire for ``len x 10 / baud`` seconds from
when the host wrote it (or from when the wire became free), then each servo waits its Return Delay Time
and sends its reply, one servo after the other. Without it replies go out as soon as they are built.

How the server waits for a reply's due time depends on how it is scheduled (measured by
``bench/bench_emulator_timeouts.py``, which pings a bare pty echo and the emulator side by side under
load with the SDK's 4.1 ms ping timeout at latency timer 1 ms). Under SCHED_FIFO (``--realtime``) a
reply due within ``SPIN_RT_S`` (a ping's 0.74 ms at 1 Mbps, a 20-servo fast read's ~1 ms at 2 Mbps)
is waited for awake, reading and time-stamping any bytes that arrive meanwhile: a second, timed
wake-up per reply is one more chance to be late, and a real-time thread loses nothing by keeping the
CPU. Under normal scheduling it sleeps in ``select()`` until ``SPIN_S`` before the due time: Linux's
fair scheduler treats a thread that spins as a CPU hog and then wakes it late for the next request
(traced: 7 ms median from the host's write to the emulator's read when spinning, 0.8 ms when
sleeping), which costs more than the timed wake-up saves. It also asks for a short EEVDF slice
(``FAIR_SLICE_S``; Linux 6.12+ reads a SCHED_OTHER thread's ``sched_runtime`` as its slice, no
privilege needed), so its wake-ups may preempt a busy process instead of waiting out that process's
slice.

With nothing due (no reply, partial packet, timed fault, physics or moving servo:
:meth:`Bus.next_tick`) the loop sleeps until the host writes or :meth:`SimulatedBus._poke` wakes it,
instead of polling every few milliseconds (CPU that a loaded machine's other threads need).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import platform
import select
import struct
import sys
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterable

from sim.servos import packets as P
from sim.servos.bus import Bus, BusConfigError
from sim.servos.faults import Fault, parse_faults

SPIN_S = 0.0002  # wire timing, normal scheduling: select() sleeps until this close to the due time
SPIN_RT_S = 0.003  # wire timing, real-time thread: a reply due within this is waited for awake
IDLE_EXPIRE_S = 0.010  # a partial packet with no new byte for this long is dropped (firmware timeout)
IDLE_WAIT_S = 0.5  # longest sleep with nothing due (the host's bytes, stop and wait_idle wake it earlier)
THREAD_NAME = "sim-servos"  # the server thread's name in /proc/PID/task/TID/comm (and top -H)
FAIR_SLICE_S = 0.0001  # normal scheduling: the EEVDF slice the server thread asks for (module docstring)


class SimulatedBus:
    """A pty-backed bus of simulated Dynamixel servos, served from a background thread.

    ``with SimulatedBus.from_servos([(1, "XM430-W350"), ...]) as bus: bus.port`` gives the device path;
    ``bus.servo(id)`` the servo model (registers, :meth:`goal_history`), ``bus.faults`` the fault set.
    """

    def __init__(self, bus: Bus, baudrate: int = 1_000_000, wire_timing: bool = False,
                 strict_baud: bool = False) -> None:
        self.bus = bus
        self.baudrate = int(baudrate)
        self.wire_timing = bool(wire_timing)
        self.strict_baud = bool(strict_baud)
        self.trace = None  # a text stream: every instruction and reply in hex (debugging a driver)
        self.port: str = ""
        self._master = -1
        self._slave = -1
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._wake_r, self._wake_w = -1, -1
        self.lock = threading.RLock()
        self._parser = P.make_parser(bus.protocol)
        self._pending: list[tuple[float, bytes]] = []
        self._wire_free = 0.0
        self._last_byte = 0.0  # arrival of the last byte read (the firmware's receive timeout counts from it)
        self._spin_s = SPIN_S  # set by the server thread from its own scheduling policy
        self.error: BaseException | None = None
        self.closed = threading.Event()
        self._iterations = 0
        self.slice_s: float | None = None  # the fair-scheduler slice the server thread was granted
        bus.on_vanish = self._vanish

    # --- construction ------------------------------------------------------------------------------
    @classmethod
    def from_servos(cls, servos: Iterable[tuple[int, str]], protocol: float = 2.0, baudrate: int = 1_000_000,
                    wire_timing: bool = False, faults: str | list[Fault] | None = None,
                    clock: Callable[[], float] = time.monotonic, registers: dict[str, int] | None = None,
                    initial_angles: dict[int, float] | None = None,
                    strict_baud: bool = False,
                    servo_registers: dict[int, dict[str, int]] | None = None) -> SimulatedBus:
        """A bus with these ``(id, model)`` servos. ``registers`` overrides factory values on every
        servo (e.g. ``{"Return_Delay_Time": 0}``), ``servo_registers`` on one servo each (``{3:
        {"Baud_Rate": 1}}``: a servo left at another baud), ``faults`` is a spec string or a fault list."""
        fl = parse_faults(faults) if isinstance(faults, str) or faults is None else list(faults)
        bus = Bus(servos, protocol=protocol, clock=clock, faults=fl, initial_angles=initial_angles)
        from embody.servo import tables as T

        for s in bus.servos.values():
            with contextlib.suppress(KeyError):
                s.set("Baud_Rate", T.baud_value(int(baudrate), bus.protocol))
            own = (servo_registers or {}).get(s.id, {})
            for name, value in {**(registers or {}), **own}.items():
                if name not in s.table:
                    raise BusConfigError(f"servo {s.id} ({s.table.key}) has no register {name!r}")
                s.poke(name, value)
        absent = sorted(set(servo_registers or {}) - set(bus.servos))
        if absent:
            raise BusConfigError(f"register overrides for absent servo id(s) {absent}")
        return cls(bus, baudrate=baudrate, wire_timing=wire_timing, strict_baud=strict_baud)

    @classmethod
    def from_robot(cls, spec, *, baudrate: int | None = None, physics: bool = False,
                   **kwargs) -> SimulatedBus:
        """A bus for a :class:`embody.robot.RobotSpec`: its servo ids, models, protocol and baud rate.
        Servos start at the robot's rest pose; ``physics=True`` couples them to a MuJoCo model of it."""
        servos = [(j.servo_id, j.model) for j in spec.joints]
        rest = spec.transmission.to_servo(spec.rest)  # gears and couplings: embody.transmission
        angles = {j.servo_id: float(a) for j, a in zip(spec.joints, rest, strict=True)}
        kwargs.setdefault("initial_angles", angles)
        sb = cls.from_servos(servos, protocol=spec.bus.protocol,
                             baudrate=baudrate or spec.bus.baudrate, **kwargs)
        if physics:
            from sim.servos.physics import Physics

            sb.bus.physics = Physics(spec, sb.bus)
        return sb

    # --- in-process API ----------------------------------------------------------------------------
    def servo(self, dxl_id: int):
        return self.bus.servos[dxl_id]

    @property
    def servos(self):
        return self.bus.servos

    @property
    def faults(self):
        return self.bus.faults

    def goal_history(self, dxl_id: int) -> list[int]:
        """Every Goal_Position (ticks) servo ``dxl_id`` accepted, in order (after the server has handled
        everything already written to the port)."""
        self._settle()
        with self.lock:
            return self.bus.servos[dxl_id].goal_positions()

    def commands(self, dxl_id: int):
        """Every write servo ``dxl_id`` received (accepted or refused), as :class:`Command` records."""
        self._settle()
        with self.lock:
            return list(self.bus.servos[dxl_id].commands)

    def _settle(self) -> None:
        if self._thread is not None and threading.current_thread() is not self._thread:
            self.wait_idle(0.5)

    def wait_idle(self, timeout: float = 2.0) -> bool:
        """Block until the server has read and handled every byte written to the port so far (tests use
        this after a write that gets no reply, e.g. a sync write). False on timeout.

        The kernel moves bytes from the pty's slave to its master asynchronously, so "nothing to read"
        must hold twice, at least 2 ms and two server-loop iterations apart, with no partial packet
        parsed and no reply waiting."""
        deadline = time.monotonic() + timeout
        quiet_since: tuple[float, int] | None = None
        while time.monotonic() < deadline:
            if self._master < 0:
                return True
            try:
                waiting = struct.unpack("i", fcntl.ioctl(self._master, termios.FIONREAD, b"\0\0\0\0"))[0]
            except OSError:
                return True
            if waiting == 0 and not self._pending and not self._parser.pending:
                now = time.monotonic()
                if quiet_since is None:
                    quiet_since = (now, self._iterations)
                elif now - quiet_since[0] >= 0.002 and self._iterations >= quiet_since[1] + 2:
                    return True
                self._poke()  # the loop sleeps while nothing is due: make it go round
            else:
                quiet_since = None
            time.sleep(0.0005)
        return False

    def add_fault(self, spec: str | Fault) -> list[Fault]:
        """Add faults (spec string or :class:`Fault`); times in the spec are seconds since the bus started."""
        fl = parse_faults(spec) if isinstance(spec, str) else [spec]
        with self.lock:
            for f in fl:
                self.bus.faults.add(f)
        self._poke()  # a timed fault may be due before the loop would wake by itself
        return fl

    def _now_rel(self) -> float:
        return self.bus.rel(self.bus.clock())

    def silence(self, dxl_id: int) -> Fault:
        """Servo ``dxl_id`` stops answering (drops off the bus) until :meth:`restore`."""
        return self.add_fault(Fault("silent", frozenset([dxl_id]), self._now_rel()))[0]

    def restore(self, dxl_id: int | None = None) -> None:
        """Undo :meth:`silence` (and other window faults) for one servo, or all faults when None."""
        with self.lock:
            self.bus.faults.clear(None, dxl_id)

    def inject_hardware_error(self, dxl_id: int, bits: int) -> None:
        with self.lock:
            self.bus.servos[dxl_id].raise_hardware_error(self.bus.clock(), bits)

    def set_supply_voltage(self, volts: float) -> None:
        with self.lock:
            self.bus.set_supply_voltage(volts)

    def vanish(self) -> None:
        """Close the pty now: the port disappears as an unplugged adapter's would."""
        self._vanish()

    # --- life cycle --------------------------------------------------------------------------------
    def start(self) -> SimulatedBus:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.port = os.ttyname(slave)
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)  # a poke never blocks; a full pipe already means "wake up"
        self._stop.clear()
        # A client in this process busy-waits in the SDK's receive loop holding the GIL; with the default
        # 5 ms switch interval the server thread would answer late. Shorten it while we serve.
        _shorten_switch_interval(True)
        self._switch = True
        self._thread = threading.Thread(target=self._serve, name=f"sim-servos {self.port}", daemon=True)
        self._ready.clear()
        self._thread.start()
        self._ready.wait(2.0)  # its name and scheduling are set before anyone looks at them
        return self

    def stop(self) -> None:
        self._stop.set()
        self._poke()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_fds()
        if getattr(self, "_switch", False):
            _shorten_switch_interval(False)
            self._switch = False
        for fd in (self._wake_r, self._wake_w):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._wake_r = self._wake_w = -1

    def __enter__(self) -> SimulatedBus:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _close_fds(self) -> None:
        for attr in ("_master", "_slave"):
            fd = getattr(self, attr)
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
                setattr(self, attr, -1)
        self.closed.set()

    def _vanish(self) -> None:
        self.bus.vanished = True
        if threading.current_thread() is self._thread:
            self._close_fds()
        else:
            self._stop.set()
            self._poke()
            if self._thread is not None:
                self._thread.join(timeout=2.0)
            self._close_fds()

    # --- the server loop -----------------------------------------------------------------------------
    def _byte_time(self) -> float:
        return 10.0 / self.baudrate

    def _serve(self) -> None:
        _name_thread(THREAD_NAME)
        realtime = _realtime_thread()
        self._spin_s = SPIN_RT_S if realtime else SPIN_S
        if not realtime:
            self.slice_s = _ask_for_slice(FAIR_SLICE_S)
        self._ready.set()
        try:
            self._loop()
        except BaseException as exc:  # noqa: BLE001 - reported to the owner, never silently lost
            self.error = exc
            import traceback

            sys.stderr.write(f"sim-servos: server thread for {self.port} died:\n{traceback.format_exc()}")
        finally:
            if self.bus.vanished:
                self._close_fds()

    def _timeout(self, now: float) -> float:
        """How long the loop may sleep: until a reply is due, a partial packet expires, or the bus has
        timed work (faults, physics, a moving servo); with none of these, until the host writes."""
        timeout = IDLE_WAIT_S
        t = self.bus.next_tick(now)
        if t is not None:
            timeout = min(timeout, t - now)
        if self._pending:
            timeout = min(timeout, self._pending[0][0] - now)
        if self._parser.pending:
            timeout = min(timeout, self._last_byte + IDLE_EXPIRE_S - now)
        return max(0.0, timeout)

    def _poke(self) -> None:
        """Wake the server loop (it may be sleeping until the host writes)."""
        if self._wake_w >= 0:
            with contextlib.suppress(OSError):
                os.write(self._wake_w, b"x")

    def _loop(self) -> None:
        while not self._stop.is_set() and self._master >= 0:
            self._iterations += 1
            timeout = self._timeout(time.monotonic())
            if timeout > self._spin_s or not self._pending:
                r, _, _ = select.select([self._master, self._wake_r], [], [], timeout)
            else:
                r = [self._master] if _readable(self._master) else []
            if self._stop.is_set():
                break
            if self._wake_r in r:
                with contextlib.suppress(OSError):
                    os.read(self._wake_r, 4096)
            if self._master in r:
                try:
                    data = os.read(self._master, 4096)
                except OSError as exc:
                    if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                        data = b""
                    elif exc.errno == errno.EIO:
                        data = b""  # no client has the slave open (cannot happen while we hold it)
                    else:
                        raise
                if data:
                    self._on_bytes(data, time.monotonic())
            now = time.monotonic()
            # The firmware's receive timeout counts from the last byte *on the wire*: bytes already in
            # the pty (arrived while this process was not scheduled) are not a gap, so read them first.
            if self._parser.pending and now - self._last_byte > IDLE_EXPIRE_S and not _readable(self._master):
                with self.lock:
                    for pkt in self._parser.expire():
                        self._dispatch(pkt, now, len(pkt.raw))
            with self.lock:
                self.bus.tick()
            if self.bus.vanished:
                self._close_fds()
                break
            self._flush_due()

    def client_baud(self) -> int | None:
        """The baud rate the client set on its end of the pty (pyserial's setBaudRate), if readable."""
        if self._slave < 0:
            return None
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except termios.error:
            return None
        return _SPEEDS.get(speed)

    def _on_bytes(self, data: bytes, t_in: float, flush: bool = True) -> None:
        self._last_byte = t_in
        if self.strict_baud:
            # a servo listening at another baud rate sees only framing errors: it neither acts nor answers
            self.bus.line_baud = self.client_baud()
        with self.lock:
            for pkt in self._parser.feed(data):
                self._dispatch(pkt, t_in, len(pkt.raw), flush)

    def _dispatch(self, pkt: P.Packet, t_in: float, n_bytes: int, flush: bool = True) -> None:
        replies = self.bus.handle(pkt, t_in)
        if self.trace is not None:
            t = self.bus.rel(t_in)
            flag = "" if pkt.ok else "  (bad CRC)"
            self.trace.write(f"{t:10.6f} -> {pkt.raw.hex(' ')}{flag}\n")
            for r in replies:
                self.trace.write(f"{t:10.6f} <- {r.data.hex(' ')}\n")
            self.trace.flush()
        if self.wire_timing:
            bt = self._byte_time()
            t = max(t_in, self._wire_free) + n_bytes * bt  # end of the instruction on the wire
            for r in replies:
                t += r.delay + r.late + len(r.data) * bt
                self._schedule(t, r.data)
            self._wire_free = t
        else:
            for r in replies:
                due = t_in + r.late
                self._schedule(due, r.data)
        if flush:
            self._flush_due()

    def _schedule(self, due: float, data: bytes) -> None:
        self._pending.append((due, data))
        self._pending.sort(key=lambda p: p[0])

    def _flush_due(self) -> None:
        """Write every reply that is due; wait awake for one due within ``_spin_s`` (module docstring)."""
        while self._pending:
            due, data = self._pending[0]
            if due > time.monotonic():
                if due - time.monotonic() > self._spin_s:
                    return  # far off (an injected late reply): the loop's select() sleeps until then
                self._spin_until(due)
            self._pending.pop(0)
            self._write(data)

    def _spin_until(self, due: float) -> None:
        """Hold the CPU until ``due``, taking in (not answering yet) whatever the host sends meanwhile,
        stamped with its own arrival time as wire timing needs."""
        while time.monotonic() < due:
            if self._master >= 0 and _readable(self._master):
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    return
                if data:
                    self._on_bytes(data, time.monotonic(), flush=False)

    def _write(self, data: bytes) -> None:
        if self._master < 0:
            return
        view = memoryview(data)
        deadline = time.monotonic() + 0.05
        while view:
            try:
                n = os.write(self._master, view)
                view = view[n:]
            except BlockingIOError:
                if time.monotonic() > deadline:
                    return  # nobody drains the port: drop the rest, as a wire would
                time.sleep(0.0005)
            except OSError:
                return


_SPEEDS = {getattr(termios, f"B{b}"): b for b in (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000, 1500000,
    2000000, 2500000, 3000000, 3500000, 4000000) if hasattr(termios, f"B{b}")}


_switch_users = 0
_switch_saved = 0.005
_switch_lock = threading.Lock()


def _shorten_switch_interval(on: bool) -> None:
    """Reference-counted: the interval is shortened while at least one in-process bus serves."""
    global _switch_users, _switch_saved
    with _switch_lock:
        if on:
            if _switch_users == 0:
                _switch_saved = sys.getswitchinterval()
                sys.setswitchinterval(min(_switch_saved, 0.0002))
            _switch_users += 1
        elif _switch_users > 0:
            _switch_users -= 1
            if _switch_users == 0:
                sys.setswitchinterval(_switch_saved)


def _realtime_thread() -> bool:
    """Whether the calling thread runs under a real-time policy (Linux: per thread; 0 = this one)."""
    try:
        return os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR)
    except (AttributeError, OSError):
        return False


_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274, "armv7l": 380, "riscv64": 274}


class _SchedAttr(ctypes.Structure):  # struct sched_attr, SCHED_ATTR_SIZE_VER0
    _fields_ = [("size", ctypes.c_uint32), ("policy", ctypes.c_uint32), ("flags", ctypes.c_uint64),
                ("nice", ctypes.c_int32), ("priority", ctypes.c_uint32), ("runtime", ctypes.c_uint64),
                ("deadline", ctypes.c_uint64), ("period", ctypes.c_uint64)]


def _ask_for_slice(slice_s: float) -> float | None:
    """Ask the fair scheduler for a short slice for the calling thread (Linux 6.12+ EEVDF reads a
    SCHED_OTHER thread's ``sched_runtime`` as its slice; no privilege needed). Returns the slice asked
    for, or None where the call is not available (older kernels accept and ignore it)."""
    nr = _SCHED_SETATTR.get(platform.machine())
    if not sys.platform.startswith("linux") or nr is None:
        return None
    try:
        nice = os.getpriority(os.PRIO_PROCESS, 0)
        attr = _SchedAttr(ctypes.sizeof(_SchedAttr), os.SCHED_OTHER, 0, nice, 0, int(slice_s * 1e9), 0, 0)
        if ctypes.CDLL(None, use_errno=True).syscall(nr, 0, ctypes.byref(attr), 0) != 0:
            return None
    except (OSError, AttributeError):
        return None
    return slice_s


def _name_thread(name: str) -> None:
    """Give the calling thread an OS-visible name (Linux ``PR_SET_NAME``), so tools and tests can find
    the thread that answers the host among the interpreter's others."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).prctl(15, name.encode()[:15], 0, 0, 0)


def server_threads(pid: int) -> list[int]:
    """Thread ids of the server threads of process ``pid`` (by :data:`THREAD_NAME`); [] if none."""
    out = []
    with contextlib.suppress(OSError):
        for tid in os.listdir(f"/proc/{pid}/task"):
            with contextlib.suppress(OSError), open(f"/proc/{pid}/task/{tid}/comm") as fh:
                if fh.read().strip() == THREAD_NAME:
                    out.append(int(tid))
    return out


def _readable(fd: int) -> bool:
    r, _, _ = select.select([fd], [], [], 0)
    return bool(r)


__all__ = ["SimulatedBus", "BusConfigError"]
