"""The last-stage safety gate: limits, step size and NaN, counted; properties over random targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from embody.stream.gate import SafetyGate

NAMES = ("a", "b", "c")
LOWER = np.array([-1.0, -0.5, 0.0])
UPPER = np.array([1.0, 0.5, 2.0])
VMAX = np.array([3.0, 1.0, 6.0])
DT = 1 / 30


def gate(start=(0.0, 0.0, 1.0)) -> SafetyGate:
    g = SafetyGate(NAMES, LOWER, UPPER, VMAX, DT)
    g.reset(np.array(start))
    return g


def test_passes_a_reachable_target_unchanged():
    g = gate()
    target = np.array([0.05, -0.01, 1.1])
    assert np.array_equal(g(target), target)
    assert g.clamps == 0


def test_clamps_position_to_limits_and_counts():
    g = gate(start=(0.99, 0.0, 1.0))
    out = g(np.array([1.5, 0.0, 1.0]))
    assert out[0] == 1.0
    assert g.counts["position"].tolist() == [1, 0, 0] and g.clamps == 1


def test_limits_step_to_max_velocity_times_dt():
    g = gate()
    out = g(np.array([1.0, 0.5, 2.0]))  # a jump
    assert np.allclose(np.abs(out - np.array([0.0, 0.0, 1.0])), VMAX * DT)
    assert g.counts["velocity"].tolist() == [1, 1, 1]
    # Repeated, it converges at max velocity without ever stepping further.
    for _ in range(60):
        prev = g.last.copy()
        out = g(np.array([1.0, 0.5, 2.0]))
        assert (np.abs(out - prev) <= VMAX * DT + 1e-12).all()
    assert np.allclose(out, [1.0, 0.5, 2.0])


def test_nan_holds_the_previous_goal():
    g = gate()
    g(np.array([0.05, 0.0, 1.0]))
    out = g(np.array([math.nan, math.inf, 1.0]))
    assert out[0] == 0.05 and out[1] == 0.0
    assert g.counts["nan"].tolist() == [1, 1, 0]


def test_refuses_to_start_outside_limits_or_unknown():
    g = SafetyGate(NAMES, LOWER, UPPER, VMAX, DT)
    with pytest.raises(ValueError, match="a"):
        g.reset(np.array([1.5, 0.0, 1.0]))
    with pytest.raises(ValueError, match="b"):
        g.reset(np.array([0.0, math.nan, 1.0]))
    with pytest.raises(RuntimeError):
        g(np.zeros(3))


def test_rejects_bad_construction_and_shapes():
    with pytest.raises(ValueError, match="lower > upper"):
        SafetyGate(NAMES, UPPER, LOWER, VMAX, DT)
    with pytest.raises(ValueError, match="max_velocity"):
        SafetyGate(NAMES, LOWER, UPPER, np.array([1.0, 0.0, 1.0]), DT)
    with pytest.raises(ValueError, match="expected 3"):
        gate()(np.zeros(4))


finite_or_not = st.one_of(st.floats(-10, 10), st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, (25, 3), elements=finite_or_not))
def test_no_output_ever_breaks_a_rule(targets):
    g = gate()
    prev = g.last.copy()
    for t in targets:
        out = g(t)
        assert np.isfinite(out).all()
        assert (out >= LOWER).all() and (out <= UPPER).all()
        assert (np.abs(out - prev) <= VMAX * DT + 1e-12).all()
        prev = out
