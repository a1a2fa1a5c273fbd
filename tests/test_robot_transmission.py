"""Transmissions: gear ratios, reversed servos and coupled joints (ToddlerBot's waist differential) as one
linear map, exact both ways; servo-side limits and speeds; per-joint gains written by `embody stream`."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robot_yaml import op3_raw, write_robot

from embody.cli import main
from embody.robot import RobotSpecError, load_robot
from embody.servo import tables as T
from embody.servo.units import JointCodec, ServoMap
from embody.transmission import Transmission

XM = T.table_for("XM430-W350", 2.0)

finite = st.floats(-3.0, 3.0, allow_nan=False)
ratio = st.floats(0.2, 4.0).flatmap(lambda r: st.sampled_from([r, -r]))


@st.composite
def robots(draw):
    """2..6 joints, each geared or in a 2x2 coupling with its neighbour, well-conditioned blocks."""
    n = draw(st.integers(2, 6))
    ratios = [draw(ratio) for _ in range(n)]
    offsets = [draw(st.floats(-1.0, 1.0)) for _ in range(n)]
    couplings = []
    i = 0
    while i + 1 < n:
        if draw(st.booleans()):
            a, b = draw(ratio), draw(ratio)
            c, d = draw(st.floats(-0.9, 0.9)) * abs(a), draw(st.floats(-0.9, 0.9)) * abs(b)
            block = [[a, c], [d, b]] if abs(a * b - c * d) > 0.05 else [[a, 0], [0, b]]
            couplings.append(((i, i + 1), block))
            i += 2
        else:
            i += 1
    lower = np.array([draw(st.floats(-1.5, 0.0)) for _ in range(n)])
    upper = lower + np.array([draw(st.floats(0.1, 1.5)) for _ in range(n)])
    return Transmission.build(ratios, offsets, couplings), lower, upper


@settings(max_examples=200, deadline=None)
@given(robots(), st.lists(finite, min_size=6, max_size=6))
def test_joint_to_servo_to_joint_round_trips_exactly(robot, qs):
    tr, lower, upper = robot
    q = np.array(qs[: len(lower)])
    back = tr.to_joint(tr.to_servo(q))
    assert np.allclose(back, q, rtol=0, atol=1e-12), (back - q)
    v = np.array(qs[: len(lower)]) * 2.0
    assert np.allclose(tr.joint_velocity(tr.servo_velocity(v)), v, rtol=0, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(robots(), st.lists(st.floats(-10.0, 10.0), min_size=6, max_size=6))
def test_no_servo_goal_leaves_the_servo_limits(robot, qs):
    """Whatever joint angles reach the encoder (inside the limits or far outside), every goal lies within
    the servo's own limits (its joints' limits through the map: what the sink writes as the servo's
    Min/Max_Position_Limit), and present ticks decode back to the joints within a tick's worth."""
    tr, lower, upper = robot
    n = len(lower)
    diag = [1.0 if tr.coupled(i) else float(tr.matrix[i, i]) for i in range(n)]
    codecs = [JointCodec(f"j{i}", i + 1, XM, direction=1 if diag[i] > 0 else -1, gear=abs(diag[i]),
                         zero_offset=float(tr.offset[i]), lower=float(lower[i]), upper=float(upper[i]),
                         extended=True)
              for i in range(n)]
    smap = ServoMap(tuple(codecs), tr)
    limits = smap.servo_tick_limits()
    goals = smap.encode(np.array(qs[:n]))
    for (lo, hi), sid in zip(limits, smap.ids, strict=True):
        assert lo <= goals[sid] <= hi
    inside = lower + (upper - lower) * (np.array(qs[:n]) + 10.0) / 20.0
    ticks = smap.encode(inside)
    back = smap.decode(ticks)
    # one tick of every servo mapped back through the inverse bounds the rounding error
    bound = np.abs(tr.inverse) @ np.full(n, XM.rad_per_tick / 2) + 1e-12
    assert np.all(np.abs(back - inside) <= bound)


def test_geared_joint_limits_and_speed_are_checked_on_the_servo_side(tmp_path):
    raw = op3_raw()
    raw["joints"][18]["gear_ratio"] = 2.5  # head_pan +-90 deg -> servo +-225 deg: beyond position mode
    with pytest.raises(RobotSpecError, match=r"joints\[18\] \(head_pan\).limits: the servo turns 450 deg "
                                             r"over "
                                             r"these limits \(gear ratio 2.5\).*set mode: extended_position"):
        load_robot(write_robot(tmp_path, raw))
    raw["joints"][18]["mode"] = "extended_position"
    # 206 deg/s of joint through 2.5 = 515 deg/s of servo, above the XM430-W350's 46 rpm (276 deg/s)
    with pytest.raises(RobotSpecError, match=r"joints\[18\] \(head_pan\).max_velocity: servo 19 "
                                             r"\(XM430-W350\) "
                                             r"would turn at 515 deg/s .* above its no-load speed 276 deg/s"):
        load_robot(write_robot(tmp_path, raw))
    raw["joints"][18]["max_velocity"] = 100
    spec = load_robot(write_robot(tmp_path, raw))
    j = spec.joint("head_pan")
    assert j.gear_ratio == 2.5 and j.mode == "extended_position"
    assert spec.transmission.to_servo(spec.rest)[18] == pytest.approx(0.0)


def test_direction_is_the_sign_of_the_gear_ratio_and_old_files_are_unchanged():
    poppy = load_robot("poppy_torso")
    head_y = poppy.joint("head_y")
    assert head_y.gear_ratio == -1.0 and head_y.direction == -1
    assert head_y.to_servo(0.3) == pytest.approx(-0.3 + math.radians(25))
    tr = poppy.transmission
    assert np.allclose(np.diag(tr.matrix), [j.direction for j in poppy.joints])
    assert np.count_nonzero(tr.matrix - np.diag(np.diag(tr.matrix))) == 0


def test_coupled_joint_cannot_be_mapped_alone(tmp_path):
    spec = load_robot("toddlerbot")
    with pytest.raises(ValueError, match="coupled"):
        spec.joint("waist_roll").to_servo(0.1)


# --- ToddlerBot ---------------------------------------------------------------------------------------


def test_toddlerbot_lists_30_joints_with_their_real_models(capsys):
    assert main(["robot", "toddlerbot", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    joints = {j["name"]: j for j in doc["joints"]}
    assert len(joints) == 30 and sorted(j["servo_id"] for j in doc["joints"]) == list(range(30))
    assert {j["model"] for j in doc["joints"]} == {"XC330-T288", "XC430-W150", "2XC430-W250", "2XL430-W250",
                                                   "XM430-W210"}
    assert joints["neck_yaw"]["gear_ratio"] == -1.1
    assert joints["left_hip_yaw"]["gear_ratio"] == pytest.approx(-7 / 6)
    assert joints["left_knee"]["gains"] == {"p": 2700, "i": 0, "d": 160}
    assert joints["left_sho_roll"]["gains"]["p"] == 350 and joints["waist_roll"]["coupled"]
    assert all(j["mode"] == "extended_position" for j in doc["joints"])
    (waist,) = doc["couplings"]
    # upstream's tendon: roll = 7/24 (-a1 + a2), yaw = 5/24 (a1 + a2); inverted: a1 = -12/7 roll + 12/5 yaw
    assert np.allclose(waist["servo_from_joint"], [[-12 / 7, 12 / 5], [12 / 7, 12 / 5]], atol=1e-6)


def test_toddlerbot_waist_servos_see_both_joints():
    spec = load_robot("toddlerbot")
    tr = spec.transmission
    q = np.zeros(30)
    q[spec.index("waist_yaw")] = 0.5
    s = tr.to_servo(q)
    assert s[spec.index("waist_roll")] == pytest.approx(0.5 * 12 / 5, rel=1e-6)
    assert s[spec.index("waist_yaw")] == pytest.approx(0.5 * 12 / 5, rel=1e-6)
    q[spec.index("waist_roll")] = 0.2
    back = tr.to_joint(tr.to_servo(q))
    assert np.allclose(back, q, atol=1e-12)


def test_stream_writes_the_yaml_gains_and_modes_to_the_emulator(tmp_path, capsys):
    """`embody stream` of a short ToddlerBot trajectory to the emulator: every servo answers with its real
    model number and holds the YAML's P/I/D gains and extended-position mode; the waist servos' goals are
    the coupled map of the joints'."""
    from embody.trajectory import Trajectory, save_trajectory
    from sim.servos import SimulatedBus

    spec = load_robot("toddlerbot")
    pose = spec.pose()  # the standing pose: the legs where validation holds them
    q = np.tile([pose[n] for n in spec.joint_names], (20, 1))
    for k in range(20):  # a slow waist turn: both waist servos move together
        q[k, spec.index("waist_yaw")] = 0.004 * k
    traj = tmp_path / "t.npz"
    save_trajectory(Trajectory(spec.joint_names, q, 30.0), traj)
    assert main(["validate", str(traj), "--robot", "toddlerbot"]) == 0, capsys.readouterr().out
    with SimulatedBus.from_robot(spec) as bus:
        rc = main(["stream", str(traj), "--robot", "toddlerbot", "--port", bus.port, "--no-soft-start",
                   "--no-ramp"])
        assert rc == 0, capsys.readouterr().err
        for j in spec.joints:
            s = bus.servo(j.servo_id)
            assert s.get("Model_Number") == T.table_for(j.model, 2.0).model_number, j.name
            got = (s.get("Position_P_Gain"), s.get("Position_I_Gain"), s.get("Position_D_Gain"))
            assert got == j.gains.as_tuple(), j.name
            assert s.get("Operating_Mode") == 4, j.name
        a1, a2 = (bus.goal_history(spec.joint(n).servo_id)[-1] for n in ("waist_roll", "waist_yaw"))
    want = 2048 + 0.004 * 19 * 12 / 5 / XM.rad_per_tick
    assert a1 == pytest.approx(want, abs=1) and a2 == pytest.approx(want, abs=1)


# --- limits written in radians ------------------------------------------------------------------------


def test_limits_in_radians_to_six_digits_match_degrees(tmp_path):
    """An MJCF saved by mj_saveLastXML writes ranges in radians with six digits: a YAML limit equal to
    the range in degrees must not be refused (170 deg = 2.967060 rad written, 169.99998 deg)."""
    raw = op3_raw()
    saved = tmp_path / "op3_saved.xml"
    spec = mujoco.MjSpec.from_file(raw["mjcf"])
    for entry in raw["joints"]:
        j = spec.joint(entry["name"])
        j.range = [round(math.radians(v), 6) for v in entry["limits"]]
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    spec.compiler.degree = False
    saved.write_text(spec.to_xml())
    raw["mjcf"] = str(saved)
    assert len(load_robot(write_robot(tmp_path, raw)).joints) == 20
    raw["joints"][0]["limits"] = [-147, 170.01]  # a real overshoot is still refused
    with pytest.raises(RobotSpecError, match=r"upper 170.01 deg outside MJCF range"):
        load_robot(write_robot(tmp_path, raw))
