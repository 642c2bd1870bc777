"""The scoring statistics against independent implementations, hand-computed cases and the
reductions in the reference; a null simulation for the seed-aware tests."""

import math

import numpy as np
import pytest
from scipy import stats

from midbench import scoring


def _bh_by_hand(p, q):
    m = len(p)
    order = np.argsort(p)
    passing = [i for i in range(1, m + 1) if p[order[i - 1]] <= i * q / m]
    rejected = np.zeros(m, bool)
    if passing:
        rejected[order[:max(passing)]] = True
    return rejected


@pytest.mark.parametrize("trial", range(40))
def test_benjamini_hochberg_matches_the_step_up_rule_and_scipy(trial):
    rng = np.random.default_rng(trial)
    m = int(rng.integers(1, 60))
    p = np.concatenate([rng.uniform(0, 1, m), rng.uniform(0, 0.01, int(rng.integers(0, 5)))])
    adjusted, rejected = scoring.benjamini_hochberg(p, q=0.2)
    assert np.allclose(adjusted, stats.false_discovery_control(p, method="bh"))
    assert (rejected == _bh_by_hand(p, 0.2)).all()


def test_seed_rank_test_hand_computed_cases():
    # x holds the two largest of four: 1 of the C(4, 2) = 6 assignments is as extreme
    assert scoring.seed_rank_test([3, 4], [1, 2]) == pytest.approx(1 / 6)
    assert scoring.seed_rank_test([1, 2], [3, 4]) == pytest.approx(1.0)
    # ties: mid-ranks 1, 3, 3, 3; x = {3, 3} sums to 6, and 3 of the 6 assignments reach 6
    assert scoring.seed_rank_test([2, 2], [1, 2]) == pytest.approx(0.5)
    assert scoring.min_seed_test_p(3, 3) == pytest.approx(0.05)
    assert scoring.min_seed_test_p(5, 5) == pytest.approx(1 / 252)


def test_seed_rank_test_is_exact_mann_whitney_without_ties():
    rng = np.random.default_rng(3)
    for _ in range(10):
        x, y = rng.normal(0.5, 1, 5), rng.normal(0, 1, 6)
        expected = stats.mannwhitneyu(x, y, alternative="greater", method="exact").pvalue
        assert scoring.seed_rank_test(x, y) == pytest.approx(expected)


def test_pooled_mann_whitney_hand_cases():
    assert scoring.pooled_mann_whitney([4, 5, 6], [1, 2, 3]) == pytest.approx(1 / 20)
    assert scoring.pooled_mann_whitney([1, 2, 3], [4, 5, 6]) == pytest.approx(1.0)


def test_datta_satten_with_one_observation_per_cluster_is_the_wilcoxon_rank_sum():
    rng = np.random.default_rng(5)
    x, y = rng.normal(0.3, 1, 7), np.round(rng.normal(0, 1, 9), 1)  # ties in y
    values = np.concatenate([x, y])
    groups = np.r_[np.ones(7), np.zeros(9)]
    s, expected, _ = scoring.datta_satten_statistic(values, np.arange(16), groups)
    assert s * 17 == pytest.approx(stats.rankdata(values)[:7].sum())
    assert expected * 17 == pytest.approx(7 * 17 / 2)  # E[W] = n1 (N + 1) / 2
    # its variance estimate converges to the rank sum's: Z agrees for many clusters
    x, y = rng.normal(0.2, 1, 400), rng.normal(0, 1, 400)
    z, _ = scoring.datta_satten(np.concatenate([x, y]), np.arange(800), np.r_[np.ones(400), np.zeros(400)])
    u = stats.mannwhitneyu(x, y).statistic
    wilcoxon_z = (u - 400 * 400 / 2) / math.sqrt(400 * 400 * 801 / 12)
    assert z == pytest.approx(wilcoxon_z, rel=0.01)


def test_null_simulation_seed_aware_tests_hold_alpha_and_the_pooled_test_does_not():
    rates = scoring.null_rejection_rates(reps=300, seeds=5, episodes=20, correlation=0.5)
    assert rates["seeds"] <= 0.08
    assert rates["datta-satten"] <= 0.12
    assert rates["pooled"] >= 0.25  # one-sided at 5 %: the pooled test rejects a true null far too often


def test_iqm_and_the_stratified_bootstrap_are_reproducible():
    scores = [np.array([1.0, 2.0, 3.0, 4.0, 100.0]), np.array([0.5, 1.5, 2.5])]
    assert scoring.iqm(np.arange(8.0)) == pytest.approx(3.5)  # mean of 2, 3, 4, 5
    a = scoring.stratified_bootstrap_iqm(scores, reps=500, seed=1)
    b = scoring.stratified_bootstrap_iqm(scores, reps=500, seed=1)
    c = scoring.stratified_bootstrap_iqm(scores, reps=500, seed=2)
    assert (a.low, a.high) == (b.low, b.high)
    assert (a.low, a.high) != (c.low, c.high)
    assert a.low <= a.estimate <= a.high
    assert a.estimate == pytest.approx(stats.trim_mean(np.concatenate(scores), 0.25))


def test_relative_reward_calibration_and_interval():
    assert scoring.relative_reward(-4.0, -4.0, -10.0) == pytest.approx(1.0)
    assert scoring.relative_reward(-10.0, -4.0, -10.0) == pytest.approx(0.0)
    assert scoring.relative_reward(2.0, -4.0, -10.0) == pytest.approx(2.0)
    interval = scoring.relative_reward_interval(np.array([2.0, 1.0, 3.0]), np.array([-4.0, -5.0, -3.0]), -10.0)
    assert interval.low <= interval.estimate <= interval.high and not interval.unstable
    near_floor = scoring.relative_reward_interval(np.array([2.0, 1.0]), np.array([-9.99, -10.0, -9.98]), -10.0)
    assert near_floor.unstable


def test_unknown_test_is_refused():
    with pytest.raises(ValueError, match="allowed: seeds, datta-satten, pooled"):
        scoring.compare_agents({0: np.ones(2)}, {0: np.ones(2)}, "t-test")


def test_non_inferiority_is_welch_s_t_on_a_hand_case_and_tost_takes_the_larger_side():
    x, y = np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0])
    se, df = math.sqrt(1 / 3 + 1 / 3), 4.0  # var 1 each; Welch's df is 2 + 2 with equal variances and sizes
    assert scoring.non_inferiority_p(x, y, 1.0) == pytest.approx(stats.t.sf(1.0 / se, df))
    assert scoring.tost_p(x + 0.5, y, 1.0) == pytest.approx(stats.t.sf(0.5 / se, df))  # the upper side binds
    assert scoring.non_inferiority_p([2.0, 2.0], [1.0, 1.0], 0.5) == 0.0  # no spread: exact
    assert scoring.non_inferiority_p([2.0, 2.0], [3.0, 3.0], 0.5) == 1.0
    assert math.isnan(scoring.tost_p([1.0], [1.2], 0.5))  # one seed a side is no evidence
    with pytest.raises(ValueError, match="margin must be positive"):
        scoring.tost_p(x, y, 0.0)


def test_tost_holds_its_level_at_the_margin_and_has_power_inside_it():
    rng = np.random.default_rng(3)
    at_margin = [scoring.tost_p(rng.normal(1.0, 1, 5), rng.normal(0, 1, 5), 1.0) <= 0.05 for _ in range(2000)]
    assert np.mean(at_margin) <= 0.06  # a true difference at the margin is called equivalent at most 5 % of the time
    inside = [scoring.tost_p(rng.normal(0, 1, 10), rng.normal(0, 1, 10), 1.5) <= 0.05 for _ in range(500)]
    assert np.mean(inside) > 0.8


def test_the_seed_bootstrap_difference_is_the_mean_difference_with_an_interval_from_the_seeds():
    x, y = [3.0, 4.0, 5.0, 6.0, 7.0], [1.0, 1.5, 2.0, 2.5, 3.0]
    got = scoring.seed_bootstrap_difference(x, y, seed=1)
    assert got.estimate == pytest.approx(3.0) and got.low < 3.0 < got.high
    assert got == scoring.seed_bootstrap_difference(x, y, seed=1)
    narrow = scoring.seed_bootstrap_difference([5.0] * 5, [2.0] * 5, seed=1)
    assert (narrow.low, narrow.high) == (3.0, 3.0)  # no seed spread, no interval
    wider = scoring.seed_bootstrap_difference([1.0, 3.0, 5.0, 7.0, 9.0], y, seed=1)
    assert wider.high - wider.low > got.high - got.low
