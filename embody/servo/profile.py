"""What each servo's own trajectory generator does between the streamer's goals, and its feedforward.

Validation (``sim.replay``) assumes the servo follows each goal the way a time-based profile of one
tick does: the desired position moves linearly from the previous goal to the new one during one period
and is not planned to stop there; the position loop adds ``validation.velocity_feedforward`` (a share of
the back-EMF's PWM) times that desired velocity. This module turns that assumption into registers.

**Protocol 2.0 X-series** (Drive_Mode, Profile_*, Feedforward_1st_Gain in the table):

* ``Drive_Mode`` bit 2 = 1: time-based profile. ``Profile_Velocity`` is then the time the desired
  position takes to reach a new goal, in ms, and ``Profile_Acceleration`` the ramp-up time, in ms
  (capped by the firmware at half of Profile_Velocity). A goal written while a profile is still running
  re-plans from the desired position reached so far.
* ``Profile_Velocity = ceil(1000 / rate_hz)`` (34 at 30 Hz): the period rounded *up*, so the profile
  never ends before the next goal (a profile ending 0.3 ms early would stop the desired trajectory, and
  drop the feedforward, once per tick). Re-planning from a point ``delta`` short of the goal leaves a
  steady delay of ``delta`` (< 1 ms), nothing more.
* ``Profile_Acceleration = 0``: a rectangular velocity profile per interval, the linear interpolation the
  replay uses. Any ramp time ``a`` would round each corner and delay the trajectory by ``a / 2``.
* ``Feedforward_1st_Gain`` (register 90): the e-manual's position controller adds
  ``K_FF1st * v_desired`` to the PWM, ``K_FF1st = reg / 4``, ``v_desired`` in Velocity units (0.229 rpm,
  as Velocity_Trajectory reports it), PWM in units of 1/885 of the supply. On the datasheet's torque-speed
  line the back-EMF at speed ``v`` takes ``885 * v / v0`` of PWM (``v0``: no-load speed in Velocity
  units, 46 rpm / 0.229 = 200.9 for the XM430-W350 at 12 V). Cancelling the share ``ff`` of it needs
  ``K_FF1st = ff * 885 / v0``, so ``reg = round(4 * ff * 885 / v0)``: 14 for ff 0.8 (14.1). This is the
  same quantity validation models (``ff`` of the loop's back-EMF lag ``b / kp`` led away), but the
  velocity unit of the controller's feedforward input is not spelled out in the e-manual: confirm on
  the robot (docs/hardware.md, "Feedforward check").

**Protocol 1.0 MX/AX** (Poppy Torso): no time-based profile and no feedforward registers
(validation uses ``velocity_feedforward: 0`` there). ``Moving_Speed`` is the only profile item: it is
set to the joint's max velocity (rounded up to the next unit), a cap the gate already never exceeds, so
the servo does not slow a legal step; ``Goal_Acceleration`` (MX) stays 0 (no acceleration planning).

Profiles are not a safety mechanism: the streamer's last-stage gate bounds every goal whatever the
servo does with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from embody.errors import EmbodyError
from embody.servo import tables as T


class ProfileError(EmbodyError, ValueError):
    """A feedforward share or rate the servos cannot be set up for (exit 2)."""


def profile_time_ms(rate_hz: float) -> int:
    """Profile_Velocity of a time-based profile for goals at ``rate_hz``: the period in ms, rounded up."""
    if not rate_hz > 0:
        raise ProfileError(f"rate must be positive, got {rate_hz}")
    return max(1, min(32767, math.ceil(1000.0 / float(rate_hz) - 1e-9)))


def feedforward_gain(model: str, ff: float) -> int:
    """Feedforward_1st_Gain (raw) that cancels the share ``ff`` (0..1) of the back-EMF (module docstring)."""
    if not (0.0 <= float(ff) <= 1.0) or not math.isfinite(float(ff)):
        raise ProfileError(f"{model}: velocity_feedforward must lie in [0, 1], got {ff}")
    table, v0_units = _no_load_units(model)
    return int(round(4.0 * float(ff) * table.pwm_full / v0_units))


def feedforward_share(model: str, reg: int) -> float:
    """The inverse of :func:`feedforward_gain`: the back-EMF share a register value cancels."""
    table, v0_units = _no_load_units(model)
    return reg / 4.0 * v0_units / table.pwm_full


def _no_load_units(model: str) -> tuple[T.ControlTable, float]:
    """The model's Protocol 2.0 table and its datasheet no-load speed (the catalogue's, at the rated
    voltage: what the back-EMF takes the whole PWM for) in Velocity units."""
    v0 = T.spec(model).no_load_rad_s
    if v0 is None:
        raise ProfileError(f"{model}: no datasheet no-load speed to derive Feedforward_1st_Gain from")
    try:
        table = T.table_for(model, 2.0)
    except KeyError as exc:
        raise ProfileError(f"{model}: no Feedforward_1st_Gain ({exc.args[0]})") from None
    return table, v0 / table.rad_s_per_velocity_unit


@dataclass(frozen=True)
class ProfilePolicy:
    """The profile registers of one servo and a one-line description of them (printed by the CLI)."""

    registers: dict[str, int]
    text: str


def profile_registers(table: T.ControlTable, joint, rate_hz: float, validation) -> ProfilePolicy:
    """Profile (and feedforward) registers for one joint's servo; see the module docstring."""
    if "Profile_Velocity" in table and "Drive_Mode" in table:
        pv = profile_time_ms(rate_hz)
        regs = {"Drive_Mode": table["Drive_Mode"].default | 0x04, "Profile_Velocity": pv,
                "Profile_Acceleration": 0}
        text = f"time-based profile {pv} ms, acceleration 0 ms"
        if "Feedforward_1st_Gain" in table:
            ff = validation.feedforward(joint.name)  # ValidationSettings, checked by the loader
            regs["Feedforward_1st_Gain"] = feedforward_gain(table.model, ff) if ff > 0 else 0
            regs["Feedforward_2nd_Gain"] = 0
            text += f", Feedforward_1st_Gain {regs['Feedforward_1st_Gain']} (velocity feedforward {ff:g})"
        return ProfilePolicy(regs, text)
    if "Moving_Speed" in table:
        unit = table.rad_s_per_velocity_unit
        speed = max(1, min(1023, math.ceil(float(joint.max_velocity) / unit - 1e-9)))
        regs = {"Moving_Speed": speed}
        if "Goal_Acceleration" in table:
            regs["Goal_Acceleration"] = 0
        return ProfilePolicy(regs, f"Moving_Speed {speed} ({speed * unit:.2f} rad/s cap), no feedforward "
                                   "(Protocol 1.0)")
    return ProfilePolicy({}, "no profile registers")


CALIBRATION_SPEED = 0.5  # rad/s: the guided move of `embody calibrate` (a 5 deg move takes 0.17 s)


def slow_move_registers(table: T.ControlTable, drive_mode: int, distance_rad: float,
                        speed_rad_s: float = CALIBRATION_SPEED) -> dict[str, int]:
    """RAM registers that make one lone goal of ``distance_rad`` a gentle move at ``speed_rad_s``.

    Needed because the streamer's profile (one tick, time-based) would make a single step goal a
    full-speed jump, and a power-cycled servo's Profile_Velocity 0 means no profile at all. Works in
    whichever profile mode ``drive_mode`` (the servo's Drive_Mode, EEPROM) selects."""
    speed = max(float(speed_rad_s), 1e-3)
    if "Profile_Velocity" in table:
        if drive_mode & 0x04:  # time-based: the move's duration and ramp time, ms
            total = max(1, min(32767, math.ceil(abs(distance_rad) / speed * 1000.0)))
            return {"Profile_Velocity": total, "Profile_Acceleration": total // 4}
        units = max(1, table.rad_s_to_velocity(speed))
        return {"Profile_Velocity": units, "Profile_Acceleration": 0}
    if "Moving_Speed" in table:
        return {"Moving_Speed": max(1, min(1023, table.rad_s_to_velocity(speed)))}
    return {}
