"""The servo model and the retargeter agree: what the retargeter may emit, the modelled servo tracks;
what no servo can follow still fails; real GENEA motion retargeted to the OP3 passes validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _shared_artifacts import GENEA_WORKER

from embody.robot import load_robot
from embody.trajectory import Trajectory
from retarget.limits import apply_limits
from sim.checks.tracking import delayed, saturation, sustained
from sim.model import build
from sim.validate import format_table, servo_timing, thresholds, validate

FPS = 30.0
ARMS_OUT = {"l_sho_roll": 30.0, "r_sho_roll": -30.0, "l_el": -30.0, "r_el": 30.0}  # deg, clear of the body


def _base(spec, n: int) -> np.ndarray:
    q = np.tile(np.array([spec.pose()[n] for n in spec.joint_names]), (n, 1))
    for name, deg in ARMS_OUT.items():
        q[:, spec.index(name)] = math.radians(deg)
    return q


def _worst_case_limited(spec, seconds: float = 4.0) -> np.ndarray:
    """Square-wave targets (+-40 deg, 1 Hz) on every arm and head joint through the retargeter's own
    limiter at the YAML's max_velocity and max_acceleration: bang-bang motion at both limits at once,
    the hardest thing the retargeter can emit."""
    n = int(seconds * FPS)
    q = _base(spec, n)
    t = np.arange(n) / FPS
    square = np.where(np.sin(2 * np.pi * 1.0 * t) >= 0, 1.0, -1.0)
    for k, name in enumerate(("l_sho_pitch", "r_sho_pitch", "l_sho_roll", "r_sho_roll", "l_el", "r_el",
                              "head_pan", "head_tilt")):
        i = spec.index(name)
        amp = math.radians(40.0 if "sho_pitch" in name or name == "head_pan" else 20.0)
        sign = 1.0 if k % 2 == 0 else -1.0
        q[:, i] += sign * amp * square
    out, _ = apply_limits(q, spec.lower, spec.upper, spec.max_velocity, spec.max_acceleration, FPS)
    return out


@pytest.fixture(scope="module")
def op3():
    return load_robot("op3")


def test_the_retargeters_worst_case_is_tracked(op3):
    q = _worst_case_limited(op3)
    i = op3.index("l_sho_pitch")
    v = np.abs(np.diff(q[:, i])) * FPS
    assert v.max() > 0.99 * op3.max_velocity[i]  # really at the velocity limit
    report = validate(op3, Trajectory(op3.joint_names, q, FPS))
    for name in ("velocity", "acceleration", "tracking_max", "tracking_rms", "limits_achieved"):
        assert report.check(name).passed, format_table(report)
    assert report.passed, format_table(report)


def test_poppy_worst_case_is_tracked():
    spec = load_robot("poppy_torso")
    n = 120
    q = np.tile(spec.rest, (n, 1))
    t = np.arange(n) / FPS
    square = np.where(np.sin(2 * np.pi * 1.0 * t) >= 0, 1.0, -1.0)
    for name in ("l_shoulder_y", "r_shoulder_y", "head_z"):
        q[:, spec.index(name)] += math.radians(40.0) * square
    q, _ = apply_limits(q, spec.lower, spec.upper, spec.max_velocity, spec.max_acceleration, FPS)
    report = validate(spec, Trajectory(spec.joint_names, q, FPS))
    assert report.check("tracking_max").passed and report.check("tracking_rms").passed, format_table(report)


def test_an_infeasible_trajectory_still_fails_tracking(op3):
    """Three times the servo's speed: a 3 Hz +-35 deg swing (6.6 rad/s peak, 120 rad/s^2)."""
    n = 60
    q = _base(op3, n)
    t = np.arange(n) / FPS
    q[:, op3.index("l_sho_pitch")] += math.radians(35.0) * np.sin(2 * np.pi * 3.0 * t)
    report = validate(op3, Trajectory(op3.joint_names, q, FPS))
    assert not report.check("velocity").passed and not report.check("acceleration").passed
    tmax, trms = report.check("tracking_max"), report.check("tracking_rms")
    assert not tmax.passed and tmax.worst > 20 and tmax.details["worst_joint"] == "l_sho_pitch"
    assert not trms.passed and trms.details["worst_joint"] == "l_sho_pitch"
    assert not report.passed


def test_feedforward_removes_the_lag_at_constant_speed(op3):
    """A 3 rad/s ramp: a pure-P loop trails by b/kp * v; with the YAML's feedforward the rest only."""
    n = 40
    q = _base(op3, n)
    i = op3.index("head_pan")
    q[:, i] = np.clip((np.arange(n) - 5) * 3.0 / FPS, 0.0, None) - 0.8
    sim = build(op3)
    lead, lag = servo_timing(sim, thresholds(op3))
    assert lag[i] + lead[i] == pytest.approx(0.851 / 21.1, rel=1e-3)  # b / kp of the XM430 model
    rep = validate(op3, Trajectory(op3.joint_names, q, FPS), sim=sim).replay
    behind = math.degrees(q[30, i] - rep.achieved[30, i])
    assert behind == pytest.approx(math.degrees(3.0 * lag[i]), abs=1.0)
    import dataclasses

    pure_p = dataclasses.replace(op3.validation, velocity_feedforward=0.0)

    rep_p = validate(dataclasses.replace(op3, validation=pure_p), Trajectory(op3.joint_names, q, FPS)).replay
    assert math.degrees(q[30, i] - rep_p.achieved[30, i]) == pytest.approx(
        math.degrees(3.0 * (lag[i] + lead[i])), abs=1.0)


def test_delayed_reference_and_sustained_saturation():
    q = np.arange(10.0)[:, None]
    assert np.allclose(delayed(q, 10.0, np.array([0.1])).ravel(), [0, 0, 1, 2, 3, 4, 5, 6, 7, 8])
    assert delayed(q, 10.0, None) is q
    mask = np.array([1, 1, 0, 1, 1, 1, 1, 0, 1], dtype=bool)
    assert sustained(mask, 3).tolist() == [0, 0, 0, 1, 1, 1, 1, 0, 0]
    c = saturation(mask, np.arange(9), 9, 0.3, True, timestep=0.01, sustained_s=0.03)
    assert c.worst == pytest.approx(4 / 9, abs=1e-6) and not c.passed and c.first_bad_frame == 3
    assert c.details["momentary_share"] == pytest.approx(7 / 9, abs=1e-6)


def test_feedforward_outside_zero_one_is_refused(tmp_path):
    from robot_yaml import op3_raw, write_robot

    from embody.robot import RobotSpecError, load_robot

    raw = op3_raw()
    raw["validation"]["velocity_feedforward"] = 1.5
    with pytest.raises(RobotSpecError,
                       match=r"validation.velocity_feedforward: 1.5 is out of range \[0.0, 1.0\]"):
        load_robot(write_robot(tmp_path, raw))
    raw["validation"]["velocity_feedforward"] = {"head_pan": 0.5, "head_pna": 0.5}
    with pytest.raises(RobotSpecError, match=r"validation.velocity_feedforward.head_pna: unknown key"):
        load_robot(write_robot(tmp_path, raw))


@GENEA_WORKER
@pytest.mark.parametrize("clip", ["text2motion_happy", "twh_sample1"])
def test_retargeted_genea_clip_passes_validation(genea_clips, clip):
    report = genea_clips.validated("op3", clip)
    assert report.passed, format_table(report)
    assert report.check("self_collision").worst <= 1.0
