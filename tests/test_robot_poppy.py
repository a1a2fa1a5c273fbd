"""Poppy Torso's limits against what its servos can reach, and the seam test for every shipped robot.

In position mode an MX-28 reaches ticks 0..4095 (360 deg), an AX-12A 0..1023 (300 deg); through a
joint's ``zero_offset`` and ``direction`` that is an interval of joint angles. Limits reaching past it
are cut by the driver at run time (``JointCodec.narrowed``, with a warning); the shipped YAMLs must not
need that, and must keep the validator's allowed overshoot (``achieved_limit_tolerance_deg``) short of
the seam too, so a servo that overshoots a limit by what validation accepts never wraps past 0/4095.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from embody.robot import load_robot
from embody.servo.tables import table_for
from embody.servo.units import JointCodec

ROBOTS = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "configs" / "robots").glob("*.yaml"))


def _codecs(spec):
    return [JointCodec(j.name, j.servo_id, table_for(j.model, spec.bus.protocol), j.direction, j.zero_offset,
                       j.lower, j.upper) for j in spec.joints]


@pytest.mark.parametrize("robot", ROBOTS)
def test_no_shipped_limits_cross_the_servo_seam(robot):
    spec = load_robot(robot)
    slack = math.radians(spec.validation.achieved_limit_tolerance_deg)
    for c in _codecs(spec):
        c.check_range()  # raises JointRangeError naming the joint
        assert c.narrowed() is c, f"{robot}: {c.name} limits would be cut by the driver"
        lo, hi = c.reachable()
        assert lo <= c.lower - slack and c.upper + slack <= hi, (
            f"{robot}: {c.name} limits [{math.degrees(c.lower):.1f}, {math.degrees(c.upper):.1f}] deg leave "
            f"less than the allowed overshoot to the reachable "
            f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]")


def test_the_seam_check_catches_pypots_own_limits():
    """pypot's angle_limit for l_elbow_y (-140..0) with its -90 deg offset maps past tick 0: the check
    above would fail on it (so it can fail), and the driver would cut it to -90 deg."""
    spec = load_robot("poppy_torso")
    j = spec.joint("l_elbow_y")
    c = JointCodec(j.name, j.servo_id, table_for(j.model, 1.0), j.direction, j.zero_offset,
                   math.radians(-140), j.upper)
    assert c.narrowed() is not c
    assert math.degrees(c.narrowed().lower) == pytest.approx(-90.0, abs=0.1)


def test_poppy_limits_stay_inside_pypot_and_the_mechanical_range():
    """Narrowed, never widened: every limit lies in pypot's angle_limit (poppy_torso.json)."""
    pypot = {"abs_z": (-80, 80), "bust_y": (-46, 23), "bust_x": (-40, 40), "head_z": (-100, 100),
             "head_y": (0, 50), "l_shoulder_y": (-120, 155), "l_shoulder_x": (-105, 110),
             "l_arm_z": (-90, 90), "l_elbow_y": (-140, 0), "r_shoulder_y": (-155, 120),
             "r_shoulder_x": (-110, 105), "r_arm_z": (-90, 90), "r_elbow_y": (0, 147)}
    spec = load_robot("poppy_torso")
    for j in spec.joints:
        lo, hi = pypot[j.name]
        assert lo - 1e-9 <= math.degrees(j.lower) <= math.degrees(j.upper) <= hi + 1e-9, j.name
        assert j.lower <= j.rest <= j.upper, j.name
