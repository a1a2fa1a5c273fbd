"""Dynamixel control tables, unit conversions and motor figures, shared by the emulator and the driver.

The facts live in one data file, ``catalogue.yaml`` beside this module (every model's e-manual page is
cited there); this module turns them into :class:`ControlTable` objects and lookups. It imports nothing
of the project, so ``embody.robot`` (model-name validation), ``embody.servo``'s driver (addresses,
sizes, tick<->rad), validation's motor model (``embody.servo.profile``: no-load speed) and
``sim.servos`` (the emulator's register file, its motor model) all read the same numbers and cannot
drift apart.

Keying of protocol variants
---------------------------
A *model name* is the catalogue name without the connector suffix: ``"XM430-W350"``, ``"XC330-M288"``,
``"2XL430-W250"``, ``"MX-28"``, ``"AX-12A"`` (:func:`known_models`). Common spellings are accepted by
:func:`canonical_model` (``"MX-28AT"``, ``"AX-12"``, ``"XM430-W350-T"`` ...); an unknown name is
refused naming the closest known one (:func:`unknown_model_message`).

The MX series exists with two firmwares whose control tables differ completely (Protocol 1.0: goal at
30, 2-byte items; "MX(2.0)": the X-series layout, goal at 116). Tables are therefore keyed
``"<model>@<protocol>"`` in :data:`TABLES` (``"MX-28@1.0"``, ``"MX-28@2.0"``, ``"XM430-W350@2.0"``,
``"AX-12A@1.0"``), and :func:`table_for(model, protocol)` is the one lookup everybody should use;
``protocol=None`` gives the model's factory default (:data:`DEFAULT_PROTOCOL`). X430/X540 servos can
be switched to Protocol 1.0 (``Protocol_Type`` = 1) and keep the same table, so ``XM430-W350@1.0`` is
the same layout reached through 1-byte addresses; the X330 series cannot (Protocol_Type 2 or 22).

Where models differ within the X layout: current sensing (``Present_Current`` / ``Goal_Current`` /
``Current_Limit``, unit :attr:`ControlTable.current_unit_ma`: 2.69 mA on XM/XH, 1.34 mA on XH430-V,
1 mA on X330, 3.36 mA on MX(2.0)) or none (XL430/XC430/MX-28(2.0): ``Present_Load`` in 0.1 %); one
indirect region of 20 on X330, two of 28 elsewhere; PWM_Slope on X330; external ports on X540;
Acceleration_Limit on MX(2.0). Dual-axis models (2XL430, 2XC430) are one catalogue entry with
``axes == 2``: each axis answers to its own id with its own copy of the table.

Item names follow the Protocol 2.0 e-manual with underscores (``"Goal_Position"``,
``"Present_Position"``, ``"Torque_Enable"``, ``"Hardware_Error_Status"``); Protocol 1.0 tables use the
same names where the meaning is the same (``"Temperature_Limit"`` for "Highest Limit Temperature",
``"Shutdown"`` for "Alarm Shutdown"), so a driver can address both by name. These names are stable.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
import hashlib
import marshal
import math
import os
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

CATALOGUE_PATH = Path(__file__).with_name("catalogue.yaml")

R, RW = "R", "RW"
EEPROM, RAM = "EEPROM", "RAM"

# Instruction numbers (the same in Protocol 1.0 and 2.0; the fast reads and CLEAR are 2.0 only).
PING, READ, WRITE, REG_WRITE, ACTION = 0x01, 0x02, 0x03, 0x04, 0x05
FACTORY_RESET, REBOOT, CLEAR = 0x06, 0x08, 0x10
SYNC_READ, SYNC_WRITE, FAST_SYNC_READ = 0x82, 0x83, 0x8A
BULK_READ, BULK_WRITE, FAST_BULK_READ = 0x92, 0x93, 0x9A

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
    acceleration_unit_rad_s2: float | None = None  # Profile_Acceleration / Goal_Acceleration unit
    layout: str = "x"  # "x": the X-series table (any protocol); "p1": the AX/MX Protocol 1.0 table
    bulk_read: bool = True  # answers Bulk Read (Protocol 1.0: MX only)
    reboot: bool = True  # knows the Reboot instruction (Protocol 1.0: MX only)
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
    def indirect_regions(self) -> tuple[tuple[int, int, int], ...]:
        """``(first Indirect_Data address, first Indirect_Address address, count)`` per region."""
        regions: list[list[int]] = []
        n = 1
        while f"Indirect_Data_{n}" in self._by_name:
            data, addr = self._by_name[f"Indirect_Data_{n}"], self._by_name[f"Indirect_Address_{n}"]
            if regions and data.address == regions[-1][0] + regions[-1][2]:
                regions[-1][2] += 1
            else:
                regions.append([data.address, addr.address, 1])
            n += 1
        return tuple((d, a, c) for d, a, c in regions)

    @property
    def pwm_full(self) -> int:
        """PWM units at 100 % duty (PWM_Limit's top); 0 where the table has no PWM items."""
        it = self._by_name.get("PWM_Limit")
        return int(it.hi) if it is not None and it.hi is not None else 0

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


@dataclass(frozen=True)
class ServoModel:
    """One catalogue entry: the motor's datasheet figures and where they come from.

    ``no_load_rpm``, ``stall_torque_nm`` and ``stall_current_a`` are the e-manual's figures at
    ``rated_voltage_v`` (its recommended voltage); ``None`` where the e-manual gives none.
    """

    name: str
    family: str
    page: str
    source: str
    aliases: tuple[str, ...]
    axes: int
    default_protocol: float
    protocols: tuple[float, ...]  # every protocol a table exists for (see table_for)
    model_numbers: dict[float, int]
    rated_voltage_v: float | None
    input_voltage_v: tuple[float, float] | None
    no_load_rpm: float | None
    stall_torque_nm: float | None
    stall_current_a: float | None

    @property
    def no_load_rad_s(self) -> float | None:
        """No-load speed at the rated voltage, rad/s: where the torque-speed line meets zero torque."""
        return None if self.no_load_rpm is None else self.no_load_rpm * 2.0 * math.pi / 60.0

    @property
    def stall_current_ma(self) -> float | None:
        return None if self.stall_current_a is None else self.stall_current_a * 1000.0


# --- reading the catalogue -----------------------------------------------------------------------
_MODEL_KEYS = {"family", "page", "aliases", "axes", "default_protocol", "motor", "firmware"}
_FAMILY_KEYS = {"source", "motor", "firmware"}
_MOTOR_KEYS = {"rated_voltage_v", "input_voltage_v", "no_load_rpm", "stall_torque_nm", "stall_current_a"}
_X_KEYS = {
    "layout", "model_number", "reachable_as_1", "temperature_limit", "voltage_limit", "voltage_limit_range",
    "current_limit", "current_unit_ma", "velocity_limit", "velocity_limit_max", "velocity_gains",
    "position_gains", "moving_threshold", "shutdown", "baud_max", "protocol_types", "pwm_slope",
    "indirect", "acceleration_limit", "startup_configuration", "backup_ready", "external_ports",
    "operating_modes",
}
_P1_KEYS = {
    "layout", "model_number", "mx", "current", "drive_mode", "ticks_per_rev", "position_max",
    "temperature_limit", "voltage_limit", "velocity_unit_rpm", "baud_default", "max_torque",
}


class CatalogueError(ValueError):
    """catalogue.yaml is malformed (a broken installation or a bad edit): names the key path."""


def _check_keys(where: str, d: Any, allowed: set[str]) -> dict:
    if not isinstance(d, dict):
        raise CatalogueError(f"{CATALOGUE_PATH.name}: {where}: expected a mapping, got {d!r}")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise CatalogueError(f"{CATALOGUE_PATH.name}: {where}: unknown key(s) {', '.join(unknown)}")
    return d


def _merged(family: dict, model: dict, key: str) -> dict:
    out = dict(family.get(key) or {})
    out.update(model.get(key) or {})
    return out


class _Tables(Mapping[str, ControlTable]):
    """Every control table by key, each built from its catalogue entry the first time it is asked for:
    building all of them costs tens of ms at every import (every CLI start), and a run uses a few."""

    def __init__(self) -> None:
        self._specs: dict[str, tuple[str, dict, float | None]] = {}
        self._built: dict[str, ControlTable] = {}

    def add(self, key: str, model: str, fw: dict, as_protocol: float | None = None) -> None:
        self._specs[key] = (model, fw, as_protocol)

    def __getitem__(self, key: str) -> ControlTable:
        table = self._built.get(key)
        if table is None:
            model, fw, as_protocol = self._specs[key]
            table = _x_table(model, fw) if fw["layout"] == "x" else _p1_table(model, fw)
            if as_protocol is not None:
                table = _as_protocol(table, as_protocol)
            self._built[key] = table
        return table

    def __iter__(self) -> Iterator[str]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, key: object) -> bool:
        return key in self._specs

    def with_number(self, number: int) -> list[ControlTable]:
        """The tables whose Ping returns ``number``, catalogue order (builds only those)."""
        return [self[k] for k, (_, fw, _) in self._specs.items() if int(fw["model_number"]) == number]


_LAYOUT_PROTOCOL = {"x": 2.0, "p1": 1.0}  # the protocol each layout's builder makes a table for


def cache_dir() -> Path:
    """Where the parsed catalogue is kept between runs (``$XDG_CACHE_HOME/embody``, ``~/.cache/embody``)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "embody"


def _read_catalogue(path: Path) -> Any:
    """The catalogue document. Parsing the YAML takes ~50 ms at every import (every CLI start), so the
    parsed document is kept in the user's cache, keyed by a hash of the file's bytes (an edited YAML is
    parsed afresh: the YAML stays the one source) and stored with ``marshal`` (plain data, no code)."""
    raw = path.read_bytes()
    key = hashlib.sha256(raw).hexdigest()[:20]
    cached = cache_dir() / f"catalogue-{key}-py{sys.version_info[0]}{sys.version_info[1]}-m{marshal.version}"
    with contextlib.suppress(OSError, ValueError, EOFError, TypeError):
        doc = marshal.loads(cached.read_bytes())
        if isinstance(doc, dict):
            return doc
    # libyaml's loader where installed
    doc = yaml.load(raw, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    with contextlib.suppress(OSError, ValueError):
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_name(f"{cached.name}.{os.getpid()}.tmp")
        tmp.write_bytes(marshal.dumps(doc))
        os.replace(tmp, cached)  # atomic: a concurrent reader sees the whole file or none
    return doc


def _load(path: Path = CATALOGUE_PATH) -> tuple[dict[str, ServoModel], _Tables]:
    doc = _read_catalogue(path)
    _check_keys("(top level)", doc, {"families", "models"})
    families = doc["families"]
    models: dict[str, ServoModel] = {}
    tables = _Tables()
    for name, raw in doc["models"].items():
        where = f"models.{name}"
        _check_keys(where, raw, _MODEL_KEYS)
        fam_name = raw.get("family")
        if fam_name not in families:
            raise CatalogueError(f"{path.name}: {where}.family: unknown family {fam_name!r}")
        fam = _check_keys(f"families.{fam_name}", families[fam_name], _FAMILY_KEYS)
        motor = _check_keys(f"{where}.motor", _merged(fam, raw, "motor"), _MOTOR_KEYS)
        firmwares = {}
        for proto in sorted(set(fam.get("firmware") or {}) | set(raw.get("firmware") or {})):
            fw = dict((fam.get("firmware") or {}).get(proto) or {})
            fw.update((raw.get("firmware") or {}).get(proto) or {})
            layout = fw.get("layout")
            _check_keys(f"{where}.firmware.{proto}", fw, _X_KEYS if layout == "x" else _P1_KEYS)
            if "model_number" not in fw:
                raise CatalogueError(f"{path.name}: {where}.firmware.{proto}: no model_number")
            firmwares[float(proto)] = fw
        own: list[float] = []
        for proto, fw in firmwares.items():
            layout_protocol = _LAYOUT_PROTOCOL.get(fw["layout"])
            if proto != layout_protocol:
                raise CatalogueError(f"{path.name}: {where}.firmware.{proto}: layout {fw['layout']!r} "
                                     + (f"is a Protocol {layout_protocol:.1f} table" if layout_protocol
                                        else f"is not one of {sorted(_LAYOUT_PROTOCOL)}"))
            tables.add(f"{name}@{proto:.1f}", name, fw)
            own.append(proto)
            if fw.get("reachable_as_1"):
                if 1.0 in firmwares:
                    raise CatalogueError(f"{path.name}: {where}.firmware.{proto}: reachable_as_1 beside "
                                         "a Protocol 1.0 firmware")
                tables.add(f"{name}@1.0", name, fw, as_protocol=1.0)
                own.append(1.0)
        protocols = tuple(sorted(own))
        default = float(raw.get("default_protocol", max(firmwares)))
        volts = motor.get("input_voltage_v")
        models[name] = ServoModel(
            name=name, family=fam_name, page=str(raw.get("page", fam.get("source", ""))),
            source=str(fam.get("source", "")), aliases=tuple(raw.get("aliases") or ()),
            axes=int(raw.get("axes", 1)), default_protocol=default, protocols=protocols,
            model_numbers={p: int(fw["model_number"]) for p, fw in firmwares.items()},
            rated_voltage_v=motor.get("rated_voltage_v"),
            input_voltage_v=tuple(volts) if volts is not None else None,
            no_load_rpm=motor.get("no_load_rpm"), stall_torque_nm=motor.get("stall_torque_nm"),
            stall_current_a=motor.get("stall_current_a"),
        )
    return models, tables


# --- table builders: the two layouts; the per-model values come from the catalogue ----------------
X_FIRMWARE_VERSION = 45  # what the emulator reports: new enough for Drive_Mode and Bus_Watchdog (v38+)
P1_FIRMWARE_VERSION = {True: 36, False: 24}  # MX (Realtime_Tick needs v40 on MX: not modelled), AX
X_ACCELERATION_UNIT = 214.577 * 2.0 * math.pi / 3600.0  # Profile_Acceleration: 214.577 rev/min^2, rad/s^2
MX_ACCELERATION_UNIT = math.radians(8.583)  # Goal_Acceleration (MX, Protocol 1.0): 8.583 deg/s^2


@functools.cache
def _indirect(first_addr: int, first_data: int, start: int, count: int, hi: int) -> tuple[Item, ...]:
    """One indirect region's items; shared by every table with that region (items are immutable)."""
    items = []
    for k in range(count):
        n = start + k
        items.append(Item(f"Indirect_Address_{n}", first_addr + 2 * k, 2, RW, RAM,
                          default=first_data + k, lo=64, hi=hi))
        items.append(Item(f"Indirect_Data_{n}", first_data + k, 1, RW, RAM, lo=0, hi=255))
    return tuple(items)


def _x_table(model: str, fw: dict) -> ControlTable:
    """The X-series Protocol 2.0 table (also MX(2.0)); ``fw`` is the catalogue's firmware entry."""
    number = int(fw["model_number"])
    vlo, vhi = fw["voltage_limit_range"]
    vmin, vmax = fw["voltage_limit"]
    current_limit = fw.get("current_limit")
    modes = tuple(fw.get("operating_modes", (0, 1, 3, 4, 5, 16)))
    vel_i, vel_p = fw.get("velocity_gains", (1920, 100))
    pos_d, pos_i, pos_p = fw.get("position_gains", (0, 0, 800))
    ptypes = tuple(fw.get("protocol_types", (1, 2)))
    items = [
        Item("Model_Number", 0, 2, R, EEPROM, default=number),
        Item("Model_Information", 2, 4, R, EEPROM),
        Item("Firmware_Version", 6, 1, R, EEPROM, default=X_FIRMWARE_VERSION),
        Item("ID", 7, 1, RW, EEPROM, default=1, lo=0, hi=252),
        Item("Baud_Rate", 8, 1, RW, EEPROM, default=1, lo=0, hi=int(fw.get("baud_max", 7))),
        Item("Return_Delay_Time", 9, 1, RW, EEPROM, default=250, lo=0, hi=254),
        Item("Drive_Mode", 10, 1, RW, EEPROM, default=0, lo=0, hi=13),
        Item("Operating_Mode", 11, 1, RW, EEPROM, default=3, lo=min(modes), hi=max(modes), choices=modes),
        Item("Secondary_ID", 12, 1, RW, EEPROM, default=255, lo=0, hi=255),
        Item("Protocol_Type", 13, 1, RW, EEPROM, default=2, lo=min(ptypes), hi=max(ptypes), choices=ptypes),
        Item("Homing_Offset", 20, 4, RW, EEPROM, default=0, lo=-1044479, hi=1044479, signed=True),
        Item("Moving_Threshold", 24, 4, RW, EEPROM, default=int(fw.get("moving_threshold", 10)), lo=0,
             hi=1023),
        Item("Temperature_Limit", 31, 1, RW, EEPROM, default=int(fw["temperature_limit"]), lo=0, hi=100),
        Item("Max_Voltage_Limit", 32, 2, RW, EEPROM, default=int(vmax), lo=int(vlo), hi=int(vhi)),
        Item("Min_Voltage_Limit", 34, 2, RW, EEPROM, default=int(vmin), lo=int(vlo), hi=int(vhi)),
        Item("PWM_Limit", 36, 2, RW, EEPROM, default=885, lo=0, hi=885),
    ]
    if current_limit is not None:
        items.append(Item("Current_Limit", 38, 2, RW, EEPROM, default=int(current_limit), lo=0,
                          hi=int(current_limit)))
    if fw.get("acceleration_limit"):
        items.append(Item("Acceleration_Limit", 40, 4, RW, EEPROM, default=32767, lo=0, hi=32767))
    items += [
        Item("Velocity_Limit", 44, 4, RW, EEPROM, default=int(fw["velocity_limit"]), lo=0,
             hi=int(fw.get("velocity_limit_max", 1023))),
        Item("Max_Position_Limit", 48, 4, RW, EEPROM, default=4095, lo=0, hi=4095),
        Item("Min_Position_Limit", 52, 4, RW, EEPROM, default=0, lo=0, hi=4095),
    ]
    if fw.get("external_ports"):
        items += [Item(f"External_Port_Mode_{k}", 55 + k, 1, RW, EEPROM, default=3, lo=0, hi=3)
                  for k in (1, 2, 3)]
    if fw.get("startup_configuration"):
        items.append(Item("Startup_Configuration", 60, 1, RW, EEPROM, default=0, lo=0, hi=3))
    if "pwm_slope" in fw:
        items.append(Item("PWM_Slope", 62, 1, RW, EEPROM, default=int(fw["pwm_slope"]), lo=1, hi=255))
    items += [
        Item("Shutdown", 63, 1, RW, EEPROM, default=int(fw.get("shutdown", 52)), lo=0, hi=255),
        Item("Torque_Enable", 64, 1, RW, RAM, default=0, lo=0, hi=1),
        Item("LED", 65, 1, RW, RAM, default=0, lo=0, hi=1),
        Item("Status_Return_Level", 68, 1, RW, RAM, default=2, lo=0, hi=2),
        Item("Registered_Instruction", 69, 1, R, RAM),
        Item("Hardware_Error_Status", 70, 1, R, RAM),
        Item("Velocity_I_Gain", 76, 2, RW, RAM, default=int(vel_i), lo=0, hi=16383),
        Item("Velocity_P_Gain", 78, 2, RW, RAM, default=int(vel_p), lo=0, hi=16383),
        Item("Position_D_Gain", 80, 2, RW, RAM, default=int(pos_d), lo=0, hi=16383),
        Item("Position_I_Gain", 82, 2, RW, RAM, default=int(pos_i), lo=0, hi=16383),
        Item("Position_P_Gain", 84, 2, RW, RAM, default=int(pos_p), lo=0, hi=16383),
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
    if fw.get("backup_ready"):
        items.append(Item("Backup_Ready", 147, 1, R, RAM))
    if fw.get("external_ports"):
        items += [Item(f"External_Port_Data_{k}", 150 + 2 * k, 2, RW, RAM) for k in (1, 2, 3)]
    regions = list(fw.get("indirect", (28, 28)))
    if regions == [20]:  # X330: Indirect_Address 1..20 at 168, Indirect_Data 1..20 at 208
        items += _indirect(168, 208, 1, 20, 227)
    elif regions == [28, 28]:
        items += _indirect(168, 224, 1, 28, 661) + _indirect(578, 634, 29, 28, 661)
    else:
        raise CatalogueError(f"{model}: indirect regions {regions} are not a known layout ([20] or [28, 28])")
    return ControlTable(
        model=model, protocol=2.0, model_number=number, items=tuple(items), firmware=X_FIRMWARE_VERSION,
        ticks_per_rev=4096, centre_tick=2048, position_min=0, position_max=4095,
        velocity_unit_rpm=0.229, current_unit_ma=float(fw["current_unit_ma"]) if current_limit is not None
        else None, acceleration_unit_rad_s2=X_ACCELERATION_UNIT,
    )


def _p1_table(model: str, fw: dict) -> ControlTable:
    """Protocol 1.0 tables (AX and MX firmware 1.0): 1-byte addresses, 2-byte positions."""
    number = int(fw["model_number"])
    mx = bool(fw["mx"])
    position_max = int(fw["position_max"])
    vmin, vmax = fw["voltage_limit"]
    firmware = P1_FIRMWARE_VERSION[mx]
    items = [
        Item("Model_Number", 0, 2, R, EEPROM, default=number),
        Item("Firmware_Version", 2, 1, R, EEPROM, default=firmware),
        Item("ID", 3, 1, RW, EEPROM, default=1, lo=0, hi=253),
        Item("Baud_Rate", 4, 1, RW, EEPROM, default=int(fw["baud_default"]), lo=0, hi=254),
        Item("Return_Delay_Time", 5, 1, RW, EEPROM, default=250, lo=0, hi=254),
        Item("CW_Angle_Limit", 6, 2, RW, EEPROM, default=0, lo=0, hi=position_max),
        Item("CCW_Angle_Limit", 8, 2, RW, EEPROM, default=position_max, lo=0, hi=position_max),
    ]
    if fw.get("drive_mode"):
        items.append(Item("Drive_Mode", 10, 1, RW, EEPROM, default=0, lo=0, hi=3))
    items += [
        Item("Temperature_Limit", 11, 1, RW, EEPROM, default=int(fw["temperature_limit"]), lo=0, hi=99),
        Item("Min_Voltage_Limit", 12, 1, RW, EEPROM, default=int(vmin), lo=50, hi=250),
        Item("Max_Voltage_Limit", 13, 1, RW, EEPROM, default=int(vmax), lo=50, hi=250),
        Item("Max_Torque", 14, 2, RW, EEPROM, default=int(fw.get("max_torque", 1023)), lo=0, hi=1023),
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
        Item("Torque_Limit", 34, 2, RW, RAM, default=int(fw.get("max_torque", 1023)), lo=0, hi=1023),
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
    current = bool(fw.get("current"))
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
        ticks_per_rev=float(fw["ticks_per_rev"]), centre_tick=(position_max + 1) // 2, position_min=0,
        position_max=position_max, velocity_unit_rpm=float(fw["velocity_unit_rpm"]),
        current_unit_ma=4.5 if current else None,
        acceleration_unit_rad_s2=MX_ACCELERATION_UNIT if mx else None, layout="p1", bulk_read=mx, reboot=mx,
    )


def _as_protocol(table: ControlTable, protocol: float) -> ControlTable:
    return ControlTable(
        model=table.model, protocol=protocol, model_number=table.model_number, items=table.items,
        firmware=table.firmware, ticks_per_rev=table.ticks_per_rev, centre_tick=table.centre_tick,
        position_min=table.position_min, position_max=table.position_max,
        velocity_unit_rpm=table.velocity_unit_rpm, current_unit_ma=table.current_unit_ma,
        acceleration_unit_rad_s2=table.acceleration_unit_rad_s2, layout=table.layout,
        bulk_read=table.bulk_read, reboot=table.reboot,
    )


#: Every catalogue entry by canonical name, in the catalogue's order.
MODELS: dict[str, ServoModel]
#: Every control table, keyed ``"<model>@<protocol>"`` (see the module docstring); built on first use.
TABLES: Mapping[str, ControlTable]
MODELS, TABLES = _load()

#: Factory firmware's protocol per model (MX servos ship with Protocol 1.0 firmware).
DEFAULT_PROTOCOL: dict[str, float] = {m.name: m.default_protocol for m in MODELS.values()}

_ALIASES: dict[str, str] = {}
for _m in MODELS.values():
    for _a in (_m.name, *_m.aliases):
        _ALIASES[_a.upper()] = _m.name


def known_models() -> list[str]:
    """Canonical model names that have a control table, sorted."""
    return sorted(MODELS)


def closest_model(name: str) -> str | None:
    """The known model nearest ``name`` in spelling, for an error message; None if nothing is near.

    A family prefix (``"XC330"``) gives that family's first model; otherwise the best
    ``difflib`` ratio over every name and alias, ties going to the earlier catalogue entry."""
    key = str(name).strip().upper()
    if not key:
        return None
    prefixed = [m for m in MODELS if m.upper().startswith(key)]
    if prefixed:
        return prefixed[0]
    order = {m: k for k, m in enumerate(MODELS)}
    scored = [(difflib.SequenceMatcher(None, key, alias).ratio(), -order[model], model)
              for alias, model in _ALIASES.items()]
    ratio, _, model = max(scored)
    return model if ratio >= 0.5 else None


def unknown_model_message(name: object) -> str:
    """``unknown servo model 'XC33O' (known: ...; closest: XC330-M288)``: one line for any bad name."""
    closest = closest_model(str(name)) if isinstance(name, str) else None
    hint = f"; closest: {closest}" if closest else ""
    return f"unknown servo model {name!r} (known: {', '.join(known_models())}{hint})"


def canonical_model(name: str) -> str:
    """``"MX-28AT"`` -> ``"MX-28"``; raises ``KeyError`` naming the known models and the closest one."""
    model = _ALIASES.get(str(name).strip().upper())
    if model is None:
        raise KeyError(unknown_model_message(name))
    return model


def is_known_model(name: str) -> bool:
    return str(name).strip().upper() in _ALIASES


def spec(model: str) -> ServoModel:
    """The catalogue entry of ``model`` (any accepted spelling): motor figures, axes, citation."""
    return MODELS[canonical_model(model)]


def protocols_for(model: str) -> list[float]:
    """Protocols the model's firmware can speak (those with a table here)."""
    return list(spec(model).protocols)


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


def models_with_number(number: int) -> list[str]:
    """Every model whose Ping returns ``number`` (XC430-W150 and -T150BB share 1070), catalogue order."""
    return list(dict.fromkeys(t.model for t in TABLES.with_number(number)))


def model_from_number(number: int) -> tuple[str, float]:
    """Inverse of :func:`model_number`: ``(model, protocol)`` for a pinged model number (the first
    catalogue entry where several models share the number)."""
    matches = TABLES.with_number(number)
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
