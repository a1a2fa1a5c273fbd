"""Scriptable faults for the simulated bus: a spec string (``--faults``) and the in-process API.

Spec syntax (full description in docs/servos.md)::

    SPEC  := ITEM ( ("," | ";") ITEM )*
    ITEM  := KIND [ ":" IDS ] [ "=" VALUE ] [ "@" START [ "-" [ END ] ] ]
    IDS   := "all" | ID ( "+" ID )*        ID := integer | integer ".." integer
    START, END := seconds since the bus started (float)

Kinds::

    silent:IDS@T1-T2     the servos drop off the bus (neither act nor answer), back at T2
    late:IDS=MS@T1-T2    replies come MS milliseconds late
    drop:IDS=N@T1-T2     the next N status packets (default 1) of each servo are lost on the wire; the
                         servos still act on the instructions (a reply destroyed by noise)
    crc:IDS@T1-T2        replies carry a wrong CRC / checksum
    length:IDS=N@T1-T2   replies' length field is off by N bytes (default +1)
    garbage=N@T1-T2      N random bytes go on the wire before each reply (default 8)
    hwerror:IDS=BITS@T   at T the Hardware Error Status gets BITS (overload|overheating|voltage|
                         encoder|shock, joined by "|", or an integer); torque drops per Shutdown
    voltage=V@T          at T the supply voltage becomes V volts (outside the limits: input voltage error)
    vanish@T             at T the pty is closed: the port disappears

Without ``@`` a window fault applies from the start for ever; ``@T`` alone means from T on;
instantaneous kinds (hwerror, voltage, vanish) fire once at START (default 0).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from embody.errors import EmbodyError
from embody.servo import tables as T

WINDOW_KINDS = ("silent", "late", "crc", "length", "garbage", "drop")
EVENT_KINDS = ("hwerror", "voltage", "vanish")
KINDS = WINDOW_KINDS + EVENT_KINDS
HW_BITS = {
    "voltage": T.HW_INPUT_VOLTAGE, "input_voltage": T.HW_INPUT_VOLTAGE, "overheating": T.HW_OVERHEATING,
    "encoder": T.HW_MOTOR_ENCODER, "shock": T.HW_ELECTRICAL_SHOCK, "electrical_shock": T.HW_ELECTRICAL_SHOCK,
    "overload": T.HW_OVERLOAD,
}


class FaultSpecError(EmbodyError, ValueError):
    """A ``--faults`` spec that cannot be parsed (exit 2)."""


@dataclass
class Fault:
    """One fault. ``ids`` None = every servo; ``end`` None = for ever."""

    kind: str
    ids: frozenset[int] | None = None
    start: float = 0.0
    end: float | None = None
    value: float | None = None
    fired: bool = False
    dropped: dict[int, int] = field(default_factory=dict)  # drop: status packets lost so far, by servo

    def active(self, t: float) -> bool:
        return self.start <= t and (self.end is None or t < self.end)

    def applies(self, dxl_id: int | None, t: float) -> bool:
        return self.active(t) and (self.ids is None or dxl_id is None or dxl_id in self.ids)


_ITEM = re.compile(
    r"^(?P<kind>[a-z_]+)(?::(?P<ids>[^=@]+))?(?:=(?P<value>[^@]+))?(?:@(?P<start>[^-]+)(?P<dash>-(?P<end>.*))?)?$"
)


def _ids(text: str, item: str) -> frozenset[int] | None:
    text = text.strip()
    if text == "all":
        return None
    out: set[int] = set()
    for part in text.split("+"):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:\.\.(\d+))?", part)
        if not m:
            raise FaultSpecError(f"fault {item!r}: servo ids must be 'all', N, N+M or N..M, got {part!r}")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) else a
        if b < a or b > 252:
            raise FaultSpecError(f"fault {item!r}: bad id range {part!r} (ids are 0..252)")
        out.update(range(a, b + 1))
    return frozenset(out)


def _seconds(text: str, item: str, what: str) -> float:
    try:
        v = float(text.strip().removesuffix("s"))
    except ValueError:
        raise FaultSpecError(f"fault {item!r}: {what} must be seconds, got {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise FaultSpecError(f"fault {item!r}: {what} must be >= 0 seconds, got {text!r}")
    return v


def _hw_bits(text: str, item: str) -> int:
    bits = 0
    for part in text.split("|"):
        part = part.strip().lower()
        if part.isdigit():
            bits |= int(part)
        elif part.startswith("0x"):
            try:
                bits |= int(part, 16)
            except ValueError:
                raise FaultSpecError(f"fault {item!r}: bad bit mask {part!r}") from None
        elif part in HW_BITS:
            bits |= HW_BITS[part]
        else:
            raise FaultSpecError(
                f"fault {item!r}: unknown hardware error {part!r}; "
                f"use {', '.join(sorted(HW_BITS))} or a number"
            )
    if not 0 < bits <= 0xFF:
        raise FaultSpecError(f"fault {item!r}: hardware error bits must be 1..255")
    return bits


def parse_faults(spec: str | None) -> list[Fault]:
    """Parse a ``--faults`` spec; raises :class:`FaultSpecError` naming the bad item."""
    if spec is None or not spec.strip():
        return []
    faults = []
    for raw in re.split(r"[,;]", spec):
        item = raw.strip()
        if not item:
            continue
        m = _ITEM.match(item.replace(" ", ""))
        if not m:
            raise FaultSpecError(f"fault {item!r}: expected KIND[:IDS][=VALUE][@START[-END]]")
        kind = m.group("kind")
        if kind not in KINDS:
            raise FaultSpecError(f"fault {item!r}: unknown kind {kind!r}; known: {', '.join(KINDS)}")
        ids = _ids(m.group("ids"), item) if m.group("ids") else None
        start = _seconds(m.group("start"), item, "start") if m.group("start") else 0.0
        end = None
        if m.group("dash") and m.group("end"):
            end = _seconds(m.group("end"), item, "end")
            if end <= start:
                raise FaultSpecError(f"fault {item!r}: end {end} s is not after start {start} s")
        if kind in EVENT_KINDS and m.group("dash"):
            raise FaultSpecError(f"fault {item!r}: {kind} happens at one time, write {kind}...@T")
        vtext = m.group("value")
        value: float | None = None
        if kind == "late":
            if vtext is None:
                raise FaultSpecError(f"fault {item!r}: late needs a delay, e.g. late:3=20@1-2 (ms)")
            value = _seconds(vtext.removesuffix("ms"), item, "delay") / 1000.0
        elif kind in ("length", "garbage", "drop"):
            default = 8 if kind == "garbage" else 1
            try:
                value = float(int(vtext)) if vtext is not None else float(default)
            except ValueError:
                raise FaultSpecError(f"fault {item!r}: {kind} takes an integer, got {vtext!r}") from None
            if kind == "length" and value == 0 or kind == "garbage" and not 0 < value <= 4096 \
                    or kind == "drop" and value < 1:
                raise FaultSpecError(f"fault {item!r}: {kind} value out of range")
        elif kind == "hwerror":
            if vtext is None:
                raise FaultSpecError(f"fault {item!r}: hwerror needs bits, e.g. hwerror:3=overload@2")
            value = float(_hw_bits(vtext, item))
        elif kind == "voltage":
            if vtext is None:
                raise FaultSpecError(f"fault {item!r}: voltage needs volts, e.g. voltage=9.0@5")
            value = _seconds(vtext.removesuffix("V").removesuffix("v"), item, "voltage")
        elif vtext is not None:
            raise FaultSpecError(f"fault {item!r}: {kind} takes no value")
        if kind in ("garbage", "voltage", "vanish") and ids is not None:
            raise FaultSpecError(f"fault {item!r}: {kind} concerns the whole bus, not servo ids")
        faults.append(Fault(kind, ids, start, end, value))
    return faults


class FaultSet:
    """The active faults of one bus, queried by the bus at reply time."""

    def __init__(self, faults: list[Fault] | None = None) -> None:
        self.faults: list[Fault] = list(faults or [])

    def add(self, fault: Fault) -> Fault:
        self.faults.append(fault)
        return fault

    def remove(self, fault: Fault) -> None:
        if fault in self.faults:
            self.faults.remove(fault)

    def clear(self, kind: str | None = None, dxl_id: int | None = None) -> None:
        keep = []
        for f in self.faults:
            match = (kind is None or f.kind == kind) and (dxl_id is None or f.ids is None or dxl_id in f.ids)
            if match and f.ids is not None and dxl_id is not None and len(f.ids) > 1:
                keep.append(Fault(f.kind, f.ids - {dxl_id}, f.start, f.end, f.value, f.fired))
            elif not match:
                keep.append(f)
        self.faults = keep

    def window(self, kind: str, dxl_id: int | None, t: float) -> Fault | None:
        for f in self.faults:
            if f.kind == kind and f.applies(dxl_id, t):
                return f
        return None

    def silent(self, dxl_id: int, t: float) -> bool:
        return self.window("silent", dxl_id, t) is not None

    def drop(self, ids: tuple[int, ...], t: float) -> bool:
        """Whether a status packet from these servos (a fast read's chain: all of them) is lost; counts
        it against the first ``drop`` fault that still has packets to lose for one of them."""
        for f in self.faults:
            if f.kind != "drop" or not f.active(t):
                continue
            for i in ids:
                if (f.ids is None or i in f.ids) and f.dropped.get(i, 0) < int(f.value or 1):
                    f.dropped[i] = f.dropped.get(i, 0) + 1
                    return True
        return False

    def due_events(self, t: float) -> list[Fault]:
        """Instantaneous faults whose time has come (each returned once)."""
        out = []
        for f in self.faults:
            if f.kind in EVENT_KINDS and not f.fired and f.start <= t:
                f.fired = True
                out.append(f)
        return out

    def next_event_time(self) -> float | None:
        times = [f.start for f in self.faults if f.kind in EVENT_KINDS and not f.fired]
        return min(times) if times else None
