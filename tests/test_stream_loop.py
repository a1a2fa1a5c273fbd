"""The streaming loop against an in-memory sink: phases, monitoring, aborts, telemetry, planning."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time

import numpy as np
import pytest

from embody.errors import EmbodyError, SafeAbort
from embody.stream import Reading, Streamer, StreamOptions, Telemetry, Thresholds, plan_frames, ramp
from embody.stream.live import Feed, LiveFrames
from embody.stream.schedule import SimulatedClock
from embody.trajectory import Trajectory, TrajectoryError

NAMES = ("a", "b")
LOWER = np.array([-1.0, -1.0])
UPPER = np.array([1.0, 1.0])
VMAX = np.array([6.0, 6.0])
REST = np.array([0.0, 0.2])


class FakeSink:
    """Follows goals exactly (or not, per test); records every call."""

    names = NAMES

    def __init__(self, start=(0.0, 0.0), temperature=30.0, stuck=False, slow_tick=None):
        self.pos = np.array(start, dtype=float)
        self.temperature = temperature
        self.stuck = stuck
        self.slow_tick = slow_tick
        self.sent: list[np.ndarray] = []
        self.closed = None
        self.pending = False

    def open(self) -> Reading:
        return self._reading()

    def _reading(self) -> Reading:
        return Reading(position=self.pos.copy(), temperature=np.full(2, self.temperature))

    def send(self, goal):
        assert not self.pending, "write between a read request and its reply"
        self.sent.append(np.array(goal))
        if not self.stuck:
            self.pos = np.array(goal)
        self.pending = True
        if self.slow_tick is not None and len(self.sent) == self.slow_tick:
            time.sleep(0.2)
        return time.monotonic()

    def read_present(self, reply_by=None):
        self.pending = False
        return self._reading()

    def close(self, torque_off):
        self.closed = torque_off


def make(sink, tmp_path=None, **opt):
    """A streamer on a simulated clock (no sleeping, no late tick) unless ``clock=None`` (the real one)."""
    th = opt.pop("thresholds", Thresholds())
    opt.setdefault("clock", SimulatedClock())
    tel = Telemetry(
        None if tmp_path is None else tmp_path / "tel.jsonl",
        {"names": list(NAMES), "rate_hz": 30.0, "robot": "fake", "port": "mem"},
    )
    return Streamer(sink, NAMES, [1, 2], LOWER, UPPER, VMAX, REST, StreamOptions(thresholds=th, **opt), tel)


def wave(n=15):
    t = np.arange(n) / 30
    return np.stack([0.3 * np.sin(2 * np.pi * t), 0.1 * t], axis=1)


def test_run_soft_start_frames_and_ramp_to_rest(tmp_path):
    sink = FakeSink(start=(0.5, -0.5))
    frames = wave()
    summary = make(sink, tmp_path).run(frames)
    assert not summary.aborted and summary.clamps == 0
    sent = np.array(sink.sent)
    # Soft start begins at the present pose and reaches frame 0; then the frames; then rest.
    assert np.allclose(sent[-1], REST)
    # Every frame went out in order, except any the loop skipped on a busy machine (counted as missed).
    idx = [next((i for i, f in enumerate(frames) if np.allclose(g, f)), None) for g in sent]
    played = [i for i in idx if i is not None and i > 0]
    assert played == sorted(played) and len(played) + summary.missed_deadlines >= len(frames) - 1
    assert (np.abs(np.diff(sent, axis=0)) <= VMAX / 30 + 1e-12).all()
    assert sink.closed is False  # default torque policy: keep
    lines = [json.loads(x) for x in (tmp_path / "tel.jsonl").read_text().splitlines()]
    assert lines[0]["header"]["robot"] == "fake" and lines[-1]["summary"]["ticks"] == len(sent)
    assert [x["tick"] for x in lines[1:-1]] == list(range(len(sent)))


def test_live_and_offline_start_one_tick_past_a_limit_the_same_way():
    """One start check and one soft start for both frame sources: a joint resting one encoder tick past
    its limit (quantisation) starts from the limit, clipped, instead of refusing to move."""
    tick = 0.0051  # one AX-12A encoder tick, rad
    frames = wave()
    frames[0, 1] = math.nan  # a NaN first frame: that joint holds during the soft start

    def play(source):
        sink = FakeSink(start=(UPPER[0] + tick, 0.05))
        streamer = make(sink)  # simulated clock: no skipped tick can tell the two runs apart
        summary = streamer.run(source)
        return np.array(sink.sent), summary

    offline, s_off = play(frames)
    feed = Feed()
    feed.push(frames)
    feed.finish()
    live, s_live = play(LiveFrames(feed))
    assert not s_off.aborted and not s_live.aborted
    assert s_off.missed_deadlines == s_live.missed_deadlines == 0
    np.testing.assert_array_equal(live, offline)  # the same soft start, frames and ramp, goal for goal
    # The soft start begins at the limit (not past it) and goes to frame 0; the NaN joint stays put.
    assert offline[0, 0] <= UPPER[0] and offline[0, 0] > frames[0, 0]
    soft = offline[: np.flatnonzero(np.isclose(offline[:, 0], frames[0, 0]))[0] + 1]
    assert (np.diff(soft[:, 0]) < 0).all() and np.allclose(soft[:, 1], 0.05)


def test_torque_off_policy_and_no_ramp():
    sink = FakeSink()
    make(sink, end_ramp=False, soft_start=False, torque_off_at_exit=True).run(wave())
    assert np.allclose(sink.sent[-1], wave()[-1])
    assert sink.closed is True


def test_runtime_nan_is_held_and_counted():
    frames = wave()
    frames[5, 0] = math.nan
    streamer = make(FakeSink(), soft_start=False, end_ramp=False)
    summary = streamer.run(frames)
    assert summary.clamps == 1 and streamer.gate.counts["nan"].tolist() == [1, 0]


def test_overheating_aborts_ramps_to_rest_and_raises_safe_abort():
    sink = FakeSink(temperature=80.0)
    streamer = make(sink)
    with pytest.raises(SafeAbort, match=r"servo 1 \(a\) at 80 C, above max_temperature 75 C") as exc:
        streamer.run(wave())
    assert exc.value.exit_code == 1
    assert streamer.tel.summary.aborted and "80 C" in streamer.tel.summary.reason
    assert np.allclose(sink.sent[-1], REST)  # the abort ramp ran (the bus answered)


def test_stuck_servo_is_a_tracking_error_abort():
    sink = FakeSink(stuck=True)
    frames = np.tile([0.9, 0.0], (40, 1))
    with pytest.raises(SafeAbort, match=r"tracking error on servo 1 \(a\)"):
        make(sink, soft_start=False).run(frames)


def test_present_outside_limits_refuses_to_move():
    sink = FakeSink(start=(1.5, 0.0))
    with pytest.raises(SafeAbort, match="outside the joint limits"):
        make(sink).run(wave())
    assert sink.sent == []


def test_missed_replies_abort_after_the_threshold():
    class Deaf(FakeSink):
        def read_present(self, reply_by=None):
            self.pending = False
            r = self._reading()
            r.position[1] = math.nan
            r.missing = [1]
            return r

    with pytest.raises(SafeAbort, match=r"no valid reply from servo 2 \(b\) for 5 consecutive reads"):
        make(Deaf(), soft_start=False).run(wave(30))


@pytest.mark.realtime
def test_a_tick_late_by_whole_periods_is_skipped_and_counted():
    streamer = make(FakeSink(slow_tick=3), soft_start=False, end_ramp=False, clock=None)  # real time
    summary = streamer.run(wave(20))
    assert summary.missed_deadlines >= 1
    assert summary.ticks < 20  # skipped rather than sent in a burst


def test_start_at_in_the_past_skips_frames_and_on_start_fires_once():
    calls = []
    streamer = make(
        FakeSink(),
        soft_start=False,
        end_ramp=False,
        start_at=time.time() - 0.2,
        on_start=lambda: calls.append(time.monotonic()),
    )
    summary = streamer.run(wave(15))
    assert calls and len(calls) == 1
    assert summary.missed_deadlines >= 5 and summary.ticks <= 10


@pytest.mark.realtime  # a signal mid-stream, on the real clock
def test_sigterm_aborts_safely_and_the_previous_handlers_come_back():
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    streamer = make(FakeSink(), soft_start=False, clock=None)  # real time: the signal comes mid-stream
    threading.Timer(0.15, os.kill, (os.getpid(), signal.SIGTERM)).start()
    with pytest.raises(SafeAbort, match="SIGTERM received"):
        streamer.run(np.zeros((60, 2)))
    # The streamer's own handler must not outlive the run (a later SIGINT would be swallowed).
    assert {sig: signal.getsignal(sig) for sig in before} == before


def test_thresholds_from_robot_yaml_units():
    th = Thresholds.from_mapping(
        {
            "tracking_error_deg": 10,
            "tracking_error_ticks_abort": 4,
            "temperature_abort_c": 70,
            "voltage_min_v": 10.0,
        }
    )
    assert th.max_tracking_error == pytest.approx(math.radians(10)) and th.tracking_error_ticks == 4
    assert th.max_temperature == 70 and th.min_voltage == 10.0 and th.max_missed_replies == 5
    with pytest.raises(EmbodyError, match=r"monitoring.temperatur_abort_c: unknown key \(did you mean "
                                          r"'temperature_abort_c'"):
        Thresholds.from_mapping({"temperatur_abort_c": 40})


def test_plan_frames_resamples_orders_and_fills_rest():
    traj = Trajectory(("b",), np.linspace(0, 1, 61)[:, None], 60.0)
    out = plan_frames(traj, NAMES, REST, 30.0)
    assert out.shape == (31, 2)
    assert np.allclose(out[:, 0], REST[0]) and np.allclose(out[:, 1], np.linspace(0, 1, 31))
    with pytest.raises(TrajectoryError, match=r"\['zz'\] are not joints"):
        plan_frames(Trajectory(("zz",), np.zeros((3, 1)), 30.0), NAMES, REST, 30.0)


def test_ramp_reaches_the_end_below_the_speed():
    r = ramp(np.zeros(2), np.array([1.0, -0.5]), np.array([1.5, 1.5]), 1 / 30)
    assert np.allclose(r[-1], [1.0, -0.5])
    assert (np.abs(np.diff(np.vstack([np.zeros(2), r]), axis=0)) <= 1.5 / 30 + 1e-9).all()


def test_a_failing_start_hook_does_not_stop_the_motion():
    def boom():
        raise RuntimeError("no audio device")

    summary = make(FakeSink(), soft_start=False, end_ramp=False, on_start=boom).run(wave(10))
    assert not summary.aborted and summary.ticks >= 9


def test_an_unexpected_error_releases_the_port_and_propagates():
    class Broken(FakeSink):
        def send(self, goal):
            if len(self.sent) == 3:
                raise ZeroDivisionError("bug")
            return super().send(goal)

    sink = Broken()
    with pytest.raises(ZeroDivisionError):
        make(sink, soft_start=False).run(wave(10))
    assert sink.closed is False  # closed, torque kept (servos hold the last goal)
