"""Control tables: the addresses the driver and the emulator share, and the tick<->rad conversions."""

from __future__ import annotations

import math

import pytest

from embody.servo import tables as T


def test_known_models_and_numbers():
    assert {"AX-12A", "MX-28", "MX-64", "XL430-W250", "XM430-W350"} <= set(T.known_models())
    assert T.known_models() == sorted(T.known_models())
    assert T.model_number("XM430-W350") == 1020
    assert T.model_number("XL430-W250") == 1060
    assert T.model_number("MX-28") == 29 and T.model_number("MX-28", 2.0) == 30
    assert T.model_number("MX-64", 1.0) == 310 and T.model_number("MX-64", 2.0) == 311
    assert T.model_number("AX-12A") == 12
    assert T.model_from_number(1020) == ("XM430-W350", 2.0)
    assert T.model_from_number(30) == ("MX-28", 2.0)


def test_aliases_and_unknown_model():
    assert T.canonical_model("MX-28AT") == "MX-28"
    assert T.canonical_model("ax-12") == "AX-12A"
    assert T.is_known_model("XM430-W350-T")
    unknown = r"unknown servo model 'XM540' \(known: 2XC430-W250.*; closest: XM540-W150\)"
    with pytest.raises(KeyError, match=unknown):
        T.canonical_model("XM540")
    with pytest.raises(KeyError, match="no Protocol 2.0 control table"):
        T.table_for("AX-12A", 2.0)


def test_xm430_addresses_match_the_emanual():
    t = T.table_for("XM430-W350")
    expect = {
        "Model_Number": (0, 2), "Firmware_Version": (6, 1), "ID": (7, 1), "Baud_Rate": (8, 1),
        "Return_Delay_Time": (9, 1), "Drive_Mode": (10, 1), "Operating_Mode": (11, 1),
        "Homing_Offset": (20, 4), "Temperature_Limit": (31, 1), "Max_Voltage_Limit": (32, 2),
        "Min_Voltage_Limit": (34, 2), "Current_Limit": (38, 2), "Velocity_Limit": (44, 4),
        "Max_Position_Limit": (48, 4), "Min_Position_Limit": (52, 4), "Shutdown": (63, 1),
        "Torque_Enable": (64, 1), "LED": (65, 1), "Status_Return_Level": (68, 1),
        "Hardware_Error_Status": (70, 1), "Position_P_Gain": (84, 2), "Bus_Watchdog": (98, 1),
        "Goal_Current": (102, 2), "Goal_Velocity": (104, 4), "Profile_Acceleration": (108, 4),
        "Profile_Velocity": (112, 4), "Goal_Position": (116, 4), "Moving": (122, 1),
        "Present_Current": (126, 2), "Present_Velocity": (128, 4), "Present_Position": (132, 4),
        "Present_Input_Voltage": (144, 2), "Present_Temperature": (146, 1),
        "Indirect_Address_1": (168, 2), "Indirect_Data_1": (224, 1), "Indirect_Address_29": (578, 2),
    }
    for name, (addr, size) in expect.items():
        assert (t[name].address, t[name].size) == (addr, size), name
    assert t["Torque_Enable"].area == T.RAM and t["Shutdown"].area == T.EEPROM
    assert t.eeprom_end == 64
    assert t["Present_Position"].access == T.R and t["Goal_Position"].writable
    assert t["Return_Delay_Time"].default == 250 and t["Shutdown"].default == 52
    assert t["Goal_Position"].range_items == ("Min_Position_Limit", "Max_Position_Limit")
    # No two items overlap.
    spans = sorted((it.address, it.address + it.size, it.name) for it in t.items)
    for (_a0, a1, n0), (b0, _, n1) in zip(spans, spans[1:], strict=False):
        assert a1 <= b0, (n0, n1)


def test_protocol1_tables():
    mx = T.table_for("MX-28", 1.0)
    assert (mx["Goal_Position"].address, mx["Goal_Position"].size) == (30, 2)
    assert (mx["Present_Position"].address, mx["Torque_Enable"].address) == (36, 24)
    ax = T.table_for("AX-12A")
    assert ax.protocol == 1.0 and ax["CW_Compliance_Slope"].address == 28
    assert "Current" in T.table_for("MX-64", 1.0) and "Current" not in mx
    assert T.table_for("MX-28", 2.0)["Goal_Position"].address == 116
    assert "Present_Load" in T.table_for("XL430-W250") and "Goal_Current" not in T.table_for("XL430-W250")


def test_tick_rad_conversions():
    xm = T.table_for("XM430-W350")
    assert xm.tick_to_rad(2048) == 0.0
    assert xm.tick_to_rad(3072) == pytest.approx(math.pi / 2)
    assert xm.rad_to_tick(-math.pi / 2) == 1024
    assert xm.rad_to_tick(10.0) == 4095 and xm.rad_to_tick(10.0, clip=False) > 4095
    ax = T.table_for("AX-12A")
    assert ax.tick_to_rad(512) == 0.0
    assert ax.tick_to_rad(1023) == pytest.approx(math.radians(150) * 511 / 512, rel=1e-3)
    assert ax.position_range_rad[0] == pytest.approx(-math.radians(150))
    assert xm.velocity_to_rad_s(1) == pytest.approx(0.0239691227, rel=1e-3)
    for tick in (0, 1, 2047, 4095):
        assert xm.rad_to_tick(xm.tick_to_rad(tick)) == tick


def test_baud_values():
    assert T.baud_rate(4) == 2_000_000 and T.baud_value(57600) == 1
    assert T.baud_rate(1, 1.0) == 1_000_000 and T.baud_value(1_000_000, 1.0) == 1
    assert T.baud_value(57600, 1.0) == 34
    with pytest.raises(KeyError):
        T.baud_value(1_500_000)
