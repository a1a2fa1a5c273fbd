"""Properties of the per-frame checks (pure numpy, no simulation): the first bad frame is exact."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from embody.robot import load_robot
from sim.checks import dynamics, limits

SPEC = load_robot("op3")
NAMES = SPEC.joint_names
REST = np.array([SPEC.pose()[n] for n in NAMES])


@settings(max_examples=60, deadline=None)
@given(frame=st.integers(1, 58), joint=st.integers(0, 19), factor=st.floats(1.05, 20))
def test_a_step_is_reported_at_its_frame(frame, joint, factor):
    q = np.tile(REST, (60, 1))
    q[frame:, joint] += factor * SPEC.max_velocity[joint] / 30.0
    c = dynamics.velocity(q, 30.0, SPEC.max_velocity, NAMES, 1.0)
    assert not c.passed and c.first_bad_frame == frame and c.frames == [frame]
    assert c.details["first_bad_joint"] == NAMES[joint]
    assert math.isclose(c.worst, factor, rel_tol=1e-6, abs_tol=1e-5)


@settings(max_examples=60, deadline=None)
@given(frame=st.integers(0, 59), joint=st.integers(0, 19), over=st.floats(0.01, 30), upper=st.booleans())
def test_a_limit_excursion_is_reported_at_its_frame(frame, joint, over, upper):
    q = np.tile(REST, (60, 1))
    edge = SPEC.upper[joint] if upper else SPEC.lower[joint]
    q[frame, joint] = edge + math.radians(over) * (1 if upper else -1)
    c = limits.commanded(q, SPEC.lower, SPEC.upper, NAMES)
    assert not c.passed and c.first_bad_frame == frame and c.details["first_bad_joint"] == NAMES[joint]
    assert math.isclose(c.worst, over, rel_tol=1e-6, abs_tol=1e-5)  # worst is rounded to 6 places


@settings(max_examples=40, deadline=None)
@given(amp=st.floats(0.0, 0.9))
def test_slow_motion_inside_the_limits_passes(amp):
    t = np.arange(90) / 30.0
    mid = (SPEC.lower + SPEC.upper) / 2
    half = (SPEC.upper - SPEC.lower) / 2
    q = mid + amp * half * np.sin(2 * np.pi * 0.05 * t)[:, None]
    assert limits.commanded(q, SPEC.lower, SPEC.upper, NAMES).passed
    assert dynamics.velocity(q, 30.0, SPEC.max_velocity, NAMES, 1.0).passed


@given(angle=st.floats(-3.0, 3.0), joint=st.sampled_from(load_robot("poppy_torso").joints))
def test_servo_convention_round_trips(angle, joint):
    assert math.isclose(joint.from_servo(joint.to_servo(angle)), angle, abs_tol=1e-12)
