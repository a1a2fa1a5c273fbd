"""Calibration: zero offsets recorded in the zero pose, directions checked by a small guided move.

A calibration file is plain YAML that a robot YAML points to (``calibration: op3.calibration.yaml``);
``embody.robot`` applies it over the joints' ``zero_offset``/``direction``. Angles are in degrees like the
robot YAML::

    robot: op3
    written: 2026-01-01T12:00:00Z by embody calibrate on /dev/ttyUSB0
    joints:
      r_sho_pitch: {zero_offset: 1.23, direction: 1}

``zero_offset`` follows the servo convention ``servo_angle = direction * joint_angle + zero_offset``: it is
the servo angle (from its centre tick) read while the joint sits at its zero pose.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from embody.errors import CheckFailed, EmbodyError
from embody.yamlconf import Problems, Section, read_yaml_mapping

if TYPE_CHECKING:  # the file format (read by embody.robot) needs neither the bus nor the SDK
    from embody.servo.bus import DynamixelBus
    from embody.servo.units import JointCodec


class CalibrationError(EmbodyError, ValueError):
    """A calibration file that cannot be used (exit 2)."""


@dataclass
class Calibration:
    robot: str
    zero_offset: dict[str, float] = field(default_factory=dict)  # rad
    direction: dict[str, int] = field(default_factory=dict)
    note: str = ""

    def to_yaml(self) -> str:
        joints = {
            name: {"zero_offset": round(math.degrees(off), 4), "direction": int(self.direction.get(name, 1))}
            for name, off in self.zero_offset.items()
        }
        doc = {"robot": self.robot, "written": self.note, "joints": joints}
        return (
            "# embody calibration (degrees); point the robot YAML at it with `calibration: <file>`\n"
            + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
        )


def write_calibration(cal: Calibration, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(cal.to_yaml())
    return path


def read_calibration(path: str | Path) -> Calibration:
    """The one parser of the format: unknown keys, a non-number offset or a direction other than +-1
    are ``CalibrationError`` naming the key path (exit 2)."""
    path = Path(path)
    doc = read_yaml_mapping(path, CalibrationError, "calibration file")
    p = Problems(str(path), CalibrationError)
    top = Section(p, doc)
    cal = Calibration(str(top.raw("robot", "") or ""), note=str(top.raw("written", "") or ""))
    for name, entry in top.items("joints"):
        off = entry.number("zero_offset", required=True, lo=-360.0 * 256, hi=360.0 * 256, unit="deg")
        direction = entry.choice("direction", (1, -1), 1)
        entry.finish()
        if off is not None and direction is not None:
            cal.zero_offset[name] = math.radians(off)
            cal.direction[name] = int(direction)
    if not top.has("joints"):
        p.add("joints", "required: a mapping joint -> {zero_offset: deg, direction: 1|-1}")
    top.finish()
    p.raise_if_any()
    return cal


def check_offsets(robot, offsets: dict[str, float]) -> None:
    """Refuse recorded zero offsets further from the YAML's than each joint's ``max_calibration_offset``
    (a robot not in its zero pose, a servo mounted a spline off): ``CalibrationError``, nothing written."""
    bad = []
    for j in robot.joints:
        if j.name not in offsets:
            continue
        moved = abs(offsets[j.name] - j.nominal_zero_offset)
        if moved > j.max_calibration_offset + 1e-12:
            bad.append(f"{j.name} {math.degrees(offsets[j.name]):+.1f} deg ({math.degrees(moved):.1f} deg "
                       "from "
                       f"the YAML's {math.degrees(j.nominal_zero_offset):g})")
    if bad:
        bound = {round(math.degrees(j.max_calibration_offset), 3) for j in robot.joints}
        limit = f"{bound.pop():g} deg" if len(bound) == 1 else "each joint's bound"
        raise CalibrationError(
            f"{robot.path.name}: zero offsets beyond max_calibration_offset ({limit}): {', '.join(bad)}; "
            "was the robot in its zero pose? nothing written"
        )


def record_zero_offsets(bus: DynamixelBus, codecs: list[JointCodec]) -> dict[str, float]:
    """Servo angle (rad from the centre tick) of every joint now: the zero offsets, if it is in zero pose."""
    state = bus.read_state_retry()
    return {c.name: c.table.tick_to_rad(state.position[c.servo_id]) for c in codecs}


def guided_move(
    bus: DynamixelBus,
    codec: JointCodec,
    move_rad: float,
    settle_s: float = 1.5,
    sleep: Callable[[float], None] = time.sleep,
) -> float:
    """Turn one servo by ``move_rad`` of *joint* angle (sign chosen to stay inside the limits), wait,
    measure, return it to where it was and torque off. Returns the joint-angle change seen (rad)."""
    sid = codec.servo_id
    start_ticks = bus.read_state_retry().position[sid]
    q0 = codec.from_ticks(start_ticks)
    step = move_rad if q0 + move_rad <= codec.upper else -move_rad
    # A gentle profile for this lone step: the streamer leaves a one-tick time-based profile behind
    # (which would make it a full-speed jump) and a power-cycled servo has none at all.
    from embody.servo.profile import slow_move_registers

    drive_mode = bus.read(sid, "Drive_Mode") if "Drive_Mode" in codec.table else 0
    for name, value in slow_move_registers(codec.table, drive_mode, step).items():
        bus.write(sid, name, value)
    bus.write(sid, "Goal_Position", start_ticks)
    bus.write(sid, "Torque_Enable", 1)
    try:
        target = codec.to_ticks(q0 + step)
        bus.write(sid, "Goal_Position", target)
        deadline = time.monotonic() + settle_s
        moved = 0.0
        while time.monotonic() < deadline:
            sleep(0.05)
            now = bus.read_state_retry().position[sid]
            moved = codec.from_ticks(now) - q0
            if abs(moved - step) < math.radians(0.5):
                break
        bus.write(sid, "Goal_Position", start_ticks)
        back = time.monotonic() + settle_s
        while time.monotonic() < back:
            sleep(0.05)
            if abs(bus.read_state_retry().position[sid] - start_ticks) <= 3:
                break
    finally:
        bus.write(sid, "Torque_Enable", 0)
    if abs(moved) < abs(step) / 2:
        raise CheckFailed(
            f"joint {codec.name} (servo {sid}) moved {math.degrees(moved):.1f} deg of a "
            f"{math.degrees(step):.1f} deg guided move: check power, wiring and that nothing blocks it"
        )
    return moved if step > 0 else -moved


def now_note(port: str) -> str:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return f"{stamp} by embody calibrate on {port}"
