"""The servo catalogue: every model in it is emulated, and the unmodified dynamixel-sdk sees each one the
way the catalogue (and so the driver) describes it; the catalogue itself refuses malformed entries."""

from __future__ import annotations

import re
import time
from pathlib import Path

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as port_handler
import pytest

from embody.servo import tables as T
from sim.servos import SimulatedBus

REPO = Path(__file__).resolve().parents[1]
OK = sdk.COMM_SUCCESS

# Registers read back per table (those the table has): identity, limits, gains, layout markers.
_PROBES = (
    "Model_Number", "Firmware_Version", "Temperature_Limit", "Max_Voltage_Limit", "Min_Voltage_Limit",
    "Velocity_Limit", "Current_Limit", "Position_P_Gain", "Velocity_I_Gain", "Moving_Threshold", "Shutdown",
    "PWM_Slope", "CCW_Angle_Limit", "P_Gain", "CW_Compliance_Slope", "Max_Torque", "Punch",
    "Indirect_Address_20", "Indirect_Address_56",
)


@pytest.fixture(autouse=True)
def _short_latency(monkeypatch):
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 8)


def _retry(port, fn, tries=5):
    """A loaded test machine can miss the SDK's reply timeout; its late reply would then be taken as the
    answer to the next request (the SDK's own weakness, IndexError on a short one), so each retry first
    waits and drains the port, as embody's driver does."""
    for _ in range(tries - 1):
        try:
            out = fn()
            if out[-2] == OK:
                return out
        except IndexError:
            pass
        time.sleep(0.05)
        port.clearPort()
    return fn()


def _read(ph, port, dxl_id, item):
    fn = {1: ph.read1ByteTxRx, 2: ph.read2ByteTxRx, 4: ph.read4ByteTxRx}[item.size]
    value, res, err = _retry(port, lambda: fn(port, dxl_id, item.address))
    assert (res, err) == (OK, 0), f"{item.name}: {ph.getTxRxResult(res)}"
    if item.signed and value >= 1 << (8 * item.size - 1):
        value -= 1 << (8 * item.size)
    return value


@pytest.mark.parametrize("key", sorted(T.TABLES))
def test_sdk_pings_and_reads_every_catalogue_model(key):
    table = T.TABLES[key]
    ids = list(range(1, T.spec(table.model).axes + 1))  # a dual-axis case answers on two ids
    with SimulatedBus.from_servos([(i, table.model) for i in ids], protocol=table.protocol) as bus:
        port = sdk.PortHandler(bus.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(table.protocol)
        try:
            for dxl_id in ids:
                number, res, err = _retry(port, lambda dxl_id=dxl_id: ph.ping(port, dxl_id))
                assert (number, res, err) == (table.model_number, OK, 0)
                # Protocol 1.0 has 1-byte addresses: Indirect 29..56 (578+) are 2.0 only (e-manual)
                probed = [table[n] for n in _PROBES if n in table
                          and (table.protocol >= 2.0 or table[n].address < 256)]
                assert len(probed) >= 6
                for item in probed:
                    assert _read(ph, port, dxl_id, item) == item.default, (key, item.name)
        finally:
            port.closePort()


def test_catalogue_covers_the_issue_models_with_their_emanual_numbers():
    numbers = {
        "XL330-M077": 1190, "XL330-M288": 1200, "XC330-M181": 1230, "XC330-M288": 1240,
        "XC330-T181": 1210, "XC330-T288": 1220, "XL430-W250": 1060, "2XL430-W250": 1090,
        "XC430-W150": 1070, "XC430-W240": 1080, "XC430-T150BB": 1070, "XC430-T240BB": 1080,
        "2XC430-W250": 1160, "XM430-W210": 1030, "XM430-W350": 1020, "XM540-W150": 1130,
        "XM540-W270": 1120, "XH430-W210": 1010, "XH430-W350": 1000, "XH430-V210": 1050,
        "XH430-V350": 1040, "XH540-W150": 1110, "XH540-W270": 1100, "XH540-V150": 1150,
        "XH540-V270": 1140, "AX-12A": 12, "AX-18A": 18,
    }
    for model, number in numbers.items():
        assert T.model_number(model) == number, model
    for model, (n1, n2) in {"MX-28": (29, 30), "MX-64": (310, 311), "MX-106": (320, 321)}.items():
        assert (T.model_number(model, 1.0), T.model_number(model, 2.0)) == (n1, n2)
        assert T.DEFAULT_PROTOCOL[model] == 1.0
    assert T.models_with_number(1070) == ["XC430-W150", "XC430-T150BB"]
    assert T.model_from_number(1070) == ("XC430-W150", 2.0)


def test_where_models_differ():
    assert T.table_for("XL330-M288").current_unit_ma == 1.0
    assert T.table_for("XM430-W350").current_unit_ma == 2.69
    assert T.table_for("MX-64", 2.0).current_unit_ma == 3.36
    assert T.table_for("XH430-V350").current_unit_ma == 1.34
    for no_current in ("XL430-W250", "2XC430-W250", "XC430-W240", "MX-28@2.0"):
        model, _, proto = no_current.partition("@")
        t = T.table_for(model, float(proto) if proto else None)
        assert "Present_Load" in t and "Present_Current" not in t and t.current_unit_ma is None
    assert T.table_for("XC330-M288").indirect_regions == ((208, 168, 20),)
    assert T.table_for("XM540-W270").indirect_regions == ((224, 168, 28), (634, 578, 28))
    assert T.protocols_for("XC330-T288") == [2.0]  # Protocol_Type 2 or 22: no Protocol 1.0 mode
    assert T.protocols_for("XM430-W350") == [1.0, 2.0]
    assert T.table_for("XM540-W150")["External_Port_Data_3"].address == 156
    assert T.spec("2XL430-W250").axes == 2 and T.spec("XL430-W250").axes == 1
    ax = T.table_for("AX-18A")
    assert not ax.bulk_read and T.table_for("MX-106", 1.0).bulk_read and "Drive_Mode" in T.table_for("MX-106")


def test_motor_figures_are_the_emanual_ones_at_the_rated_voltage():
    xl = T.spec("XL430-W250")
    assert (xl.no_load_rpm, xl.rated_voltage_v, xl.stall_current_a) == (57, 11.1, 1.3)
    assert xl.no_load_rad_s == pytest.approx(5.969, abs=1e-3)  # the figure embody.servo.profile uses
    assert T.spec("XH540-V270").stall_torque_nm == 9.2 and T.spec("XH540-V270").rated_voltage_v == 24.0
    for m in T.MODELS.values():  # the emulator's motor model needs both for every model
        assert m.no_load_rpm and m.stall_current_a and m.stall_torque_nm and m.rated_voltage_v, m.name
        assert m.page.startswith("https://emanual.robotis.com/"), m.name


def test_unknown_names_get_the_closest_known_one():
    assert T.canonical_model("xm430-w350-r") == "XM430-W350"
    assert T.closest_model("XC33O") and T.closest_model("XC33O").startswith("XC330-")
    assert T.closest_model("XC330") == "XC330-M181"
    msg = T.unknown_model_message("2XC43O")
    assert msg.startswith("unknown servo model '2XC43O' (known: 2XC430-W250, ") and msg.endswith(
        "; closest: 2XC430-W250)")
    assert T.closest_model("qq") is None and "closest" not in T.unknown_model_message("qq")


def test_a_malformed_catalogue_names_the_key(tmp_path):
    text = T.CATALOGUE_PATH.read_text()
    bad = tmp_path / "catalogue.yaml"
    bad.write_text(text.replace("      \"2.0\": {model_number: 1190,", "      \"2.0\": {model_numbr: 1190,"))
    with pytest.raises(T.CatalogueError, match=r"models\.XL330-M077\.firmware\.2\.0: unknown key\(s\) "
                                               r"model_numbr"):
        T._load(bad)  # noqa: SLF001
    bad.write_text(text.replace("    family: XM540\n", "    family: XM541\n", 1))
    with pytest.raises(T.CatalogueError, match=r"models\.XM540-W150\.family: unknown family 'XM541'"):
        T._load(bad)  # noqa: SLF001


def test_the_parsed_catalogue_is_cached_by_content_and_an_edit_is_read_afresh(tmp_path, monkeypatch):
    """Import reads the cache, not the YAML (its parse is most of the import's cost); the YAML stays the
    one source: an edited file has another hash and is parsed again, a corrupt cache is ignored."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    copy = tmp_path / "catalogue.yaml"
    copy.write_text(T.CATALOGUE_PATH.read_text())
    models, tables = T._load(copy)  # noqa: SLF001 - parses and fills the cache
    (cached,) = (tmp_path / "cache" / "embody").iterdir()
    parses = []
    real_load = T.yaml.load
    monkeypatch.setattr(T.yaml, "load", lambda *a, **k: parses.append(1) or real_load(*a, **k))
    again, again_tables = T._load(copy)  # noqa: SLF001
    assert parses == [] and again == models and list(again_tables) == list(tables)
    assert again_tables["XM430-W350@2.0"] == T.TABLES["XM430-W350@2.0"]
    copy.write_text(copy.read_text().replace("motor: {no_load_rpm: 46, stall_torque_nm: 4.1",
                                             "motor: {no_load_rpm: 47, stall_torque_nm: 4.1", 1))
    edited, _ = T._load(copy)  # noqa: SLF001
    assert parses == [1] and edited["XM430-W350"].no_load_rpm == 47
    cached.write_bytes(b"\x00garbage")
    copy.write_text(T.CATALOGUE_PATH.read_text())
    assert T._load(copy)[0] == models and parses == [1, 1]  # noqa: SLF001


def test_tables_are_built_on_first_use_only():
    _, tables = T._load()  # noqa: SLF001
    assert len(tables) == len(T.TABLES) and not tables._built  # noqa: SLF001
    assert tables["XL330-M288@2.0"].model_number == 1200
    assert list(tables._built) == ["XL330-M288@2.0"]  # noqa: SLF001
    assert [t.key for t in tables.with_number(1070)] == ["XC430-W150@2.0", "XC430-W150@1.0",
                                                         "XC430-T150BB@2.0", "XC430-T150BB@1.0"]


def _doc_row(m: T.ServoModel) -> str:
    numbers = " / ".join(f"{n} ({p:.1f})" if len(m.model_numbers) > 1 else str(n)
                         for p, n in sorted(m.model_numbers.items()))
    current = []
    for p in m.protocols:
        unit = T.TABLES[f"{m.name}@{p:.1f}"].current_unit_ma
        current.append(f"{unit:g} mA" if unit else "load")
    lo, hi = m.input_voltage_v
    volts = f"{lo:g} V" if lo == hi else f"{lo:g}–{hi:g} V"
    return (f"| {m.name} | {' / '.join(f'{p:.1f}' for p in m.protocols)} | {numbers} | "
            f"{' / '.join(dict.fromkeys(current))} | {m.no_load_rpm:g} | {m.stall_torque_nm:g} | "
            f"{m.stall_current_a:g} | {m.rated_voltage_v:g} V ({volts}) | {m.axes} |")


def test_docs_servo_table_matches_the_catalogue():
    expected = [_doc_row(m) for m in T.MODELS.values()]
    text = (REPO / "docs" / "servos.md").read_text()
    block = text.split("<!-- catalogue -->", 1)[1].split("<!-- /catalogue -->", 1)[0]
    rows = [line for line in block.splitlines() if re.match(r"\| [0-9A-Z]", line) and "Model" not in line]
    assert rows == expected, "docs/servos.md catalogue table is stale; expected rows:\n" + "\n".join(expected)
