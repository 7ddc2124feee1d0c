"""Tests of mares_ea.reference."""

from __future__ import annotations

import numpy as np
import pytest

import mares_ea
from mares_ea import Reference


def test_step_limits():
    r = Reference.step(2.0, 3.0, initial=1.0)
    assert r(2.0) == 4.0 and r(2.0, "left") == 1.0
    assert np.array_equal(r([0.0, 5.0]), [1.0, 4.0])


def test_ramp_with_and_without_end():
    assert Reference.ramp(1.0, -2.0, end=3.0)([0.0, 2.0, 3.0, 10.0]).tolist() == [0, -2, -4, -4]
    assert Reference.ramp(1.0, 0.5)(11.0) == 5.0


def test_sum_scale_and_slope_scenario():
    r = 2 * Reference.step(1.0, 1.0) - Reference.ramp(0.0, 1.0, end=1.0) + 0.5
    assert r(0.5) == pytest.approx(0.0)
    assert r(1.0) == pytest.approx(1.5)


def test_a_number_minus_a_reference_and_a_reference_over_a_number():
    r = Reference.step(1.0, 2.0) + Reference.ramp(0.0, 0.5, end=4.0)
    t = np.linspace(0.0, 6.0, 61)
    np.testing.assert_allclose((1 - r)(t), 1 - r(t), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose((r / 4)(t), r(t) / 4, rtol=1e-15, atol=1e-15)
    for divisor in (0, 1e-320):
        with pytest.raises(mares_ea.MaresEaError, match="cannot divide a reference by"):
            r / divisor
    with pytest.raises(mares_ea.MaresEaError, match="divisor must be finite"):
        r / 2**1100
    with pytest.raises(TypeError, match=r"unsupported operand type.*-"):
        "1" - r


def test_piecewise_linear_with_jump():
    r = Reference.piecewise_linear([0, 5, 5, 10], [0, 1, 3, 3])
    assert r(2.5) == 0.5 and r(5.0, "left") == 1.0 and r(5.0) == 3.0


def test_sampled_is_linear_between_samples():
    t = np.arange(4) * 0.1
    r = Reference.sampled(t, [0.0, 1.0, 0.0, 2.0])
    assert r(0.05) == pytest.approx(0.5)


@pytest.mark.parametrize(
    "build",
    [
        lambda: Reference.step(np.nan, 1.0),
        lambda: Reference.ramp(2.0, 1.0, end=1.0),
        lambda: Reference.piecewise_linear([1, 0], [0, 0]),
        lambda: Reference.piecewise_linear([0, 1], [0]),
        lambda: Reference.piecewise_linear([0, 0, 0], [0, 1, 2]),
        lambda: Reference.sampled([0, 0], [1, 1]),
    ],
)
def test_invalid_references(build):
    with pytest.raises(ValueError):
        build()


def test_breakpoints_are_every_components_times_sorted_once():
    r = Reference.ramp(5.0, 1.0, end=20.0) + Reference.step(1.0, 1.0) + Reference.step(5.0, 2.0)
    assert r.breakpoints == (1.0, 5.0, 20.0)
    assert (3 * r).breakpoints == r.breakpoints
    assert Reference.constant(2.0).breakpoints == (0.0,)


def test_sample_end_survives_algebra_and_is_the_earliest():
    a = Reference.sampled([0.0, 1.0, 4.0], [0.0, 1.0, 2.0])
    b = Reference.sampled([0.0, 6.0], [1.0, 1.0])
    assert a.sample_end == 4.0 and b.sample_end == 6.0
    assert (2 * a).sample_end == 4.0 and (-a).sample_end == 4.0
    assert (a + b).sample_end == 4.0 and (b - a).sample_end == 4.0
    assert (Reference.step(1.0, 1.0) + b + 1.0).sample_end == 6.0
    # Equal samples through piecewise_linear are a shape, not data that runs out.
    assert Reference.piecewise_linear([0.0, 4.0], [0.0, 2.0]).sample_end is None
    assert Reference.step(1.0, 1.0).sample_end is None
