"""The report's statistics: IQM, bootstrap intervals, stratified bootstrap, performance profiles."""

import numpy as np
import pytest
from scipy import stats as scipy_stats

from soarbench.report.stats import (
    bootstrap_mean,
    iqm,
    iqm_weights,
    keyed_rng,
    performance_profile,
    stratified_bootstrap_iqm,
)


def test_iqm_weights_sum_to_one_and_match_trimmed_mean_for_multiples_of_four():
    for n in range(1, 30):
        weights = iqm_weights(n)
        assert weights.sum() == pytest.approx(1.0)
        assert np.all(weights >= 0)
    values = np.random.default_rng(0).normal(size=40)
    assert iqm(values) == pytest.approx(scipy_stats.trim_mean(values, 0.25))


def test_iqm_small_samples_and_outliers():
    assert iqm([3.0]) == 3.0
    assert iqm([1.0, 3.0]) == 2.0
    # five values: the middle three, the two neighbours of the median at 0.3 each
    assert iqm([0.0, 1.0, 2.0, 3.0, 100.0]) == pytest.approx(0.3 * 1 + 0.4 * 2 + 0.3 * 3)
    assert iqm([1.0, 2.0, 3.0, 4.0, -1e9, 1e9, 2.5, 3.5]) == pytest.approx(np.mean([2.0, 2.5, 3.0, 3.5]))
    assert np.isnan(iqm([np.nan]))


def test_bootstrap_mean_is_seeded_and_brackets_the_mean():
    values = np.random.default_rng(1).normal(10.0, 2.0, size=50)
    a = bootstrap_mean(values, keyed_rng("x"))
    b = bootstrap_mean(values, keyed_rng("x"))
    assert a == b
    assert a.low < a.point < a.high
    assert a.point == pytest.approx(values.mean())
    # ~ mean +- 1.96 sigma / sqrt(n)
    assert a.high - a.low == pytest.approx(2 * 1.96 * values.std(ddof=1) / np.sqrt(50), rel=0.2)
    assert bootstrap_mean([np.nan], keyed_rng("x")) is None
    single = bootstrap_mean([5.0], keyed_rng("x"))
    assert single.degenerate and single.point == 5.0


def test_keyed_rng_differs_between_keys():
    assert keyed_rng("a", 1).random() != keyed_rng("a", 2).random()
    assert keyed_rng("a", 1).random() == keyed_rng("a", 1).random()


def test_stratified_bootstrap_keeps_strata_and_is_degenerate_with_one_run_each():
    one_run_each = [[0.1], [0.5], [0.9], [0.3]]
    estimate = stratified_bootstrap_iqm(one_run_each, keyed_rng("s"))
    assert estimate.degenerate and estimate.point == pytest.approx(iqm([0.1, 0.5, 0.9, 0.3]))
    rng = np.random.default_rng(3)
    strata = [rng.normal(loc, 0.1, size=5) for loc in (0.0, 1.0, 2.0)]
    estimate = stratified_bootstrap_iqm(strata, keyed_rng("s"))
    assert estimate.low < estimate.point < estimate.high
    assert estimate.n == 15
    # resampling within strata keeps each scenario's weight: the interval stays near the middle
    # stratum (an unstratified bootstrap of 15 runs could draw all from one scenario)
    assert 0.7 < estimate.low and estimate.high < 1.3
    assert stratified_bootstrap_iqm([[], [np.nan]], keyed_rng("s")) is None


def test_performance_profile_counts_strictly_greater():
    fractions = performance_profile([0.0, 0.5, 1.0, 1.0], np.array([-1.0, 0.0, 0.5, 0.99, 1.0]))
    assert fractions.tolist() == [1.0, 0.75, 0.5, 0.5, 0.0]
    assert np.all(np.isnan(performance_profile([], np.array([0.0]))))
