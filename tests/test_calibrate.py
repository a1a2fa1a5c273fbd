"""`embody calibrate` against the emulator: zero offsets from the zero pose, guided direction checks."""

from __future__ import annotations

import math
import time

import pytest
import yaml

from embody.cli import main
from embody.robot import RobotSpecError, load_robot
from embody.servo.calibration import CalibrationError, read_calibration

SimulatedBus = pytest.importorskip("sim.servos.server").SimulatedBus
ROBOT = load_robot("op3")


@pytest.fixture
def sim():
    # The robot "sits in its zero pose" with servos that read these angles (the offsets to find).
    angles = {j.servo_id: math.radians(3.0 * ((j.servo_id % 5) - 2)) for j in ROBOT.joints}
    servos = [(j.servo_id, j.model) for j in ROBOT.joints]
    with SimulatedBus.from_servos(servos, baudrate=2_000_000, initial_angles=angles) as bus:
        bus.expected = angles
        yield bus


def test_records_zero_offsets_and_keeps_directions_with_yes(sim, tmp_path, capsys):
    out = tmp_path / "op3.calibration.yaml"
    rc = main(
        [
            "calibrate",
            "--robot",
            "op3",
            "--port",
            sim.port,
            "-o",
            str(out),
            "--yes",
            "--joints",
            "r_sho_pitch,head_pan",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    cal = read_calibration(out)
    assert cal.robot == "op3" and set(cal.zero_offset) == set(ROBOT.joint_names)
    for j in ROBOT.joints:
        assert cal.zero_offset[j.name] == pytest.approx(sim.expected[j.servo_id], abs=0.003)
        assert cal.direction[j.name] == j.direction
    # The guided moves really reached the servos, and each came back and was left with torque off.
    for name in ("r_sho_pitch", "head_pan"):
        sid = ROBOT.joint(name).servo_id
        assert len(sim.goal_history(sid)) >= 3
        assert not sim.servo(sid).torque
    assert "calibration: op3.calibration.yaml" in capsys.readouterr().out


def test_answering_no_flips_that_joint(sim, tmp_path, monkeypatch):
    answers = iter(["", "n", "y"])  # pose ready; r_sho_pitch wrong way; head_pan fine
    monkeypatch.setattr("builtins.input", lambda _prompt: next(answers))
    out = tmp_path / "cal.yaml"
    assert (
        main(
            [
                "calibrate",
                "--robot",
                "op3",
                "--port",
                sim.port,
                "-o",
                str(out),
                "--joints",
                "r_sho_pitch,head_pan",
                "--flip",
                "l_el",
            ]
        )
        == 0
    )
    cal = read_calibration(out)
    assert (
        cal.direction["r_sho_pitch"] == -1 and cal.direction["head_pan"] == 1 and cal.direction["l_el"] == -1
    )


def test_bad_inputs_exit_2(capsys, tmp_path):
    assert main(["calibrate", "--robot", "op3", "--port", "sim", "--joints", "tail"]) == 2
    assert "unknown joint(s) tail" in capsys.readouterr().err
    assert main(["calibrate", "--robot", "op3", "--port", "sim", "--move-deg", "90"]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: {a: {zero_offset: 1, direction: 2}}\n")
    with pytest.raises(CalibrationError, match="direction"):
        read_calibration(bad)
    with pytest.raises(CalibrationError, match="no such calibration file"):
        read_calibration(tmp_path / "none.yaml")
    bad.write_text("joints: {a: {zero_offset: 1, offset: 2}}\n")
    with pytest.raises(CalibrationError,
                       match=r"bad.yaml: joints.a.offset: unknown key \(did you mean 'zero_offset'"):
        read_calibration(bad)


def test_offsets_beyond_the_yaml_bound_are_refused_and_nothing_is_written(tmp_path, capsys):
    """A robot that is not in its zero pose (here one servo 75 deg off) must not be calibrated with
    --yes: exit 2 naming the joint and the bound, no file."""
    angles = {j.servo_id: 0.0 for j in ROBOT.joints}
    angles[ROBOT.joint("head_pan").servo_id] = math.radians(75.0)
    servos = [(j.servo_id, j.model) for j in ROBOT.joints]
    out = tmp_path / "op3.calibration.yaml"
    with SimulatedBus.from_servos(servos, baudrate=2_000_000, initial_angles=angles) as bus:
        rc = main(["calibrate", "--robot", "op3", "--port", bus.port, "-o", str(out), "--yes"])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists(), err
    assert "max_calibration_offset (30 deg): head_pan +75.0 deg" in err and err.count("\n") == 1
    # and a YAML whose bound allows it calibrates (the bound is the YAML's)
    raw = yaml.safe_load(ROBOT.path.read_text())
    raw["mjcf"] = str(ROBOT.mjcf)
    raw["joint_defaults"]["max_calibration_offset"] = 80
    wide = tmp_path / "op3.yaml"
    wide.write_text(yaml.safe_dump(raw))
    with SimulatedBus.from_servos(servos, baudrate=2_000_000, initial_angles=angles) as bus:
        rc = main(["calibrate", "--robot", str(wide), "--port", bus.port, "-o", str(out), "--yes",
                   "--no-directions"])
    assert rc == 0 and out.exists()
    # the loader applies the same bound to a calibration file it is pointed at
    raw["joint_defaults"]["max_calibration_offset"] = 30
    raw["calibration"] = str(out)
    wide.write_text(yaml.safe_dump(raw))
    with pytest.raises(RobotSpecError, match=r"calibration: joints.head_pan.zero_offset 7[45][.0-9]* deg is "
                                             r"75.0 deg from the "
                                             r"YAML's 0 deg, beyond max_calibration_offset 30 deg"):
        load_robot(wide)


def test_no_answer_on_stdin_is_a_usage_error(sim, tmp_path, monkeypatch, capsys):
    def eof(_prompt):
        raise EOFError

    monkeypatch.setattr("builtins.input", eof)
    assert main(["calibrate", "--robot", "op3", "--port", sim.port, "-o", str(tmp_path / "c.yaml")]) == 2
    assert "--yes" in capsys.readouterr().err


def test_robot_yaml_pointing_at_the_file_uses_it(sim, tmp_path):
    out = tmp_path / "cal.yaml"
    assert (
        main(
            [
                "calibrate",
                "--robot",
                "op3",
                "--port",
                sim.port,
                "-o",
                str(out),
                "--yes",
                "--no-directions",
                "--flip",
                "head_tilt",
            ]
        )
        == 0
    )
    text = ROBOT.path.read_text().replace("mjcf: op3/op3.xml", f"mjcf: {ROBOT.mjcf}")
    yaml_path = tmp_path / "op3.yaml"
    yaml_path.write_text(text + "\ncalibration: cal.yaml\n")
    robot = load_robot(yaml_path)
    for j in robot.joints:
        assert j.zero_offset == pytest.approx(sim.expected[j.servo_id], abs=0.003)
    assert robot.joint("head_tilt").direction == -1


def test_guided_move_is_gentle_whatever_profile_the_streamer_left(tmp_path):
    """After a stream the servos keep a one-tick time-based profile (Drive_Mode bit 2 is EEPROM): the
    guided move must not become a full-speed jump. Measured from the emulator: the desired trajectory
    of the moved servo never runs faster than the calibration speed."""
    from embody.robot import load_robot
    from embody.servo.bus import DynamixelBus
    from embody.servo.calibration import guided_move
    from embody.servo.profile import CALIBRATION_SPEED, slow_move_registers
    from embody.servo.tables import table_for
    from embody.stream.sinks import codecs_for
    from sim.servos.server import SimulatedBus

    robot = load_robot("op3")
    codec = next(c for c in codecs_for(robot) if c.name == "head_pan").narrowed()
    table = table_for("XM430-W350", 2.0)
    timed = {"Profile_Velocity": 175, "Profile_Acceleration": 43}  # 5 deg at 0.5 rad/s: 175 ms
    assert slow_move_registers(table, 4, math.radians(5)) == timed
    assert slow_move_registers(table, 0, 1.0) == {"Profile_Velocity": 21, "Profile_Acceleration": 0}
    assert slow_move_registers(table_for("MX-28", 1.0), 0, 1.0) == {"Moving_Speed": 42}
    sb = SimulatedBus.from_robot(robot, wire_timing=False)
    sb.start()
    try:
        servo = sb.bus.servos[codec.servo_id]
        servo.poke("Drive_Mode", 4)
        servo.poke("Profile_Velocity", 34)
        bus = DynamixelBus(sb.port, robot.bus.baudrate, 2.0, {codec.servo_id: "XM430-W350"})
        bus.open()
        peak = []

        def sleep(s):  # watch the desired velocity every ~2 ms while the calibration waits
            end = time.monotonic() + s
            while time.monotonic() < end:
                v = bus.read(codec.servo_id, "Velocity_Trajectory")
                peak.append(abs(v) * table.rad_s_per_velocity_unit)
                time.sleep(0.002)

        moved = guided_move(bus, codec, math.radians(5), sleep=sleep)
        bus.close()
    finally:
        sb.stop()
    assert moved == pytest.approx(math.radians(5), abs=math.radians(1))
    assert max(peak) <= CALIBRATION_SPEED * 1.4 + 0.05, max(peak)
