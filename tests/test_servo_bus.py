"""The bus driver, through the real dynamixel-sdk, against the byte-level emulator on a pty."""

from __future__ import annotations

import pytest

from embody.servo.bus import DynamixelBus, PortLost, PortOpenError, ServoError, ServoMismatch

SimulatedBus = pytest.importorskip("sim.servos.server").SimulatedBus

XM = "XM430-W350"


@pytest.fixture
def sim3():
    angles = {1: 0.5, 2: -0.5, 5: 1.0}
    with SimulatedBus.from_servos(
        [(1, XM), (2, XM), (5, XM)], baudrate=2_000_000, initial_angles=angles
    ) as sim:
        yield sim


def open_bus(sim, models=None, **kw) -> DynamixelBus:
    bus = DynamixelBus(sim.port, 2_000_000, sim.bus.protocol, models or {1: XM, 2: XM, 5: XM}, **kw)
    bus.open()
    return bus


def test_scan_ping_and_model_check(sim3):
    with open_bus(sim3) as bus:
        assert bus.scan(range(8)) == {1: 1020, 2: 1020, 5: 1020}
        assert bus.ping(4) is None
        bus.check_models()
        assert bus.read_mode == "fast"


def test_model_mismatch_and_absent_servo_are_named(sim3):
    bus = DynamixelBus(sim3.port, 2_000_000, 2.0, {1: XM, 2: "XL430-W250", 7: XM}, retries=0)
    with bus:
        bus.open(probe=False)
        with pytest.raises(ServoMismatch) as exc:
            bus.check_models()
    msg = str(exc.value)
    assert "servo 2 is XM430-W350 (model 1020), configured XL430-W250" in msg
    assert "servo 7 (XM430-W350) does not answer" in msg
    assert exc.value.exit_code == 2


def test_named_registers_and_configure_writes_eeprom_with_torque_off(sim3):
    with open_bus(sim3) as bus:
        bus.set_torque(True)
        assert sim3.servo(1).torque
        changed = bus.configure(
            {1: {"Return_Delay_Time": 0, "Max_Position_Limit": 3500, "Profile_Velocity": 100}}
        )
        assert "servo 1 Return_Delay_Time=0" in changed
        assert bus.read(1, "Max_Position_Limit") == 3500
        assert bus.read(1, "Return_Delay_Time") == 0
        assert not sim3.servo(1).torque  # EEPROM needs torque off; configure did that first
        assert bus.configure({1: {"Return_Delay_Time": 0}}) == []  # unchanged EEPROM is not rewritten
        with pytest.raises(Exception, match="read-only"):
            bus.write(1, "Present_Position", 3)
        with pytest.raises(Exception, match="no register"):
            bus.configure({1: {"No_Such_Register": 1}})


def test_eeprom_write_with_torque_on_is_a_named_failure(sim3):
    with open_bus(sim3, retries=1) as bus:
        bus.set_torque(True, [2])
        with pytest.raises(ServoError, match=r"servo 2: write Return_Delay_Time=0"):
            bus.write(2, "Return_Delay_Time", 0)


@pytest.mark.parametrize("mode", ["fast", "sync", "bulk", "single"])
def test_every_read_mode_returns_the_same_state(sim3, mode):
    with open_bus(sim3) as bus:
        state = bus.read_state(mode)
        assert state.mode == mode and not state.missing and not state.corrupt
        assert set(state.position) == {1, 2, 5}
        assert all(15 <= t <= 80 for t in state.temperature.values())
        rpt = 2 * 3.141592653589793 / 4096
        for i, angle in {1: 0.5, 2: -0.5, 5: 1.0}.items():
            assert abs(state.position[i] - (2048 + angle / rpt)) <= 2
            assert state.velocity[i] == 0
        assert all(v > 0 for v in state.voltage.values())


def test_write_between_request_and_reply_is_refused(sim3):
    with open_bus(sim3) as bus:
        bus.request_state()
        with pytest.raises(ServoError, match="pipelining"):
            bus.write_goals({1: 2048, 2: 2048, 5: 2048})
        assert not bus.collect_state().missing
        bus.write_goals({1: 2048, 2: 2048, 5: 2048})


def test_silent_servo_is_named_and_fast_read_degrades_to_sync(sim3):
    with open_bus(sim3) as bus:
        sim3.silence(2)
        state = bus.read_state()
        assert state.mode == "fast" and 2 in state.missing  # one packet for all: the whole read is lost
        state = bus.read_state()  # per-servo packets now, so the others still report
        assert state.mode == "sync" and state.missing == [2] and set(state.position) == {1, 5}
        with pytest.raises(ServoError, match=r"servo\(s\) 2 after"):
            bus.read_state_retry()
        sim3.restore()
        assert not bus.read_state_retry().missing


def test_corrupt_replies_are_reported_not_raised(sim3):
    with open_bus(sim3) as bus:
        sim3.add_fault("crc:5")
        state = bus.read_state("sync")
        assert state.corrupt and state.missing == [5]
        assert bus.stats["corrupt"] >= 1


def test_alert_bit_and_hardware_error_status(sim3):
    with open_bus(sim3) as bus:
        bus.set_torque(True)
        sim3.inject_hardware_error(5, 0x20)
        state = bus.read_state()
        assert state.alerts == [5]
        assert bus.read_hardware_errors() == {5: 0x20}


def test_vanished_port_is_port_lost(sim3):
    bus = open_bus(sim3)
    sim3.vanish()
    with pytest.raises(PortLost, match="serial port lost"):
        for _ in range(3):
            bus.read_state()
            bus.write_goals({1: 2048, 2: 2048, 5: 2048})
    bus.close()


def test_bad_port_and_baud_are_exit_2(tmp_path, sim3):
    with pytest.raises(PortOpenError, match="cannot open") as exc:
        DynamixelBus(str(tmp_path / "ttyNONE"), 2_000_000, 2.0, {1: XM}).open()
    assert exc.value.exit_code == 2
    with pytest.raises(PortOpenError, match="baud rate 4500000"):
        DynamixelBus(sim3.port, 4_500_000, 2.0, {1: XM}).open()


def test_protocol_1_bus_mx_bulk_and_ax_single():
    servos = [(1, "MX-28"), (2, "MX-28")]
    with SimulatedBus.from_servos(servos, protocol=1.0, baudrate=1_000_000) as sim:
        with DynamixelBus(sim.port, 1_000_000, 1.0, dict(servos)) as bus:
            bus.open()
            assert bus.read_mode == "bulk"
            bus.check_models()
            bus.set_torque(True)
            bus.write_goals({1: 1500, 2: 2500})
            assert sim.goal_history(1)[-1] == 1500
            assert set(bus.read_state().position) == {1, 2}
    servos = [(1, "MX-28"), (3, "AX-12A")]
    with SimulatedBus.from_servos(servos, protocol=1.0, baudrate=1_000_000) as sim:
        with DynamixelBus(sim.port, 1_000_000, 1.0, dict(servos)) as bus:
            bus.open()
            assert bus.read_mode == "single"
            assert set(bus.read_state().position) == {1, 3}
