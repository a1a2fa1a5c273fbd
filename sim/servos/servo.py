"""One simulated Dynamixel: its register file, the checks its firmware makes, and its motion in time.

The register file is a ``bytearray`` laid out by the shared control table, so every address, size and
default is the one the robot-side driver uses. Writes are checked the way the firmware checks them
(whole items only, read-only and undefined addresses, EEPROM locked while torque is on in Protocol 2.0,
value ranges including ranges that depend on other items) and applied atomically.

Motion is evaluated lazily: :meth:`SimServo.advance` integrates from the last evaluated time to
``now`` in steps of at most ``MAX_STEP`` seconds, so a servo nobody talks to costs nothing and results
do not depend on how often the bus polls. The model, per step:

* position modes: the firmware's trapezoidal profile (Profile_Velocity / Profile_Acceleration, 0 = no
  limit; Drive_Mode bit 2: time-based, both in ms) produces a desired trajectory (Position_Trajectory /
  Velocity_Trajectory); the shaft follows it as a first-order lag whose time constant shrinks with
  Position_P_Gain, plus Feedforward_1st_Gain's share of the desired velocity
  (:meth:`SimServo.feedforward_share`), capped at the no-load speed;
* velocity mode: Goal_Velocity through the acceleration profile;
* current/PWM modes: the shaft holds still (no load model);
* Present_Current grows with the tracking error and acceleration; temperature rises with current^2
  and cools towards ambient; over Temperature_Limit (or on an injected fault) Hardware_Error_Status is
  set and, for the bits enabled in Shutdown, torque drops until Reboot;
* Bus_Watchdog: with torque on and a value 1..127, a silence longer than value x 20 ms stops the servo,
  the register reads -1 and Goal_* writes return Data Range Error until the watchdog is written 0.

In physics mode an external simulator owns the shaft angle (:attr:`external_angle`); the servo still
runs its profile and reports what the simulator says.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from embody.servo import tables as T

MAX_STEP = 0.002  # s, integration step of the motion model
AMBIENT_C = 25.0
ERR_P1_ANGLE_LIMIT = 0x102  # internal: a Protocol 1.0 goal outside CW/CCW_Angle_Limit (Angle Limit bit)
FIRMWARE_GOAL_ITEMS = ("Goal_Position", "Goal_Velocity", "Goal_Current", "Goal_PWM")


_LAYOUTS: dict[str, dict[str, tuple[int, struct.Struct, int, int]]] = {}
_FMT = {(1, False): "<B", (1, True): "<b", (2, False): "<H", (2, True): "<h",
        (4, False): "<I", (4, True): "<i"}


def _layout(table: T.ControlTable) -> dict[str, tuple[int, struct.Struct, int, int]]:
    """name -> (address, struct, lowest, highest raw value) for fast register access."""
    lay = _LAYOUTS.get(table.key)
    if lay is None:
        lay = {}
        for it in table.items:
            bits = 8 * it.size
            lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if it.signed else (0, (1 << bits) - 1)
            lay[it.name] = (it.address, struct.Struct(_FMT[(it.size, it.signed)]), lo, hi)
        _LAYOUTS[table.key] = lay
    return lay


# Items whose writes do not change what the motion model caches in cfg().
_NOT_CONFIG = frozenset({"Goal_Position", "Goal_Velocity", "Goal_Current", "Goal_PWM", "LED"})


@dataclass
class Command:
    """One write a servo accepted (or refused): what the streamer's tests inspect from the bus side."""

    t: float
    instruction: int
    address: int
    data: bytes
    error: int
    item: str | None = None
    value: int | None = None


@dataclass
class _Profile:
    pos: float = 0.0  # desired trajectory position, rad (servo frame, before homing offset)
    vel: float = 0.0  # rad/s


@dataclass
class SimServo:
    id: int
    table: T.ControlTable
    regs: bytearray = field(default_factory=bytearray)
    commands: list[Command] = field(default_factory=list)
    angle: float = 0.0  # shaft angle, rad, 0 = centre tick
    velocity: float = 0.0  # rad/s
    current_ma: float = 0.0
    temperature: float = AMBIENT_C
    supply_v: float = 12.0
    external_angle: float | None = None  # physics mode: the simulator's angle
    t: float = 0.0  # time the state was last evaluated
    last_rx: float = 0.0  # last instruction addressed to this servo (watchdog)
    watchdog_expired: bool = False
    registered: tuple[int, bytes] | None = None
    _profile: _Profile = field(default_factory=_Profile)
    _target: float = 0.0  # rad, where the profile is heading
    _stall_time: float = 0.0
    t0: float = 0.0
    _cfg: dict | None = None
    _last_pub: tuple | None = None
    _lay: dict = field(default_factory=dict, repr=False)
    no_load_rad_s: float = field(default=0.0, init=False)  # datasheet no-load speed (catalogue)
    stall_ma: float = field(default=0.0, init=False)  # datasheet stall current (catalogue)
    _indirect: tuple = field(default=(), init=False, repr=False)
    _time_limits: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        self._lay = _layout(self.table)
        motor = T.spec(self.table.model)
        # The catalogue's datasheet figures (at the rated voltage) drive the motion and current model.
        self.no_load_rad_s = motor.no_load_rad_s
        self.stall_ma = motor.stall_current_ma
        self._indirect = self.table.indirect_regions if self.p2 else ()

    @classmethod
    def create(cls, dxl_id: int, model: str, protocol: float, t: float = 0.0, angle: float = 0.0) -> SimServo:
        table = T.table_for(model, protocol)
        servo = cls(id=dxl_id, table=table, t=t, last_rx=t, t0=t, angle=angle,
                    supply_v=T.spec(model).rated_voltage_v)
        servo.factory_reset(0xFF)
        servo.set("ID", dxl_id)
        servo.id = dxl_id
        servo._profile = _Profile(angle, 0.0)
        servo._target = angle
        servo._goal_to_present()
        servo._publish(t)
        return servo

    def _goal_to_present(self) -> None:
        """At power-up and reboot the firmware starts with Goal_Position = Present_Position."""
        it = self.table["Goal_Position"]
        ticks = round(self.angle_to_ticks(self.angle))
        self.set("Goal_Position", max(it.lo, min(it.hi, ticks)) if it.lo is not None else ticks)

    # --- raw register access --------------------------------------------------------------------
    def get(self, name: str) -> int:
        addr, st, _, _ = self._lay[name]
        return st.unpack_from(self.regs, addr)[0]

    def set(self, name: str, value: int) -> None:
        entry = self._lay.get(name)
        if entry is None:
            return
        addr, st, lo, hi = entry
        v = int(value)
        st.pack_into(self.regs, addr, lo if v < lo else hi if v > hi else v)

    def poke(self, name: str, value: int) -> None:
        """Set a register from outside the protocol (test set-up, fault injection)."""
        self.set(name, value)
        self._cfg = None
        if name == "Goal_Position":
            self._target = self.ticks_to_angle(self.get("Goal_Position"))

    def place(self, angle: float, t: float | None = None) -> None:
        """Put the shaft at ``angle`` (rad) at rest, as if moved by hand (test set-up)."""
        self.angle = float(angle)
        self.velocity = 0.0
        self._hold_here()
        self._last_pub = None
        self._publish(self.t if t is None else t)

    def refresh(self, t: float) -> None:
        """Bring the present-state registers up to time ``t`` (reads do this themselves)."""
        self.advance(t)
        self._publish(t)

    def cfg(self) -> dict:
        """Register values the motion model reads every step, cached until a write changes them."""
        if self._cfg is None:
            p2 = self.p2
            vmax, amax = self._profile_limits()
            self._cfg = {
                "torque": self.get("Torque_Enable") == 1,
                "mode": self.get("Operating_Mode") if p2 else 3,
                "wd": self.get("Bus_Watchdog") if p2 else 0,
                "vmax": vmax, "amax": amax, "tau": self._tau(),
                "temp_limit": self.get("Temperature_Limit"),
                "vmin": self.get("Min_Voltage_Limit") / 10.0,
                "vmax_lim": self.get("Max_Voltage_Limit") / 10.0,
                "no_load": self.no_load_rad_s,
                "stall": self.stall_ma,
                "ff": self.feedforward_share(),
            }
        return self._cfg

    def has(self, name: str) -> bool:
        return name in self.table

    @property
    def p2(self) -> bool:
        """The X-series firmware (Hardware_Error_Status, profiles, ROM lock), whichever protocol the bus
        speaks: an X servo switched to Protocol 1.0 keeps its table and its behaviour."""
        return self.table.layout == "x"

    @property
    def torque(self) -> bool:
        return self.get("Torque_Enable") == 1

    @property
    def hardware_error(self) -> int:
        if self.p2:
            return self.get("Hardware_Error_Status")
        return self._p1_hw

    _p1_hw: int = 0

    def return_delay_s(self) -> float:
        return self.get("Return_Delay_Time") * 2e-6

    def status_return_level(self) -> int:
        return self.get("Status_Return_Level")

    # --- resets ----------------------------------------------------------------------------------
    def factory_reset(self, mode: int = 0xFF) -> None:
        keep_id = self.get("ID") if self.regs else self.id
        keep_baud = self.get("Baud_Rate") if self.regs else None
        self.regs = bytearray(self.table.size)
        for it in self.table.items:
            self.set(it.name, it.default)
        if mode in (0x01, 0x02):
            self.set("ID", keep_id)
        if mode == 0x02 and keep_baud is not None:
            self.set("Baud_Rate", keep_baud)
        self.id = self.get("ID")
        self.watchdog_expired = False
        self.registered = None
        self._p1_hw = 0
        self._cfg = None

    def reboot(self, t: float) -> None:
        """RAM back to defaults, errors cleared, torque off; the shaft stays where it is."""
        self.advance(t)
        eeprom = bytes(self.regs[: self.table.eeprom_end])
        for it in self.table.items:
            if not it.eeprom:
                self.set(it.name, it.default)
        self.regs[: self.table.eeprom_end] = eeprom
        self.watchdog_expired = False
        self.registered = None
        self._p1_hw = 0
        self._cfg = None
        self._hold_here()
        self._goal_to_present()

    # --- conversions between the shaft angle and register values ----------------------------------
    def _sign(self) -> int:
        return -1 if (self.p2 and self.get("Drive_Mode") & 1) else 1

    def _offset_ticks(self) -> int:
        if self.p2:
            return self.get("Homing_Offset")
        return 0

    def angle_to_ticks(self, angle: float) -> float:
        return self.table.centre_tick + self._sign() * angle / self.table.rad_per_tick + self._offset_ticks()

    def ticks_to_angle(self, ticks: float) -> float:
        t = self.table
        return (ticks - self._offset_ticks() - t.centre_tick) * self._sign() * t.rad_per_tick

    def _hold_here(self) -> None:
        self._profile = _Profile(self.angle, 0.0)
        self._target = self.angle

    # --- writes ----------------------------------------------------------------------------------
    def check_write(self, address: int, data: bytes) -> int:
        """Firmware's error for writing ``data`` at ``address`` (0 = accepted). Protocol 2.0 numbers;
        the Protocol 1.0 bus maps them to its error bits."""
        n = len(data)
        if n == 0:
            return T.ERR_DATA_LENGTH
        end = address + n
        if address < 0 or end > self.table.size:
            return T.ERR_ACCESS
        items = self.table.items_overlapping(address, n)
        covered = sum(it.size for it in items)
        if covered != n:
            # a gap (undefined address) inside, or an item only partly written
            if items and (items[0].address < address or items[-1].address + items[-1].size > end):
                return T.ERR_DATA_LENGTH
            return T.ERR_ACCESS
        if items[0].address < address or items[-1].address + items[-1].size > end:
            return T.ERR_DATA_LENGTH
        for it in items:
            if not it.writable:
                return T.ERR_ACCESS
        if self.p2 and self.torque and any(it.eeprom for it in items):
            # ROM lock: EEPROM is writable only with torque off (unless this write turns torque off, which
            # it cannot, Torque_Enable being the first RAM item).
            return T.ERR_ACCESS
        if not self.p2 and self.get("Lock") == 1 and any(it.eeprom for it in items):
            return T.ERR_ACCESS
        new = {it.name: int.from_bytes(data[it.address - address: it.address - address + it.size], "little",
                                       signed=it.signed) for it in items}
        for it in items:
            v = new[it.name]
            if self.watchdog_expired and it.name in FIRMWARE_GOAL_ITEMS:
                return T.ERR_DATA_RANGE
            if not self._in_range(it, v, new):
                if not self.p2 and it.name == "Goal_Position" and it.lo <= v <= it.hi:
                    return ERR_P1_ANGLE_LIMIT
                return T.ERR_DATA_RANGE
        return 0

    def _value_in(self, name: str, new: dict[str, int]) -> int:
        """The value ``name`` will have after a write that sets ``new``."""
        v = new.get(name)
        return self.get(name) if v is None else v

    def _in_range(self, it: T.Item, v: int, regs: dict[str, int]) -> bool:
        if it.choices is not None and v not in it.choices:
            return False
        if it.range_items is not None:
            if it.name == "Goal_Position" and self.p2 and self._value_in("Operating_Mode", regs) == 4:
                return -1_048_575 <= v <= 1_048_575  # extended position mode ignores the limits
            bounds = []
            for ref in it.range_items:
                neg = ref.startswith("-")
                name = ref.lstrip("-")
                if name not in self.table:
                    bounds.append(None)
                    continue
                b = self._value_in(name, regs)
                bounds.append(-b if neg else b)
            lo, hi = bounds
            if not self.p2 and lo == 0 and hi == 0:
                lo, hi = it.lo, it.hi  # Protocol 1.0 wheel mode (both angle limits 0): any position
            return not (lo is not None and v < lo or hi is not None and v > hi)
        if it.lo is not None and v < it.lo:
            return False
        return not (it.hi is not None and v > it.hi)

    # --- indirect addressing (Protocol 2.0 X/MX(2.0)): Indirect_Data_n mirrors the byte at Indirect_Address_n
    def _indirect_target(self, addr: int) -> int | None:
        for d0, a0, n in self._indirect:
            if d0 <= addr < d0 + n:
                return struct.unpack_from("<H", self.regs, a0 + 2 * (addr - d0))[0]
        return None

    def _touches_indirect(self, address: int, length: int) -> bool:
        return any(address < d0 + n and d0 < address + length for d0, _, n in self._indirect)

    def _indirect_write(self, t: float, address: int, data: bytes, instruction: int) -> int:
        """Route a write of Indirect_Data bytes to the addressed items, checked as whole items."""
        targets = []
        for k, b in enumerate(data):
            tgt = self._indirect_target(address + k)
            if tgt is None:
                return T.ERR_ACCESS  # a write mixing indirect data and other items
            targets.append((tgt, b))
        targets.sort()
        groups: list[tuple[int, bytearray]] = []
        for tgt, b in targets:
            if groups and groups[-1][0] + len(groups[-1][1]) == tgt:
                groups[-1][1].append(b)
            else:
                groups.append((tgt, bytearray([b])))
        for addr, chunk in groups:
            err = self.check_write(addr, bytes(chunk))
            if err:
                self.commands.append(Command(t, instruction, address, bytes(data), err))
                return err
        for addr, chunk in groups:
            self.write(t, addr, bytes(chunk), instruction)
        return 0

    def write(self, t: float, address: int, data: bytes, instruction: int = 0x03) -> int:
        """Check then apply a write; every attempt is recorded in :attr:`commands`."""
        self.advance(t)
        if self._touches_indirect(address, len(data)):
            return self._indirect_write(t, address, data, instruction)
        err = self.check_write(address, data)
        first = self.table.item_at(address)
        value = None
        if first is not None and first.size == len(data):
            value = int.from_bytes(data, "little", signed=first.signed)
        self.commands.append(Command(t, instruction, address, bytes(data), err,
                                     first.name if first else None, value))
        if err:
            return err
        self.apply_write(t, address, bytes(data))
        return 0

    def apply_write(self, t: float, address: int, data: bytes) -> None:
        before_torque = self.torque
        items = self.table.items_overlapping(address, len(data))
        names = {it.name for it in items}
        if "Torque_Enable" in names and data[self.table["Torque_Enable"].address - address] == 1 \
                and not self.p2 and self._p1_hw:
            # Protocol 1.0 alarms are conditions, not latches: those that have passed clear at torque-on
            c = self.cfg()
            keep = self._p1_hw & ~T.HW_OVERLOAD
            if self.temperature <= c["temp_limit"]:
                keep &= ~T.HW_OVERHEATING
            if c["vmin"] <= self.supply_v <= c["vmax_lim"]:
                keep &= ~T.HW_INPUT_VOLTAGE
            self._p1_hw = keep
        if "Torque_Enable" in names and data[self.table["Torque_Enable"].address - address] == 1 \
                and self.hardware_error and (self.p2 or self.p1_error_bits() & self.get("Shutdown")):
            # Protocol 2.0: torque cannot come back on before a Reboot; Protocol 1.0: not while the alarm
            # condition lasts. The write is swallowed.
            data = bytearray(data)
            data[self.table["Torque_Enable"].address - address] = 0
        self.regs[address: address + len(data)] = data
        if not names <= _NOT_CONFIG:
            self._cfg = None
        if "Bus_Watchdog" in names and self.get("Bus_Watchdog") == 0:
            self.watchdog_expired = False
        if "Torque_Enable" in names and self.torque and not before_torque:
            # Goal follows the present position at torque-on, so enabling never jumps.
            self._hold_here()
            goal = "Goal_Position"
            if "Goal_Position" not in names:
                self.set(goal, round(self.angle_to_ticks(self.angle)))
            self.last_rx = t
        if "Goal_Position" in names:
            self._target = self.ticks_to_angle(self.get("Goal_Position"))
            self._time_limits = self._time_based_limits()
        if "ID" in names:
            self.id = self.get("ID")

    def read(self, t: float, address: int, length: int) -> tuple[int, bytes]:
        self.advance(t)
        if length <= 0:
            return T.ERR_DATA_LENGTH, b""
        if address < 0 or address + length > self.table.size:
            return T.ERR_ACCESS, b""
        self._publish(t)
        if self._touches_indirect(address, length):
            out = bytearray(self.regs[address: address + length])
            for k in range(length):
                tgt = self._indirect_target(address + k)
                if tgt is not None:
                    out[k] = self.regs[tgt] if tgt < self.table.size else 0
            return 0, bytes(out)
        return 0, bytes(self.regs[address: address + length])

    def goal_positions(self) -> list[int]:
        """Every Goal_Position value the servo accepted, in order (ticks)."""
        return [c.value for c in self.commands if c.item == "Goal_Position" and c.error == 0
                and c.value is not None]

    # --- hardware errors -------------------------------------------------------------------------
    def raise_hardware_error(self, t: float, bits: int) -> None:
        self.advance(t)
        self._set_hw(self.hardware_error | bits)

    def _set_hw(self, bits: int) -> None:
        self._cfg = None
        if self.p2:
            self.set("Hardware_Error_Status", bits)
            if bits & self.get("Shutdown"):
                self.set("Torque_Enable", 0)
        else:
            self._p1_hw = bits
            p1 = 0
            if bits & T.HW_INPUT_VOLTAGE:
                p1 |= T.P1_ERR_INPUT_VOLTAGE
            if bits & T.HW_OVERHEATING:
                p1 |= T.P1_ERR_OVERHEATING
            if bits & T.HW_OVERLOAD:
                p1 |= T.P1_ERR_OVERLOAD
            if p1 & self.get("Shutdown"):
                self.set("Torque_Enable", 0)

    def p1_error_bits(self) -> int:
        bits = 0
        hw = self.hardware_error
        if hw & T.HW_INPUT_VOLTAGE:
            bits |= T.P1_ERR_INPUT_VOLTAGE
        if hw & T.HW_OVERHEATING:
            bits |= T.P1_ERR_OVERHEATING
        if hw & T.HW_OVERLOAD:
            bits |= T.P1_ERR_OVERLOAD
        return bits

    # --- motion ----------------------------------------------------------------------------------
    def note_rx(self, t: float) -> None:
        """An instruction reached this servo: feeds the bus watchdog."""
        self.advance(t)
        self.last_rx = t

    def _time_based_limits(self) -> tuple[float, float] | None:
        """Drive_Mode bit 2 (time-based profile): Profile_Velocity is the move's duration and
        Profile_Acceleration its acceleration time, in ms; the limits follow from the distance."""
        if not (self.p2 and self.get("Drive_Mode") & 4):
            return None
        total = self.get("Profile_Velocity") / 1000.0
        acc = min(self.get("Profile_Acceleration") / 1000.0, total / 2)
        if total <= 0:
            return None
        dist = abs(self._target - self._profile.pos)
        vmax = dist / (total - acc) if total > acc else math.inf
        amax = vmax / acc if acc > 0 else math.inf
        return max(vmax, 1e-9), amax

    def _profile_limits(self) -> tuple[float, float]:
        """(max velocity rad/s, max acceleration rad/s^2) of the profile; inf where unlimited."""
        vmax = self.no_load_rad_s
        amax = math.inf
        if self.p2:
            pv = self.get("Profile_Velocity")
            pa = self.get("Profile_Acceleration")
            if self.get("Drive_Mode") & 4:  # time-based profile: Profile_Velocity is the move time in ms
                return vmax, amax
            if pv > 0:
                vmax = min(vmax, pv * self.table.rad_s_per_velocity_unit)
            if pa > 0:
                amax = pa * self.table.acceleration_unit_rad_s2
        else:
            sp = self.get("Moving_Speed")
            if sp > 0:
                vmax = min(vmax, (sp & 0x3FF) * self.table.rad_s_per_velocity_unit)
            if self.has("Goal_Acceleration") and self.get("Goal_Acceleration") > 0:
                amax = self.get("Goal_Acceleration") * self.table.acceleration_unit_rad_s2
        return vmax, amax

    def feedforward_share(self) -> float:
        """Share of the profile's desired velocity the position loop feeds forward (Feedforward_1st_Gain).

        The firmware adds ``reg / 4 * v_desired`` (Velocity units) to its PWM; on the torque-speed line
        PWM 885 (100 %) runs the shaft at the no-load speed, so that term alone drives the shaft at
        ``reg / 4 * v0_units / 885`` of the desired velocity: the share of the back-EMF lag it removes
        (``embody.servo.profile`` derives the register from the same relation; validation's
        ``velocity_feedforward``). 0 without the register (Protocol 1.0)."""
        if not self.has("Feedforward_1st_Gain"):
            return 0.0
        reg = self.get("Feedforward_1st_Gain")
        v0_units = self.no_load_rad_s / self.table.rad_s_per_velocity_unit
        return max(0.0, min(1.5, reg / 4.0 * v0_units / self.table.pwm_full))

    def _tau(self) -> float:
        kp = self.get("Position_P_Gain") if self.has("Position_P_Gain") else (
            self.get("P_Gain") * 25 if self.has("P_Gain") else 800)
        return 0.02 * 800.0 / max(kp, 1)

    def advance(self, now: float) -> None:
        """Integrate the motion model up to ``now``."""
        if now <= self.t:
            return
        while self.t < now:
            if self._quiescent():
                self._rest_until(now)
                return
            dt = min(MAX_STEP, now - self.t)
            self._step(self.t + dt, dt)
            self.t += dt

    def at_rest(self) -> bool:
        """Whether time alone changes nothing but what :meth:`advance` works out in one step (the bus
        need not wake up to catch this servo up)."""
        return self._quiescent()

    def _quiescent(self) -> bool:
        """Nothing but temperature can change: at rest on target (or torque off), no simulator."""
        if self.external_angle is not None or self.velocity != 0.0 or self._stall_time:
            return False
        p = self._profile
        return p.vel == 0.0 and p.pos == self._target and abs(self.angle - p.pos) < 1e-9

    def _rest_until(self, now: float) -> None:
        c = self.cfg()
        if c["torque"] and 0 < c["wd"] <= 127 and not self.watchdog_expired \
                and now - self.last_rx > c["wd"] * 0.020:
            self.watchdog_expired = True
            self.set("Bus_Watchdog", -1)
            self._cfg = None
        dt = now - self.t
        self.angle = self._profile.pos
        self.current_ma = 0.0
        self.temperature += (AMBIENT_C - self.temperature) * (1.0 - math.exp(-dt / 300.0))
        self.t = now
        self._check_limits(self.cfg())

    def _step(self, t: float, dt: float) -> None:
        c = self.cfg()
        wd = c["wd"]
        if c["torque"] and 0 < wd <= 127 and not self.watchdog_expired and t - self.last_rx > wd * 0.020:
            self.watchdog_expired = True
            self.set("Bus_Watchdog", -1)
            self._cfg = None
            self._hold_here()
            c = self.cfg()
        active = c["torque"] and not self.watchdog_expired
        prev_angle, prev_vel = self.angle, self.velocity
        stall = c["stall"]
        if active:
            mode = c["mode"]
            vmax, amax = c["vmax"], c["amax"]
            if self._time_limits is not None:
                vmax, amax = min(vmax, self._time_limits[0]), self._time_limits[1]
            p = self._profile
            if mode in (3, 4, 5):
                err = self._target - p.pos
                # trapezoid: never faster than what still allows stopping at the target
                v_stop = math.sqrt(2 * amax * abs(err)) if amax != math.inf else math.inf
                v_des = math.copysign(min(vmax, v_stop, abs(err) / dt), err)
                if amax != math.inf:
                    p.vel += max(-amax * dt, min(amax * dt, v_des - p.vel))
                else:
                    p.vel = v_des
                p.pos += p.vel * dt
                if (err >= 0 and p.pos >= self._target) or (err <= 0 and p.pos <= self._target):
                    if abs(p.vel) <= (amax * dt if amax != math.inf else math.inf) or err == 0:
                        p.pos, p.vel = self._target, 0.0
                    else:
                        p.pos = self._target
            elif mode == 1:
                goal_v = self.get("Goal_Velocity") * self.table.rad_s_per_velocity_unit
                goal_v = max(-vmax, min(vmax, goal_v))
                if amax != math.inf:
                    p.vel += max(-amax * dt, min(amax * dt, goal_v - p.vel))
                else:
                    p.vel = goal_v
                p.pos += p.vel * dt
                self._target = p.pos
            else:
                p.vel = 0.0
                self._target = p.pos
            if self.external_angle is None:
                # first-order lag behind the profile, less what the velocity feedforward leads away
                step = (p.pos - self.angle) * (1.0 - math.exp(-dt / c["tau"])) + c["ff"] * p.vel * dt
                cap = c["no_load"] * dt
                step = max(-cap, min(cap, step))
                self.angle += step
                if abs(p.pos - self.angle) < 1e-6 and p.vel == 0.0:
                    self.angle = p.pos  # settled (encoder resolution is 1.5e-3 rad)
        else:
            self._profile = _Profile(self.angle, 0.0)
            self._target = self.angle
        if self.external_angle is not None:
            self.angle = self.external_angle
        self.velocity = (self.angle - prev_angle) / dt
        accel = (self.velocity - prev_vel) / dt
        if active:
            err = self._profile.pos - self.angle
            cur = 4.0 * stall * err + 0.002 * stall * accel
            if abs(self.velocity) > 1e-3:
                cur += math.copysign(40.0, self.velocity)
            self.current_ma = max(-stall, min(stall, cur))
        else:
            self.current_ma = 0.0
        # thermal model: heating ~ I^2 (70 K above ambient at stall), time constant 5 min
        heat = 70.0 * (self.current_ma / stall) ** 2
        self.temperature += (AMBIENT_C + heat - self.temperature) * (dt / 300.0)
        if active and abs(self.current_ma) >= 0.99 * stall:
            self._stall_time += dt
            if self._stall_time > 1.0 and not self.hardware_error & T.HW_OVERLOAD:
                self._set_hw(self.hardware_error | T.HW_OVERLOAD)
        else:
            self._stall_time = 0.0
        self._check_limits(c)

    def _check_limits(self, c: dict) -> None:
        """Temperature and supply voltage against their limits: the firmware's alarms."""
        if self.temperature > c["temp_limit"] and not self.hardware_error & T.HW_OVERHEATING:
            self._set_hw(self.hardware_error | T.HW_OVERHEATING)
        if not c["vmin"] <= self.supply_v <= c["vmax_lim"] and not self.hardware_error & T.HW_INPUT_VOLTAGE:
            self._set_hw(self.hardware_error | T.HW_INPUT_VOLTAGE)

    def _publish(self, t: float) -> None:
        """Write the present-state registers from the model (only what changed since the last time)."""
        tab = self.table
        if self.has("Realtime_Tick"):
            self.set("Realtime_Tick", int((t - self.t0) * 1000) % 32768)
        key = (self.angle, self.velocity, self.current_ma, round(self.temperature), self._profile.pos,
               self._profile.vel, self._target, self.registered is not None, self.supply_v, self._cfg is None)
        if key == self._last_pub:
            return
        self._last_pub = key
        pos_ticks = round(self.angle_to_ticks(self.angle))
        vel_units = round(self._sign() * self.velocity / tab.rad_s_per_velocity_unit)
        if self.p2:
            self.set("Present_Position", pos_ticks)
            self.set("Present_Velocity", vel_units)
            self.set("Position_Trajectory", round(self.angle_to_ticks(self._profile.pos)))
            self.set("Velocity_Trajectory",
                     round(self._sign() * self._profile.vel / tab.rad_s_per_velocity_unit))
            if tab.current_unit_ma:
                self.set("Present_Current", round(self._sign() * self.current_ma / tab.current_unit_ma))
            else:
                self.set("Present_Load", round(self._sign() * 1000.0 * self.current_ma / self.stall_ma))
            self.set("Present_PWM", round(tab.pwm_full * self.current_ma / self.stall_ma))
            self.set("Present_Input_Voltage", round(self.supply_v * 10))
            self.set("Present_Temperature", round(self.temperature))
            moving = abs(self.velocity) > self.get("Moving_Threshold") * tab.rad_s_per_velocity_unit
            self.set("Moving", int(moving))
            in_pos = abs(self._target - self.angle) < 4 * tab.rad_per_tick
            profiling = abs(self._target - self._profile.pos) > 1e-9 or abs(self._profile.vel) > 1e-9
            following = abs(self._profile.pos - self.angle) > 0.1
            self.set("Moving_Status", int(in_pos) | (int(profiling) << 1) | (int(following) << 3))
            self.set("Registered_Instruction", int(self.registered is not None))
        else:
            self.set("Present_Position", max(0, min(tab.position_max, pos_ticks)))
            speed = abs(vel_units) & 0x3FF
            self.set("Present_Speed", speed | (0x400 if vel_units < 0 else 0))
            load = min(1023, round(1023 * abs(self.current_ma) / self.stall_ma))
            self.set("Present_Load", load | (0x400 if self.current_ma < 0 else 0))
            self.set("Present_Voltage", round(self.supply_v * 10))
            self.set("Present_Temperature", round(self.temperature))
            self.set("Moving", int(abs(self.velocity) > 0.01))
            self.set("Registered", int(self.registered is not None))
