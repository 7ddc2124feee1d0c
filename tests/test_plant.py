"""Tests of mares_ea.plant."""

from __future__ import annotations

import numpy as np
import pytest

from mares_ea import LinearPlant, augment_integrators, mares


def test_plant_is_immutable_and_copies():
    A = np.eye(2)
    p = LinearPlant(A, np.ones((2, 1)))
    A[0, 0] = 5.0
    assert p.A[0, 0] == 1.0
    with pytest.raises(ValueError):
        p.A[0, 0] = 3.0
    assert p.state_names == ("x0", "x1") and p.input_names == ("u0",)


@pytest.mark.parametrize(
    ("A", "B", "match_"),
    [
        (np.zeros((2, 3)), np.zeros((2, 1)), "square"),
        (np.zeros((2, 2)), np.zeros((3, 1)), "one row per state"),
        (np.zeros(2), np.zeros((2, 1)), "2-D"),
        (np.array([[np.nan]]), np.zeros((1, 1)), "NaN"),
        ([["a"]], np.zeros((1, 1)), "numeric"),
    ],
)
def test_plant_validation(A, B, match_):
    with pytest.raises(ValueError, match=match_):
        LinearPlant(A, B)


def test_names_validation():
    with pytest.raises(ValueError, match="2 names for 1"):
        LinearPlant(np.eye(1), np.ones((1, 1)), state_names=["a", "b"])
    with pytest.raises(ValueError, match="unique"):
        LinearPlant(np.eye(2), np.ones((2, 1)), state_names=["a", "a"])


def test_augment_integrators_structure():
    aug = mares.paper_plant()
    assert aug.state_names == ("u", "w", "q", "theta", "z", "xi_theta", "xi_z")
    assert aug.output_names == ("theta", "z")
    E = np.zeros((2, 7))
    E[0, 3] = E[1, 4] = 1
    assert np.array_equal(aug.E, E)
    assert np.array_equal(aug.A[5:, :], -E)
    assert np.array_equal(aug.G[5:], np.eye(2)) and not aug.G[:5].any()
    assert not aug.B[5:].any()
    assert aug.base == mares.diving_model()


def test_second_order_integrator():
    aug = augment_integrators(mares.diving_model(), {"theta": 1, "z": 2})
    assert aug.state_names[-3:] == ("xi_theta", "xi_z", "xi2_z")
    assert aug.A[7, 6] == 1.0  # xi2_z' = xi_z
    assert not aug.G[7].any()


def test_with_matrices_reaugments():
    aug = mares.paper_plant()
    base = mares.diving_model(mares.MaresParameters(m33=80.0))
    again = aug.with_matrices(base.A, base.B)
    assert again.state_names == aug.state_names
    assert np.array_equal(again.A[:5, :5], base.A)


def test_augment_errors():
    with pytest.raises(ValueError, match="unknown state"):
        augment_integrators(mares.diving_model(), ["depth"])
    with pytest.raises(ValueError, match="already augmented"):
        augment_integrators(mares.paper_plant(), ["z"])
    with pytest.raises(ValueError, match="order"):
        augment_integrators(mares.diving_model(), ["z"], order=3)


def test_with_matrices_keeps_tracked_outputs():
    p = LinearPlant([[-1.0]], [[1.0]], ["x"], E=[[1.0]], G=[[1.0]])
    q = p.with_matrices([[-2.0]], [[1.0]])
    assert q.n_outputs == 1 and q.output_names == ("x",) and q.A[0, 0] == -2.0


def test_a_complex_or_malformed_plant_is_the_packages_error():
    from mares_ea import MaresEaError

    with pytest.raises(MaresEaError, match="A must be real"):
        LinearPlant(np.eye(2) + 1j, np.ones((2, 1)))
    with pytest.raises(MaresEaError, match="A must be square"):
        LinearPlant(np.ones((2, 3)), np.ones((2, 1)))
