"""The robot YAML's ``validation:`` and ``monitoring:`` sections as typed, frozen settings.

Parsed once, by the robot loader (``embody.robot``), with every key checked (unknown keys and
out-of-range values are errors naming the key path); validation (``sim.validate``, ``sim.model``,
``sim.render``), the servo profile (``embody.servo.profile``) and the streamer's monitor read the
attributes, never the raw mapping. Each default is written here once.

A leaf: imports nothing of the project except ``embody.errors`` and ``embody.yamlconf``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from embody.errors import EmbodyError
from embody.yamlconf import Problems, Section

#: Check names of ``sim.validate`` (what ``validation.soft_checks`` may name).
CHECK_NAMES = (
    "limits_commanded", "velocity", "acceleration", "held_joints", "stability", "limits_achieved",
    "self_collision", "tracking_max", "tracking_rms", "saturation", "tilt", "feet_contact", "foot_slide",
)


@dataclass(frozen=True)
class CameraSettings:
    """``validation.camera``: the render's free camera (degrees; distance as a share of the default)."""

    azimuth: float = 180.0  # looking along -x: at the front of an x-forward robot
    elevation: float = -12.0
    distance_scale: float = 1.0


@dataclass(frozen=True)
class ValidationSettings:
    """Thresholds of ``embody validate`` (units in the names: deg, mm, s, shares)."""

    settle_s: float = 0.5
    achieved_limit_tolerance_deg: float = 2.0
    velocity_factor: float = 1.0
    acceleration_factor: float = 1.0
    penetration_tolerance_mm: float = 1.0
    tracking_max_deg: float = 15.0
    tracking_rms_deg: float = 5.0
    saturation_share_max: float = 0.05
    saturation_sustained_s: float = 0.1
    #: share 0..1 of the loop's back-EMF lag the servo's velocity feedforward removes: one value, or
    #: per joint (joints not named get 0)
    velocity_feedforward: float | Mapping[str, float] = 0.0
    tilt_max_deg: float = 15.0
    foot_slide_max_mm: float = 15.0
    feet_contact_min_share: float = 0.95
    held_tolerance_deg: float = 1.0
    fps_tolerance: float = 1e-6
    soft_checks: tuple[str, ...] = ("saturation",)
    #: N m/rad of the position servo added to a joint the MJCF has no actuator for (a URDF)
    default_kp: float = 10.0
    #: N m/rad of servo stiffness per unit of the Position P Gain register, where the MJCF's kp were
    #: written from the YAML's gains (ToddlerBot: 1/128, upstream's identified model): validation then
    #: checks every MJCF kp against the gains reflected through the transmission (None: not checked)
    kp_per_p_gain: float | None = None
    camera: CameraSettings = field(default_factory=CameraSettings)

    def feedforward(self, joint: str) -> float:
        """The velocity feedforward share of one joint."""
        ff = self.velocity_feedforward
        return float(ff.get(joint, 0.0)) if isinstance(ff, Mapping) else float(ff)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, CameraSettings):
                v = {g.name: getattr(v, g.name) for g in fields(v)}
            elif isinstance(v, Mapping):
                v = dict(v)
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


#: Upper bounds of what a sane robot file sets (a value beyond is a typo: 150 instead of 15.0).
_DEG_MAX = 180.0


def parse_validation(sec: Section, joint_names: list[str] | None = None) -> ValidationSettings:
    """``validation:`` checked key by key; every problem goes to ``sec.problems``."""
    d = ValidationSettings()
    num = sec.number
    kw: dict[str, Any] = {
        "settle_s": num("settle_s", d.settle_s, lo=0.0, hi=10.0, unit="s"),
        "achieved_limit_tolerance_deg": num("achieved_limit_tolerance_deg", d.achieved_limit_tolerance_deg,
                                            lo=0.0, hi=_DEG_MAX, unit="deg"),
        # At most 1: the streamer's safety gate limits every step to max_velocity / rate, so validation
        # may be stricter than the gate, never laxer (one velocity limit: the joint's max_velocity).
        "velocity_factor": num("velocity_factor", d.velocity_factor, lo=0.0, hi=1.0, lo_open=True),
        "acceleration_factor": num("acceleration_factor", d.acceleration_factor, lo=0.0, hi=10.0,
                                   lo_open=True),
        "penetration_tolerance_mm": num("penetration_tolerance_mm", d.penetration_tolerance_mm, lo=0.0,
                                        hi=100.0, unit="mm"),
        "tracking_max_deg": num("tracking_max_deg", d.tracking_max_deg, lo=0.0, hi=_DEG_MAX, lo_open=True,
                                unit="deg"),
        "tracking_rms_deg": num("tracking_rms_deg", d.tracking_rms_deg, lo=0.0, hi=_DEG_MAX, lo_open=True,
                                unit="deg"),
        "saturation_share_max": num("saturation_share_max", d.saturation_share_max, lo=0.0, hi=1.0),
        "saturation_sustained_s": num("saturation_sustained_s", d.saturation_sustained_s, lo=0.0, hi=10.0,
                                      unit="s"),
        "tilt_max_deg": num("tilt_max_deg", d.tilt_max_deg, lo=0.0, hi=90.0, lo_open=True, unit="deg"),
        "foot_slide_max_mm": num("foot_slide_max_mm", d.foot_slide_max_mm, lo=0.0, hi=1000.0, unit="mm"),
        "feet_contact_min_share": num("feet_contact_min_share", d.feet_contact_min_share, lo=0.0, hi=1.0),
        "held_tolerance_deg": num("held_tolerance_deg", d.held_tolerance_deg, lo=0.0, hi=_DEG_MAX,
                                  unit="deg"),
        "fps_tolerance": num("fps_tolerance", d.fps_tolerance, lo=0.0, hi=0.5),
        "default_kp": num("default_kp", d.default_kp, lo=0.0, hi=1e6, lo_open=True, unit="N m/rad"),
        "kp_per_p_gain": num("kp_per_p_gain", None, lo=0.0, hi=10.0, lo_open=True),
    }
    kw["velocity_feedforward"] = _feedforward(sec, d.velocity_feedforward, joint_names)
    soft = sec.sequence("soft_checks", list(d.soft_checks))
    for i, name in enumerate(soft or []):
        if name not in CHECK_NAMES:
            hint = _hint(str(name), CHECK_NAMES)
            sec.problems.add(f"{sec.key('soft_checks')}[{i}]",
                             f"{name!r} is not a check{hint} (checks: {', '.join(CHECK_NAMES)})")
    kw["soft_checks"] = tuple(str(s) for s in (soft or []) if s in CHECK_NAMES)
    cam = sec.section("camera")
    dc = CameraSettings()
    kw["camera"] = CameraSettings(
        azimuth=cam.number("azimuth", dc.azimuth, lo=-360.0, hi=360.0, unit="deg"),
        elevation=cam.number("elevation", dc.elevation, lo=-90.0, hi=90.0, unit="deg"),
        distance_scale=cam.number("distance_scale", dc.distance_scale, lo=0.0, hi=100.0, lo_open=True),
    )
    cam.finish()
    sec.finish()
    return ValidationSettings(**kw)


def _feedforward(sec: Section, default: float, joint_names: list[str] | None) -> float | dict[str, float]:
    if isinstance(sec.data.get("velocity_feedforward"), Mapping):
        per = sec.section("velocity_feedforward")
        out: dict[str, float] = {}
        for name in list(per.data):
            if joint_names is not None and name not in joint_names:
                per.raw(name)
                per.bad(name, f"unknown key: not a joint of this robot{_hint(str(name), joint_names)}")
                continue
            out[str(name)] = per.number(name, 0.0, lo=0.0, hi=1.0)
        per.finish()
        return out
    return sec.number("velocity_feedforward", default, lo=0.0, hi=1.0)


def _hint(name: str, known) -> str:
    from embody.yamlconf import closest

    c = closest(name, known)
    return f" (did you mean {c!r}?)" if c else ""


@dataclass(frozen=True)
class Thresholds:
    """The streamer's monitoring limits (rad, C, V; the YAML writes degrees): ``monitoring:``."""

    max_tracking_error: float = math.radians(20.0)  # rad between a goal and the position read after it
    tracking_error_ticks: int = 3  # consecutive ticks over max_tracking_error before aborting
    tracking_window_ticks: int = 4  # error = distance to the nearest of the last N goals (servo lag)
    warn_temperature: float = 65.0  # degrees C: logged once per servo
    max_temperature: float = 75.0  # degrees C: abort (the XM430's own Temperature_Limit is 80)
    min_voltage: float = 0.0  # volts, 0 = not checked
    max_voltage: float = math.inf
    max_missed_replies: int = 5  # consecutive reads without a valid reply from one servo
    abort_on_hardware_error: bool = True

    @classmethod
    def from_mapping(cls, data: Mapping | Thresholds | None, source: str = "monitoring",
                     error_cls: type[EmbodyError] = EmbodyError) -> Thresholds:
        """A parsed section as it is, or a raw ``monitoring`` mapping checked like the robot loader does
        (an unknown key or an out-of-range value raises ``error_cls`` naming it)."""
        if isinstance(data, Thresholds):
            return data
        problems = Problems(source, error_cls)
        out = parse_monitoring(Section(problems, data, "monitoring"))
        problems.raise_if_any()
        return out


def parse_monitoring(sec: Section) -> Thresholds:
    """``monitoring:`` checked key by key (degrees, C, V as written there)."""
    d = Thresholds()
    deg = sec.number("tracking_error_deg", math.degrees(d.max_tracking_error), lo=0.0, hi=_DEG_MAX,
                     lo_open=True, unit="deg")
    warn = sec.number("temperature_warn_c", d.warn_temperature, lo=0.0, hi=100.0, unit="C")
    abort = sec.number("temperature_abort_c", d.max_temperature, lo=0.0, hi=100.0, unit="C")
    vmin = sec.number("voltage_min_v", d.min_voltage, lo=0.0, hi=30.0, unit="V")
    vmax = sec.number("voltage_max_v", None, lo=0.0, hi=30.0, lo_open=True, unit="V")
    out = Thresholds(
        max_tracking_error=math.radians(deg),
        tracking_error_ticks=sec.integer("tracking_error_ticks_abort", d.tracking_error_ticks, lo=1, hi=1000),
        tracking_window_ticks=sec.integer("tracking_window_ticks", d.tracking_window_ticks, lo=1, hi=100),
        warn_temperature=warn,
        max_temperature=abort,
        min_voltage=vmin,
        max_voltage=math.inf if vmax is None else vmax,
        max_missed_replies=sec.integer("max_missed_replies", d.max_missed_replies, lo=1, hi=10**9),
        abort_on_hardware_error=sec.boolean("abort_on_hardware_error", d.abort_on_hardware_error),
    )
    if warn > abort:
        sec.bad("temperature_warn_c", f"{warn:g} C is above temperature_abort_c {abort:g} C")
    if vmax is not None and vmin >= vmax:
        sec.bad("voltage_min_v", f"{vmin:g} V is not below voltage_max_v {vmax:g} V")
    sec.finish()
    return out
