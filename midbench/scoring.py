"""The statistics of the scoring harness: calibration, rank tests, FDR control, interval estimates.

Each function states its source: the paper; Benjamini & Hochberg 1995; Datta & Satten 2005;
Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice" (rliable).

Seeds are clusters: the episodes of one trained policy share that policy and are correlated, so
the default test compares the per-seed means of the two agents with an exact permutation rank
test (:func:`seed_rank_test`). :func:`datta_satten` uses every episode while treating seeds as
clusters; :func:`pooled_mann_whitney` is the paper's test on pooled episodes, kept for comparison
with the paper and labelled as such: it does not hold its level when seeds differ.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

EXACT_LIMIT = 200_000  # permutations enumerated exactly; beyond, the normal approximation
TESTS = ("seeds", "datta-satten", "pooled")


# --- calibration ----------------------------------------------------------------------------------
def relative_reward(r: np.ndarray | float, r_blind: np.ndarray | float, r_min: float):
    """RR_blind = (r - r_min) / (r_blind - r_min) (paper, Sec. "Reward relative to blind"): blind
    scores 1, above 1 beats blind. Unstable when r_blind is close to r_min; not finite at r_min."""
    with np.errstate(divide="ignore", invalid="ignore"):  # callers flag it (compare: "unstable")
        return (np.asarray(r, float) - r_min) / (np.asarray(r_blind, float) - r_min)


@dataclass
class Interval:
    estimate: float
    low: float
    high: float
    unstable: bool = False  # the denominator's interval comes near zero


def relative_reward_interval(agent_seed_means: np.ndarray, blind_seed_means: np.ndarray, r_min: float,
                             reps: int = 2000, seed: int | list[int] = 0, level: float = 0.95) -> Interval:
    """RR_blind of the mean return over seeds, with a percentile bootstrap interval that resamples
    the seeds of the agent and of blind independently (seeds are the independent units). ``seed``
    is anything ``numpy.random.default_rng`` takes."""
    rng = np.random.default_rng(seed)
    agent = np.asarray(agent_seed_means, float)
    blind = np.asarray(blind_seed_means, float)
    agent_boot = agent[rng.integers(len(agent), size=(reps, len(agent)))].mean(1)
    blind_boot = blind[rng.integers(len(blind), size=(reps, len(blind)))].mean(1)
    denominator = blind_boot - r_min
    spread = max(abs(r_min), float(np.abs(blind - r_min).max()), 1e-9)
    unstable = bool(np.quantile(denominator, (1 - level) / 2) <= 0.05 * spread)
    ratios = (agent_boot - r_min) / np.where(np.abs(denominator) < 1e-12, np.nan, denominator)
    defined = ratios[~np.isnan(ratios)]  # none where blind is at r_min in every resample
    low, high = np.quantile(defined, [(1 - level) / 2, (1 + level) / 2]) if defined.size else (math.nan, math.nan)
    return Interval(float(relative_reward(agent.mean(), blind.mean(), r_min)), float(low), float(high), unstable)


# --- multiple comparisons -------------------------------------------------------------------------
def benjamini_hochberg(p_values, q: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """(adjusted p-values, rejected) by Benjamini & Hochberg (1995): reject the k smallest where k
    is the largest i with p_(i) <= i q / m; adjusted q_(i) = min_{j >= i} min(1, m p_(j) / j)."""
    p = np.asarray(p_values, float)
    m = len(p)
    if m == 0:
        return p.copy(), np.zeros(0, bool)
    order = np.argsort(p, kind="stable")
    scaled = p[order] * m / np.arange(1, m + 1)
    adjusted_sorted = np.minimum(1.0, np.minimum.accumulate(scaled[::-1])[::-1])
    adjusted = np.empty(m)
    adjusted[order] = adjusted_sorted
    return adjusted, adjusted <= q


# --- rank tests -----------------------------------------------------------------------------------
def seed_rank_test(x_seed_means, y_seed_means) -> float:
    """One-sided p-value that x tends to exceed y: the Wilcoxon rank sum of x's seed means (mid-ranks
    for ties) against its exact permutation distribution over the assignments of seeds to the two
    agents (normal approximation beyond :data:`EXACT_LIMIT` assignments)."""
    x, y = np.asarray(x_seed_means, float), np.asarray(y_seed_means, float)
    n, m = len(x), len(y)
    if math.comb(n + m, n) > EXACT_LIMIT:
        return float(stats.mannwhitneyu(x, y, alternative="greater", method="asymptotic").pvalue)
    ranks = stats.rankdata(np.concatenate([x, y]))
    observed = ranks[:n].sum()
    sums = np.array([ranks[list(c)].sum() for c in itertools.combinations(range(n + m), n)])
    return float(np.mean(sums >= observed - 1e-9))


def min_seed_test_p(n: int, m: int) -> float:
    """The smallest p-value :func:`seed_rank_test` can give with n and m seeds: 1 / C(n + m, n)."""
    return 1.0 / math.comb(n + m, n)


def pooled_mann_whitney(x, y) -> float:
    """The paper's test: one-sided Mann-Whitney U on pooled episodes (x greater). Exact only for
    small samples without ties; with ties, a permutation method for fewer than 10 values
    (scipy's advice); otherwise the tie-corrected normal approximation. Ignores seeds."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ties = len(np.unique(np.concatenate([x, y]))) < len(x) + len(y)
    if min(len(x), len(y)) < 10:
        method = stats.PermutationMethod(n_resamples=9999, random_state=0) if ties else "exact"
    else:
        method = "asymptotic"
    return float(stats.mannwhitneyu(x, y, alternative="greater", method=method).pvalue)


def _mid_ecdf(sample: np.ndarray, points: np.ndarray) -> np.ndarray:
    """F(x) = (1/n) sum_l [1(X_l < x) + 1/2 1(X_l = x)] at each point."""
    s = np.sort(sample)
    below = np.searchsorted(s, points, side="left")
    at_or_below = np.searchsorted(s, points, side="right")
    return (below + 0.5 * (at_or_below - below)) / len(s)


def datta_satten_statistic(values, clusters, groups) -> tuple[float, float, float]:
    """(S, E[S], Var S) of the Datta & Satten (2005) clustered rank sum (formulas in the reference).
    With one observation per cluster, S (M + 1) is the Wilcoxon rank sum of group 1."""
    values, clusters, groups = np.asarray(values, float), np.asarray(clusters), np.asarray(groups, int)
    ids = list(dict.fromkeys(clusters.tolist()))
    members = [clusters == c for c in ids]
    M = len(ids)
    n = np.array([m.sum() for m in members], float)
    n1 = np.array([groups[m].sum() for m in members], float)
    # F~(X_ik) = sum over the other clusters of their mid-ECDF at X_ik
    per_cluster = np.stack([_mid_ecdf(values[m], values) for m in members])  # (M, N)
    own = np.array([ids.index(c) for c in clusters.tolist()])
    f_tilde = per_cluster.sum(0) - per_cluster[own, np.arange(len(values))]
    s = sum(((groups[m] * (1 + f_tilde[m])).sum() / n[i]) for i, m in enumerate(members)) / (M + 1)
    expected = 0.5 * (n1 / n).sum()
    f_hat = _mid_ecdf(values, values)
    a = (n1 / n).sum()
    w = np.array([(((M - 1) * groups[m] - (a - n1[i] / n[i])) * f_hat[m]).sum() / (n[i] * (M + 1))
                  for i, m in enumerate(members)])
    ew = M / (2 * (M + 1)) * (n1 / n - a / M)
    return float(s), float(expected), float(((w - ew) ** 2).sum())


def datta_satten(values, clusters, groups) -> tuple[float, float]:
    """(Z, one-sided p that group 1 exceeds group 0) of the Datta & Satten (2005) clustered rank-sum
    test, seeds as clusters; Z = (S - E[S]) / sqrt(Var S) is asymptotically N(0, 1), so it wants
    about ten clusters or more. With one observation per cluster Z tends to the Wilcoxon rank-sum Z."""
    s, expected, variance = datta_satten_statistic(values, clusters, groups)
    z = (s - expected) / math.sqrt(variance) if variance > 0 else 0.0
    return float(z), float(stats.norm.sf(z))


def compare_agents(x_by_seed: dict, y_by_seed: dict, test: str = "seeds") -> float:
    """One-sided p-value that agent x beats agent y; each maps seed -> per-episode values."""
    if test == "seeds":
        return seed_rank_test([v.mean() for v in x_by_seed.values()], [v.mean() for v in y_by_seed.values()])
    if test == "pooled":
        return pooled_mann_whitney(np.concatenate(list(x_by_seed.values())), np.concatenate(list(y_by_seed.values())))
    if test == "datta-satten":
        values, clusters, groups = [], [], []
        for group, by_seed in ((1, x_by_seed), (0, y_by_seed)):
            for seed, v in by_seed.items():
                values.append(v)
                clusters += [f"{group}:{seed}"] * len(v)
                groups += [group] * len(v)
        return datta_satten(np.concatenate(values), np.array(clusters), np.array(groups))[1]
    raise ValueError(f"test {test!r} is not allowed; allowed: {', '.join(TESTS)}")


# --- interval estimates ---------------------------------------------------------------------------
def iqm(scores) -> float:
    """Interquartile mean: the mean of the middle 50 % (rliable; scipy's trim_mean at 0.25)."""
    return float(stats.trim_mean(np.asarray(scores, float).ravel(), 0.25))


def stratified_bootstrap_iqm(scores_per_task: list[np.ndarray], reps: int = 2000, seed: int | list[int] = 0,
                             level: float = 0.95) -> Interval:
    """IQM over all runs of all tasks with a stratified percentile bootstrap interval (rliable):
    runs (seeds, each already averaged over its episodes) are resampled within each task. Seeded
    here, unlike rliable's ignored ``random_state``."""
    rng = np.random.default_rng(seed)
    samples = [np.asarray(s, float)[rng.integers(len(s), size=(reps, len(s)))] for s in scores_per_task]
    boot = stats.trim_mean(np.concatenate(samples, axis=1), 0.25, axis=1)
    low, high = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return Interval(iqm(np.concatenate([np.ravel(s) for s in scores_per_task])), float(low), float(high))


# --- effect sizes and equivalence ----------------------------------------------------------------
def seed_bootstrap_difference(x_seed_means, y_seed_means, reps: int = 2000, seed: int | list[int] = 0,
                              level: float = 0.95) -> Interval:
    """mean(x) - mean(y) over seeds, with a percentile bootstrap interval that resamples each agent's
    seeds independently (the seeds are the independent units). With 5 seeds a side the percentile
    interval is somewhat too narrow: read it as an effect size's scale, the tests as the evidence."""
    rng = np.random.default_rng(seed)
    x, y = np.asarray(x_seed_means, float), np.asarray(y_seed_means, float)
    boot = (x[rng.integers(len(x), size=(reps, len(x)))].mean(1)
            - y[rng.integers(len(y), size=(reps, len(y)))].mean(1))
    low, high = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return Interval(float(x.mean() - y.mean()), float(low), float(high))


def non_inferiority_p(x_seed_means, y_seed_means, margin: float) -> float:
    """One-sided Welch t-test p-value that mean(x) > mean(y) - margin (x is no worse than y by the
    margin or more); ``margin`` > 0, in the seed means' units; NaN with fewer than two seeds a side."""
    if margin <= 0:
        raise ValueError(f"the margin must be positive, got {margin}")
    x, y = np.asarray(x_seed_means, float), np.asarray(y_seed_means, float)
    if min(len(x), len(y)) < 2:
        return math.nan  # one seed has no spread to test against: no evidence either way
    if np.ptp(x) == 0 and np.ptp(y) == 0:  # no spread: the t statistic is not defined, the answer is exact
        return 0.0 if x[0] > y[0] - margin else 1.0
    with warnings.catch_warnings():  # scipy warns of precision loss when one side has no spread; the p holds
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(stats.ttest_ind(x + margin, y, equal_var=False, alternative="greater").pvalue)


def tost_p(x_seed_means, y_seed_means, margin: float) -> float:
    """Two one-sided tests (Schuirmann 1987) that |mean(x) - mean(y)| < margin, Welch's t on seed
    means: the larger of the two one-sided p-values. Equivalence at ``alpha`` when it is below
    ``alpha``; a p above it says nothing (not "different"); NaN with fewer than two seeds a side."""
    sides = (non_inferiority_p(x_seed_means, y_seed_means, margin),
             non_inferiority_p(y_seed_means, x_seed_means, margin))
    return math.nan if any(map(math.isnan, sides)) else max(sides)


# --- null simulation ------------------------------------------------------------------------------
def null_rejection_rates(reps: int = 300, seeds: int = 5, episodes: int = 20, correlation: float = 0.5,
                         alpha: float = 0.05, seed: int = 11) -> dict[str, float]:
    """How often each test rejects a true null (two identical agents, one-sided at ``alpha``) when
    episodes of a seed share a random seed effect with intra-seed correlation ``correlation``."""
    rng = np.random.default_rng(seed)
    rejections = {test: 0 for test in TESTS}

    def agent():
        effects = rng.normal(0, math.sqrt(correlation), seeds)
        return {s: effects[s] + rng.normal(0, math.sqrt(1 - correlation), episodes) for s in range(seeds)}

    for _ in range(reps):
        x, y = agent(), agent()
        for test in TESTS:
            rejections[test] += compare_agents(x, y, test) <= alpha
    return {test: count / reps for test, count in rejections.items()}
