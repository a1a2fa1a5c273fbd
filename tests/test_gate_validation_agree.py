"""One velocity limit: a trajectory that passes validation's position and velocity checks is never
changed by the streamer's safety gate (for the OP3 and ToddlerBot, with its gears and the waist
differential), and its servo-side steps stay within each servo's no-load speed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from embody.robot import load_robot
from embody.servo import tables as T
from embody.stream.gate import SafetyGate
from sim.checks import dynamics, limits

ROBOTS = {name: load_robot(name) for name in ("op3", "toddlerbot")}


@st.composite
def trajectories(draw, spec):
    """Random walks at up to (and often exactly at) each joint's max velocity, inside the limits."""
    n, k = len(spec.joints), draw(st.integers(2, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    share = draw(st.sampled_from([0.5, 0.999999999, 1.0]))  # 0.999999999: what retarget's limiter leaves
    start = spec.lower + rng.random(n) * (spec.upper - spec.lower)
    moving = rng.random(n) < draw(st.sampled_from([0.05, 0.3, 1.0]))  # a few joints, or all of them
    steps = rng.choice([-1.0, 1.0], size=(k - 1, n)) * moving * share * spec.max_velocity / spec.rate_hz
    q = np.vstack([start, start + np.cumsum(steps, axis=0)])
    return np.clip(q, spec.lower, spec.upper)


def passes_validation_checks(spec, q) -> bool:
    cfg = spec.validation
    names = spec.joint_names
    return (limits.commanded(q, spec.lower, spec.upper, names).passed
            and dynamics.velocity(q, spec.rate_hz, spec.max_velocity, names, cfg.velocity_factor).passed)


@pytest.mark.parametrize("robot", sorted(ROBOTS))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_trajectory_passing_validation_is_never_clamped_by_the_gate(robot, data):
    spec = ROBOTS[robot]
    q = data.draw(trajectories(spec))
    if not passes_validation_checks(spec, q):
        return  # only what validation lets through matters here
    gate = SafetyGate(spec.joint_names, spec.lower, spec.upper, spec.max_velocity, 1.0 / spec.rate_hz)
    gate.reset(q[0])
    out = np.array([gate(row) for row in q])
    assert gate.clamps == 0, {k: int(v.sum()) for k, v in gate.counts.items()}
    np.testing.assert_array_equal(out, q)
    # The other side of the transmission: no servo asked to turn faster than it can.
    servo = spec.transmission.to_servo(q)
    v0 = np.array([T.spec(j.model).no_load_rad_s or np.inf for j in spec.joints])
    assert (np.abs(np.diff(servo, axis=0)) * spec.rate_hz <= v0 * (1 + 1e-9)).all()


def test_validation_may_be_stricter_than_the_gate_never_laxer(tmp_path):
    """validation.velocity_factor above 1 would pass what the gate clamps: the loader refuses it."""
    from robot_yaml import op3_raw, write_robot

    from embody.robot import RobotSpecError

    raw = op3_raw()
    raw["validation"]["velocity_factor"] = 1.5
    with pytest.raises(RobotSpecError, match=r"validation.velocity_factor"):
        load_robot(write_robot(tmp_path, raw))
    raw["validation"]["velocity_factor"] = 0.8
    assert load_robot(write_robot(tmp_path, raw)).validation.velocity_factor == 0.8
