"""Bring-up commands against the emulator on a pty with scripted faults: a missing servo, a servo at
another baud rate, a wrong model, a hardware error, a wrong mode. The emulator's server thread runs in
this process (``bus()``: no interpreter to start per bus); the scans of a mismatching bus and of a
Protocol 1.0 bus talk to `python -m sim.servos` in its own process, as `embody sim-servos` runs."""

from __future__ import annotations

import io
import json
import sys

import pytest

from embody.cli import main

runner = pytest.importorskip("sim.servos.runner")

OP3_BAUD = 2_000_000
# op3's 20 ids: 18 left at the factory 57600, 19 an XL430 instead of an XM430, 20 absent
FAULTY = "1..18:XM430-W350,19:XL430-W250"


def bus(servos=FAULTY, baud=OP3_BAUD, regs=None, faults=None):
    from sim.servos.server import SimulatedBus

    return SimulatedBus.from_servos(runner.parse_servo_list(servos), baudrate=baud, strict_baud=True,
                                    servo_registers=runner.parse_servo_registers(regs), faults=faults)


def last_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("error:") and "Traceback" not in "\n".join(err)
    return err[-1]


def test_scan_reports_each_mismatch_against_the_robot_and_exits_1(capsys):
    with runner.start_process(servos=FAULTY, baud=OP3_BAUD, strict_baud=True, faults="hwerror:2=overload@0",
                              servo_registers="18:Baud_Rate=1,3:Operating_Mode=1") as proc:
        rc = main(["scan", "--port", proc.port, "--robot", "op3", "--protocol", "2",
                   "--baud", "2000000,57600", "--json"])
    assert rc == 1
    doc = json.loads(capsys.readouterr().out)
    status = {r["id"]: r["status"] for r in doc["rows"]}
    assert status[1] == "ok" and status[4] == "ok"
    assert status[2] == "hardware error: overload"
    assert status[3].startswith("wrong mode: velocity")
    assert status[18] == "wrong baud: 57600, the robot's bus is 2000000"
    assert status[19] == "wrong model: XL430-W250 (model 1060)"
    assert status[20] == "missing"
    assert doc["ok"] is False
    found = {s["id"]: s for s in doc["servos"]}
    assert found[18]["baud"] == 57600 and found[1]["return_delay_us"] == 500
    assert found[1]["firmware"] is not None and found[1]["voltage_v"] == pytest.approx(12.0, abs=1.0)


def test_scan_of_a_matching_bus_exits_0_and_an_extra_servo_is_named(capsys):
    with bus(servos="1..20:XM430-W350,30:XM430-W350") as proc:
        rc = main(["scan", "--port", proc.port, "--robot", "op3", "--protocol", "2", "--baud", "2000000"])
    out = capsys.readouterr().out
    assert rc == 1 and "extra: not in the robot description" in out
    with bus(servos="1..20:XM430-W350") as proc:
        rc = main(["scan", "--port", proc.port, "--robot", "op3", "--protocol", "2", "--baud", "2000000"])
    assert rc == 0 and "op3: all 20 servos match" in capsys.readouterr().out


def test_servo_status_clear_and_torque_off(capsys):
    with bus(faults="hwerror:2=overload@0") as proc:
        args = ["--robot", "op3", "--port", proc.port, "--ids", "1..3"]
        assert main(["servo", "status", *args]) == 1
        out = capsys.readouterr().out
        assert "overload" in out.splitlines()[3] and out.splitlines()[3].startswith("2 ")
        assert main(["servo", "clear", *args]) == 0
        assert "rebooted 1 servo(s): 2" in capsys.readouterr().out
        assert main(["servo", "status", *args]) == 0
        capsys.readouterr()
        assert main(["servo", "torque-off", "--robot", "op3", "--port", proc.port]) == 1
        assert "19 of 20 servos; no answer from 20" in capsys.readouterr().out  # 20 is not on the bus
        assert main(["servo", "status", "--robot", "op3", "--port", proc.port, "--ids", "21"]) == 2
        assert "op3 has no servo id(s) [21]" in last_error(capsys)


def test_setup_servos_sets_id_baud_and_return_delay_of_a_factory_servo(capsys):
    with bus(servos="1:XM430-W350", baud=57600) as proc:
        rc = main(["setup-servos", "--robot", "op3", "--port", proc.port, "--joint", "r_el", "--yes",
                   "--baud", "57600,2000000"])
        assert rc == 0, capsys.readouterr()
        assert "r_el: servo 5 set (XM430-W350, 2000000 baud, return delay 0 us)" in capsys.readouterr().out
        rc = main(["scan", "--port", proc.port, "--protocol", "2", "--baud", "2000000,57600", "--json"])
    servos = json.loads(capsys.readouterr().out)["servos"]
    assert [(s["id"], s["baud"], s["return_delay_us"]) for s in servos] == [(5, 2_000_000, 0)]


def test_setup_servos_refuses_a_wrong_model_and_an_empty_bus(capsys):
    with bus(servos="1:XL430-W250", baud=57600) as proc:
        rc = main(["setup-servos", "--robot", "op3", "--port", proc.port, "--joint", "r_el", "--yes",
                   "--baud", "57600"])
    out = capsys.readouterr().out
    assert rc == 1 and "r_el: not set up: the connected servo is XL430-W250, r_el needs XM430-W350" in out
    with bus(servos="1:XM430-W350", baud=1_000_000) as proc:  # nothing can answer: short timeouts do
        rc = main(["setup-servos", "--robot", "op3", "--port", proc.port, "--joint", "r_el", "--yes",
                   "--baud", "57600", "--latency-ms", "1"])
    assert rc == 1 and "no servo answers" in capsys.readouterr().out


def test_setup_servos_in_a_script_needs_yes(capsys, monkeypatch):
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))
    assert main(["setup-servos", "--robot", "op3", "--port", "/dev/null"]) == 2
    assert "add --yes" in last_error(capsys)


def test_stream_at_the_wrong_baud_is_one_line_that_suggests_scan(tmp_path, capsys):
    import numpy as np

    from embody.robot import load_robot
    from embody.trajectory import Trajectory, save_trajectory

    robot = load_robot("op3")
    traj = save_trajectory(Trajectory(robot.joint_names, np.tile(robot.rest, (3, 1)), 30.0),
                           tmp_path / "t.npz")
    with bus(servos="1..20:XM430-W350", baud=57600) as proc:
        rc = main(["stream", str(traj), "--robot", "op3", "--port", proc.port, "--unvalidated", "--yes"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len([e for e in err if e.startswith("error:")]) == 1
    assert "no servo answers at 2000000 baud" in err[-1] and f"embody scan --port {proc.port}" in err[-1]


def test_exercise_moves_one_joint_and_reports_tracking(capsys, tmp_path):
    tel = tmp_path / "ex.jsonl"
    rc = main(["exercise", "--robot", "op3", "--port", "sim", "--joint", "head_pan", "--period-s", "1",
               "--cycles", "1", "--telemetry", str(tel)])
    out = capsys.readouterr().out
    assert rc == 0 and "tracking of head_pan: lag" in out
    lines = [json.loads(x) for x in tel.read_text().splitlines()]
    k = lines[0]["header"]["names"].index("head_pan")
    goals = [t["goal"][k] for t in lines if "tick" in t]
    assert max(goals) == pytest.approx(-min(goals), abs=0.02) and 0.1 < max(goals) < 0.18  # +-10 deg
    others = [t["goal"][0] for t in lines if "tick" in t]
    assert max(others) - min(others) < 1e-6  # nothing else moved


def test_exercise_aborts_on_a_hardware_error_and_refuses_bad_joints(capsys):
    rc = main(["exercise", "--robot", "op3", "--port", "sim", "--joint", "head_pan", "--period-s", "2",
               "--cycles", "1", "--faults", "hwerror:19=overload@1.5"])
    assert rc == 1 and "hardware error on servo 19 (head_pan)" in last_error(capsys)
    assert main(["exercise", "--robot", "op3", "--port", "sim", "--joint", "tail"]) == 2
    assert "not a joint of op3" in last_error(capsys)
    assert main(["exercise", "--robot", "op3", "--port", "sim", "--joint", "r_knee"]) == 2
    assert "standing pose" in last_error(capsys)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_ports_lists_and_names_the_adapter_that_appeared(capsys, monkeypatch):
    from types import SimpleNamespace

    from embody.commands import ports

    u2d2 = SimpleNamespace(device="/dev/ttyUSB0", vid=0x0403, pid=0x6014, description="U2D2",
                           serial_number="FT4NNZ", hwid="")
    seen = iter([{}, {"/dev/ttyUSB0": u2d2}])
    monkeypatch.setattr(ports, "_comports", lambda: next(seen))
    monkeypatch.setattr(sys, "stdin", _Terminal("\n"))
    assert main(["ports", "--plug"]) == 0
    out = capsys.readouterr().out
    assert "0403:6014" in out and "your adapter is /dev/ttyUSB0" in out
    monkeypatch.setattr(ports, "_comports", lambda: {})
    with bus(servos="1:XM430-W350") as proc:
        assert main(["ports", proc.port]) == 0
        assert "pty (none)" in capsys.readouterr().out
    assert main(["ports"]) == 1 and "no serial adapter found" in capsys.readouterr().out


def test_scan_can_leave_the_opencr_out_and_power_on_needs_one(capsys):
    with bus(servos="1..20:XM430-W350,200:XM430-W350") as proc:  # an id-200 device stands in for it
        args = ["scan", "--port", proc.port, "--robot", "op3", "--protocol", "2", "--baud", "2000000"]
        assert main(args) == 1 and "200" in capsys.readouterr().out
        assert main([*args, "--ignore-ids", "200"]) == 0
        capsys.readouterr()
    with bus(servos="1..20:XM430-W350") as proc:
        assert main(["servo", "power-on", "--robot", "op3", "--port", proc.port]) == 1
    assert "the OpenCR (id 200) did not accept it" in capsys.readouterr().out
    with bus(servos="1:XM430-W350", baud=57600) as proc:
        assert main(["scan", "--port", proc.port, "--protocol", "2", "--baud", "1000000"]) == 1
    assert "no servo answered" in capsys.readouterr().out


def test_ports_says_how_to_get_permission(monkeypatch, tmp_path):
    from embody.commands import ports

    dev = tmp_path / "ttyUSB0"
    dev.write_text("")
    monkeypatch.setattr(ports.os, "access", lambda *_a: False)
    hint = ports.access(str(dev))
    assert hint.startswith("no permission: sudo usermod -aG ") and "log in again" in hint


def test_setup_servos_asks_before_each_servo(capsys, monkeypatch):
    with bus(servos="1:XM430-W350", baud=57600) as proc:
        monkeypatch.setattr(sys, "stdin", _Terminal("\nn\n"))  # connected; then: do not write
        rc = main(["setup-servos", "--robot", "op3", "--port", proc.port, "--joint", "r_el",
                   "--baud", "57600"])
        assert rc == 1 and "r_el: not set up: skipped" in capsys.readouterr().out
        monkeypatch.setattr(sys, "stdin", _Terminal("\ny\n"))
        rc = main(["setup-servos", "--robot", "op3", "--port", proc.port, "--joint", "r_el", "--baud",
                   "57600,2000000"])
    assert rc == 0 and "r_el: servo 5 set" in capsys.readouterr().out


def test_scan_of_a_protocol_1_bus_names_the_error_bits(capsys):
    with runner.start_process(servos="1..3:MX-28", protocol=1.0, baud=1_000_000, strict_baud=True,
                              faults="hwerror:2=overload@0") as proc:
        rc = main(["scan", "--port", proc.port, "--protocol", "1", "--baud", "1000000", "--ids", "1..4",
                   "--json"])
    servos = {s["id"]: s for s in json.loads(capsys.readouterr().out)["servos"]}
    assert rc == 0 and sorted(servos) == [1, 2, 3]
    assert servos[1]["model"] == "MX-28" and servos[1]["protocol"] == 1.0 and servos[1]["mode"] is None
    assert servos[2]["hw_error_text"] == "overload"


def test_exercise_on_a_port_that_does_not_open_leaves_no_telemetry(tmp_path, capsys):
    tel = tmp_path / "ex.jsonl"
    rc = main(["exercise", "--robot", "op3", "--port", str(tmp_path / "ttyUSB9"), "--joint", "head_pan",
               "--period-s", "1", "--cycles", "1", "--telemetry", str(tel)])
    assert rc == 2 and "cannot open serial port" in last_error(capsys) and not tel.exists()


def test_bring_up_of_a_robot_on_two_buses_takes_one_bus_at_a_time(tmp_path, capsys):
    from robot_yaml import two_bus_op3_raw, write_robot

    robot = str(write_robot(tmp_path, two_bus_op3_raw()))
    with bus(servos="1..12:XM430-W350") as proc:
        args = ["scan", "--port", proc.port, "--robot", robot, "--protocol", "2", "--baud", "2000000"]
        assert main(args) == 2 and "give --bus (upper, legs)" in last_error(capsys)
        assert main([*args, "--bus", "legs"]) == 0
        assert "all 12 servos match" in capsys.readouterr().out
    # exercise streams to every bus (one emulator process per bus with --port sim)
    assert main(["exercise", "--robot", robot, "--port", "sim", "--joint", "head_pan", "--period-s", "1",
                 "--cycles", "1"]) == 0
    assert "tracking of head_pan: lag" in capsys.readouterr().out
    assert main(["exercise", "--robot", robot, "--port", "/dev/ttyUSB0", "--joint", "head_pan"]) == 2
    assert "give --port NAME=DEVICE per bus" in last_error(capsys)
