"""Validation in MuJoCo: crafted trajectories are caught at the right frame; a gentle gesture passes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from embody.cli import main
from embody.robot import load_robot
from embody.trajectory import Trajectory, save_trajectory
from sim.validate import ValidationInputError, format_table, validate

FPS = 30.0


def gentle(spec, seconds: float = 3.0) -> np.ndarray:
    """A slow in-limit arm and head gesture around the rest pose (legs at the standing pose)."""
    t = np.arange(int(seconds * FPS)) / FPS
    q = np.tile(np.array([spec.pose()[n] for n in spec.joint_names]), (len(t), 1))
    s = np.sin(2 * np.pi * 0.5 * t)
    moves = {"l_sho_pitch": 20 * s, "r_sho_pitch": -20 * s, "l_sho_roll": -10 - 8 * s,
             "r_sho_roll": 10 + 8 * s, "l_el": -25 - 10 * s, "r_el": 25 + 10 * s, "head_pan": 15 * s,
             "head_tilt": -5 + 5 * s}
    for name, deg in moves.items():
        q[:, spec.index(name)] += np.radians(deg)
    return q


def traj(spec, q) -> Trajectory:
    return Trajectory(spec.joint_names, q, FPS)


def test_gentle_gesture_passes(op3):
    report = validate(op3, traj(op3, gentle(op3)))
    assert report.passed, format_table(report)
    names = [c.name for c in report.checks]
    for expected in ("limits_commanded", "velocity", "acceleration", "held_joints", "stability",
                     "limits_achieved", "self_collision", "tracking_max", "tracking_rms", "saturation",
                     "tilt", "feet_contact", "foot_slide"):
        assert expected in names
    assert report.check("tilt").worst < 10
    assert report.check("feet_contact").details["feet"] == ["l_ank_roll_link", "r_ank_roll_link"]


def test_joint_past_its_limit_is_caught_at_the_right_frame(op3):
    q = gentle(op3)
    i = op3.index("head_pan")
    q[:, i] = np.radians(np.arange(len(q)) * 2.0)  # 60 deg/s ramp: crosses +90 deg after frame 45
    report = validate(op3, traj(op3, q))
    c = report.check("limits_commanded")
    assert not c.passed and not report.passed
    assert c.first_bad_frame == int(np.argmax(q[:, i] > op3.upper[i])) == 46
    assert c.details["first_bad_joint"] == "head_pan"
    assert report.check("velocity").passed  # the ramp itself is slow enough
    ach = report.check("limits_achieved")
    # The servo follows the slow ramp (velocity feedforward leaves it a fraction of a degree behind), so
    # it crosses the limit with the command, not before it.
    assert not ach.passed and ach.first_bad_frame >= c.first_bad_frame


def test_step_too_fast_for_the_servo(op3):
    q = gentle(op3)
    i = op3.index("r_sho_pitch")
    q[50:, i] += math.radians(30)  # 30 deg in one frame = 15.7 rad/s, the servo does 3.6
    report = validate(op3, traj(op3, q))
    v = report.check("velocity")
    assert not v.passed and v.first_bad_frame == 50 and v.details["first_bad_joint"] == "r_sho_pitch"
    assert v.frames == [50]
    assert v.worst == pytest.approx(math.radians(30) * FPS / op3.joint("r_sho_pitch").max_velocity, rel=0.05)
    assert not report.check("acceleration").passed
    assert report.check("acceleration").first_bad_frame == 50
    assert report.check("limits_commanded").passed


def test_arms_driven_into_the_torso(op3):
    q = gentle(op3, 4.0)
    q[:] = q[0]
    n = len(q)
    ramp = np.clip((np.arange(n) - 15) / 45.0, 0, 1)  # frames 15..60, slow
    start = q[0].copy()
    for name, deg in (("l_sho_roll", 90.0), ("l_el", -120.0)):
        i = op3.index(name)
        q[:, i] = start[i] + ramp * (math.radians(deg) - start[i])
    report = validate(op3, traj(op3, q))
    c = report.check("self_collision")
    assert not c.passed and not report.passed
    assert 15 < c.first_bad_frame <= 60
    pair = c.details["pairs"][0]
    assert "l_el_link" in pair["bodies"]
    assert any(set(p["bodies"]) == {"body_link", "l_el_link"} for p in c.details["pairs"])
    assert c.worst > 20  # mm: deep, not grazing
    for ok in ("limits_commanded", "velocity", "acceleration"):
        assert report.check(ok).passed, ok  # it is the collision, nothing else, that fails it


def test_legs_commanded_away_from_the_standing_pose(op3):
    q = gentle(op3)
    q[30:, op3.index("l_knee")] += math.radians(5)
    c = validate(op3, traj(op3, q)).check("held_joints")
    assert not c.passed and c.first_bad_frame == 30 and c.details["first_bad_joint"] == "l_knee"


def test_held_joints_may_be_left_out(op3):
    q = gentle(op3)
    arms = [i for i, n in enumerate(op3.joint_names) if n not in op3.standing_pose]
    t = Trajectory([op3.joint_names[i] for i in arms], q[:, arms], FPS)
    report = validate(op3, t)
    assert report.passed and "held_joints" in [c.name for c in report.checks]


def test_poppy_torso_fixed_base_gesture_passes():
    spec = load_robot("poppy_torso")
    t = np.arange(90) / FPS
    q = np.tile(spec.rest, (len(t), 1))
    q[:, spec.index("head_z")] += np.radians(20) * np.sin(2 * np.pi * 0.5 * t)
    q[:, spec.index("head_y")] += np.radians(20) * (1 - np.cos(2 * np.pi * 0.5 * t)) / 2
    q[:, spec.index("l_elbow_y")] -= np.radians(30) * (1 - np.cos(2 * np.pi * 0.5 * t)) / 2
    report = validate(spec, traj(spec, q))
    assert report.passed, format_table(report)
    assert "tilt" not in [c.name for c in report.checks]  # fixed base: no balance checks


# --- bad input: exit 2 -----------------------------------------------------------------------


def test_unknown_joint_names(op3):
    t = Trajectory(["l_sho_pitch", "tail"], np.zeros((5, 2)), FPS)
    with pytest.raises(ValidationInputError, match=r"joint\(s\) tail not in robot 'op3'"):
        validate(op3, t, source="x.npz")


def test_missing_joint(op3):
    names = [n for n in op3.joint_names if n != "l_el"]
    t = Trajectory(names, np.zeros((5, len(names))), FPS)
    with pytest.raises(ValidationInputError, match=r"x.npz: missing joint\(s\) l_el of robot 'op3'"):
        validate(op3, t, source="x.npz")


def test_wrong_fps(op3):
    with pytest.raises(ValidationInputError, match=r"fps 25 but robot 'op3' streams at 30 Hz"):
        validate(op3, Trajectory(op3.joint_names, gentle(op3, 1.0), 25.0), source="x.npz")


def _npz(path, names, positions, fps):
    with open(path, "wb") as fh:
        np.savez(fh, names=np.array(names), positions=positions, fps=np.float64(fps))
    return path


def test_cli_nan_exits_2_naming_frame_and_joint(op3, tmp_path, capsys):
    q = gentle(op3, 1.0)
    q[12, op3.index("r_el")] = np.nan
    path = _npz(tmp_path / "nan.npz", op3.joint_names, q, FPS)
    assert main(["validate", str(path), "--robot", "op3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "frame 12" in err and "'r_el'" in err and err.count("\n") == 1


def test_cli_empty_file_exits_2(op3, tmp_path, capsys):
    path = _npz(tmp_path / "empty.npz", op3.joint_names, np.zeros((0, 20)), FPS)
    assert main(["validate", str(path), "--robot", "op3"]) == 2
    assert "zero frames" in capsys.readouterr().err


def test_cli_unknown_joint_exits_2(tmp_path, capsys):
    path = _npz(tmp_path / "u.npz", ["neck_yaw"], np.zeros((3, 1)), FPS)
    assert main(["validate", str(path), "--robot", "op3"]) == 2
    assert "neck_yaw not in robot 'op3'" in capsys.readouterr().err


def test_cli_audio_needs_render(op3, tmp_path, capsys):
    path = save_trajectory(traj(op3, gentle(op3, 1.0)), tmp_path / "g.npz")
    assert main(["validate", str(path), "--robot", "op3", "--audio", "x.wav"]) == 2
    assert "--audio needs --render" in capsys.readouterr().err


def test_cli_pass_and_fail_exit_codes_and_report(op3, tmp_path, capsys):
    good = save_trajectory(traj(op3, gentle(op3, 2.0)), tmp_path / "good.npz")
    assert main(["validate", str(good), "--robot", "op3", "--report", str(tmp_path / "good.json")]) == 0
    out = capsys.readouterr().out
    assert "PASSED" in out and "self_collision" in out
    rep = json.loads((tmp_path / "good.json").read_text())
    assert rep["passed"] is True and rep["frames"] == 60 and rep["checks"]["velocity"]["passed"]

    q = gentle(op3, 2.0)
    q[40:, op3.index("l_sho_pitch")] += math.radians(40)
    bad = save_trajectory(traj(op3, q), tmp_path / "bad.npz")
    assert main(["validate", str(bad), "--robot", "op3", "--report", str(tmp_path / "bad.json")]) == 1
    out = capsys.readouterr().out
    assert "FAILED" in out and "40 (l_sho_pitch)" in out
    rep = json.loads((tmp_path / "bad.json").read_text())
    assert rep["passed"] is False
    v = rep["checks"]["velocity"]
    assert v["first_bad_frame"] == 40 and v["frames"] == [40] and v["worst"] > v["limit"]


def test_a_diverging_simulation_fails_stability(op3, tmp_path):
    import yaml

    from embody.robot import ROBOTS_DIR

    xml = (ROBOTS_DIR / "op3" / "op3.xml").read_text()
    for old, new in (('kp="21.1"', 'kp="1e6"'), ('forcerange="-4.1 4.1"', 'forcerange="-1e9 1e9"'),
                     ('timestep="0.004"', 'timestep="0.02"'), ('damping="0.851"', 'damping="0"'),
                     ('integrator="implicitfast"', 'integrator="Euler"')):
        assert old in xml
        xml = xml.replace(old, new)
    (tmp_path / "stiff.xml").write_text(xml)
    raw = yaml.safe_load((ROBOTS_DIR / "op3.yaml").read_text())
    raw["mjcf"] = "stiff.xml"
    (tmp_path / "stiff.yaml").write_text(yaml.safe_dump(raw))
    spec = load_robot(tmp_path / "stiff.yaml")
    report = validate(spec, traj(spec, gentle(spec, 1.0)))
    c = report.check("stability")
    assert not c.passed and not report.passed and c.first_bad_frame is not None
    assert "tracking_max" not in [x.name for x in report.checks]  # nothing else is judged on a blown-up run


def test_poppy_forearm_driven_into_the_chest():
    spec = load_robot("poppy_torso")
    n = 75
    q = np.tile(spec.rest, (n, 1))
    ramp = np.clip((np.arange(n) - 10) / 50.0, 0, 1)
    q[:, spec.index("l_arm_z")] = ramp * math.radians(90)
    q[:, spec.index("l_elbow_y")] = ramp * spec.joint("l_elbow_y").lower  # fully bent (-87 deg: the seam)
    q[:, spec.index("l_shoulder_x")] += ramp * math.radians(20)  # and swung in across the torso
    report = validate(spec, traj(spec, q))
    c = report.check("self_collision")
    assert not c.passed and 10 < c.first_bad_frame < 60
    torso = {"chest", "spine"}
    assert any("l_forearm" in p["bodies"] and torso & set(p["bodies"]) for p in c.details["pairs"])
    assert report.check("limits_commanded").passed and report.check("velocity").passed
