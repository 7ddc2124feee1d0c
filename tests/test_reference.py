"""Tests of mares_ea.reference."""

from __future__ import annotations

import numpy as np
import pytest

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
