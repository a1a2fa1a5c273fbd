"""Per-joint servo gains: the YAML's reach the servos (test_robot_transmission.py checks the emulator's
registers), validation's actuators agree with them (a mismatch names both values), and a one-off
``--gains`` override is applied by `embody validate` as by `embody stream` and is part of the robot's
description (so a verdict's hash of ``RobotSpec.to_dict()`` covers it)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from embody.cli import main
from embody.robot import ROBOTS_DIR, RobotSpecError, load_robot
from embody.trajectory import Trajectory, save_trajectory

TODDLER = ROBOTS_DIR / "toddlerbot.yaml"


def _toddler_copy(tmp_path, edit=None):
    raw = yaml.safe_load(TODDLER.read_text())
    raw["mjcf"] = str((TODDLER.parent / raw["mjcf"]).resolve())
    if edit:
        edit(raw)
    path = tmp_path / "toddlerbot.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def standing(tmp_path_factory):
    spec = load_robot("toddlerbot")
    path = tmp_path_factory.mktemp("gains") / "stand.npz"
    pose = np.array([spec.pose()[n] for n in spec.joint_names])
    save_trajectory(Trajectory(spec.joint_names, np.tile(pose, (45, 1)), 30.0), path)
    return path


def test_validation_uses_the_gains_override(standing, capsys):
    """ToddlerBot standing still passes at its own gains; validated with P 100 on every servo (what
    `embody stream --gains 100,0,0` would write) it falls, as issue 14 saw the real robot do."""
    assert main(["validate", str(standing), "--robot", "toddlerbot"]) == 0, capsys.readouterr().out
    capsys.readouterr()
    assert main(["validate", str(standing), "--robot", "toddlerbot", "--gains", "100,0,0"]) == 1
    out = capsys.readouterr().out
    assert "tilt" in out and "FAILED" in out


def test_mjcf_kp_disagreeing_with_the_yaml_gains_is_an_error_naming_both(tmp_path, standing, capsys):
    def edit(raw):
        raw["joints"][0]["gains"] = {"p": 1000, "i": 0, "d": 0}

    rc = main(["validate", str(standing), "--robot", str(_toddler_copy(tmp_path, edit))])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert ("joints[0] (neck_yaw).gains: P 1000 x kp_per_p_gain 0.0078125 through the transmission is kp "
            "9.453 N m/rad, but the MJCF's actuator 'neck_yaw_act' has kp 14.18") in err[0]


def test_override_is_checked_per_register_and_recorded_in_the_description():
    spec = load_robot("toddlerbot")
    assert spec.to_dict()["gains_override"] is None
    over = spec.with_gains((800, 0, 0))
    assert over.to_dict()["gains_override"] == [800, 0, 0] and over.to_dict() != spec.to_dict()
    assert over.effective_gains(over.joint("left_knee")) == (800, 0, 0)
    assert spec.effective_gains(spec.joint("left_knee")) == (2700, 0, 160)
    with pytest.raises(RobotSpecError, match=r"--gains: 20000 is outside Position_P_Gain 0..16383 of XC330"):
        spec.with_gains((20000, 0, 0))
    with pytest.raises(RobotSpecError, match="outside P_Gain 0..254 of MX-28"):
        load_robot("poppy_torso").with_gains((800, 0, 0))
    op3 = load_robot("op3")
    assert op3.effective_gains(op3.joints[0]) is None  # factory gains: the OP3's YAML sets none


def test_stream_records_the_resolved_gains_in_the_telemetry_header(tmp_path, standing, capsys):
    from sim.servos import SimulatedBus

    spec = load_robot("toddlerbot")
    tel = tmp_path / "t.jsonl"
    # the override is part of what was validated: stream refuses it until validate has seen it too
    assert main(["validate", str(standing), "--robot", "toddlerbot", "--gains", "900,0,0"]) == 0, \
        capsys.readouterr().out
    with SimulatedBus.from_robot(spec) as bus:
        rc = main(["stream", str(standing), "--robot", "toddlerbot", "--port", bus.port, "--no-soft-start",
                   "--no-ramp", "--telemetry", str(tel), "--gains", "900,0,0"])
        assert rc == 0, capsys.readouterr().err
        assert bus.servo(7).get("Position_P_Gain") == 900 and bus.servo(7).get("Position_D_Gain") == 0
    header = json.loads(tel.read_text().splitlines()[0])["header"]
    assert header["gains"]["left_knee"] == [900, 0, 0]


def test_a_motor_actuator_is_refused_naming_it(tmp_path, standing, capsys):
    """A torque <motor> on a driven joint (upstream ToddlerBot's own MJCF has them) would take the
    angles validation sends as torques: exit 2 naming the actuator."""
    xml = (TODDLER.parent / "toddlerbot" / "toddlerbot.xml").read_text()
    xml = xml.replace('<position name="neck_yaw_act" joint="neck_yaw" kp="14.18"',
                      '<motor name="neck_yaw_act" joint="neck_yaw" gear="1"')
    (tmp_path / "tb.xml").write_text(xml)

    def edit(raw):
        raw["mjcf"] = str(tmp_path / "tb.xml")

    rc = main(["validate", str(standing), "--robot", str(_toddler_copy(tmp_path, edit))])
    err = capsys.readouterr().err
    assert rc == 2 and "actuator 'neck_yaw_act' on joint neck_yaw is not a position servo" in err, err
