"""A robot on two adapters through the command line: `embody stream --port NAME=DEVICE` per bus against
two emulator processes (`embody sim-servos --bus NAME`), `--port sim` starting one emulator per bus, and a
fault on one bus aborting both with exit 1, the telemetry naming the bus."""

from __future__ import annotations

import json

import numpy as np
import pytest
from robot_yaml import two_bus_op3_raw, write_robot

from embody.cli import main
from embody.commands._buses import parse_faults, parse_ports
from embody.errors import UsageError
from embody.robot import load_robot
from embody.servo.tables import table_for
from embody.stream.simport import start_simulator
from embody.trajectory import Trajectory, save_trajectory

pytest.importorskip("sim.servos.runner")

def two_bus_op3(tmp_path):
    """The OP3 with arms and head on adapter `upper`, legs on `legs` (ids restarting at 1)."""
    return write_robot(tmp_path, two_bus_op3_raw(), "op3_two_bus.yaml")


def head_turn(path, spec, seconds=2.0):
    rate = spec.rate_hz
    t = np.arange(int(seconds * rate)) / rate
    pos = np.tile(spec.rest, (len(t), 1))
    pos[:, spec.index("head_pan")] = 0.3 * np.sin(2 * np.pi * 0.5 * t)
    pos[:, spec.index("r_sho_pitch")] = spec.rest[spec.index("r_sho_pitch")] + 0.2 * np.sin(np.pi * t)
    save_trajectory(Trajectory(spec.joint_names, pos, rate), path)
    return path


def telemetry(path):
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    return lines[0]["header"], [x for x in lines if "tick" in x], lines[-1]["summary"]


def goals(commands):
    out: dict[int, list[int]] = {}
    for c in commands:
        if c.get("item") == "Goal_Position":
            out.setdefault(c["id"], []).append(c["value"])
    return out


def test_port_per_bus_and_faults_per_bus_parse(tmp_path):
    spec = load_robot(two_bus_op3(tmp_path))
    assert parse_ports(spec, ["legs=/dev/ttyACM3"]).ports == {"upper": "/dev/ttyUSB0", "legs": "/dev/ttyACM3"}
    assert parse_ports(spec, ["sim"]).sim
    for bad, why in ((["/dev/ttyUSB0"], "give --port NAME=DEVICE per bus"),
                     (["arms=/dev/ttyUSB3"], "no bus named arms"),
                     (["legs=/dev/ttyUSB0"], "named for more than one bus"),
                     (["legs=/dev/a", "legs=/dev/b"], "bus legs given twice"),
                     (["sim", "legs=/dev/a"], "--port sim stands alone")):
        with pytest.raises(UsageError, match=why):
            parse_ports(spec, bad)
    assert parse_faults(spec, ["legs=silent:3@1", "legs=vanish@2"]) == {"legs": "silent:3@1,vanish@2"}
    with pytest.raises(UsageError, match="--faults NAME=SPEC"):
        parse_faults(spec, ["vanish@2"])
    with pytest.raises(UsageError, match="has one bus"):
        parse_ports(load_robot("op3"), ["legs=/dev/ttyUSB1"])


# realtime: two emulator processes answer on the real clock; on a busy core a late reply aborts the stream
@pytest.mark.realtime
def test_stream_drives_two_emulator_processes_after_validation(tmp_path, capsys):
    robot = two_bus_op3(tmp_path)
    spec = load_robot(robot)
    traj = head_turn(tmp_path / "t.npz", spec)
    assert main(["validate", str(traj), "--robot", str(robot)]) == 0
    tel = tmp_path / "tel.jsonl"
    upper = start_simulator(str(robot), bus="upper", record=tmp_path / "upper.jsonl")
    legs = start_simulator(str(robot), bus="legs", record=tmp_path / "legs.jsonl")
    try:
        rc = main(["stream", str(traj), "--robot", str(robot), "--port", f"upper={upper.port}",
                   "--port", f"legs={legs.port}", "--telemetry", str(tel)])
    finally:
        upper.close()
        legs.close()
    assert rc == 0, capsys.readouterr().err
    header, ticks, summary = telemetry(tel)
    assert header["port"] == {"upper": upper.port, "legs": legs.port}
    assert header["validation"]["verdict"] == "passed" and not summary["aborted"]
    up, lo = goals(upper.commands()), goals(legs.commands())
    head, knee = spec.joint("head_pan"), spec.joint("l_knee")
    assert set(up) == {j.servo_id for j in spec.joints if j.bus == "upper"}
    assert set(lo) == set(range(1, 13))  # the legs' own ids on their own bus
    assert len(up[head.servo_id]) == len(lo[knee.servo_id]) >= len(ticks)  # one transfer per bus per tick
    assert len(set(up[head.servo_id])) > 10 and len(set(lo[knee.servo_id])) <= 2  # head moved, legs held


# realtime: the emulators answer on the real clock until the fault (a late reply under load aborts first,
# naming a silent servo instead of the lost port: once in a fresh-clone run beside the realtime pass)
@pytest.mark.realtime
def test_a_vanishing_bus_aborts_both_with_exit_1_naming_it(tmp_path, capsys):
    robot = two_bus_op3(tmp_path)
    spec = load_robot(robot)
    traj = head_turn(tmp_path / "t.npz", spec, seconds=8.0)
    tel = tmp_path / "tel.jsonl"
    rc = main(["stream", str(traj), "--robot", str(robot), "--port", "sim", "--faults", "legs=vanish@3",
               "--telemetry", str(tel), "--unvalidated"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    assert "error: bus legs (" in err and "serial port lost" in err
    header, ticks, summary = telemetry(tel)
    assert set(header["port"]) == {"upper", "legs"}
    assert summary["aborted"] and summary["reason"].startswith("bus legs (")
    assert 10 < len(ticks) < 8 * spec.rate_hz  # it streamed on both, then both stopped


def test_a_silent_bus_aborts_both_and_the_healthy_one_ramps_to_rest(tmp_path, capsys, loopback):
    """Both buses in this process on the loop's simulated clock (the silence at 3 s, the monitor's
    consecutive missing reads and the abort ramp cost their computing time, not 15 s of real time)."""
    robot = two_bus_op3(tmp_path)
    spec = load_robot(robot)
    traj = head_turn(tmp_path / "t.npz", spec, seconds=8.0)
    loopback.start(spec, bus="upper")
    loopback.start(spec, bus="legs", faults="silent:all@3-60")
    rc = main(["stream", str(traj), "--robot", str(robot), "--port", f"upper={loopback.port_of('upper')}",
               "--port", f"legs={loopback.port_of('legs')}", "--unvalidated", "--yes", "--torque-at-exit",
               "off"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err and "no valid reply" in err, err
    assert "bus legs" in err  # the silent bus is the one named
    cmds = loopback.commands("upper")
    head = spec.joint("head_pan")
    last_goal = goals(cmds)[head.servo_id][-1]
    rest_tick = table_for(head.model, 2.0).rad_to_tick(spec.rest[spec.index("head_pan")])
    assert abs(last_goal - rest_tick) <= 1  # the healthy bus ramped to rest
    torque = [c["value"] for c in cmds if c.get("item") == "Torque_Enable" and c["id"] == head.servo_id]
    assert torque[-1] == 0  # and torque went off as asked


def test_sim_servos_needs_a_bus_for_a_robot_with_buses(tmp_path, capsys):
    robot = two_bus_op3(tmp_path)
    assert main(["sim-servos", "--robot", str(robot)]) == 2
    assert "give --bus NAME (one emulator per bus)" in capsys.readouterr().err
    assert main(["sim-servos", "--robot", str(robot), "--bus", "arms"]) == 2
    assert "--bus arms: robot" in capsys.readouterr().err


def test_calibrate_reads_every_bus(tmp_path, capsys):
    """Zero offsets from two adapters, each with its own servo ids, and a guided move on each bus."""
    import math

    from embody.servo.calibration import read_calibration

    SimulatedBus = pytest.importorskip("sim.servos.server").SimulatedBus
    robot = two_bus_op3(tmp_path)
    spec = load_robot(robot)
    buses = {}
    for name in ("upper", "legs"):
        part = spec.on_bus(name)
        angles = {j.servo_id: math.radians(2.0 * ((j.servo_id % 5) - 2) + (1.0 if name == "legs" else 0.0))
                  for j in part.joints}
        buses[name] = SimulatedBus.from_servos([(j.servo_id, j.model) for j in part.joints],
                                               baudrate=part.bus.baudrate, initial_angles=angles)
        buses[name].expected = angles
    out = tmp_path / "cal.yaml"
    with buses["upper"], buses["legs"]:
        rc = main(["calibrate", "--robot", str(robot), "--port", f"upper={buses['upper'].port}",
                   "--port", f"legs={buses['legs'].port}", "-o", str(out), "--yes",
                   "--joints", "head_pan,l_knee"])
        assert rc == 0, capsys.readouterr().err
        for name in ("head_pan", "l_knee"):
            j = spec.joint(name)
            assert len(buses[j.bus].goal_history(j.servo_id)) >= 3  # the guided move went to its own bus
    cal = read_calibration(out)
    for j in spec.joints:
        assert cal.zero_offset[j.name] == pytest.approx(buses[j.bus].expected[j.servo_id], abs=0.003), j.name
