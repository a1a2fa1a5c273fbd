"""Radians <-> ticks per joint: zero offset, direction, the 0/4095 seam, Protocol 1.0 models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from embody.servo.tables import table_for
from embody.servo.units import JointCodec, JointRangeError, decode, encode

XM = table_for("XM430-W350", 2.0)
AX = table_for("AX-12A", 1.0)


def test_centre_and_direction():
    c = JointCodec("j", 1, XM)
    assert c.to_ticks(0.0) == 2048
    assert c.to_ticks(math.pi / 2) == 3072
    r = JointCodec("j", 1, XM, direction=-1)
    assert r.to_ticks(math.pi / 2) == 1024
    assert r.from_ticks(1024) == pytest.approx(math.pi / 2)


def test_zero_offset_is_the_servo_angle_at_joint_zero():
    c = JointCodec("j", 1, XM, zero_offset=0.5)
    assert c.from_ticks(c.to_ticks(0.0)) == pytest.approx(0.0, abs=XM.rad_per_tick)
    assert c.to_ticks(0.0) == XM.rad_to_tick(0.5)


def test_seam_readings_unwrap_near_the_joint_range():
    # A joint living around +pi in servo terms: zero offset pi-0.2, range [-0.1, 0.1].
    c = JointCodec("j", 1, XM, zero_offset=math.pi - 0.15, lower=-0.1, upper=0.1)
    # Just past the seam the servo reads a tick near 0, i.e. -pi + small; the joint is still near +0.15.
    q = c.from_ticks(5)
    assert q == pytest.approx(XM.tick_to_rad(5) - (math.pi - 0.15) + 2 * math.pi)
    assert abs(q) < 0.3


def test_range_across_the_seam_is_refused_with_joint_and_servo():
    c = JointCodec("r_sho_pitch", 7, XM, zero_offset=math.pi - 0.05, lower=-0.5, upper=0.5)
    with pytest.raises(JointRangeError, match=r"r_sho_pitch.*servo 7.*seam"):
        c.check_range()
    JointCodec("ok", 1, XM, lower=-3.0, upper=3.0).check_range()


def test_bad_direction():
    with pytest.raises(JointRangeError, match="direction"):
        JointCodec("j", 1, XM, direction=0)


def test_ax12_300_degrees():
    c = JointCodec("head", 3, AX, lower=-2.5, upper=2.5)
    assert c.to_ticks(0.0) == 512
    assert c.to_ticks(math.radians(150)) == 1023
    assert c.from_ticks(0) == pytest.approx(-math.radians(150), abs=1e-3)
    c.check_range()


def test_encode_decode_by_servo_id_and_missing_is_nan():
    codecs = [JointCodec("a", 3, XM), JointCodec("b", 9, XM, direction=-1)]
    ticks = encode(codecs, np.array([0.1, 0.2]))
    assert set(ticks) == {3, 9}
    back = decode(codecs, {3: ticks[3]})
    assert back[0] == pytest.approx(0.1, abs=XM.rad_per_tick) and math.isnan(back[1])


@given(
    q=st.floats(-3.0, 3.0),
    offset=st.floats(-0.1, 0.1),
    direction=st.sampled_from([1, -1]),
)
def test_round_trip_within_one_tick(q, offset, direction):
    c = JointCodec("j", 1, XM, direction=direction, zero_offset=offset, lower=-3.05, upper=3.05)
    assert abs(c.from_ticks(c.to_ticks(q)) - q) <= XM.rad_per_tick / 2 + 1e-9


def test_limits_beyond_the_seam_are_narrowed_to_the_reachable_part():
    # Poppy's elbow: zero offset -90 deg, limits [-140, 0] deg; the servo reaches servo angles >= -180.
    c = JointCodec("l_elbow_y", 44, XM, zero_offset=math.radians(-90), lower=math.radians(-140), upper=0.0)
    n = c.narrowed()
    assert n.upper == 0.0 and n.lower == pytest.approx(XM.tick_to_rad(0) + math.radians(90))
    n.check_range()
    assert JointCodec("ok", 1, XM, lower=-1.0, upper=1.0).narrowed().lower == -1.0
    far = JointCodec("far", 2, AX, zero_offset=0.0, lower=2.7, upper=3.0)  # AX-12A reaches only +-150 deg
    with pytest.raises(JointRangeError, match="far"):
        far.narrowed()
