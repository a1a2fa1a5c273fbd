"""The servo profile the streamer sets is the one validation assumes, checked from the emulator's side.

Validation (``embody validate``) replays a trajectory through MuJoCo with each goal linearly
interpolated over one frame and the XM430's velocity feedforward as a target lead. The streamer sets a
time-based profile of one tick and Feedforward_1st_Gain so the servo does the same
(``embody.servo.profile``); here a retargeted GENEA clip is streamed to the emulator with ``--physics``,
the registers are read back through the protocol, and the present positions are compared with the
streamed goals the way validation compares achieved with commanded positions. The emulator runs in this
process on the loop's simulated clock (the ``loopback`` fixture, conftest.py), so the comparison does not
depend on how busy the machine is.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math

import numpy as np
import pytest
from conftest import shared_path

from embody.cli import main
from embody.robot import load_robot
from embody.servo import tables as T
from embody.servo.profile import ProfileError, feedforward_gain, feedforward_share, profile_time_ms
from embody.stream import DynamixelSink
from embody.stream.sinks import codecs_for, profile_policy, servo_settings
from embody.trajectory import Trajectory, save_trajectory

# --- registers ---------------------------------------------------------------------------------------


def test_op3_gets_a_time_based_profile_of_one_tick_and_feedforward_from_validation():
    robot = load_robot("op3")
    codecs = [c.narrowed() for c in codecs_for(robot)]
    settings = servo_settings(robot, codecs)
    assert robot.validation.velocity_feedforward == 0.8
    for regs in settings.values():
        assert regs["Drive_Mode"] == 4  # bit 2 time-based; bit 0 (reverse) off: directions are in software
        assert regs["Profile_Velocity"] == 34  # ceil(1000 / 30) ms: never ends before the next goal
        assert regs["Profile_Acceleration"] == 0  # rectangular velocity per interval = linear interpolation
        assert regs["Feedforward_1st_Gain"] == 14
        assert regs["Feedforward_2nd_Gain"] == 0
    assert servo_settings(robot, codecs, rate_hz=50.0)[1]["Profile_Velocity"] == 20
    (line,) = profile_policy(robot, codecs)
    assert line.startswith("time-based profile 34 ms, acceleration 0 ms, Feedforward_1st_Gain 14")


def test_feedforward_gain_follows_the_torque_speed_line():
    # 4 x ff x 885 PWM / (46 rpm / 0.229 rpm per unit) = 14.10 for ff 0.8
    assert 4 * 0.8 * 885 / (46.0 / 0.229) == pytest.approx(14.1, abs=0.01)
    assert feedforward_gain("XM430-W350", 0.8) == 14
    assert feedforward_gain("XM430-W350", 0.0) == 0
    assert feedforward_gain("XM430-W350", 1.0) == 18
    assert feedforward_share("XM430-W350", 14) == pytest.approx(0.8, abs=0.01)
    with pytest.raises(ProfileError, match=r"velocity_feedforward must lie in \[0, 1\], got 1.5"):
        feedforward_gain("XM430-W350", 1.5)
    with pytest.raises(ProfileError, match="AX-12A: no Feedforward_1st_Gain"):
        feedforward_gain("AX-12A", 0.5)  # Protocol 1.0 only: no feedforward register
    assert profile_time_ms(30.0) == 34 and profile_time_ms(100.0) == 10
    with pytest.raises(ProfileError, match="rate must be positive"):
        profile_time_ms(0.0)


def test_feedforward_per_joint_mapping_and_a_bad_value():
    robot = load_robot("op3")
    codecs = [c.narrowed() for c in codecs_for(robot)]
    ff = {"head_pan": 0.5}
    per_joint = dataclasses.replace(robot, validation=dataclasses.replace(robot.validation,
                                                                          velocity_feedforward=ff))
    s = servo_settings(per_joint, codecs)
    head = next(j.servo_id for j in robot.joints if j.name == "head_pan")
    assert s[head]["Feedforward_1st_Gain"] == feedforward_gain("XM430-W350", 0.5) == 9
    assert all(r["Feedforward_1st_Gain"] == 0 for sid, r in s.items() if sid != head)
    # a bad value never gets this far: the robot loader refuses it naming the key (tests/test_config_typos.py)


def test_protocol_1_keeps_moving_speed_as_a_cap_and_has_no_feedforward():
    robot = load_robot("poppy_torso")
    codecs = [c.narrowed() for c in codecs_for(robot)]
    settings = servo_settings(robot, codecs)
    for joint, codec in zip(robot.joints, codecs, strict=True):
        regs = settings[joint.servo_id]
        unit = codec.table.rad_s_per_velocity_unit
        assert regs["Moving_Speed"] == math.ceil(joint.max_velocity / unit - 1e-9)
        assert regs["Moving_Speed"] * unit >= joint.max_velocity  # never slows a step the gate allows
        assert "Drive_Mode" not in regs and "Feedforward_1st_Gain" not in regs
        if "Goal_Acceleration" in codec.table:
            assert regs["Goal_Acceleration"] == 0
    assert all("no feedforward (Protocol 1.0)" in line for line in profile_policy(robot, codecs))


def test_a_limit_across_the_seam_is_cut_with_a_warning_naming_joint_yaml_limit_and_reach(caplog):
    robot = load_robot("poppy_torso")
    k = next(i for i, j in enumerate(robot.joints) if j.name == "l_shoulder_y")
    j = robot.joints[k]
    crossing = dataclasses.replace(j, zero_offset=math.radians(90), lower=math.radians(-120),
                                   upper=math.radians(155))
    joints = list(robot.joints)
    joints[k] = crossing
    with caplog.at_level(logging.WARNING, logger="embody.stream.sinks"):
        sink = DynamixelSink(dataclasses.replace(robot, joints=joints), "unused")
    (msg,) = [r.getMessage() for r in caplog.records if "l_shoulder_y" in r.getMessage()]
    assert "YAML limits [-120.0, 155.0] deg cross the position-mode seam" in msg
    lo, hi = sink.codecs[k].reachable()
    assert f"the servo reaches [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg" in msg
    assert f"cut to [-120.0, {math.degrees(hi):.1f}] deg at runtime" in msg
    assert sink.upper[k] == pytest.approx(hi)


# --- from the emulator's side ---------------------------------------------------------------------------

CLIP_S = 6.0


@pytest.fixture(scope="module")
def genea_clip(tmp_path_factory):
    """text2motion_happy retargeted to the OP3 (first 6 s), and what `embody validate` says about it."""
    from embody.motion import read_bvh
    from retarget import retarget_motion
    from sim.validate import validate

    robot = load_robot("op3")
    traj, _ = retarget_motion(read_bvh(shared_path("genea2023", "text2motion_happy.bvh")), robot)
    assert list(traj.names) == list(robot.joint_names)  # telemetry goals come in the robot's joint order
    n = int(CLIP_S * traj.fps)
    traj = Trajectory(traj.names, traj.positions[:n], traj.fps)
    path = tmp_path_factory.mktemp("clip") / "happy.npz"
    save_trajectory(traj, path)
    report = validate(robot, traj, source="text2motion_happy")
    assert report.passed
    rms = report.check("tracking_rms")
    # Validation tracks the joints it drives (the legs' standing pose is held, not tracked): the same here.
    lag = {n: rms.details["lag_ms"][n] / 1000.0 for n in robot.joint_names if n in rms.details["lag_ms"]}
    return path, traj, report, lag


def _emulator_tracking(tel_path, traj, lag_s: dict[str, float], profile_s):
    """(worst joint RMS, max) deg of present vs goals, as validation measures achieved vs commanded.

    A present position in tick k's telemetry was read right after tick k-1's write (pipelined), so it is
    timed at that write. The servo's desired position reaches each goal ``profile_s`` after the goal was
    written (time-based profile), and the loop trails it by the residual lag validation allows for; the
    reference is the goal sequence delayed by both (from the model, never fitted)."""
    lines = [json.loads(x) for x in tel_path.read_text().splitlines()]
    ticks = [x for x in lines if "tick" in x]
    assert not [x for x in lines if "summary" in x][0]["summary"]["aborted"]
    t_sent = np.array([x["t_sent"] for x in ticks])
    goal = np.array([x["goal"] for x in ticks])
    # Two phases, each on its own absolute clock (tick k due at t0 + k * dt; tick numbers count skipped
    # ticks too): the soft start, which ends on the first tick that sent frame 0 (it holds until the gate
    # is there), and the trajectory, whose frame f is tick k0 + f (--no-ramp: nothing after it).
    robot = load_robot("op3")
    lower = np.array([j.lower for j in robot.joints])
    upper = np.array([j.upper for j in robot.joints])
    rate = traj.fps
    max_step = np.asarray(robot.max_velocity) / rate
    numbers = np.array([x["tick"] for x in ticks])
    offsets = np.array([x["t_sched"] - x["tick"] / rate for x in ticks])
    frame0 = np.clip(traj.positions[0], lower, upper)
    start = int(np.flatnonzero(np.isclose(goal, frame0, atol=1e-5).all(axis=1))[0]) + 1
    assert np.ptp(offsets[:start]) <= 2e-6 and np.ptp(offsets[start:]) <= 2e-6, "deadlines not absolute"
    k0 = numbers[start - 1] + 1
    assert numbers[-1] - k0 < traj.n_frames
    frame_of = {i: int(numbers[i] - k0) for i in range(start, len(ticks))}
    # Frame alignment on every tick that ran: each goal is exactly what the safety gate makes of that
    # tick's frame from the goal sent before it (a skipped tick does not move the gate, so the next
    # one's catch-up step may be clamped to max_velocity * dt). A goal from the wrong frame fails this.
    for i in frame_of:
        want = np.clip(traj.positions[frame_of[i]], lower, upper)
        want = goal[i - 1] + np.clip(want - goal[i - 1], -max_step, max_step)
        assert np.allclose(goal[i], want, atol=1e-5), f"tick {numbers[i]}: not the gated frame"
    same = [np.allclose(goal[i], traj.positions[f], atol=1e-5) for i, f in frame_of.items()]
    assert np.mean(same) >= 0.5, "the streamed goals are mostly not the trajectory's frames"
    cols = [traj.names.index(n) for n in lag_s]
    lags = list(lag_s.values())
    errs = []
    for i in sorted(frame_of)[3:]:
        # a tick sent late on a busy test machine is not the servo's doing: only on-time pairs count
        if ticks[i]["present"] is None or ticks[i]["late_ms"] > 5 or ticks[i - 1]["late_ms"] > 5:
            continue
        t_read = t_sent[i - 1]
        present = np.array(ticks[i]["present"])[cols]
        ref = [np.interp(t_read - profile_s - lag, t_sent, goal[:, j])
               for j, lag in zip(cols, lags, strict=True)]
        errs.append(np.degrees(np.abs(present - ref)))
    err = np.array(errs)
    assert len(err) >= 0.5 * traj.n_frames, f"only {len(err)} on-time ticks"
    return float(np.sqrt((err**2).mean(axis=0)).max()), float(err.max())


def _read_back(robot, port, names):
    sink = DynamixelSink(robot, port, latency_ms=1.0)
    sink.bus.open()
    try:
        return {sid: {n: sink.bus.read(sid, n) for n in names} for sid in sink.ids}
    finally:
        sink.bus.close()


def _stream_genea(path, tel, capsys, loopback, *extra):
    rc = main(["stream", str(path), "--robot", "op3", "--port", loopback.port, "--latency-ms", "1",
               "--no-ramp", "--telemetry", str(tel), "--unvalidated", "--yes", *extra])
    return rc, capsys.readouterr().err


def test_streamed_genea_clip_tracks_on_the_physics_emulator_like_validation(genea_clip, tmp_path, capsys,
                                                                           loopback):
    path, traj, report, lag = genea_clip
    robot = load_robot("op3")
    v_rms, v_max = report.check("tracking_rms").worst, report.check("tracking_max").worst
    tel = tmp_path / "tel.jsonl"
    loopback.start("op3", physics=True)
    rc, err = _stream_genea(path, tel, capsys, loopback)
    assert rc == 0
    assert "profile: time-based profile 34 ms, acceleration 0 ms, Feedforward_1st_Gain 14" in err
    regs = _read_back(robot, loopback.port, ("Drive_Mode", "Profile_Velocity", "Profile_Acceleration",
                                             "Feedforward_1st_Gain", "Feedforward_2nd_Gain"))
    for sid, r in regs.items():
        assert r == {"Drive_Mode": 4, "Profile_Velocity": 34, "Profile_Acceleration": 0,
                     "Feedforward_1st_Gain": 14, "Feedforward_2nd_Gain": 0}, f"servo {sid}: {r}"
    rms, worst = _emulator_tracking(tel, traj, lag, 34e-3)
    print(f"tracking, worst joint RMS / max deg: emulator {rms:.2f} / {worst:.2f}, "
          f"validate {v_rms:.2f} / {v_max:.2f}")
    # Comparable: within 1.5 deg of RMS and inside validation's own limit; the old profile (next test)
    # is ~5 deg worse. The emulator shares the loop's simulated clock, so no descheduled process can
    # spoil the run: one run decides.
    assert rms <= v_rms + 1.5, (rms, v_rms)
    assert worst <= robot.validation.tracking_max_deg, worst


def test_the_old_velocity_based_profile_would_not_track_like_validation(genea_clip, tmp_path, capsys,
                                                                      loopback):
    """The same check against the profile written before (Profile_Velocity = max_velocity, Profile_
    Acceleration = max_acceleration, no feedforward): the servo plans to stop at every goal, the error
    grows well beyond validation's. Proves the check above can fail."""
    path, traj, report, lag = genea_clip
    table = T.table_for("XM430-W350", 2.0)
    old = {"Profile_Velocity": table.rad_s_to_velocity(3.6),
           "Profile_Acceleration": round(40.0 / (214.577 * 2 * math.pi / 3600.0)), "Return_Delay_Time": 0}
    tel = tmp_path / "tel.jsonl"
    loopback.start("op3", physics=True, registers=old)
    rc, _ = _stream_genea(path, tel, capsys, loopback, "--no-configure")
    if rc == 1:
        # The servo lags so far behind that the streamer's monitor may stop it first (seen when a loaded
        # host delayed a few ticks: 0.353 rad for 3 ticks): the same verdict, from the safety side.
        summary = json.loads(tel.read_text().splitlines()[-1])["summary"]
        assert summary["reason"].startswith("tracking error on servo"), summary["reason"]
        return
    assert rc == 0
    rms, worst = _emulator_tracking(tel, traj, lag, 34e-3)
    print(f"old velocity-based profile, worst joint RMS / max deg: emulator {rms:.2f} / {worst:.2f}")
    assert rms > report.check("tracking_rms").worst + 3.0, rms
