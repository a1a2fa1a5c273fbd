"""A robot on two adapters (``buses:``): the loader, and one stream driving two emulators on the same
deadline, where a fault on one bus aborts both safely."""

from __future__ import annotations

import numpy as np
import pytest
from robot_yaml import op3_raw, two_bus_op3_raw, write_robot

from embody.errors import SafeAbort
from embody.robot import RobotSpecError, load_robot
from embody.stream import Streamer, StreamOptions
from embody.stream.sinks import MultiBusSink, sink_for
from embody.stream.telemetry import Telemetry

pytest.importorskip("sim.servos.server")

def _two_bus_op3(tmp_path):
    """The OP3 with arms and head on adapter `upper`, legs on `legs`, the legs' ids restarting at 1."""
    raw = two_bus_op3_raw()
    return load_robot(write_robot(tmp_path, raw)), raw


def test_buses_load_with_ids_unique_per_bus(tmp_path):
    spec, raw = _two_bus_op3(tmp_path)
    assert set(spec.buses) == {"upper", "legs"} and spec.bus == spec.buses["upper"]
    legs = spec.on_bus("legs")
    assert len(legs.joints) == 12 and [j.servo_id for j in legs.joints] == list(range(1, 13))
    assert not legs.buses and legs.bus.port == "/dev/ttyUSB1"
    assert spec.to_dict()["joints"][6]["bus"] == "legs"
    raw["joints"][0]["bus"] = "lower"
    with pytest.raises(RobotSpecError, match=r"joints\[0\] \(r_sho_pitch\).bus: 'lower' is not one of "
                                             r"'upper', 'legs'"):
        load_robot(write_robot(tmp_path, raw))
    raw["joints"][0]["bus"] = "upper"
    raw["joints"][1]["id"] = 1  # r_sho_pitch has id 1 on upper too
    with pytest.raises(RobotSpecError, match=r"servo id 1 already used on bus upper by joints\[0\]"):
        load_robot(write_robot(tmp_path, raw))


def test_a_joint_cannot_name_a_bus_of_a_one_bus_robot(tmp_path):
    raw = op3_raw()
    raw["joints"][0]["bus"] = "upper"
    with pytest.raises(RobotSpecError, match=r"joints\[0\] \(r_sho_pitch\).bus: this robot has one bus"):
        load_robot(write_robot(tmp_path, raw))


def _stream(spec, sink, frames):
    options = StreamOptions(rate_hz=30.0, soft_start=False, end_ramp=False)
    header = {"names": spec.joint_names, "rate_hz": 30.0, "robot": spec.name}
    return Streamer.for_robot(sink, spec, options, Telemetry(None, header)).run(frames)


def test_one_stream_drives_both_buses_on_the_same_deadline(tmp_path, loopback):
    """Both emulators in this process behind loopback ports, on the loop's simulated clock (on the real
    clock a loaded machine made the emulators answer late; test_stream_buses_cli drives two emulator
    processes on real ptys)."""
    spec, _ = _two_bus_op3(tmp_path)
    pose = np.array([spec.pose()[n] for n in spec.joint_names])
    frames = np.tile(pose, (30, 1))
    head = spec.index("head_pan")
    frames[:, head] += np.linspace(0.0, 0.3, 30)  # a slow head turn on `upper`
    loopback.start(spec, bus="upper")
    loopback.start(spec, bus="legs")
    upper, legs = (loopback.sims[loopback.port_of(bus)] for bus in ("upper", "legs"))
    sink = sink_for(spec, ports={bus: loopback.port_of(bus) for bus in ("upper", "legs")})
    assert isinstance(sink, MultiBusSink)
    summary = _stream(spec, sink, frames)
    assert not summary.aborted
    n_upper = len(upper.goal_history(spec.joint("head_pan").servo_id))
    n_legs = len(legs.goal_history(spec.joint("l_knee").servo_id))
    # every tick put one goal on each bus (plus the start's goal := present on each)
    assert n_upper == n_legs >= 30
    last = upper.goal_history(spec.joint("head_pan").servo_id)[-1]
    want = upper.servo(spec.joint("head_pan").servo_id).table.rad_to_tick(frames[-1, head])
    assert abs(last - want) <= 1
    knee = spec.joint("l_knee")
    assert legs.goal_history(knee.servo_id)[-1] == legs.servo(knee.servo_id).table.rad_to_tick(
        spec.standing_pose["l_knee"])


def test_a_fault_on_one_bus_aborts_both(tmp_path, loopback):
    """Both emulators in this process behind loopback ports, on the loop's simulated clock: the 4 s
    before the silence cost their computing time only."""
    spec, _ = _two_bus_op3(tmp_path)
    pose = np.array([spec.pose()[n] for n in spec.joint_names])
    frames = np.tile(pose, (300, 1))  # 10 s: the legs go silent 4 s after their emulator started
    loopback.start(spec, bus="upper")
    loopback.start(spec, bus="legs", faults="silent:all@4-60")
    sink = sink_for(spec, ports={bus: loopback.port_of(bus) for bus in ("upper", "legs")})
    with pytest.raises(SafeAbort, match=r"no valid reply from servo 1 on bus legs \(r_hip_yaw\)"):
        _stream(spec, sink, frames)
    sent = len(loopback.sims[loopback.port_of("upper")].goal_history(spec.joint("head_pan").servo_id))
    assert 4 * 30 - 5 <= sent < 300  # it streamed until the silence, then the healthy bus stopped too
    assert all(s.bus.port is None for s in sink.sinks)  # every port released
    with pytest.raises(Exception, match="give a port per bus"):
        sink_for(spec, port="/dev/ttyUSB0")
