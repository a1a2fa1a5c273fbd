"""The emulator honours the profile registers the streamer sets: time-based profile of one tick and
Feedforward_1st_Gain, in its own motion model and in ``--physics`` (on a hand-driven clock)."""

from __future__ import annotations

import math

import pytest

from embody.servo import tables as T
from sim.servos import packets as P
from sim.servos.bus import Bus

XM = "XM430-W350"
TICK = 1.0 / 30.0


class Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def send(bus, raw):
    out = []
    for pkt in P.make_parser(bus.protocol).feed(raw):
        out += bus.handle(pkt)
    return out


def write(bus, dxl_id, name, value):
    it = T.table_for(XM)[name]
    data = it.address.to_bytes(2, "little") + int(value).to_bytes(it.size, "little", signed=value < 0)
    (status,) = send(bus, P.packet2(dxl_id, 0x03, data))
    assert status.data[8] == 0, f"{name}={value} refused"


def read_item(bus, dxl_id, name):
    it = T.table_for(XM)[name]
    params = it.address.to_bytes(2, "little") + it.size.to_bytes(2, "little")
    (r,) = send(bus, P.packet2(dxl_id, 0x02, params))
    return int.from_bytes(r.data[9:9 + it.size], "little", signed=it.signed)


def _setup(bus, dxl_id, ff):
    write(bus, dxl_id, "Drive_Mode", 4)
    write(bus, dxl_id, "Profile_Velocity", 34)
    write(bus, dxl_id, "Profile_Acceleration", 0)
    write(bus, dxl_id, "Feedforward_1st_Gain", ff)
    write(bus, dxl_id, "Torque_Enable", 1)


def _ramp(bus, clock, dxl_id, speed, seconds, start_tick, sub=0.002):
    """Goals on a ramp at ``speed`` rad/s every 1/30 s; returns (shaft - desired, desired - last goal)
    lag in ticks, sampled just before each goal after the first half."""
    rpt = T.table_for(XM).rad_per_tick
    lags, profile_lags = [], []
    n = int(seconds / TICK)
    for k in range(1, n + 1):
        goal = round(start_tick + speed * k * TICK / rpt)
        write(bus, dxl_id, "Goal_Position", goal)
        for _ in range(round(TICK / sub)):
            clock.t += sub
            bus.tick()
        if k > n // 2:
            traj = read_item(bus, dxl_id, "Position_Trajectory")
            lags.append(traj - read_item(bus, dxl_id, "Present_Position"))
            profile_lags.append(goal - traj)
    return sum(lags) / len(lags), max(abs(x) for x in profile_lags)


def test_time_based_profile_of_one_tick_interpolates_between_goals_without_stopping():
    clock = Clock()
    bus = Bus([(1, XM)], protocol=2.0, clock=clock)
    _setup(bus, 1, 0)
    start = read_item(bus, 1, "Present_Position")
    write(bus, 1, "Goal_Position", start + 60)
    for _ in range(8):  # half of the 34 ms profile
        clock.t += 0.002
        bus.tick()
    assert read_item(bus, 1, "Position_Trajectory") == pytest.approx(start + 30, abs=3)  # linear, not a step
    vel = read_item(bus, 1, "Velocity_Trajectory") * T.table_for(XM).rad_s_per_velocity_unit
    assert vel == pytest.approx(60 * T.table_for(XM).rad_per_tick / 0.034, rel=0.05)  # constant speed
    # On a ramp of goals the desired position is never more than the last 1/30 s step behind the goal:
    # no stop planned at each goal (a velocity-based profile at 3.6 rad/s, 40 rad/s^2 plans ~9 deg).
    _lag, profile_lag = _ramp(bus, clock, 1, 2.0, 1.0, start + 60)
    step_ticks = 2.0 * TICK / T.table_for(XM).rad_per_tick
    assert profile_lag <= 0.1 * step_ticks + 2


def test_feedforward_first_gain_removes_its_share_of_the_loop_lag():
    clock = Clock()
    bus = Bus([(1, XM), (2, XM)], protocol=2.0, clock=clock)
    _setup(bus, 1, 0)
    _setup(bus, 2, 14)
    servo2 = bus.servos[2]
    share = servo2.feedforward_share()
    assert share == pytest.approx(0.8, abs=0.02)  # 14 / 4 x (4.8 rad/s / 0.02398) / 885
    lags = {}
    for sid in (1, 2):
        start = read_item(bus, sid, "Present_Position")
        lags[sid], _ = _ramp(bus, clock, sid, 2.0, 1.0, start)
    assert lags[1] > 10  # pure P: tau x v = 20 ms x 2 rad/s = 26 ticks behind the profile
    assert lags[2] == pytest.approx((1 - share) * lags[1], abs=2.0)


def test_feedforward_leads_the_physics_actuator_like_the_replay():
    """``--physics``: the actuator's target is the profile led by share x b/kp x v, the lead
    ``sim.replay`` models; with Feedforward_1st_Gain 14 the joint trails the profile by ~(1 - 0.8) of
    the pure-P lag b/kp."""
    from embody.robot import load_robot
    from sim.servos.server import SimulatedBus

    spec = load_robot("op3")
    j = next(j for j in spec.joints if j.name == "head_pan")
    results = {}
    for ff in (0, 14):
        clock = Clock()
        sb = SimulatedBus.from_robot(spec, physics=True, clock=clock)
        bus = sb.bus
        _setup(bus, j.servo_id, ff)
        start = read_item(bus, j.servo_id, "Present_Position")
        results[ff], _ = _ramp(bus, clock, j.servo_id, 1.5, 0.8, start, sub=0.004)
        lag_s = bus.physics.loop_lag[j.servo_id]
    v_ticks = 1.5 / T.table_for(XM).rad_per_tick
    assert lag_s == pytest.approx(0.851 / 21.1, rel=0.05)  # b / kp of the OP3 MJCF (docs/robots.md 5a)
    assert results[0] == pytest.approx(lag_s * v_ticks, rel=0.35)
    share = 14 / 4 * (4.8 / T.table_for(XM).rad_s_per_velocity_unit) / 885
    assert results[14] < 0.45 * results[0]
    assert results[14] == pytest.approx((1 - share) * lag_s * v_ticks, abs=0.15 * lag_s * v_ticks + 3)
    assert math.isfinite(results[14])
