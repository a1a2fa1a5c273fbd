"""The streaming loop: one tick per period on absolute deadlines, every goal through the safety gate.

One tick, in this order (the ROBOTIS pipelining rule: no write between a read request and its reply)::

    collect the read requested last tick (select, no CPU) -> monitor -> gate -> sleep until t_sched
    -> write goal -> request the next read -> telemetry

A run is: open the sink (present pose) -> the start check -> soft start to the first frame -> the frames
on the shared clock -> ramp to rest. The frames come from a ``FrameSource``: ``PlannedFrames`` (a whole
trajectory, ``embody stream`` and offline ``perform``) or ``embody.stream.live.LiveFrames`` (frames
arriving while playing, ``perform --live``); both go through this one loop, start check and ramp.
A monitoring breach, SIGINT/SIGTERM, a lost port or a source's ``StreamAbort`` aborts: the servos hold
the last gated goal, a ramp to rest runs if the bus still answers, the torque policy is applied, and
``SafeAbort`` (exit 1) carries the reason.
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from embody.errors import EmbodyError, SafeAbort
from embody.servo.bus import PortLost, ServoError
from embody.stream import schedule
from embody.stream.gate import SafetyGate
from embody.stream.monitor import Monitor, Thresholds
from embody.stream.schedule import MonotonicClock, Schedule
from embody.stream.sinks import Reading, Sink
from embody.stream.telemetry import Summary, Telemetry
from embody.trajectory import Trajectory, TrajectoryError

log = logging.getLogger(__name__)


PRESENT_TOLERANCE_RAD = 0.011  # two AX-12A ticks (0.0051 rad each): quantisation, not a position


class StreamError(EmbodyError, ValueError):
    """A trajectory or option the streamer cannot play (exit 2)."""


@dataclass
class StreamOptions:
    rate_hz: float = 30.0
    soft_start: bool = True
    end_ramp: bool = True  # ramp to rest after the last frame (abort ramps always run if the bus answers)
    ramp_speed: float = 0.25  # soft start and ramps: peak speed as a fraction of each joint's max velocity
    torque_off_at_exit: bool = False  # False: servos keep holding the last goal
    start_at: float | None = None  # wall-clock (time.time()) instant of frame 0: the clock shared with audio
    latency_offset: float = 0.0  # s; each goal is sent this much before its frame time (servo lag)
    on_start: Callable[[], None] | None = None  # called at frame 0's instant (audio playback)
    # Avatars (embody.avatar.vmc.VMCSink) on this same loop: open() before the sink, send(frame_index,
    # t_frame, goal) right after each trajectory frame's write, close() at the end. They never block.
    frame_sinks: Sequence = ()
    thresholds: Thresholds = field(default_factory=Thresholds)
    clock: MonotonicClock | None = None  # the loop's deadlines and sleeps; None: embody.stream.schedule.CLOCK


def plan_frames(traj: Trajectory, names: Sequence[str], rest: np.ndarray, rate_hz: float) -> np.ndarray:
    """Trajectory -> (K, n) targets in ``names`` order sampled at ``rate_hz``; absent joints hold ``rest``.

    Linear interpolation between frames, so a file at another fps plays at the right speed. NaN values
    are kept (the gate rejects them); only structural problems raise.
    """
    unknown = [n for n in traj.names if n not in names]
    if unknown:
        raise TrajectoryError(f"trajectory joints {unknown} are not joints of the robot ({', '.join(names)})")
    pos = np.asarray(traj.positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[0] == 0 or pos.shape[1] != len(traj.names):
        raise TrajectoryError(f"trajectory positions must be (frames>0, {len(traj.names)}), got {pos.shape}")
    n_out = max(1, int(math.floor((traj.n_frames - 1) * rate_hz / traj.fps + 1e-9)) + 1)
    t_out = np.arange(n_out) / rate_hz
    t_in = np.arange(traj.n_frames) / traj.fps
    out = np.tile(np.asarray(rest, dtype=np.float64), (n_out, 1))
    for j, name in enumerate(traj.names):
        col = pos[:, j]
        k = list(names).index(name)
        if traj.n_frames == 1:
            out[:, k] = col[0]
        elif math.isclose(rate_hz, traj.fps):
            out[:, k] = col[:n_out]
        else:
            out[:, k] = np.interp(t_out, t_in, col)
            # np.interp spreads a NaN to its neighbours only through arithmetic; keep NaN frames NaN.
            bad = ~np.isfinite(col)
            if bad.any():
                near = np.clip(np.rint(t_out * traj.fps).astype(int), 0, traj.n_frames - 1)
                out[bad[near], k] = np.nan
    return out


def ramp(start: np.ndarray, end: np.ndarray, speed: np.ndarray, dt: float) -> np.ndarray:
    """(m, n) cosine-profile steps from ``start`` to ``end`` (end included) with peak speed <= ``speed``."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    delta = end - start
    ticks = np.abs(delta) / (np.asarray(speed, float) * dt) * (math.pi / 2.0)
    m = max(1, int(math.ceil(float(np.nanmax(ticks, initial=0.0)))))
    u = np.arange(1, m + 1) / m
    s = 0.5 - 0.5 * np.cos(math.pi * u)
    return start + s[:, None] * delta


def _call_start_hook(hook: Callable[[], None]) -> None:
    """Start audio (or whatever runs on the shared clock); its failure must not stop the motion."""
    try:
        hook()
    except Exception as exc:  # noqa: BLE001 - e.g. PortAudioError: no output device
        log.error("start hook failed (%s); motion continues without it", exc)


class StreamAbort(Exception):
    """Stop the run safely (hold, ramp to rest if the bus answers): raised inside the loop, by a frame
    source too; ``Streamer.run`` turns it into ``SafeAbort`` (exit 1)."""

    def __init__(self, reason: str, port_lost: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.port_lost = port_lost


@contextlib.contextmanager
def bus_errors() -> Iterator[None]:
    """A sink's ``PortLost`` / ``ServoError`` as an abort (after a lost port no ramp is tried)."""
    try:
        yield
    except PortLost as exc:
        raise StreamAbort(str(exc), port_lost=True) from None
    except ServoError as exc:
        raise StreamAbort(str(exc)) from None


class FrameSource(Protocol):
    """Where a run's frames come from. Any method may raise ``StreamAbort``."""

    def start(self) -> np.ndarray:
        """Called once the sink holds the present pose: the first frame, which the soft start reaches
        (NaN joints stay where they are). May wait for it."""
        ...

    def done(self, i: int) -> bool:
        """True when there is no frame ``i`` and none will come."""
        ...

    def frame(self, i: int) -> np.ndarray | None:
        """Frame ``i`` (due at frame 0's instant + i dt), or None when it is not there yet: the loop holds
        the last goal for that tick and the frame is dropped if it comes later."""
        ...


class PlannedFrames:
    """A whole (K, n) trajectory, known before the run."""

    def __init__(self, frames: np.ndarray) -> None:
        self.frames = frames

    def start(self) -> np.ndarray:
        return self.frames[0]

    def done(self, i: int) -> bool:
        return i >= len(self.frames)

    def frame(self, i: int) -> np.ndarray:
        return self.frames[i]


class Streamer:
    """Plays a frame source to a Sink at ``options.rate_hz``; see the module docstring."""

    @classmethod
    def for_robot(cls, sink, robot, options: StreamOptions, telemetry: Telemetry):
        """The streamer for a robot's servo sink: the robot's joints, ids, buses, speeds and rest pose, and
        the sink's limits (the YAML's, cut to what the servos can reach)."""
        return cls(sink, robot.joint_names, [j.servo_id for j in robot.joints], sink.lower, sink.upper,
                   robot.max_velocity, robot.rest, options, telemetry,
                   buses=[j.bus for j in robot.joints])  # fmt: skip

    def __init__(
        self,
        sink: Sink,
        names: Sequence[str],
        servo_ids: Sequence[int],
        lower: np.ndarray,
        upper: np.ndarray,
        max_velocity: np.ndarray,
        rest: np.ndarray,
        options: StreamOptions,
        telemetry: Telemetry,
        buses: Sequence[str] | None = None,
    ) -> None:
        self.sink = sink
        self.names = tuple(names)
        self.opt = options
        if not options.rate_hz > 0:
            raise StreamError(f"rate must be positive, got {options.rate_hz}")
        self.dt = 1.0 / options.rate_hz
        self.clock = options.clock if options.clock is not None else schedule.CLOCK
        self.gate = SafetyGate(names, lower, upper, max_velocity, self.dt)
        self.max_velocity = np.asarray(max_velocity, float)
        self.rest = np.clip(np.asarray(rest, float), self.gate.lower, self.gate.upper)
        self.monitor = Monitor(names, servo_ids, options.thresholds, buses)  # buses: ids repeat across them
        self.tel = telemetry
        self._tick_no = 0
        self._signals: list[str] = []
        self._signals_seen = 0
        self._monitoring = True
        self.last_reading: Reading | None = None
        self.t_first_command: float | None = None  # when the first goal went out (on self.clock)
        self.t_frame0: float | None = None  # frame 0's instant (on self.clock)
        self.held_ticks = 0  # ticks that held the last goal because the source had no frame yet

    # ---- signals -----------------------------------------------------------------------------
    def _on_signal(self, signum, _frame) -> None:
        self._signals.append(signal.Signals(signum).name)

    def _install_signals(self) -> dict:
        old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old[sig] = signal.signal(sig, self._on_signal)
        return old

    def _check_stop(self) -> None:
        if len(self._signals) > self._signals_seen:
            self._signals_seen = len(self._signals)
            raise StreamAbort(f"{self._signals[-1]} received")

    # ---- one tick ----------------------------------------------------------------------------
    def _read(self, reply_by: float | None = None) -> Reading | None:
        with bus_errors():
            reading = self.sink.read_present(None if reply_by is None else self.clock.to_monotonic(reply_by))
        if reading is not None:
            self.last_reading = reading
        return reading

    def _tick(self, target: np.ndarray, sched: Schedule, k_sched: int, frame: int | None = None) -> None:
        """One period, due at ``sched.at(k_sched)``. The reply to the previous read is taken and the goal
        computed *before* the deadline (waiting in select, no CPU), so at the deadline only the write
        remains."""
        k = self._tick_no
        self._tick_no += 1
        t_sched = sched.at(k_sched)
        if self.clock.now() > t_sched + self.dt:  # a whole period behind: skip rather than burst
            self.tel.skipped()
            return
        self._check_stop()
        reading = self._read(reply_by=t_sched - min(0.2 * self.dt, 0.003))
        if self._monitoring:
            reason = self.monitor.check(reading)
            if reason:
                raise StreamAbort(reason)
        goal = self.gate(target)
        sched.wait(k_sched)
        self._check_stop()
        with bus_errors():
            t_sent = self.clock.from_monotonic(self.sink.send(goal))
        if self.t_first_command is None:
            self.t_first_command = t_sent
        self.monitor.sent(goal)
        present = None if reading is None else reading.position
        self.tel.tick(k, t_sched, t_sent, goal, present, self.dt, reading)
        if frame is not None:
            for fs in self.opt.frame_sinks:  # after the bus write: an avatar never delays the robot
                fs.send(frame, frame * self.dt, goal)

    def _ramp_to(self, end: np.ndarray) -> None:
        """Soft start / ramp to ``end``, then hold ``end`` until the gate reaches it: a tick skipped on a
        busy host must not leave the robot short of the pose (the gate bounds every step anyway)."""
        speed = self.max_velocity * self.opt.ramp_speed
        end = np.clip(end, self.gate.lower, self.gate.upper)  # where the gate will let it go
        targets = ramp(self.gate.last, end, speed, self.dt)
        sched = Schedule(self.clock.now() + self.dt, self.dt, self.clock)
        for i, target in enumerate(targets):
            self._tick(target, sched, i)
        extra = len(targets)
        while not np.allclose(self.gate.last, end, atol=1e-9) and extra < 2 * len(targets) + 30:
            self._tick(end, sched, extra)
            extra += 1

    # ---- a run -------------------------------------------------------------------------------
    def run(self, frames: np.ndarray | FrameSource) -> Summary:
        """Play ``frames`` ((K, n) targets, or a FrameSource). Returns the summary; raises SafeAbort
        (exit 1) after a safe abort."""
        if isinstance(frames, np.ndarray) or not hasattr(frames, "frame"):
            frames = np.asarray(frames, dtype=np.float64)
            if frames.ndim != 2 or frames.shape[1] != len(self.names) or frames.shape[0] == 0:
                raise StreamError(f"frames must be (K>0, {len(self.names)}), got {frames.shape}")
            frames = PlannedFrames(frames)
        old = self._install_signals()
        try:
            try:
                for fs in self.opt.frame_sinks:  # a bad avatar target fails before anything moves
                    fs.open()
                self._run(frames)
            except StreamAbort as abort:
                self._abort(abort)
            except BaseException as exc:  # not a fault we handle: servos hold their goal, port released
                self.tel.summary.aborted = True
                self.tel.summary.reason = self.tel.summary.reason or f"{type(exc).__name__}: {exc}"
                self.sink.close(torque_off=False)
                raise
            else:
                self.sink.close(torque_off=self.opt.torque_off_at_exit)
        finally:
            for fs in self.opt.frame_sinks:
                fs.close()
            for sig, handler in old.items():
                signal.signal(sig, handler)
            self.tel.summary.clamps = self.gate.clamps
            self.tel.close()
        return self.tel.summary

    def _start(self) -> Reading:
        """Open the sink and start the gate from the present pose, or refuse to move."""
        with bus_errors():
            present = self.sink.open()
        self.last_reading = present
        # A joint resting on a limit reads up to an encoder tick or two past it (AX-12A: 0.3 deg/tick):
        # that is on the limit, not outside it; start the gate from the clipped value (a sub-degree step).
        bad = self.gate.outside_limits(present.position, tol=PRESENT_TOLERANCE_RAD)
        if bad:
            raise StreamAbort(
                f"present pose outside the joint limits or unknown for {', '.join(bad)}: "
                "not moving (move them inside with torque off)"
            )
        start = np.clip(present.position, self.gate.lower, self.gate.upper)
        self.gate.reset(start)
        self.monitor.sent(start)
        return present

    def _run(self, source: FrameSource) -> None:
        present = self._start()
        first = np.asarray(source.start(), dtype=np.float64)
        if self.opt.soft_start:
            self._ramp_to(np.where(np.isfinite(first), first, present.position))
        # The frames on the shared clock: frame i is due at t0 + i*dt - latency_offset.
        if self.opt.start_at is not None:
            t0 = self.clock.from_wall(self.opt.start_at)
        else:
            t0 = self.clock.now() + self.dt + max(0.0, self.opt.latency_offset)
        self.t_frame0 = t0
        sched = Schedule(t0 - self.opt.latency_offset, self.dt, self.clock)
        i = 0
        for _ in range(sched.first_due_after(self.clock.now())):  # frames whose time already passed
            if source.done(i):
                break
            self._tick_no += 1
            self.tel.skipped()
            i += 1
        hook = self.opt.on_start
        while not source.done(i):
            target = source.frame(i)
            held = target is None
            if held:
                target = self.gate.last
                self.held_ticks += 1
            if hook is not None and t0 <= sched.at(i):
                self.clock.sleep_until(t0)
                _call_start_hook(hook)
                hook = None
            self._tick(target, sched, i, frame=None if held else i)
            i += 1
        if hook is not None:
            self.clock.sleep_until(t0)
            _call_start_hook(hook)
        if self.opt.end_ramp:
            self._ramp_to(self.rest)

    def _abort(self, abort: StreamAbort) -> None:
        summary = self.tel.summary
        summary.aborted, summary.reason = True, abort.reason
        log.error("aborting: %s", abort.reason)
        port_ok = not abort.port_lost
        if port_ok and self.gate.last is not None:
            self._monitoring = False
            try:
                # Servos hold the last gated goal by themselves; ramp to rest only if the bus answers.
                reading = self._read()
                if reading is not None and len(reading.missing) < len(self.names):
                    self._ramp_to(self.rest)
            except StreamAbort as again:
                port_ok = not again.port_lost
                log.error("abort ramp stopped: %s", again.reason)
        if port_ok:
            self.sink.close(torque_off=self.opt.torque_off_at_exit)
        else:
            self.sink.close(torque_off=False)  # nothing can be sent; just release the port
        raise SafeAbort(abort.reason)
