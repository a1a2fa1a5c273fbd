"""Servo behaviour in (simulated) time, fault injection and physics coupling, on a hand-driven clock."""

from __future__ import annotations

import math

import pytest

from embody.servo import tables as T
from sim.servos import packets as P
from sim.servos.bus import Bus
from sim.servos.faults import Fault, FaultSpecError, parse_faults
from sim.servos.server import IDLE_WAIT_S, SimulatedBus

XM = "XM430-W350"


class Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def make_bus(servos=((1, XM),), protocol=2.0, faults=None):
    clock = Clock()
    return Bus(list(servos), protocol=protocol, clock=clock, faults=faults), clock


def send(bus, raw):
    out = []
    for pkt in P.make_parser(bus.protocol).feed(raw):
        out += bus.handle(pkt)
    return out


def write(bus, dxl_id, addr, value, size):
    return send(bus, P.packet2(dxl_id, 0x03, addr.to_bytes(2, "little") + value.to_bytes(size, "little",
                                                                                       signed=value < 0)))


def read_item(bus, dxl_id, name):
    it = T.table_for(XM)[name]
    params = it.address.to_bytes(2, "little") + it.size.to_bytes(2, "little")
    (r,) = send(bus, P.packet2(dxl_id, 0x02, params))
    return int.from_bytes(r.data[9:9 + it.size], "little", signed=it.signed)


def run(bus, clock, seconds, dt=0.01):
    for _ in range(round(seconds / dt)):
        clock.t += dt
        bus.tick()


def test_profile_velocity_limits_the_speed_and_the_motor_lags():
    bus, clock = make_bus()
    write(bus, 1, 112, 50, 4)  # Profile_Velocity 50 x 0.229 rpm = 1.2 rad/s
    write(bus, 1, 64, 1, 1)
    write(bus, 1, 116, 3072, 4)  # +pi/2
    run(bus, clock, 0.5)
    pos = read_item(bus, 1, "Present_Position")
    traj = read_item(bus, 1, "Position_Trajectory")
    v = 50 * 0.229 * 2 * math.pi / 60
    assert traj == pytest.approx(2048 + v * 0.5 / T.table_for(XM).rad_per_tick, abs=3)
    assert pos < traj  # first-order lag behind the profile
    assert read_item(bus, 1, "Moving") == 1
    assert read_item(bus, 1, "Present_Velocity") == pytest.approx(50, abs=3)
    assert read_item(bus, 1, "Present_Current") > 0  # tracking error needs current
    run(bus, clock, 1.5)
    assert read_item(bus, 1, "Present_Position") == 3072
    assert read_item(bus, 1, "Moving") == 0
    assert read_item(bus, 1, "Moving_Status") & 1  # in position


def test_profile_acceleration_ramps_velocity():
    bus, clock = make_bus()
    write(bus, 1, 108, 10, 4)  # 10 x 214.577 rev/min^2 = 0.374 rad/s^2... x60: 37.5 rad/min^2
    write(bus, 1, 112, 200, 4)
    write(bus, 1, 64, 1, 1)
    write(bus, 1, 116, 4000, 4)
    run(bus, clock, 0.2)
    v1 = read_item(bus, 1, "Velocity_Trajectory")
    run(bus, clock, 0.2)
    v2 = read_item(bus, 1, "Velocity_Trajectory")
    a = 10 * 214.577 * 2 * math.pi / 3600  # rad/s^2
    assert 0 < v1 < v2
    assert (v2 - v1) * T.table_for(XM).rad_s_per_velocity_unit == pytest.approx(a * 0.2, rel=0.1)


def test_torque_off_servo_does_not_move_and_torque_on_holds_present_position():
    bus, clock = make_bus()
    write(bus, 1, 116, 3000, 4)
    run(bus, clock, 0.5)
    assert read_item(bus, 1, "Present_Position") == 2048
    write(bus, 1, 64, 1, 1)
    assert read_item(bus, 1, "Goal_Position") == 2048  # goal follows the shaft at torque-on
    run(bus, clock, 0.3)
    assert read_item(bus, 1, "Present_Position") == 2048


def test_bus_watchdog_stops_the_servo_and_locks_goals_until_cleared():
    bus, clock = make_bus()
    write(bus, 1, 64, 1, 1)
    write(bus, 1, 98, 5, 1)  # 100 ms
    write(bus, 1, 116, 4000, 4)
    clock.t += 0.05
    bus.tick()
    assert read_item(bus, 1, "Bus_Watchdog") == 5
    clock.t += 0.15  # silence > 100 ms
    bus.tick()
    assert bus.servos[1].watchdog_expired
    (r,) = send(bus, P.packet2(1, 0x02, (98).to_bytes(2, "little") + (1).to_bytes(2, "little")))
    assert r.data[9] == 0xFF  # -1
    (r,) = write(bus, 1, 116, 2500, 4)
    assert r.data[8] == T.ERR_DATA_RANGE
    stopped = read_item(bus, 1, "Present_Position")
    run(bus, clock, 0.3)
    assert abs(read_item(bus, 1, "Present_Position") - stopped) < 60  # motor lag only, no profile
    write(bus, 1, 98, 0, 1)
    (r,) = write(bus, 1, 116, 2500, 4)
    assert r.data[8] == 0


def test_temperature_rises_with_load_and_overheating_drops_torque():
    bus, clock = make_bus()
    s = bus.servos[1]
    write(bus, 1, 31, 40, 1)  # Temperature_Limit 40 C (EEPROM, torque still off)
    write(bus, 1, 63, T.HW_OVERHEATING, 1)  # Shutdown on overheating only
    write(bus, 1, 64, 1, 1)
    s.external_angle = s.angle  # a blocked shaft: the simulator holds it where it is
    write(bus, 1, 116, 3000, 4)
    t0 = read_item(bus, 1, "Present_Temperature")
    run(bus, clock, 20.0, dt=0.05)
    assert read_item(bus, 1, "Present_Temperature") > t0 + 2
    assert read_item(bus, 1, "Hardware_Error_Status") == T.HW_OVERLOAD  # stalled > 1 s; not a shutdown bit
    assert read_item(bus, 1, "Torque_Enable") == 1
    run(bus, clock, 80.0, dt=0.05)
    assert read_item(bus, 1, "Hardware_Error_Status") & T.HW_OVERHEATING
    assert read_item(bus, 1, "Torque_Enable") == 0
    hot = read_item(bus, 1, "Present_Temperature")
    run(bus, clock, 600.0, dt=1.0)
    assert read_item(bus, 1, "Present_Temperature") < hot - 10  # cools with no current


def test_supply_voltage_outside_limits_is_an_input_voltage_error():
    bus, clock = make_bus(faults=parse_faults("voltage=8.0@1"))
    write(bus, 1, 64, 1, 1)
    run(bus, clock, 0.5)
    assert read_item(bus, 1, "Hardware_Error_Status") == 0
    run(bus, clock, 1.0)
    assert read_item(bus, 1, "Present_Input_Voltage") == 80
    assert read_item(bus, 1, "Hardware_Error_Status") & T.HW_INPUT_VOLTAGE
    assert read_item(bus, 1, "Torque_Enable") == 1  # input voltage is not in the default Shutdown (52)


# --- faults ---------------------------------------------------------------------------------------

def test_fault_spec_parsing():
    fs = parse_faults("silent:3@2-4, late:1+2=20@1-, crc:5..7, length:2=-2@0.5-1; hwerror:4=overload|0x04@3,"
                      "garbage=5@1-2, vanish@10")
    kinds = [(f.kind, f.ids, f.start, f.end, f.value) for f in fs]
    assert kinds[0] == ("silent", frozenset({3}), 2.0, 4.0, None)
    assert kinds[1] == ("late", frozenset({1, 2}), 1.0, None, 0.02)
    assert kinds[2] == ("crc", frozenset({5, 6, 7}), 0.0, None, None)
    assert kinds[3][4] == -2.0 and kinds[4][4] == float(T.HW_OVERLOAD | T.HW_OVERHEATING)
    assert kinds[6] == ("vanish", None, 10.0, None, None)
    assert parse_faults("") == [] and parse_faults(None) == []


@pytest.mark.parametrize("spec, message", [
    ("explode:3", "unknown kind 'explode'"),
    ("silent:x", "servo ids must be"),
    ("late:3@1-2", "late needs a delay"),
    ("silent:3@4-2", "end 2.0 s is not after start 4.0 s"),
    ("hwerror:3=melted@1", "unknown hardware error 'melted'"),
    ("vanish@1-2", "vanish happens at one time"),
    ("silent:3@soon", "start must be seconds"),
    ("crc:1=4", "crc takes no value"),
    ("garbage:3=4", "concerns the whole bus"),
    ("silent:3@@", "start must be seconds"),
    (":3", "expected KIND"),
])
def test_bad_fault_specs_are_named(spec, message):
    with pytest.raises(FaultSpecError, match=message) as exc:
        parse_faults(spec)
    assert exc.value.exit_code == 2


def test_silent_servo_drops_off_and_comes_back():
    bus, clock = make_bus(((1, XM), (2, XM)), faults=parse_faults("silent:2@1-2"))
    assert len(send(bus, P.packet2(2, 0x01))) == 1
    clock.t += 1.5
    assert send(bus, P.packet2(2, 0x01)) == []
    assert [r.servo_id for r in send(bus, P.packet2(0xFE, 0x82, bytes([132, 0, 4, 0, 1, 2])))] == [1]
    send(bus, P.packet2(2, 0x03, bytes([65, 0, 1])))
    assert bus.servos[2].get("LED") == 0  # off the bus: it did not act either
    clock.t += 1.0
    assert len(send(bus, P.packet2(2, 0x01))) == 1


def test_late_crc_length_garbage_faults_shape_the_replies():
    bus, clock = make_bus(((1, XM), (2, XM)), faults=parse_faults("late:1=20, crc:2@0-1, length:1=3@0-1"))
    (r1,) = send(bus, P.packet2(1, 0x01))
    (r2,) = send(bus, P.packet2(2, 0x01))
    assert r1.late == pytest.approx(0.020)
    assert (r1.data[5] | r1.data[6] << 8) == 7 + 3
    assert P.crc16(r2.data[:-2]) != (r2.data[-2] | r2.data[-1] << 8)
    clock.t += 2
    bus.faults.add(Fault("garbage", None, 0.0, None, 6))
    (r2,) = send(bus, P.packet2(2, 0x01))
    assert len(r2.data) == 14 + 6 and r2.data[6:] == P.status2(2, 0, bytes([0xFC, 0x03, 45]))


def test_hwerror_fault_fires_at_its_time():
    bus, clock = make_bus(((1, XM), (2, XM)), faults=parse_faults("hwerror:2=overheating@1"))
    write(bus, 2, 64, 1, 1)
    run(bus, clock, 0.5)
    assert bus.servos[2].hardware_error == 0
    run(bus, clock, 1.0)
    assert bus.servos[2].hardware_error == T.HW_OVERHEATING and not bus.servos[2].torque
    (r,) = send(bus, P.packet2(2, 0x01))
    assert r.data[8] == T.ERR_ALERT
    assert bus.servos[1].hardware_error == 0


# --- wire timing (the schedule, not the wall clock) ------------------------------------------------

def test_wire_timing_schedules_replies_at_baud_plus_return_delay():
    sb = SimulatedBus.from_servos([(1, XM), (2, XM)], baudrate=1_000_000, wire_timing=True)
    sb.servo(2).poke("Return_Delay_Time", 10)  # 20 us
    req = P.packet2(0xFE, 0x82, bytes([132, 0, 4, 0, 1, 2]))
    (pkt,) = P.Parser2().feed(req)
    t_in = sb.bus.clock() + 10.0  # in the future: nothing gets flushed during the test
    sb._dispatch(pkt, t_in, len(req))  # noqa: SLF001
    due = [d for d, _ in sb._pending]  # noqa: SLF001
    bt = 10 / 1_000_000
    first = t_in + len(req) * bt + 500e-6 + 15 * bt
    assert due[0] == pytest.approx(first)
    assert due[1] == pytest.approx(first + 20e-6 + 15 * bt)


def test_server_sleeps_until_the_host_writes_yet_timed_faults_fire():
    """With nothing due the server loop does not wake every few ms (CPU the host's threads need under
    load), but a timed fault added while it sleeps still fires on time, without any packet."""
    import time

    with SimulatedBus.from_servos([(1, XM)]) as sb:
        time.sleep(0.05)
        i0 = sb._iterations  # noqa: SLF001
        time.sleep(0.3)
        assert sb._iterations - i0 <= 2  # noqa: SLF001 - 60 with a 5 ms poll
        sb._poke()  # noqa: SLF001 - the loop goes round now and then sleeps its longest ...
        time.sleep(0.02)
        sb.add_fault(f"voltage=9.5@{sb.bus.rel(sb.bus.clock()) + 0.05:.3f}")  # ... unless woken for this
        # Due 0.05 s from now; unwoken, the loop would apply it only at the end of its IDLE_WAIT_S sleep
        # (0.5 s after the poke). Polled up to 0.4 s, so a starved test process (the parallel pass runs
        # at nice 5 beside the realtime pass) gets 0.35 s of slack without hiding a missed wake-up.
        assert IDLE_WAIT_S == 0.5
        deadline = time.monotonic() + 0.4
        while sb.bus.supply_v != 9.5 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert sb.bus.supply_v == 9.5


def test_server_thread_is_named_and_asks_for_a_short_fair_slice():
    import os
    import sys

    from sim.servos.server import FAIR_SLICE_S, THREAD_NAME, server_threads

    if not sys.platform.startswith("linux"):
        pytest.skip("thread names and slices are Linux facilities")
    with SimulatedBus.from_servos([(1, XM)]) as sb:
        (tid,) = server_threads(os.getpid())
        assert tid == sb._thread.native_id  # noqa: SLF001
        if os.sched_getscheduler(tid) == os.SCHED_OTHER:
            sched = open(f"/proc/self/task/{tid}/sched").read()
            if "se.slice" in sched:  # an EEVDF kernel that shows it
                line = next(ln for ln in sched.splitlines() if ln.startswith("se.slice"))
                assert int(line.split(":")[1]) == int(FAIR_SLICE_S * 1e9)
            assert sb.slice_s == FAIR_SLICE_S
        assert THREAD_NAME == "sim-servos"


# --- physics ------------------------------------------------------------------------------------------

def test_physics_drives_the_op3_model_from_goal_positions():
    from embody.robot import load_robot

    spec = load_robot("op3")
    clock = Clock()
    sb = SimulatedBus.from_robot(spec, physics=True, clock=clock)
    bus = sb.bus
    j = next(j for j in spec.joints if j.name == "l_el")
    s = bus.servos[j.servo_id]
    write(bus, j.servo_id, 64, 1, 1)
    goal = s.table.rad_to_tick(s.angle - 0.8)  # within the elbow range (-158..15 deg)
    write(bus, j.servo_id, 116, goal, 4)
    for _ in range(150):
        clock.t += 0.01
        bus.tick()
    joint = bus.physics.joint_angles()[[jj.servo_id for jj in spec.joints].index(j.servo_id)]
    assert abs(read_item(bus, j.servo_id, "Present_Position") - goal) <= 20
    assert j.direction * joint + j.zero_offset == pytest.approx(s.angle, abs=1e-9)
    # a servo with torque off is limp: the present position is whatever the simulation says
    assert bus.physics.steps > 100


def test_time_based_profile_finishes_the_move_in_the_given_time():
    bus, clock = make_bus()
    write(bus, 1, 10, 4, 1)  # Drive_Mode bit 2: time-based profile
    write(bus, 1, 112, 500, 4)  # the move takes 500 ms ...
    write(bus, 1, 108, 100, 4)  # ... with 100 ms of acceleration and of deceleration
    write(bus, 1, 64, 1, 1)
    write(bus, 1, 116, 3048, 4)
    run(bus, clock, 0.25)
    assert read_item(bus, 1, "Position_Trajectory") == pytest.approx(2048 + 500, abs=25)  # half way
    run(bus, clock, 0.26)
    assert read_item(bus, 1, "Position_Trajectory") == 3048


def test_protocol1_alarm_drops_torque_and_clears_when_the_condition_has_passed():
    bus, clock = make_bus(((1, "AX-12A"),), protocol=1.0)
    s = bus.servos[1]
    send(bus, P.packet1(1, 0x03, bytes([24, 1])))
    s.raise_hardware_error(clock.t, T.HW_OVERLOAD)
    assert not s.torque  # Alarm Shutdown (36) includes overload
    (r,) = send(bus, P.packet1(1, 0x01))
    assert r.data[4] & T.P1_ERR_OVERLOAD
    send(bus, P.packet1(1, 0x03, bytes([24, 1])))
    assert s.torque  # overload clears when torque is switched on again
    (r,) = send(bus, P.packet1(1, 0x01))
    assert r.data[4] == 0
    s.temperature = 90.0  # above its 70 C limit
    clock.t += 0.01
    bus.tick()
    assert not s.torque and s.p1_error_bits() & T.P1_ERR_OVERHEATING
    send(bus, P.packet1(1, 0x03, bytes([24, 1])))
    assert not s.torque  # still too hot


def test_a_fault_on_any_servo_of_a_fast_read_shapes_the_whole_packet():
    bus, clock = make_bus(((1, XM), (2, XM), (3, XM)), faults=parse_faults("late:2=15, crc:3"))
    (r,) = send(bus, P.packet2(0xFE, 0x8A, bytes([132, 0, 4, 0, 1, 2, 3])))
    assert r.chain == (1, 2, 3) and r.late == pytest.approx(0.015)
    assert P.crc16(r.data[:-2]) != (r.data[-2] | r.data[-1] << 8)
