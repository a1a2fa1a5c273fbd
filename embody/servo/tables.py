"""Dynamixel control tables and unit conversions, shared by the bus emulator and the robot-side driver.

Pure data: this module imports nothing of the project, so ``embody.robot`` (model-name validation),
``embody.servo``'s driver (addresses, sizes, tick<->rad) and ``sim.servos`` (the emulator's register
file) all read the same numbers and cannot drift apart.

Keying of protocol variants
---------------------------
A *model name* is the catalogue name without the connector suffix: ``"XM430-W350"``, ``"XL430-W250"``,
``"MX-28"``, ``"MX-64"``, ``"AX-12A"`` (:func:`known_models`). Common spellings are accepted by
:func:`canonical_model` (``"MX-28AT"``, ``"AX-12"``, ``"XM430-W350-T"`` ...).

The MX series exists with two firmwares whose control tables differ completely (Protocol 1.0: goal at
30, 2-byte items; "MX(2.0)": the X-series layout, goal at 116). Tables are therefore keyed
``"<model>@<protocol>"`` in :data:`TABLES` (``"MX-28@1.0"``, ``"MX-28@2.0"``, ``"XM430-W350@2.0"``,
``"AX-12A@1.0"``), and :func:`table_for(model, protocol)` is the one lookup everybody should use;
``protocol=None`` gives the model's factory default (:data:`DEFAULT_PROTOCOL`). X-series servos can
be switched to Protocol 1.0 (``Protocol_Type`` = 1) and keep the same table, so ``XM430-W350@1.0`` is
the same layout reached through 1-byte addresses.

Item names follow the Protocol 2.0 e-manual with underscores (``"Goal_Position"``,
``"Present_Position"``, ``"Torque_Enable"``, ``"Hardware_Error_Status"``); Protocol 1.0 tables use the
same names where the meaning is the same (``"Temperature_Limit"`` for "Highest Limit Temperature",
``"Shutdown"`` for "Alarm Shutdown"), so a driver can address both by name. These names are stable.

Sources: the ROBOTIS e-manual pages of each model, ``../shared/reference/dynamixel-op3.md`` §2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

R, RW = "R", "RW"
EEPROM, RAM = "EEPROM", "RAM"

# Status return levels and the Protocol 2.0 status error numbers (bits 6..0 of the error byte).
ERR_RESULT_FAIL = 0x01
ERR_INSTRUCTION = 0x02
ERR_CRC = 0x03
ERR_DATA_RANGE = 0x04
ERR_DATA_LENGTH = 0x05
ERR_DATA_LIMIT = 0x06
ERR_ACCESS = 0x07
ERR_ALERT = 0x80

# Protocol 1.0 error bits.
P1_ERR_INPUT_VOLTAGE = 0x01
P1_ERR_ANGLE_LIMIT = 0x02
P1_ERR_OVERHEATING = 0x04
P1_ERR_RANGE = 0x08
P1_ERR_CHECKSUM = 0x10
P1_ERR_OVERLOAD = 0x20
P1_ERR_INSTRUCTION = 0x40

# Hardware Error Status (Protocol 2.0, address 70) / Shutdown bits.
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20


@dataclass(frozen=True)
class Item:
    """One control-table entry.

    ``lo``/``hi`` is the static valid range of the raw value; ``range_items`` names items whose
    *current* values bound it instead (e.g. Goal_Position within Min/Max_Position_Limit); a leading
    ``-`` negates (``("-Velocity_Limit", "Velocity_Limit")``).
    """

    name: str
    address: int
    size: int
    access: str
    area: str
    default: int = 0
    lo: int | None = None
    hi: int | None = None
    signed: bool = False
    range_items: tuple[str, str] | None = None
    choices: tuple[int, ...] | None = None  # the only valid values, where they are not a range

    @property
    def writable(self) -> bool:
        return self.access == RW

    @property
    def eeprom(self) -> bool:
        return self.area == EEPROM


@dataclass(frozen=True)
class ControlTable:
    """A model's control table plus the constants needed to convert its units.

    Positions: ``ticks_per_rev`` ticks per full turn, ``centre_tick`` is 0 rad, valid ticks are
    ``position_min..position_max`` (AX-12A: 1024 ticks over 300 degrees, centre 512).
    """

    model: str
    protocol: float
    model_number: int
    items: tuple[Item, ...]
    firmware: int
    ticks_per_rev: float
    centre_tick: int
    position_min: int
    position_max: int
    velocity_unit_rpm: float  # raw velocity unit, rev/min per tick
    current_unit_ma: float | None = None  # raw current unit in mA (None: the model reports load)
    size: int = 0  # bytes of the register file (last address + size)
    _by_name: dict[str, Item] = field(default_factory=dict, repr=False, compare=False)
    _owner: tuple[Item | None, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        by_name = {it.name: it for it in self.items}
        if len(by_name) != len(self.items):
            raise ValueError(f"{self.model}: duplicate item names")
        object.__setattr__(self, "_by_name", by_name)
        size = max(it.address + it.size for it in self.items)
        object.__setattr__(self, "size", size)
        owner: list[Item | None] = [None] * size
        for it in self.items:
            for a in range(it.address, it.address + it.size):
                if owner[a] is not None:
                    raise ValueError(f"{self.model}: {it.name} overlaps {owner[a].name}")
                owner[a] = it
        object.__setattr__(self, "_owner", tuple(owner))

    @property
    def key(self) -> str:
        return f"{self.model}@{self.protocol:.1f}"

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Item:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"{self.key} has no control-table item {name!r}") from None

    def get(self, name: str) -> Item | None:
        return self._by_name.get(name)

    def names(self) -> list[str]:
        return [it.name for it in self.items]

    def item_at(self, address: int) -> Item | None:
        """The item that starts exactly at ``address``."""
        it = self._owner[address] if 0 <= address < self.size else None
        return it if it is not None and it.address == address else None

    def items_overlapping(self, address: int, length: int) -> list[Item]:
        """Items touched by the bytes ``address .. address+length-1``, in address order."""
        out: list[Item] = []
        for a in range(max(0, address), min(self.size, address + length)):
            it = self._owner[a]
            if it is not None and (not out or out[-1] is not it):
                out.append(it)
        return out

    @property
    def eeprom_end(self) -> int:
        """First RAM address: writes below it are EEPROM writes (locked while torque is on in P2.0)."""
        return min(it.address for it in self.items if it.area == RAM)

    # --- unit conversions -------------------------------------------------------------------
    @property
    def rad_per_tick(self) -> float:
        return 2.0 * math.pi / self.ticks_per_rev

    def tick_to_rad(self, tick: float) -> float:
        """Raw position -> radians, ``centre_tick`` being 0 rad."""
        return (float(tick) - self.centre_tick) * self.rad_per_tick

    def rad_to_tick(self, rad: float, clip: bool = True) -> int:
        """Radians -> nearest raw position; clipped to the servo's position range unless ``clip`` is off."""
        tick = int(round(self.centre_tick + float(rad) / self.rad_per_tick))
        if clip:
            tick = max(self.position_min, min(self.position_max, tick))
        return tick

    @property
    def position_range_rad(self) -> tuple[float, float]:
        return self.tick_to_rad(self.position_min), self.tick_to_rad(self.position_max)

    @property
    def rad_s_per_velocity_unit(self) -> float:
        return self.velocity_unit_rpm * 2.0 * math.pi / 60.0

    def velocity_to_rad_s(self, raw: float) -> float:
        return float(raw) * self.rad_s_per_velocity_unit

    def rad_s_to_velocity(self, rad_s: float) -> int:
        return int(round(float(rad_s) / self.rad_s_per_velocity_unit))


# ---------------------------------------------------------------------------------------------
# Table builders. Protocol 2.0 X / MX(2.0) layout first.


def _indirect(first_addr: int, first_data: int, start: int, count: int) -> list[Item]:
    items = []
    for k in range(count):
        n = start + k
        items.append(Item(f"Indirect_Address_{n}", first_addr + 2 * k, 2, RW, RAM,
                          default=first_data + k, lo=64, hi=661))
        items.append(Item(f"Indirect_Data_{n}", first_data + k, 1, RW, RAM, lo=0, hi=255))
    return items


def _p2_table(
    model: str,
    number: int,
    *,
    temperature_limit: int,
    max_voltage: int,
    min_voltage: int,
    voltage_range: tuple[int, int],
    current_limit: int | None,
    velocity_limit: int,
    velocity_gains: tuple[int, int],
    position_gains: tuple[int, int, int],
    acceleration_limit: bool = False,
    operating_modes: tuple[int, ...] = (0, 1, 3, 4, 5, 16),
    firmware: int = 45,
) -> ControlTable:
    vlo, vhi = voltage_range
    items = [
        Item("Model_Number", 0, 2, R, EEPROM, default=number),
        Item("Model_Information", 2, 4, R, EEPROM),
        Item("Firmware_Version", 6, 1, R, EEPROM, default=firmware),
        Item("ID", 7, 1, RW, EEPROM, default=1, lo=0, hi=252),
        Item("Baud_Rate", 8, 1, RW, EEPROM, default=1, lo=0, hi=7),
        Item("Return_Delay_Time", 9, 1, RW, EEPROM, default=250, lo=0, hi=254),
        Item("Drive_Mode", 10, 1, RW, EEPROM, default=0, lo=0, hi=13),
        Item("Operating_Mode", 11, 1, RW, EEPROM, default=3, lo=min(operating_modes), hi=max(operating_modes),
             choices=operating_modes),
        Item("Secondary_ID", 12, 1, RW, EEPROM, default=255, lo=0, hi=255),
        Item("Protocol_Type", 13, 1, RW, EEPROM, default=2, lo=1, hi=2),
        Item("Homing_Offset", 20, 4, RW, EEPROM, default=0, lo=-1044479, hi=1044479, signed=True),
        Item("Moving_Threshold", 24, 4, RW, EEPROM, default=10, lo=0, hi=1023),
        Item("Temperature_Limit", 31, 1, RW, EEPROM, default=temperature_limit, lo=0, hi=100),
        Item("Max_Voltage_Limit", 32, 2, RW, EEPROM, default=max_voltage, lo=vlo, hi=vhi),
        Item("Min_Voltage_Limit", 34, 2, RW, EEPROM, default=min_voltage, lo=vlo, hi=vhi),
        Item("PWM_Limit", 36, 2, RW, EEPROM, default=885, lo=0, hi=885),
    ]
    if current_limit is not None:
        items.append(Item("Current_Limit", 38, 2, RW, EEPROM, default=current_limit, lo=0, hi=current_limit))
    if acceleration_limit:
        items.append(Item("Acceleration_Limit", 40, 4, RW, EEPROM, default=32767, lo=0, hi=32767))
    items += [
        Item("Velocity_Limit", 44, 4, RW, EEPROM, default=velocity_limit, lo=0, hi=1023),
        Item("Max_Position_Limit", 48, 4, RW, EEPROM, default=4095, lo=0, hi=4095),
        Item("Min_Position_Limit", 52, 4, RW, EEPROM, default=0, lo=0, hi=4095),
        Item("Shutdown", 63, 1, RW, EEPROM, default=52, lo=0, hi=255),
        Item("Torque_Enable", 64, 1, RW, RAM, default=0, lo=0, hi=1),
        Item("LED", 65, 1, RW, RAM, default=0, lo=0, hi=1),
        Item("Status_Return_Level", 68, 1, RW, RAM, default=2, lo=0, hi=2),
        Item("Registered_Instruction", 69, 1, R, RAM),
        Item("Hardware_Error_Status", 70, 1, R, RAM),
        Item("Velocity_I_Gain", 76, 2, RW, RAM, default=velocity_gains[0], lo=0, hi=16383),
        Item("Velocity_P_Gain", 78, 2, RW, RAM, default=velocity_gains[1], lo=0, hi=16383),
        Item("Position_D_Gain", 80, 2, RW, RAM, default=position_gains[0], lo=0, hi=16383),
        Item("Position_I_Gain", 82, 2, RW, RAM, default=position_gains[1], lo=0, hi=16383),
        Item("Position_P_Gain", 84, 2, RW, RAM, default=position_gains[2], lo=0, hi=16383),
        Item("Feedforward_2nd_Gain", 88, 2, RW, RAM, default=0, lo=0, hi=16383),
        Item("Feedforward_1st_Gain", 90, 2, RW, RAM, default=0, lo=0, hi=16383),
        Item("Bus_Watchdog", 98, 1, RW, RAM, default=0, lo=0, hi=127, signed=True),
        Item("Goal_PWM", 100, 2, RW, RAM, default=0, signed=True, range_items=("-PWM_Limit", "PWM_Limit")),
    ]
    if current_limit is not None:
        items.append(Item("Goal_Current", 102, 2, RW, RAM, default=0, signed=True,
                          range_items=("-Current_Limit", "Current_Limit")))
    items += [
        Item("Goal_Velocity", 104, 4, RW, RAM, default=0, signed=True,
             range_items=("-Velocity_Limit", "Velocity_Limit")),
        Item("Profile_Acceleration", 108, 4, RW, RAM, default=0, lo=0, hi=32767),
        Item("Profile_Velocity", 112, 4, RW, RAM, default=0, lo=0, hi=32767),
        Item("Goal_Position", 116, 4, RW, RAM, default=0, signed=True,
             range_items=("Min_Position_Limit", "Max_Position_Limit")),
        Item("Realtime_Tick", 120, 2, R, RAM),
        Item("Moving", 122, 1, R, RAM),
        Item("Moving_Status", 123, 1, R, RAM),
        Item("Present_PWM", 124, 2, R, RAM, signed=True),
        Item("Present_Current" if current_limit is not None else "Present_Load", 126, 2, R, RAM, signed=True),
        Item("Present_Velocity", 128, 4, R, RAM, signed=True),
        Item("Present_Position", 132, 4, R, RAM, signed=True),
        Item("Velocity_Trajectory", 136, 4, R, RAM, signed=True),
        Item("Position_Trajectory", 140, 4, R, RAM, signed=True),
        Item("Present_Input_Voltage", 144, 2, R, RAM, default=120),
        Item("Present_Temperature", 146, 1, R, RAM, default=25),
    ]
    items += _indirect(168, 224, 1, 28)
    items += _indirect(578, 634, 29, 28)
    return ControlTable(
        model=model, protocol=2.0, model_number=number, items=tuple(items), firmware=firmware,
        ticks_per_rev=4096, centre_tick=2048, position_min=0, position_max=4095,
        velocity_unit_rpm=0.229, current_unit_ma=2.69 if current_limit is not None else None,
    )


def _p1_table(
    model: str,
    number: int,
    *,
    ticks_per_rev: float,
    centre: int,
    position_max: int,
    temperature_limit: int,
    voltage: tuple[int, int],
    mx: bool,
    current: bool = False,
    firmware: int = 36,
) -> ControlTable:
    """Protocol 1.0 tables (AX-12A and MX firmware 1.0): 1-byte addresses, 2-byte positions."""
    items = [
        Item("Model_Number", 0, 2, R, EEPROM, default=number),
        Item("Firmware_Version", 2, 1, R, EEPROM, default=firmware),
        Item("ID", 3, 1, RW, EEPROM, default=1, lo=0, hi=253),
        Item("Baud_Rate", 4, 1, RW, EEPROM, default=34 if mx else 1, lo=0, hi=254),
        Item("Return_Delay_Time", 5, 1, RW, EEPROM, default=250, lo=0, hi=254),
        Item("CW_Angle_Limit", 6, 2, RW, EEPROM, default=0, lo=0, hi=position_max),
        Item("CCW_Angle_Limit", 8, 2, RW, EEPROM, default=position_max, lo=0, hi=position_max),
        Item("Temperature_Limit", 11, 1, RW, EEPROM, default=temperature_limit, lo=0, hi=99),
        Item("Min_Voltage_Limit", 12, 1, RW, EEPROM, default=voltage[0], lo=50, hi=250),
        Item("Max_Voltage_Limit", 13, 1, RW, EEPROM, default=voltage[1], lo=50, hi=250),
        Item("Max_Torque", 14, 2, RW, EEPROM, default=1023, lo=0, hi=1023),
        Item("Status_Return_Level", 16, 1, RW, EEPROM, default=2, lo=0, hi=2),
        Item("Alarm_LED", 17, 1, RW, EEPROM, default=36, lo=0, hi=127),
        Item("Shutdown", 18, 1, RW, EEPROM, default=36, lo=0, hi=127),
    ]
    if mx:
        items += [
            Item("Multi_Turn_Offset", 20, 2, RW, EEPROM, default=0, lo=-24576, hi=24576, signed=True),
            Item("Resolution_Divider", 22, 1, RW, EEPROM, default=1, lo=1, hi=4),
        ]
    items += [
        Item("Torque_Enable", 24, 1, RW, RAM, default=0, lo=0, hi=1),
        Item("LED", 25, 1, RW, RAM, default=0, lo=0, hi=1),
    ]
    if mx:
        items += [
            Item("D_Gain", 26, 1, RW, RAM, default=0, lo=0, hi=254),
            Item("I_Gain", 27, 1, RW, RAM, default=0, lo=0, hi=254),
            Item("P_Gain", 28, 1, RW, RAM, default=32, lo=0, hi=254),
        ]
    else:
        items += [
            Item("CW_Compliance_Margin", 26, 1, RW, RAM, default=1, lo=0, hi=255),
            Item("CCW_Compliance_Margin", 27, 1, RW, RAM, default=1, lo=0, hi=255),
            Item("CW_Compliance_Slope", 28, 1, RW, RAM, default=32, lo=0, hi=254),
            Item("CCW_Compliance_Slope", 29, 1, RW, RAM, default=32, lo=0, hi=254),
        ]
    items += [
        Item("Goal_Position", 30, 2, RW, RAM, default=0, lo=0, hi=position_max,
             range_items=("CW_Angle_Limit", "CCW_Angle_Limit")),
        Item("Moving_Speed", 32, 2, RW, RAM, default=0, lo=0, hi=2047),
        Item("Torque_Limit", 34, 2, RW, RAM, default=1023, lo=0, hi=1023),
        Item("Present_Position", 36, 2, R, RAM),
        Item("Present_Speed", 38, 2, R, RAM),
        Item("Present_Load", 40, 2, R, RAM),
        Item("Present_Voltage", 42, 1, R, RAM, default=120),
        Item("Present_Temperature", 43, 1, R, RAM, default=25),
        Item("Registered", 44, 1, R, RAM),
        Item("Moving", 46, 1, R, RAM),
        Item("Lock", 47, 1, RW, RAM, default=0, lo=0, hi=1),
        Item("Punch", 48, 2, RW, RAM, default=0 if mx else 32, lo=0, hi=1023),
    ]
    if mx:
        items.append(Item("Realtime_Tick", 50, 2, R, RAM))
        if current:
            items += [
                Item("Current", 68, 2, RW, RAM, default=2048, lo=0, hi=4095),
                Item("Torque_Control_Mode_Enable", 70, 1, RW, RAM, default=0, lo=0, hi=1),
                Item("Goal_Torque", 71, 2, RW, RAM, default=0, lo=0, hi=2047),
            ]
        items.append(Item("Goal_Acceleration", 73, 1, RW, RAM, default=0, lo=0, hi=254))
    return ControlTable(
        model=model, protocol=1.0, model_number=number, items=tuple(items), firmware=firmware,
        ticks_per_rev=ticks_per_rev, centre_tick=centre, position_min=0, position_max=position_max,
        velocity_unit_rpm=0.114 if mx else 0.111, current_unit_ma=4.5 if current else None,
    )


def _as_protocol(table: ControlTable, protocol: float) -> ControlTable:
    return ControlTable(
        model=table.model, protocol=protocol, model_number=table.model_number, items=table.items,
        firmware=table.firmware, ticks_per_rev=table.ticks_per_rev, centre_tick=table.centre_tick,
        position_min=table.position_min, position_max=table.position_max,
        velocity_unit_rpm=table.velocity_unit_rpm, current_unit_ma=table.current_unit_ma,
    )


_XM430 = _p2_table("XM430-W350", 1020, temperature_limit=80, max_voltage=160, min_voltage=95,
                   voltage_range=(95, 160), current_limit=1193, velocity_limit=350,
                   velocity_gains=(1920, 100), position_gains=(0, 0, 800))
_XL430 = _p2_table("XL430-W250", 1060, temperature_limit=72, max_voltage=140, min_voltage=60,
                   voltage_range=(60, 140), current_limit=None, velocity_limit=265,
                   velocity_gains=(1000, 100), position_gains=(0, 0, 640), operating_modes=(1, 3, 4, 16))
_MX28_2 = _p2_table("MX-28", 30, temperature_limit=80, max_voltage=160, min_voltage=95,
                    voltage_range=(95, 160), current_limit=None, velocity_limit=230,
                    velocity_gains=(1920, 100), position_gains=(0, 0, 850), acceleration_limit=True,
                    operating_modes=(1, 3, 4, 16))
_MX64_2 = _p2_table("MX-64", 311, temperature_limit=80, max_voltage=160, min_voltage=95,
                    voltage_range=(95, 160), current_limit=1941, velocity_limit=285,
                    velocity_gains=(1920, 100), position_gains=(0, 0, 850), acceleration_limit=True)
_MX28_1 = _p1_table("MX-28", 29, ticks_per_rev=4096, centre=2048, position_max=4095, temperature_limit=80,
                    voltage=(60, 160), mx=True)
_MX64_1 = _p1_table("MX-64", 310, ticks_per_rev=4096, centre=2048, position_max=4095, temperature_limit=80,
                    voltage=(60, 160), mx=True, current=True)
_AX12A = _p1_table("AX-12A", 12, ticks_per_rev=1024 * 360 / 300, centre=512, position_max=1023,
                   temperature_limit=70, voltage=(60, 140), mx=False, firmware=24)

#: Every control table, keyed ``"<model>@<protocol>"`` (see the module docstring).
TABLES: dict[str, ControlTable] = {
    t.key: t
    for t in (
        _XM430, _as_protocol(_XM430, 1.0),
        _XL430, _as_protocol(_XL430, 1.0),
        _MX28_1, _MX28_2, _MX64_1, _MX64_2,
        _AX12A,
    )
}

#: Factory firmware's protocol per model (MX servos ship with Protocol 1.0 firmware).
DEFAULT_PROTOCOL: dict[str, float] = {
    "XM430-W350": 2.0, "XL430-W250": 2.0, "MX-28": 1.0, "MX-64": 1.0, "AX-12A": 1.0,
}

_ALIASES = {
    "AX-12": "AX-12A", "AX12A": "AX-12A", "AX12": "AX-12A", "AX-12W": None,
    "MX-28AT": "MX-28", "MX-28AR": "MX-28", "MX-28T": "MX-28", "MX-28R": "MX-28", "MX28": "MX-28",
    "MX-64AT": "MX-64", "MX-64AR": "MX-64", "MX-64T": "MX-64", "MX-64R": "MX-64", "MX64": "MX-64",
    "XM430-W350-T": "XM430-W350", "XM430-W350-R": "XM430-W350",
    "XL430-W250-T": "XL430-W250",
}


def known_models() -> list[str]:
    """Canonical model names that have a control table, sorted."""
    return sorted(DEFAULT_PROTOCOL)


def canonical_model(name: str) -> str:
    """``"MX-28AT"`` -> ``"MX-28"``; raises ``KeyError`` naming the known models for anything unknown."""
    key = str(name).strip().upper()
    for model in DEFAULT_PROTOCOL:
        if key == model.upper():
            return model
    alias = _ALIASES.get(key)
    if alias:
        return alias
    raise KeyError(f"unknown Dynamixel model {name!r}; known: {', '.join(known_models())}")


def is_known_model(name: str) -> bool:
    try:
        canonical_model(name)
    except KeyError:
        return False
    return True


def protocols_for(model: str) -> list[float]:
    """Protocols the model's firmware can speak (those with a table here)."""
    m = canonical_model(model)
    return sorted(t.protocol for t in TABLES.values() if t.model == m)


def table_for(model: str, protocol: float | None = None) -> ControlTable:
    """The control table of ``model`` under ``protocol`` (None: the factory default protocol)."""
    m = canonical_model(model)
    p = DEFAULT_PROTOCOL[m] if protocol is None else float(protocol)
    try:
        return TABLES[f"{m}@{p:.1f}"]
    except KeyError:
        raise KeyError(
            f"Dynamixel {m} has no Protocol {p:.1f} control table (it speaks {protocols_for(m)})"
        ) from None


def model_number(name: str, protocol: float | None = None) -> int:
    """Model number a Ping returns (MX-28: 29 with Protocol 1.0 firmware, 30 with 2.0)."""
    return table_for(name, protocol).model_number


def model_from_number(number: int) -> tuple[str, float]:
    """Inverse of :func:`model_number`: ``(model, protocol)`` for a pinged model number."""
    matches = [t for t in TABLES.values() if t.model_number == number]
    for t in matches:
        if t.protocol == DEFAULT_PROTOCOL[t.model]:
            return t.model, t.protocol
    if matches:
        return matches[0].model, matches[0].protocol
    raise KeyError(f"unknown Dynamixel model number {number}")


def baud_rate(value: int, protocol: float = 2.0) -> int:
    """Baud rate in bit/s for the raw Baud_Rate register value."""
    if protocol >= 2.0:
        table = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
                 6: 4_000_000, 7: 4_500_000}
        if value not in table:
            raise KeyError(f"Baud_Rate value {value} is not defined for Protocol 2.0")
        return table[value]
    special = {250: 2_250_000, 251: 2_500_000, 252: 3_000_000}
    if value in special:
        return special[value]
    return int(round(2_000_000 / (value + 1)))


def baud_value(baud: int, protocol: float = 2.0) -> int:
    """Raw Baud_Rate register value for a baud rate in bit/s (nearest defined one must match exactly)."""
    if protocol >= 2.0:
        for v in range(8):
            if baud_rate(v, protocol) == baud:
                return v
        raise KeyError(f"baud rate {baud} has no Protocol 2.0 Baud_Rate value")
    for v in (250, 251, 252):
        if baud_rate(v, protocol) == baud:
            return v
    v = int(round(2_000_000 / baud)) - 1
    if not 0 <= v <= 249 or abs(baud_rate(v, protocol) - baud) > 0.03 * baud:
        raise KeyError(f"baud rate {baud} has no Protocol 1.0 Baud_Rate value")
    return v
