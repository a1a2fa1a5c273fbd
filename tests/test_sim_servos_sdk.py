"""The unmodified dynamixel-sdk talks to the simulated bus through its pty (OP3: Protocol 2.0, 20 servos;
Poppy Torso: Protocol 1.0)."""

from __future__ import annotations

import time

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as port_handler
import pytest

from embody.robot import load_robot
from embody.servo import tables as T
from sim.servos import SimulatedBus

OK = sdk.COMM_SUCCESS


@pytest.fixture(autouse=True)
def _short_latency(monkeypatch):
    # A missing servo costs 2 * LATENCY_TIMER + 2 ms; 16 ms (the default) makes every timeout 34 ms.
    # 8 ms (18 ms per timeout) leaves room for a loaded 2-core test machine to schedule the server thread.
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 8)


def _open(bus, baud):
    port = sdk.PortHandler(bus.port)
    assert port.openPort()
    assert port.setBaudRate(baud)
    return port


@pytest.fixture
def op3():
    spec = load_robot("op3")
    with SimulatedBus.from_robot(spec) as bus:
        port = _open(bus, spec.bus.baudrate)
        yield spec, bus, port, sdk.PacketHandler(2.0)
        port.closePort()


def _retry(fn, tries=5):
    """The SDK's own retry pattern (lerobot uses num_retry): a loaded CI box can miss one deadline."""
    for _ in range(tries - 1):
        out = fn()
        # the SDK returns result, (result, error) or (value, result, error)
        res = out if isinstance(out, int) else out[1] if len(out) == 3 else out[0]
        if res == OK:
            return out
    return fn()


def test_ping_read_write_every_op3_servo(op3):
    spec, bus, port, ph = op3
    ids = [j.servo_id for j in spec.joints]
    assert ids == list(range(1, 21))
    for i in ids:
        model, res, err = _retry(lambda i=i: ph.ping(port, i))
        assert (model, res, err) == (1020, OK, 0)
    _, res, _ = ph.ping(port, 42)
    assert res == sdk.COMM_RX_TIMEOUT
    res, err = _retry(lambda: ph.write1ByteTxRx(port, 5, 64, 1))
    assert (res, err) == (OK, 0)
    res, err = _retry(lambda: ph.write4ByteTxRx(port, 5, 116, 2500))
    assert (res, err) == (OK, 0)
    assert bus.goal_history(5)[-1] == 2500
    fw, res, err = _retry(lambda: ph.read1ByteTxRx(port, 5, 6))
    assert (res, err) == (OK, 0) and fw == bus.servo(5).get("Firmware_Version")


def test_broadcast_ping_finds_all_20(op3):
    _, _, port, ph = op3
    found, res = ph.broadcastPing(port)
    assert res == OK
    assert sorted(found) == list(range(1, 21))
    assert all(v[0] == 1020 for v in found.values())


def test_group_sync_write_then_sync_read_and_fast_sync_read(op3):
    spec, bus, port, ph = op3
    ids = [j.servo_id for j in spec.joints]
    tab = T.table_for("XM430-W350")
    ten = sdk.GroupSyncWrite(port, ph, tab["Torque_Enable"].address, 1)
    for i in ids:
        ten.addParam(i, [1])
    assert ten.txPacket() == OK
    gsw = sdk.GroupSyncWrite(port, ph, tab["Goal_Position"].address, 4)
    goals = {i: 1500 + 40 * i for i in ids}
    for i in ids:
        gsw.addParam(i, list(goals[i].to_bytes(4, "little")))
    assert gsw.txPacket() == OK
    assert bus.wait_idle()
    for i in ids:
        assert bus.goal_history(i) == [goals[i]]
    time.sleep(0.6)  # no-load speed 4.8 rad/s: every servo reaches its goal well within this
    gsr = sdk.GroupSyncRead(port, ph, tab["Present_Position"].address, 4)
    for i in ids:
        assert gsr.addParam(i)
    assert _retry(gsr.txRxPacket) == OK
    for i in ids:
        assert gsr.isAvailable(i, 132, 4)
        assert abs(gsr.getData(i, 132, 4) - goals[i]) <= 2
    assert _retry(gsr.fastSyncRead) == OK
    for i in ids:
        assert abs(gsr.getData(i, 132, 4) - goals[i]) <= 2


def test_fast_sync_read_of_current_velocity_position(op3):
    spec, bus, port, ph = op3
    gsr = sdk.GroupSyncRead(port, ph, 126, 10)
    for j in spec.joints:
        gsr.addParam(j.servo_id)
    assert _retry(gsr.fastSyncRead) == OK
    for j in spec.joints:
        pos = gsr.getData(j.servo_id, 132, 4)
        expect = bus.servo(j.servo_id).table.rad_to_tick(j.direction * j.rest + j.zero_offset)
        assert abs(pos - expect) <= 1


def test_group_bulk_read_and_fast_bulk_read(op3):
    spec, bus, port, ph = op3
    # A different block per servo. dynamixel-sdk 4.1.0's fastBulkReadRx finds each servo's length with
    # param.index(id), which hits any earlier parameter byte equal to the id, so every address and
    # length byte here is > 20 (or 0) to keep that lookup right for ids 1..20.
    items = [(126, 24), (112, 36), (100, 48), (64, 30), (116, 32)]
    gbr = sdk.GroupBulkRead(port, ph)
    for k, j in enumerate(spec.joints):
        assert gbr.addParam(j.servo_id, *items[k % len(items)])
    for read in (gbr.txRxPacket, gbr.fastBulkRead):
        assert _retry(read) == OK
        for k, j in enumerate(spec.joints):
            addr, size = items[k % len(items)]
            assert gbr.isAvailable(j.servo_id, addr, size)
            s = bus.servo(j.servo_id)
            if addr <= 132 < addr + size:
                assert gbr.getData(j.servo_id, 132, 4) == s.get("Present_Position")
            else:
                assert gbr.getData(j.servo_id, 68, 1) == s.get("Status_Return_Level") == 2
        assert gbr.getData(3, 116, 4) == bus.servo(3).get("Goal_Position")
        assert gbr.getData(4, 65, 1) == 0 and gbr.getData(9, 65, 1) == 0


def test_bulk_write_reg_write_action_reboot(op3):
    _, bus, port, ph = op3
    gbw = sdk.GroupBulkWrite(port, ph)
    assert gbw.addParam(1, 65, 1, [1])
    assert gbw.addParam(2, 116, 4, list((1000).to_bytes(4, "little")))
    assert gbw.txPacket() == OK
    assert bus.wait_idle()
    assert bus.servo(1).get("LED") == 1 and bus.goal_history(2) == [1000]
    res, err = _retry(lambda: ph.regWriteTxRx(port, 4, 116, 4, list((3000).to_bytes(4, "little"))))
    assert (res, err) == (OK, 0)
    assert bus.goal_history(4) == []  # registered, not yet applied
    assert ph.action(port, sdk.BROADCAST_ID) == OK
    assert bus.wait_idle()
    assert bus.goal_history(4) == [3000]
    res, err = _retry(lambda: ph.reboot(port, 4))
    assert (res, err) == (OK, 0)


def test_poppy_torso_ids_match_pypots_config(shared_file):
    import json

    ref = json.loads(shared_file("robots", "poppy_torso", "poppy_torso.json").read_text())
    spec = load_robot("poppy_torso")
    assert {j.servo_id: T.canonical_model(j.model) for j in spec.joints} == {
        m["id"]: T.canonical_model(m["type"]) for m in ref["motors"].values()}


def test_protocol1_poppy_torso():
    spec = load_robot("poppy_torso")
    assert spec.bus.protocol == 1.0 and len(spec.joints) == 13
    with SimulatedBus.from_robot(spec) as bus:
        port = _open(bus, spec.bus.baudrate)
        ph = sdk.PacketHandler(1.0)
        for j in spec.joints:
            model, res, err = _retry(lambda j=j: ph.ping(port, j.servo_id))
            assert (res, err) == (OK, 0)
            assert model == T.model_number(j.model, 1.0)
        mx = next(j for j in spec.joints if j.model == "MX-28")
        res, err = _retry(lambda: ph.write1ByteTxRx(port, mx.servo_id, 24, 1))
        assert (res, err) == (OK, 0)
        res, err = _retry(lambda: ph.write2ByteTxRx(port, mx.servo_id, 30, 2100))
        assert (res, err) == (OK, 0)
        # out of range for a 12-bit servo: the Range error bit
        res, err = _retry(lambda: ph.write2ByteTxRx(port, mx.servo_id, 30, 5000))
        assert res == OK and err & T.P1_ERR_RANGE
        gsw = sdk.GroupSyncWrite(port, ph, 30, 2)
        for j in spec.joints:
            gsw.addParam(j.servo_id, [0x00, 0x02])  # 512
        assert gsw.txPacket() == OK
        assert bus.wait_idle()
        assert all(bus.goal_history(j.servo_id)[-1] == 512 for j in spec.joints)
        mxs = [j.servo_id for j in spec.joints if j.model.startswith("MX")]
        gbr = sdk.GroupBulkRead(port, ph)
        for i in mxs:
            assert gbr.addParam(i, 36, 2)
        # dynamixel-sdk 4.1.0's GroupBulkRead.txPacket passes a stray argument to the Protocol 1.0
        # bulkReadTx (TypeError), so send the group's own parameters through that handler directly.
        gbr.makeParam()

        def bulk_read():
            res = ph.bulkReadTx(port, gbr.param, len(mxs) * 3)
            return res if res != OK else gbr.rxPacket()

        assert _retry(bulk_read) == OK
        for i in mxs:
            assert gbr.getData(i, 36, 2) == bus.servo(i).get("Present_Position")
        pos, res, err = _retry(lambda: ph.read2ByteTxRx(port, 36, 36))  # AX-12A head: centre 512
        assert (pos, res, err) == (512, OK, 0)
        port.closePort()


def test_garbage_and_a_dangling_partial_packet_on_the_wire_do_not_break_the_bus():
    with SimulatedBus.from_servos([(1, "XM430-W350")]) as bus:
        port = _open(bus, 1_000_000)
        ph = sdk.PacketHandler(2.0)
        port.writePort(bytes([0x00, 0xFF, 0x13, 0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x40, 0x00, 0x02]))  # cut off
        time.sleep(0.05)  # longer than the emulator's 10 ms receive timeout
        model, res, err = _retry(lambda: ph.ping(port, 1))
        assert (model, res, err) == (1020, OK, 0)
        port.closePort()


def test_protocol1_reg_write_and_action():
    with SimulatedBus.from_servos([(1, "MX-28"), (2, "AX-12A")], protocol=1.0) as bus:
        port = _open(bus, 1_000_000)
        ph = sdk.PacketHandler(1.0)
        res, err = _retry(lambda: ph.regWriteTxRx(port, 2, 30, 2, [0x00, 0x03]))
        assert (res, err) == (OK, 0) and bus.goal_history(2) == []
        assert ph.action(port, sdk.BROADCAST_ID) == OK
        assert bus.goal_history(2) == [768]
        res, err = _retry(lambda: ph.write1ByteTxRx(port, 1, 0, 5))  # Model_Number is read-only
        assert res == OK and err & T.P1_ERR_RANGE
        port.closePort()


def test_strict_baud_servos_only_hear_their_own_baud_rate():
    with SimulatedBus.from_servos([(1, "XM430-W350"), (2, "XM430-W350")], baudrate=2_000_000,
                                  strict_baud=True) as bus:
        bus.servo(2).poke("Baud_Rate", 1)  # still at the factory 57600
        port = _open(bus, 2_000_000)
        ph = sdk.PacketHandler(2.0)
        assert _retry(lambda: ph.ping(port, 1))[1] == OK
        assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT
        assert port.setBaudRate(57600)
        assert _retry(lambda: ph.ping(port, 2))[1] == OK
        assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
        port.closePort()
