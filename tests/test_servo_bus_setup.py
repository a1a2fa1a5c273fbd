"""Set-up transfers against a responder that answers late or loses a status packet (the emulator's
``drop`` and ``late`` faults), and a state read whose request went out late: what the driver promises."""

from __future__ import annotations

import os
import select
import time

import pytest

from embody.servo.bus import DynamixelBus, ServoError
from embody.servo.latency import PTY_SETUP_REPLY_MS

SimulatedBus = pytest.importorskip("sim.servos.server").SimulatedBus
parse_faults = pytest.importorskip("sim.servos.faults").parse_faults

XM = "XM430-W350"
IDS = (1, 2, 5)


def sim_with(faults: str | None = None) -> SimulatedBus:
    return SimulatedBus.from_servos([(i, XM) for i in IDS], baudrate=2_000_000, faults=faults)


def open_bus(sim, **kw) -> DynamixelBus:
    bus = DynamixelBus(sim.port, 2_000_000, 2.0, {i: XM for i in IDS}, **kw)
    bus.open(probe=False)
    return bus


def torque_writes(sim, dxl_id: int) -> list[int]:
    return [c.value for c in sim.commands(dxl_id) if c.item == "Torque_Enable" and not c.error]


def test_drop_fault_spec():
    (f,) = parse_faults("drop:4")
    assert f.kind == "drop" and f.ids == frozenset({4}) and f.value == 1.0
    assert parse_faults("drop:1+2=3@0.5-2")[0].value == 3.0
    with pytest.raises(ValueError, match="drop value out of range"):
        parse_faults("drop:1=0")


def test_a_lost_ping_reply_at_start_up_is_retried_not_reported_as_a_silent_servo():
    with sim_with("drop:2") as sim, open_bus(sim) as bus:
        bus.check_models()
        assert bus.stats["setup_retries"] == 1


def test_a_lost_write_status_is_retried_and_the_write_lands():
    with sim_with() as sim, open_bus(sim) as bus:
        sim.add_fault("drop:2")  # the servo acts on the write; only its status packet is lost
        bus.set_torque(True)
        assert bus.stats["setup_retries"] == 1
        assert torque_writes(sim, 2) == [1, 1]  # the write and its retry, both accepted
        assert [torque_writes(sim, i) for i in (1, 5)] == [[1], [1]]
        assert bus.read(2, "Torque_Enable") == 1


def test_a_status_packet_lost_on_every_try_is_a_named_failure():
    with sim_with("drop:5=3") as sim, open_bus(sim) as bus:
        with pytest.raises(ServoError, match=r"servo 5: write Torque_Enable=1: There is no status packet"):
            bus.write(5, "Torque_Enable", 1)
        assert bus.stats["setup_retries"] == bus.retries == 2
        assert len(torque_writes(sim, 5)) == 3  # every try reached the servo
        assert bus.read(5, "Torque_Enable") == 1  # the drop budget is spent: it answers again


@pytest.mark.realtime  # late replies against the SDK's reply timeouts
def test_set_up_waits_for_a_late_emulator_instead_of_timing_out():
    # 40 ms late: three times the SDK's own timeout on a pty (wire + 2 x 5 ms + 2 ms), well inside the
    # set-up floor. Every set-up transfer gets its own answer, first try, with the right value.
    late_ms = 40
    assert late_ms < PTY_SETUP_REPLY_MS / 2
    with sim_with(f"late:all={late_ms}") as sim, open_bus(sim) as bus:
        assert bus._read_time_s() * 1000 < late_ms  # noqa: SLF001 - the streaming timeout would miss it
        bus.check_models()
        bus.configure({i: {"Return_Delay_Time": 0, "Position_P_Gain": 700 + i} for i in IDS})
        assert {i: bus.read(i, "Position_P_Gain") for i in IDS} == {1: 701, 2: 702, 5: 705}
        assert {i: bus.read(i, "Position_D_Gain") for i in IDS} == {1: 0, 2: 0, 5: 0}
        bus.read_mode = bus._probe_read_mode()  # noqa: SLF001
        assert bus.read_mode == "fast"  # the best mode, not the first that happens to answer in time
        assert not bus.read_state_retry().missing
        assert bus.stats["setup_retries"] == 0


@pytest.mark.realtime
def test_streaming_reads_keep_the_sdk_timeout_and_no_set_up_floor():
    with sim_with("late:all=40") as sim, open_bus(sim) as bus:
        bus.read_mode = "fast"
        bus.request_state()
        state = bus.collect_state(reply_by=time.monotonic() + 0.02)
        assert state.missing == list(IDS)  # a tick does not wait 40 ms: the streamer's monitor decides
        bus.request_state()
        assert not bus.collect_state().missing  # off the clock (abort paths): the set-up floor


@pytest.mark.realtime
def test_a_read_requested_late_gets_the_sdk_timeout_even_past_reply_by():
    # The request went out late, so the instant the streamer wants the reply by has already passed;
    # the replies are still on the wire for the SDK's own timeout and the goal cannot be written over
    # them, so the driver waits for them rather than reporting every servo missing.
    with sim_with("late:all=5") as sim, open_bus(sim, latency_ms=40.0) as bus:
        bus.read_mode = "fast"
        bus.request_state()
        state = bus.collect_state(reply_by=time.monotonic() - 0.010)
        assert not state.missing and set(state.position) == set(IDS)


@pytest.mark.realtime
def test_a_packet_split_while_the_emulator_was_not_scheduled_is_still_answered(monkeypatch):
    """The firmware's 10 ms receive timeout counts gaps on the wire: the rest of a packet that arrived
    while the emulator was not running is waiting in the pty, not missing."""
    from sim.servos import packets as P

    with sim_with() as sim:
        handle = sim._on_bytes  # noqa: SLF001

        def descheduled_after_reading(data, t_in):
            handle(data, t_in)
            time.sleep(0.05)  # the rest of the packet arrives meanwhile

        monkeypatch.setattr(sim, "_on_bytes", descheduled_after_reading)
        fd = os.open(sim.port, os.O_RDWR | os.O_NOCTTY)
        try:
            ping = P.packet2(1, 0x01)
            os.write(fd, ping[:5])
            deadline = time.monotonic() + 2.0
            while not sim._parser.pending and time.monotonic() < deadline:  # noqa: SLF001
                time.sleep(0.001)
            os.write(fd, ping[5:])
            reply = b""
            while len(reply) < 14 and select.select([fd], [], [], 2.0)[0]:
                reply += os.read(fd, 64)
        finally:
            os.close(fd)
    assert reply[:9] == bytes([0xFF, 0xFF, 0xFD, 0x00, 1, 7, 0, 0x55, 0])  # ping status from servo 1


def test_only_a_pty_gets_the_set_up_floor(tmp_path):
    from embody.servo.latency import detect_latency

    with sim_with() as sim:
        assert detect_latency(sim.port).setup_reply_ms == PTY_SETUP_REPLY_MS
        assert detect_latency(sim.port, override_ms=2.0).setup_reply_ms == PTY_SETUP_REPLY_MS
    adapter = tmp_path / "ttyUSB0"
    adapter.mkdir()
    (adapter / "latency_timer").write_text("1\n")
    lat = detect_latency("/dev/ttyUSB0", root=tmp_path)
    assert lat.ms == 1.0 and lat.setup_reply_ms == 0.0  # a real adapter keeps the SDK's formula
