"""The streaming loop: one tick per period on absolute deadlines, every goal through the safety gate.

One tick, in this order (the ROBOTIS pipelining rule: no write between a read request and its reply)::

    collect the read requested last tick (select, no CPU) -> monitor -> gate -> sleep until t_sched
    -> write goal -> request the next read -> telemetry

A run is: open the sink (present pose) -> soft start to the first frame -> the trajectory on the shared
clock -> ramp to rest. A monitoring breach, SIGINT/SIGTERM or a lost port aborts: the servos hold the last
gated goal, a ramp to rest runs if the bus still answers, the torque policy is applied, and
``SafeAbort`` (exit 1) carries the reason.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from embody.errors import EmbodyError, SafeAbort
from embody.servo.bus import PortLost, ServoError
from embody.stream.gate import SafetyGate
from embody.stream.monitor import Monitor, Thresholds
from embody.stream.schedule import Schedule, now, sleep_until, wall_to_monotonic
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


class _Abort(Exception):
    def __init__(self, reason: str, port_lost: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.port_lost = port_lost


class Streamer:
    """Plays (K, n) targets to a Sink at ``options.rate_hz``; see the module docstring."""

    @classmethod
    def for_robot(cls, sink, robot, options: StreamOptions, telemetry: Telemetry):
        """The streamer for a robot's servo sink: the robot's joints, ids, speeds and rest pose, and the
        sink's limits (the YAML's, cut to what the servos can reach)."""
        return cls(sink, robot.joint_names, [j.servo_id for j in robot.joints], sink.lower, sink.upper,
                   robot.max_velocity, robot.rest, options, telemetry)  # fmt: skip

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
    ) -> None:
        self.sink = sink
        self.names = tuple(names)
        self.opt = options
        if not options.rate_hz > 0:
            raise StreamError(f"rate must be positive, got {options.rate_hz}")
        self.dt = 1.0 / options.rate_hz
        self.gate = SafetyGate(names, lower, upper, max_velocity, self.dt)
        self.max_velocity = np.asarray(max_velocity, float)
        self.rest = np.clip(np.asarray(rest, float), self.gate.lower, self.gate.upper)
        self.monitor = Monitor(names, servo_ids, options.thresholds)
        self.tel = telemetry
        self._tick_no = 0
        self._signals: list[str] = []
        self._signals_seen = 0
        self._monitoring = True
        self.last_reading: Reading | None = None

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
            raise _Abort(f"{self._signals[-1]} received")

    # ---- one tick ----------------------------------------------------------------------------
    def _read(self, reply_by: float | None = None) -> Reading | None:
        try:
            reading = self.sink.read_present(reply_by)
        except PortLost as exc:
            raise _Abort(str(exc), port_lost=True) from None
        except ServoError as exc:
            raise _Abort(str(exc)) from None
        if reading is not None:
            self.last_reading = reading
        return reading

    def _tick(self, target: np.ndarray, t_sched: float, frame: int | None = None) -> None:
        """One period. The reply to the previous read is taken and the goal computed *before* the
        deadline (waiting in select, no CPU), so at the deadline only the write remains."""
        k = self._tick_no
        self._tick_no += 1
        if now() > t_sched + self.dt:  # a whole period behind: skip rather than burst
            self.tel.skipped()
            return
        self._check_stop()
        reading = self._read(reply_by=t_sched - min(0.2 * self.dt, 0.003))
        if self._monitoring:
            reason = self.monitor.check(reading)
            if reason:
                raise _Abort(reason)
        goal = self.gate(target)
        sleep_until(t_sched)
        self._check_stop()
        try:
            t_sent = self.sink.send(goal)
        except PortLost as exc:
            raise _Abort(str(exc), port_lost=True) from None
        except ServoError as exc:
            raise _Abort(str(exc)) from None
        self.monitor.sent(goal)
        present = None if reading is None else reading.position
        self.tel.tick(k, t_sched, t_sent, goal, present, self.dt, reading)
        if frame is not None:
            for fs in self.opt.frame_sinks:  # after the bus write: an avatar never delays the robot
                fs.send(frame, frame * self.dt, goal)

    def _play(self, targets: np.ndarray, schedule: Schedule, start_k: int = 0) -> None:
        for i in range(start_k, len(targets)):
            self._tick(targets[i], schedule.at(i))

    def _ramp_to(self, end: np.ndarray) -> None:
        """Soft start / ramp to ``end``, then hold ``end`` until the gate reaches it: a tick skipped on a
        busy host must not leave the robot short of the pose (the gate bounds every step anyway)."""
        speed = self.max_velocity * self.opt.ramp_speed
        end = np.clip(end, self.gate.lower, self.gate.upper)  # where the gate will let it go
        targets = ramp(self.gate.last, end, speed, self.dt)
        sched = Schedule(now() + self.dt, self.dt)
        self._play(targets, sched)
        extra = len(targets)
        while not np.allclose(self.gate.last, end, atol=1e-9) and extra < 2 * len(targets) + 30:
            self._tick(end, sched.at(extra))
            extra += 1

    # ---- a run -------------------------------------------------------------------------------
    def run(self, frames: np.ndarray) -> Summary:
        """Play ``frames`` (K, n). Returns the summary; raises SafeAbort (exit 1) after a safe abort."""
        frames = np.asarray(frames, dtype=np.float64)
        if frames.ndim != 2 or frames.shape[1] != len(self.names) or frames.shape[0] == 0:
            raise StreamError(f"frames must be (K>0, {len(self.names)}), got {frames.shape}")
        old = self._install_signals()
        try:
            try:
                for fs in self.opt.frame_sinks:  # a bad avatar target fails before anything moves
                    fs.open()
                self._run(frames)
            except _Abort as abort:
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

    def _run(self, frames: np.ndarray) -> None:
        try:
            present = self.sink.open()
        except PortLost as exc:
            raise _Abort(str(exc), port_lost=True) from None
        except ServoError as exc:
            raise _Abort(str(exc)) from None
        except BaseException:  # bad configuration (exit 2): nothing moved; release the port
            self.sink.close(torque_off=False)
            raise
        self.last_reading = present
        # A joint resting on a limit reads up to an encoder tick or two past it (AX-12A: 0.3 deg/tick):
        # that is on the limit, not outside it; start the gate from the clipped value (a sub-degree step).
        bad = self.gate.outside_limits(present.position, tol=PRESENT_TOLERANCE_RAD)
        if bad:
            raise _Abort(
                f"present pose outside the joint limits or unknown for {', '.join(bad)}: "
                "not moving (move them inside with torque off)"
            )
        start = np.clip(present.position, self.gate.lower, self.gate.upper)
        self.gate.reset(start)
        self.monitor.sent(start)
        if self.opt.soft_start:
            self._ramp_to(np.where(np.isfinite(frames[0]), frames[0], present.position))
        # The trajectory on the shared clock: frame i is due at t0 + i*dt - latency_offset.
        if self.opt.start_at is not None:
            t0 = wall_to_monotonic(self.opt.start_at)
        else:
            t0 = now() + self.dt + max(0.0, self.opt.latency_offset)
        sched = Schedule(t0 - self.opt.latency_offset, self.dt)
        first_k = sched.first_due_after(now())
        for _ in range(min(first_k, len(frames))):  # frames whose time already passed
            self._tick_no += 1
            self.tel.skipped()
        hook = self.opt.on_start
        for i in range(first_k, len(frames)):
            if hook is not None and t0 <= sched.at(i):
                sleep_until(t0)
                _call_start_hook(hook)
                hook = None
            self._tick(frames[i], sched.at(i), frame=i)
        if hook is not None:
            sleep_until(t0)
            _call_start_hook(hook)
        if self.opt.end_ramp:
            self._ramp_to(self.rest)

    def _abort(self, abort: _Abort) -> None:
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
            except _Abort as again:
                port_ok = not again.port_lost
                log.error("abort ramp stopped: %s", again.reason)
        if port_ok:
            self.sink.close(torque_off=self.opt.torque_off_at_exit)
        else:
            self.sink.close(torque_off=False)  # nothing can be sent; just release the port
        raise SafeAbort(abort.reason)
