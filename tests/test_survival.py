"""tools/survival.py: the Kaplan-Meier estimate against hand-computed examples with censoring."""

import importlib.util
import math
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location('survival', ROOT / 'tools' / 'survival.py')
survival = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(survival)


def test_product_limit_by_hand_with_a_censored_run_between_events():
    # t=3: 5 at risk, 1 event -> 4/5; t=5: 4 at risk (5, 5+, 8+, 10), 1 event -> 0.8 * 3/4;
    # t=10: 1 at risk, 1 event -> 0. The censored runs at 5 and 8 leave the curve flat.
    curve = survival.kaplan_meier([3, 5, 5, 8, 10], [True, True, False, False, True])
    assert curve.times.tolist() == [3.0, 5.0, 10.0]
    assert curve.at_risk.tolist() == [5, 4, 1]
    assert curve.events.tolist() == [1, 1, 1]
    np.testing.assert_allclose(curve.survival, [0.8, 0.6, 0.0])
    # The median is where S first reaches 0.5: 10, not the median 5 of the runs that finished.
    assert survival.km_median([3, 5, 5, 8, 10], [True, True, False, False, True]) == 10.0


def test_a_run_censored_at_an_event_time_is_still_at_risk_there():
    # t=2: 3 at risk (2, 2+, 3), 1 event -> 2/3; t=3: 1 at risk -> 0. Dropping the censored
    # run from the risk set at 2 would give S(2) = 1/2 and the median 2 instead of 3.
    curve = survival.kaplan_meier([2, 2, 3], [True, False, True])
    np.testing.assert_allclose(curve.survival, [2 / 3, 0.0])
    assert survival.km_median([2, 2, 3], [True, False, True]) == 3.0


def test_ties_and_a_median_exactly_at_one_half():
    curve = survival.kaplan_meier([1, 2, 2, 3], [True, True, False, True])
    np.testing.assert_allclose(curve.survival, [0.75, 0.5, 0.0])
    assert survival.km_median([1, 2, 2, 3], [True, True, False, True]) == 2.0
    # Two events at one time: d_j = 2 of n_j = 4.
    np.testing.assert_allclose(survival.kaplan_meier([4, 4, 6, 7], [True] * 4).survival,
                               [0.5, 0.25, 0.0])


def test_no_median_while_more_than_half_are_censored():
    assert survival.km_median([1, 4, 4, 4], [True, False, False, False]) is None
    assert survival.km_median([9, 9], [False, False]) is None
    # Without censoring the estimate is the empirical one: S(t) = share of times > t.
    np.testing.assert_allclose(survival.kaplan_meier([1, 2, 3, 4], [True] * 4).survival,
                               [0.75, 0.5, 0.25, 0.0])


def test_censored_before_every_event_only_shrinks_the_risk_set():
    curve = survival.kaplan_meier([2, 5, 5], [False, True, True])
    assert curve.at_risk.tolist() == [2]
    np.testing.assert_allclose(curve.survival, [0.0])


def test_bad_input_is_refused():
    with pytest.raises(ValueError):
        survival.kaplan_meier([1, 2], [True])
    with pytest.raises(ValueError):
        survival.kaplan_meier([1, math.inf], [True, False])


def test_ratio_of_medians_and_its_bootstrap_interval():
    point, (low, high) = survival.bootstrap_ratio(([10, 10, 10], [True] * 3),
                                                  ([2, 2, 2], [True] * 3), draws=50)
    assert point == 5.0 and low == 5.0 and high == 5.0
    # Every slow run censored: no point ratio, and the interval is open above.
    point, (low, high) = survival.bootstrap_ratio(([10, 10, 10], [False] * 3),
                                                  ([2, 3, 4], [True] * 3), draws=50)
    assert point is None and math.isinf(low) and math.isinf(high)
    # Spread: the interval contains the point ratio and is ordered.
    point, (low, high) = survival.bootstrap_ratio(
        ([4, 6, 8, 20, 30], [True, True, True, True, False]), ([1, 2, 3, 4, 5], [True] * 5),
        draws=500, seed=1)
    assert point == 8.0 / 3.0
    assert low <= point <= high
