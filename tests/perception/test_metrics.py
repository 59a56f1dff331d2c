"""AP with Hungarian matching and chi-square bounds, on cases worked out by hand."""

import numpy as np
import pytest

from conav_drake.perception.metrics import (
    average_precision,
    chi_square_bounds,
    match_count,
    normalised_error_squared,
)


def test_hungarian_matching_is_one_to_one_within_the_radius():
    truth = np.array([[0.0, 0.0], [1.0, 0.0]])
    # Two detections near the first leg: only one may match it; the second is 0.6 m from the other.
    predicted = np.array([[0.05, 0.0], [0.4, 0.0]])
    assert match_count(predicted, truth, 0.3) == 1
    assert match_count(predicted, truth, 0.7) == 2  # the optimal assignment uses both
    assert match_count(np.zeros((0, 2)), truth, 0.3) == 0


def test_perfect_detections_have_ap_one_and_false_positives_lower_it():
    truths = [np.array([[1.0, 0.0]]), np.array([[2.0, 0.5], [2.0, -0.5]])]
    perfect = [(t.copy(), np.full(len(t), 0.9)) for t in truths]
    assert average_precision(perfect, truths, 0.3) == pytest.approx(1.0)
    # A confident false positive ranked above everything caps precision below 1 at all recalls.
    with_false = [(np.r_[t, [[5.0, 5.0]]], np.r_[np.full(len(t), 0.5), 0.99]) for t in truths]
    ap = average_precision(with_false, truths, 0.3)
    assert 0.5 < ap < 1.0
    # A low-scored false positive does not hurt: the envelope keeps the precision of higher thresholds.
    low_false = [(np.r_[t, [[5.0, 5.0]]], np.r_[np.full(len(t), 0.9), 0.01]) for t in truths]
    assert average_precision(low_false, truths, 0.3) == pytest.approx(1.0)


def test_missed_legs_cap_the_recall():
    truths = [np.array([[1.0, 0.0], [3.0, 0.0]])]
    half = [(np.array([[1.0, 0.0]]), np.array([0.9]))]
    assert average_precision(half, truths, 0.3) == pytest.approx(0.5)


def test_chi_square_bounds_and_nees():
    low, high = chi_square_bounds(2, 1)
    assert low == pytest.approx(0.0506, abs=1e-3) and high == pytest.approx(7.378, abs=1e-3)
    low, high = chi_square_bounds(4, 50)
    assert low < 4 < high and high - low < 2
    assert normalised_error_squared(np.array([1.0, 2.0]), np.diag([1.0, 4.0])) == pytest.approx(2.0)
