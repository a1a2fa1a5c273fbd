"""The emulator at the byte level, without a pty: e-manual packets, status errors, parser robustness."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from embody.servo import tables as T
from sim.servos import packets as P
from sim.servos.bus import Bus, BusConfigError

XM = "XM430-W350"
H = bytes.fromhex


class Clock:
    """A hand-driven clock: behaviour in time is tested without wall-clock waits."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def make_bus(servos=((1, XM), (2, XM)), protocol=2.0, **kw):
    clock = Clock()
    return Bus(list(servos), protocol=protocol, clock=clock, **kw), clock


def send(bus: Bus, raw: bytes) -> list[bytes]:
    parser = P.make_parser(bus.protocol)
    out = []
    for pkt in parser.feed(raw):
        out += [r.data for r in bus.handle(pkt)]
    return out


def status(bus, raw):
    """(id, error, params) of the single status a request gets."""
    replies = send(bus, raw)
    assert len(replies) == 1, replies
    r = replies[0]
    return r[4], r[8], r[9:-2]


# --- e-manual examples (../shared/reference/dynamixel-op3.md §2), byte for byte -----------------------

def test_emanual_instruction_packets_are_built_byte_for_byte():
    assert P.packet2(1, 0x01) == H("FFFFFD00 01 0300 01 194E")
    assert P.packet2(0xFE, 0x01) == H("FFFFFD00 FE 0300 01 3142")
    assert P.packet2(1, 0x02, H("8400 0400")) == H("FFFFFD00 01 0700 02 84000400 1D15")
    assert P.packet2(1, 0x03, H("7400 00020000")) == H("FFFFFD00 01 0900 03 7400 00020000 CA89")
    assert P.packet2(0xFE, 0x82, H("8400 0400 0102")) == H("FFFFFD00 FE 0900 82 84000400 0102 CEFA")
    assert P.packet2(0xFE, 0x83, H("7400 0400 01 96000000 02 AA000000")) == \
        H("FFFFFD00 FE 1100 83 74000400 0196000000 02AA000000 8287")
    assert P.packet2(1, 0x08) == H("FFFFFD00 01 0300 08 2F4E")
    assert P.packet2(1, 0x05) == H("FFFFFD00 01 0300 05 02CE")


def _emanual_servo(bus, dxl_id, position):
    s = bus.servos[dxl_id]
    s.poke("Model_Number", 1030)  # the e-manual's examples come from an XM430-W210, firmware 38
    s.poke("Firmware_Version", 38)
    s.place(s.ticks_to_angle(position))


def test_emanual_ping_and_broadcast_ping_status():
    bus, _ = make_bus()
    _emanual_servo(bus, 1, 0)
    _emanual_servo(bus, 2, 0)
    assert send(bus, H("FFFFFD00 01 0300 01 194E")) == [H("FFFFFD00 01 0700 55 00 060426 655D")]
    assert send(bus, H("FFFFFD00 FE 0300 01 3142")) == [
        H("FFFFFD00 01 0700 55 00 060426 655D"), H("FFFFFD00 02 0700 55 00 060426 6F6D")]


def test_emanual_read_write_sync_read_sync_write_status():
    bus, _ = make_bus()
    _emanual_servo(bus, 1, 166)
    _emanual_servo(bus, 2, 2079)
    assert send(bus, H("FFFFFD00 01 0700 02 84000400 1D15")) == [H("FFFFFD00 01 0800 55 00 A6000000 8CC0")]
    assert send(bus, H("FFFFFD00 FE 0900 82 84000400 0102 CEFA")) == [
        H("FFFFFD00 01 0800 55 00 A6000000 8CC0"), H("FFFFFD00 02 0800 55 00 1F080000 BABE")]
    assert send(bus, H("FFFFFD00 01 0900 03 7400 00020000 CA89")) == [H("FFFFFD00 01 0400 55 00 A10C")]
    assert bus.servos[1].goal_positions() == [512]
    assert send(bus, H("FFFFFD00 FE 1100 83 74000400 0196000000 02AA000000 8287")) == []
    assert bus.servos[1].goal_positions() == [512, 150] and bus.servos[2].goal_positions() == [170]
    assert send(bus, H("FFFFFD00 01 0300 08 2F4E")) == [H("FFFFFD00 01 0400 55 00 A10C")]  # reboot


# --- status errors -----------------------------------------------------------------------------------

def test_eeprom_write_with_torque_on_is_an_access_error():
    bus, _ = make_bus()
    assert status(bus, P.packet2(1, 0x03, bytes([64, 0, 1]))) == (1, 0, b"")  # torque on
    # Return Delay Time (9) is EEPROM: locked while torque is on
    assert status(bus, P.packet2(1, 0x03, bytes([9, 0, 0]))) == (1, T.ERR_ACCESS, b"")
    assert bus.servos[1].get("Return_Delay_Time") == 250
    assert status(bus, P.packet2(1, 0x03, bytes([64, 0, 0]))) == (1, 0, b"")
    assert status(bus, P.packet2(1, 0x03, bytes([9, 0, 0]))) == (1, 0, b"")
    assert bus.servos[1].get("Return_Delay_Time") == 0


def test_read_only_undefined_range_and_length_errors():
    bus, _ = make_bus()
    assert status(bus, P.packet2(1, 0x03, H("8400 00080000")))[1] == T.ERR_ACCESS  # Present_Position
    assert status(bus, P.packet2(1, 0x03, H("0E00 01")))[1] == T.ERR_ACCESS  # 14: no item there
    assert status(bus, P.packet2(1, 0x03, H("7400 0010")))[1] == T.ERR_DATA_LENGTH  # 2 of 4 bytes
    assert status(bus, P.packet2(1, 0x03, H("7500 000000")))[1] == T.ERR_DATA_LENGTH  # mid-item start
    assert status(bus, P.packet2(1, 0x03, H("7400 00100000")))[1] == T.ERR_DATA_RANGE  # 4096 > max limit
    assert status(bus, P.packet2(1, 0x03, H("4000 02")))[1] == T.ERR_DATA_RANGE  # Torque_Enable = 2
    assert status(bus, P.packet2(1, 0x03, H("0B00 02")))[1] == T.ERR_DATA_RANGE  # no operating mode 2
    assert status(bus, P.packet2(1, 0x02, H("0010 0400")))[1] == T.ERR_ACCESS  # read past the table
    assert status(bus, P.packet2(1, 0x02, H("8400")))[1] == T.ERR_DATA_LENGTH  # Read needs 4 params
    assert status(bus, P.packet2(1, 0x77))[1] == T.ERR_INSTRUCTION
    assert status(bus, P.packet2(1, 0x05))[1] == T.ERR_INSTRUCTION  # Action with nothing registered
    assert bus.servos[1].goal_positions() == []
    # a refused write is still recorded, so a test can see what was attempted
    assert [c.error for c in bus.servos[1].commands][:3] == [T.ERR_ACCESS, T.ERR_ACCESS, T.ERR_DATA_LENGTH]


def test_goal_range_follows_the_position_limits():
    bus, _ = make_bus()
    status(bus, P.packet2(1, 0x03, H("3000") + (3000).to_bytes(4, "little")))  # Max_Position_Limit
    assert status(bus, P.packet2(1, 0x03, H("7400") + (3001).to_bytes(4, "little")))[1] == T.ERR_DATA_RANGE
    assert status(bus, P.packet2(1, 0x03, H("7400") + (3000).to_bytes(4, "little")))[1] == 0


def test_crc_error_is_answered_by_the_addressed_servo_only():
    bus, _ = make_bus()
    bad = bytearray(P.packet2(1, 0x02, H("84000400")))
    bad[-1] ^= 0xFF
    assert status(bus, bytes(bad)) == (1, T.ERR_CRC, b"")
    bad_b = bytearray(P.packet2(0xFE, 0x01))
    bad_b[-2] ^= 1
    assert send(bus, bytes(bad_b)) == []


def test_status_return_level_and_broadcast_silence():
    bus, _ = make_bus()
    assert send(bus, P.packet2(1, 0x03, bytes([68, 0, 1]))) == []  # SRL 1 (ping + read) applies at once
    assert send(bus, P.packet2(1, 0x03, bytes([65, 0, 1]))) == []
    assert bus.servos[1].get("LED") == 1  # acted on, silently
    assert status(bus, P.packet2(1, 0x02, H("41000100")))[2] == b"\x01"
    status(bus, P.packet2(1, 0x01))
    bus.servos[1].poke("Status_Return_Level", 0)
    assert send(bus, P.packet2(1, 0x02, H("41000100"))) == []
    assert status(bus, P.packet2(1, 0x01))[0] == 1  # ping always answered
    assert send(bus, P.packet2(0xFE, 0x03, bytes([65, 0, 0]))) == []  # broadcast write: no status
    assert bus.servos[2].get("LED") == 0 and bus.servos[1].get("LED") == 0
    assert send(bus, P.packet2(0xFE, 0x02, H("84000400"))) == []  # broadcast read is ignored


def test_return_delay_time_is_carried_with_each_reply():
    bus, _ = make_bus()
    bus.servos[2].poke("Return_Delay_Time", 1)
    replies = []
    for pkt in P.Parser2().feed(P.packet2(0xFE, 0x82, H("84000400 0201"))):
        replies = bus.handle(pkt)
    assert [r.servo_id for r in replies] == [2, 1]  # the order of the id list
    assert [r.delay for r in replies] == [pytest.approx(2e-6), pytest.approx(500e-6)]


def test_reg_write_action_factory_reset_clear():
    bus, _ = make_bus()
    assert status(bus, P.packet2(1, 0x04, H("4100 01")))[1] == 0
    assert bus.servos[1].get("LED") == 0 and bus.servos[1].get("Registered_Instruction") == 1
    assert send(bus, P.packet2(0xFE, 0x05)) == []
    assert bus.servos[1].get("LED") == 1 and bus.servos[2].get("LED") == 0
    status(bus, P.packet2(2, 0x03, H("0900 00")))  # Return_Delay_Time 0
    assert status(bus, P.packet2(2, 0x06, b"\x02"))[1] == 0  # reset all but ID and baud
    assert bus.servos[2].get("Return_Delay_Time") == 250 and 2 in bus.servos
    assert status(bus, P.packet2(2, 0x06, b"\x07"))[1] == T.ERR_DATA_RANGE
    assert status(bus, P.packet2(1, 0x10, bytes([0x01, 0x44, 0x58, 0x4C, 0x22])))[1] == 0  # Clear
    assert status(bus, P.packet2(1, 0x10, b"\x01\x00"))[1] == T.ERR_DATA_RANGE
    bus, _ = make_bus(((2, XM), (3, XM)))
    assert status(bus, P.packet2(2, 0x06, b"\xff"))[0] == 2  # answered with the old id ...
    assert sorted(bus.servos) == [1, 3]  # ... then the servo is id 1, as from the factory
    assert send(bus, P.packet2(0xFE, 0x06, b"\xff")) == [] and sorted(bus.servos) == [1, 3]


def test_id_change_rekeys_the_servo():
    bus, _ = make_bus()
    assert status(bus, P.packet2(2, 0x03, H("0700 09")))[1] == 0
    assert 9 in bus.servos and 2 not in bus.servos
    assert status(bus, P.packet2(9, 0x01))[0] == 9
    assert send(bus, P.packet2(2, 0x01)) == []


# --- fast sync read ------------------------------------------------------------------------------------

def test_fast_sync_read_packet_layout():
    bus, _ = make_bus(((1, XM), (2, XM), (3, XM)))
    for i, pos in ((1, 100), (2, 0xFFFD), (3, 3000)):
        bus.servos[i].place(bus.servos[i].ticks_to_angle(pos))
    (reply,) = send(bus, P.packet2(0xFE, 0x8A, H("84000400 010203")))
    assert reply[:8] == H("FFFFFD00 FE 1900 55")  # LEN = N*(X+4)+1 = 25
    assert len(reply) == 8 + 3 * 8
    seg = reply[8:]
    assert [seg[k * 8 + 1] for k in range(3)] == [1, 2, 3]
    assert [int.from_bytes(seg[k * 8 + 2: k * 8 + 6], "little") for k in range(3)] == [100, 0xFFFD, 3000]
    assert P.crc16(reply[:-2]) == reply[-2] | reply[-1] << 8  # the last CRC covers the whole packet
    assert P.crc16(reply[:14]) == reply[14] | reply[15] << 8  # a running CRC after each servo


def test_fast_sync_read_with_a_missing_servo_is_truncated():
    bus, _ = make_bus(((1, XM), (2, XM), (3, XM)))
    bus.faults.add(__import__("sim.servos.faults", fromlist=["Fault"]).Fault("silent", frozenset({2})))
    (reply,) = send(bus, P.packet2(0xFE, 0x8A, H("84000400 010203")))
    declared = reply[5] | reply[6] << 8
    assert len(reply) < declared + 7  # the SDK waits for the rest, then reports a corrupt packet


# --- protocol 1.0 ----------------------------------------------------------------------------------

def test_protocol1_ping_read_write_and_errors():
    bus, _ = make_bus(((1, "MX-28"), (3, "AX-12A")), protocol=1.0)
    assert P.packet1(1, 0x01) == H("FFFF 01 02 01 FB")
    assert send(bus, H("FFFF 01 02 01 FB")) == [H("FFFF 01 02 00 FC")]
    (r,) = send(bus, P.packet1(3, 0x02, bytes([0, 2])))
    assert r == P.packet1(3, 0, (12).to_bytes(2, "little"))  # model number 12
    (r,) = send(bus, P.packet1(1, 0x03, bytes([30]) + (4000).to_bytes(2, "little")))
    assert r[4] == 0
    (r,) = send(bus, P.packet1(3, 0x03, bytes([30]) + (1024).to_bytes(2, "little")))
    assert r[4] & T.P1_ERR_RANGE  # AX-12A positions are 0..1023
    (r,) = send(bus, P.packet1(1, 0x03, bytes([8]) + (3000).to_bytes(2, "little")))  # CCW limit 3000
    (r,) = send(bus, P.packet1(1, 0x03, bytes([30]) + (3500).to_bytes(2, "little")))
    assert r[4] & T.P1_ERR_ANGLE_LIMIT
    (r,) = send(bus, P.packet1(1, 0x55))
    assert r[4] & T.P1_ERR_INSTRUCTION
    bad = bytearray(P.packet1(1, 0x01))
    bad[-1] ^= 0x0F
    (r,) = send(bus, bytes(bad))
    assert r[4] & T.P1_ERR_CHECKSUM
    # Protocol 1.0 EEPROM is writable with torque on (its lock is the Lock register)
    send(bus, P.packet1(1, 0x03, bytes([24, 1])))
    (r,) = send(bus, P.packet1(1, 0x03, bytes([5, 0])))
    assert r[4] == 0 and bus.servos[1].get("Return_Delay_Time") == 0


def test_protocol1_sync_write_and_mx_only_bulk_read():
    bus, _ = make_bus(((1, "MX-28"), (2, "MX-64"), (3, "AX-12A")), protocol=1.0)
    sw = P.packet1(0xFE, 0x83, bytes([30, 2, 1, 0x00, 0x08, 2, 0x00, 0x04, 3, 0x00, 0x02]))
    assert send(bus, sw) == []
    assert [bus.servos[i].goal_positions() for i in (1, 2, 3)] == [[2048], [1024], [512]]
    replies = send(bus, P.packet1(0xFE, 0x92, bytes([0, 2, 2, 36, 2, 1, 36, 2, 3, 36])))
    assert [r[2] for r in replies] == [2, 1]  # in request order; the AX-12A does not do bulk read


def test_hardware_error_sets_alert_and_drops_torque_until_reboot():
    bus, clock = make_bus()
    status(bus, P.packet2(1, 0x03, H("4000 01")))
    bus.servos[1].raise_hardware_error(clock.t, T.HW_OVERLOAD)
    assert bus.servos[1].get("Torque_Enable") == 0
    sid, err, data = status(bus, P.packet2(1, 0x02, H("46000100")))
    assert err == T.ERR_ALERT and data == bytes([T.HW_OVERLOAD])
    status(bus, P.packet2(1, 0x03, H("4000 01")))
    assert bus.servos[1].get("Torque_Enable") == 0  # cannot come back before a reboot
    assert status(bus, P.packet2(1, 0x08))[1] == T.ERR_ALERT  # the reply still sees the error
    assert status(bus, P.packet2(1, 0x02, H("46000100"))) == (1, 0, b"\x00")
    assert status(bus, P.packet2(1, 0x03, H("4000 01")))[1] == 0 and bus.servos[1].get("Torque_Enable") == 1


def test_bad_bus_configurations():
    with pytest.raises(BusConfigError, match="servo id 3 appears twice"):
        Bus([(3, XM), (3, XM)])
    with pytest.raises(BusConfigError, match="servo 4: unknown servo model 'XM999'"):
        Bus([(4, "XM999")])
    with pytest.raises(BusConfigError, match="no Protocol 2.0 control table"):
        Bus([(4, "AX-12A")], protocol=2.0)


# --- parser robustness ----------------------------------------------------------------------------

def test_garbage_partial_packets_and_bad_crc_do_not_desynchronise():
    p = P.Parser2()
    good = P.packet2(1, 0x02, H("84000400"))
    bad = bytearray(P.packet2(2, 0x01))
    bad[-1] ^= 1
    stream = b"\x00\xff\x13\xff\xff\xfd" + good[:9] + bytes(bad) + good + b"\xff\xff\xfd\x00\x01\x50"
    pkts = p.feed(stream)
    # the truncated copy swallows the bad packet as its tail: CRC fails, scanning resumes inside it
    assert [(k.id, k.ok) for k in pkts if k.ok] == [(1, True)]
    assert pkts[-1].raw == good
    assert p.expire() == [] and p.pending == 0


def test_byte_stuffing_round_trip():
    params = H("7400 04 FFFFFD 00")
    raw = P.packet2(1, 0x03, params)
    assert b"\xff\xff\xfd\xfd" in raw
    (pkt,) = P.Parser2().feed(raw)
    assert pkt.params == params
    assert P.unstuff(P.stuff(b"\xff\xff\xfd\xff\xff\xfd")) == b"\xff\xff\xfd\xff\xff\xfd"


_ids = st.one_of(st.integers(0, 0xFC), st.just(0xFE))
_packet = st.one_of(
    st.builds(lambda i, n, p: P.packet2(i, n, p), _ids, st.integers(0, 255), st.binary(max_size=40)),
    st.binary(max_size=12),  # noise
    st.builds(lambda i, n, p: P.packet2(i, n, p)[:-1] + b"\x00", st.integers(0, 0xFC), st.integers(0, 255),
              st.binary(max_size=8)),  # wrong CRC
)


@settings(max_examples=150, deadline=None)
@given(st.lists(_packet, max_size=8), st.lists(st.integers(0, 400), max_size=10))
def test_any_split_of_a_byte_stream_gives_the_same_packets(chunks, cuts):
    stream = b"".join(chunks)
    whole = P.Parser2().feed(stream)
    split = P.Parser2()
    got = []
    edges = sorted({min(c, len(stream)) for c in cuts})
    prev = 0
    for e in edges + [len(stream)]:
        got += split.feed(stream[prev:e])
        prev = e
    assert got == whole
    # once the receive timeout has dropped any dangling partial packet, every well-formed packet that was
    # put on the wire has been found, whatever noise surrounded it
    while split.pending:
        more = split.expire()
        whole += more
    found = [pk.raw for pk in whole if pk.ok]
    for c in chunks:
        if len(c) >= 10 and c[:4] == P.HEADER2 and c[4] != 0xFD and P.crc16(c[:-2]) == (c[-2] | c[-1] << 8):
            assert c in found


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(
    st.builds(lambda i, n, p: P.packet1(i, n, p), st.integers(0, 0xFE), st.integers(0, 255),
              st.binary(max_size=20)),
    st.binary(max_size=8)), max_size=8), st.lists(st.integers(0, 200), max_size=8))
def test_protocol1_parser_split_invariance(chunks, cuts):
    stream = b"".join(chunks)
    whole = P.Parser1().feed(stream)
    split = P.Parser1()
    got, prev = [], 0
    for e in sorted({min(c, len(stream)) for c in cuts}) + [len(stream)]:
        got += split.feed(stream[prev:e])
        prev = e
    assert got == whole


def test_indirect_addressing_reads_and_writes_the_addressed_items():
    bus, _ = make_bus()
    s = bus.servos[1]
    s.place(s.ticks_to_angle(3000))
    # Indirect_Address_1..4 -> Present_Position (132..135), 5..8 -> Goal_Position (116..119)
    addrs = b"".join((a).to_bytes(2, "little") for a in [132, 133, 134, 135, 116, 117, 118, 119])
    assert status(bus, P.packet2(1, 0x03, (168).to_bytes(2, "little") + addrs))[1] == 0
    _, err, data = status(bus, P.packet2(1, 0x02, H("E000 0400")))  # Indirect_Data_1..4
    assert err == 0 and int.from_bytes(data, "little") == 3000
    assert status(bus, P.packet2(1, 0x03, H("E400") + (1234).to_bytes(4, "little")))[1] == 0
    assert s.goal_positions() == [1234]
    assert status(bus, P.packet2(1, 0x03, H("E400 0010")))[1] == T.ERR_DATA_LENGTH  # half of Goal_Position
    assert status(bus, P.packet2(1, 0x03, H("E000 00000000")))[1] == T.ERR_ACCESS  # Present_Position is R


@given(params=st.binary(max_size=20), flip=st.integers(0, 200))
def test_a_remembered_packet_never_hides_a_damaged_or_different_one(params, flip):
    """The parser remembers valid packets by their exact bytes (the host repeats its requests); a copy
    with any byte changed is parsed afresh, so a bad CRC is still reported and new params are seen."""
    parser = P.Parser2()
    good = P.packet2(1, 0x03, bytes([116, 0]) + params)
    (first,) = parser.feed(good)
    (again,) = parser.feed(good)
    assert again is first and first.ok and first.params == bytes([116, 0]) + P.unstuff(P.stuff(params))
    damaged = bytearray(good)
    damaged[7 + flip % (len(good) - 7)] ^= 0x01  # instruction, params or CRC
    fresh = P.Parser2().feed(bytes(damaged))
    assert parser.feed(bytes(damaged)) == fresh  # the same as a parser that never saw the good one
    assert all(p is not first for p in fresh)
