"""The study's statistics (pure functions): bootstrap intervals over seeds, Kaplan-Meier summaries
of censored update counts, paired signed-rank tests with Holm's correction, binomial intervals.

Choices, and why:

- **Intervals over seeds by the percentile bootstrap.** The seed is the unit of replication (a
  seed fixes the training tasks, the held-out tasks and every random stream), so intervals
  resample seeds with replacement. The percentile interval of a non-negative statistic
  (a distance, a count of updates, an error) stays non-negative, unlike a t-interval on a few
  skewed values. `RESAMPLES` resamples drawn from a generator seeded with `RANDOM_STATE`, so the
  same seeds always give the same intervals (metrics.json is byte-identical run to run). With
  k seeds there are only C(2k - 1, k) distinct resamples (10 for 3 seeds): the percentile
  interval then understates the uncertainty, which the report says. Fewer than 2 seeds: no
  interval.
- **Every statistic is a function of seed weights.** A resample is a row of counts (how often
  each seed was drawn), so the point estimate is the statistic at weights 1 and the bootstrap
  evaluates it on a (resamples, seeds) weight matrix in one vectorised step. Resampling several
  quantities with the same matrix (scratch and a variant, two methods) resamples them jointly.
- **Censored counts.** A learning run that reached the update cap without a throw within the
  threshold is right-censored: its count is "more than the cap", not the cap. The Kaplan-Meier
  estimate of the survival S(t) = P(T > t) over integer update counts gives the median (the
  smallest t with S(t) <= 1/2; undefined, i.e. beyond the cap, when S stays above 1/2) and the
  restricted mean up to tau, E[min(T, tau)] = sum_{t < tau} S(t). When every censored run stopped
  at tau itself, the restricted mean equals the plain mean with censored runs counted as tau: it
  is a defined quantity (the mean of min(T, tau)), not an estimate of E[T], which it bounds from
  below. Re-censoring at a smaller cap c (counts above c censored at c) shows how a summary moves
  with the cap.
- **Paired tests.** Variants and methods are measured on the same held-out tasks of the same
  seeds. The tasks of one seed share its training set, so their paired differences are not
  independent: the seed is the unit, each seed's mean paired difference is one observation,
  and those are compared with the Wilcoxon signed-rank test (Pratt's treatment of zero
  differences: ranked, then dropped) and Holm's step-down correction across the training-set
  sizes of one comparison (`repro.study.inference.paired_tests`).
- **Shares of seeds** (how many seeds show 2 charts): the Clopper-Pearson exact interval.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = [
    "CONFIDENCE",
    "INTERVAL_METHOD",
    "RANDOM_STATE",
    "RESAMPLES",
    "bootstrap",
    "bootstrap_mean",
    "clopper_pearson",
    "holm",
    "km_histograms",
    "km_summary",
    "percentile_interval",
    "recensor",
    "seed_weights",
    "wilcoxon_p",
]

CONFIDENCE = 0.95
"""Two-sided confidence level of every interval."""

RESAMPLES = 4000
"""Bootstrap resamples of the seeds."""

RANDOM_STATE = 20120626
"""Seed of the bootstrap's generator (fixed: the same seeds always give the same intervals)."""

INTERVAL_METHOD = (
    f"{CONFIDENCE:.0%} percentile bootstrap over seeds ({RESAMPLES} resamples of the seeds with "
    f"replacement, generator seeded {RANDOM_STATE}); none with fewer than 2 seeds"
)
"""How metrics.json's intervals are computed (its ``interval_method``)."""


def seed_weights(k: int, resamples: int = RESAMPLES, seed: int = RANDOM_STATE) -> np.ndarray:
    """(resamples, k) counts of how often each of k seeds is drawn in each bootstrap resample."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, k, size=(resamples, k))
    w = np.zeros((resamples, k))
    np.add.at(w, (np.arange(resamples)[:, None], idx), 1.0)
    return w


def percentile_interval(samples, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The percentile interval of bootstrap `samples`; NaN samples (a statistic undefined in that
    resample) are left out, +-inf kept (an unbounded end is returned as inf)."""
    s = np.asarray(samples, dtype=float)
    s = np.sort(s[~np.isnan(s)])
    if s.size == 0:
        return math.nan, math.nan
    a = (1 - confidence) / 2
    if np.all(np.isfinite(s)):
        lo, hi = np.quantile(s, a), np.quantile(s, 1 - a)
    else:  # interpolating towards an infinite end gives nan: take the order statistics
        lo, hi = np.quantile(s, a, method="lower"), np.quantile(s, 1 - a, method="higher")
    return float(lo), float(hi)


def bootstrap(
    statistic: Callable[[np.ndarray], np.ndarray], k: int, confidence: float = CONFIDENCE
) -> tuple[float, float, float]:
    """(estimate, low, high) of a statistic of k seeds.

    `statistic` maps a (m, k) matrix of seed weights to m values; the estimate is its value at
    weights 1, the interval the percentile interval over `seed_weights` resamples. Fewer than 2
    seeds: (estimate, nan, nan).
    """
    if k == 0:
        return math.nan, math.nan, math.nan
    est = float(statistic(np.ones((1, k)))[0])
    if k < 2:
        return est, math.nan, math.nan
    lo, hi = percentile_interval(statistic(seed_weights(k)), confidence)
    return est, lo, hi


def bootstrap_mean(values, confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """Mean of per-seed values and its percentile-bootstrap interval over seeds (NaN left out)."""
    v = np.asarray(list(values), dtype=float)
    v = v[np.isfinite(v)]
    return bootstrap(lambda w: (w @ v) / w.sum(axis=1), v.size, confidence)


# ----------------------------------------------------------------------------------------------
# Censored counts: Kaplan-Meier


def recensor(counts, censored, cap: int) -> tuple[np.ndarray, np.ndarray]:
    """Counts re-censored at a smaller `cap`: a count above the cap, or censored at or above it,
    becomes "censored at cap" (a success after exactly `cap` updates stays a success: it was
    observed within the cap)."""
    c = np.asarray(counts, dtype=int)
    z = np.asarray(censored, dtype=bool)
    over = (c > cap) | (z & (c >= cap))
    return np.where(over, cap, c), z | over


def km_histograms(per_seed: Sequence[tuple], cap: int) -> tuple[np.ndarray, np.ndarray]:
    """(events, censorings): (k, cap + 1) arrays counting, per seed, the runs that succeeded
    after exactly t updates and the runs censored at t, for t = 0..cap.

    `per_seed`: one (counts, censored) pair of sequences per seed; counts above `cap` are
    re-censored at it (`recensor`)."""
    k = len(per_seed)
    ev = np.zeros((k, cap + 1))
    ce = np.zeros((k, cap + 1))
    for i, (counts, cens) in enumerate(per_seed):
        c, z = recensor(counts, cens, cap)
        np.add.at(ev[i], c[~z], 1.0)
        np.add.at(ce[i], c[z], 1.0)
    return ev, ce


def _km_survival(events: np.ndarray, cens: np.ndarray) -> np.ndarray:
    """S(t) = P(T > t) for t = 0..cap, row by row, from (m, cap + 1) event / censoring counts
    (NaN rows where nothing is at risk at t = 0)."""
    total = events + cens
    at_risk = np.flip(np.cumsum(np.flip(total, axis=-1), axis=-1), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        hazard = np.where(at_risk > 0, events / np.where(at_risk > 0, at_risk, 1.0), 0.0)
    s = np.cumprod(1.0 - hazard, axis=-1)
    return np.where(at_risk[..., :1] > 0, s, np.nan)


def km_summary(events: np.ndarray, cens: np.ndarray, tau: int) -> tuple[np.ndarray, np.ndarray]:
    """(median, restricted mean up to tau) of each row of (m, cap + 1) event / censoring counts.

    The median is the smallest t with S(t) <= 1/2, inf when S stays above 1/2 up to the last
    time observed (the median lies beyond the cap); the restricted mean is sum_{t < tau} S(t).
    """
    s = _km_survival(np.atleast_2d(events), np.atleast_2d(cens))
    below = s <= 0.5
    median = np.where(below.any(axis=1), np.argmax(below, axis=1).astype(float), np.inf)
    median = np.where(np.isnan(s[:, 0]), np.nan, median)
    rmst = s[:, :tau].sum(axis=1)
    rmst = np.where(np.isnan(s[:, 0]), np.nan, rmst)
    return median, rmst


# ----------------------------------------------------------------------------------------------
# Paired comparisons


def wilcoxon_p(diffs) -> float | None:
    """Two-sided p-value of the Wilcoxon signed-rank test of paired differences (Pratt's zero
    handling); 1 when every difference is 0, None without any pair."""
    from scipy import stats

    d = np.asarray(diffs, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return None
    if not np.any(d != 0):
        return 1.0
    return float(stats.wilcoxon(d, zero_method="pratt").pvalue)


def holm(pvalues: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjusted p-values (None stays None and is not counted)."""
    idx = [i for i, p in enumerate(pvalues) if p is not None]
    m = len(idx)
    out: list[float | None] = [None] * len(pvalues)
    running = 0.0
    for rank, i in enumerate(sorted(idx, key=lambda j: pvalues[j])):  # type: ignore[arg-type,return-value]
        p = pvalues[i]
        assert p is not None
        running = max(running, min(1.0, (m - rank) * p))
        out[i] = running
    return out


def clopper_pearson(x: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial share x / n; (nan, nan) when n = 0."""
    from scipy import stats

    if n == 0:
        return math.nan, math.nan
    a = (1 - confidence) / 2
    lo = 0.0 if x == 0 else float(stats.beta.ppf(a, x, n - x + 1))
    hi = 1.0 if x == n else float(stats.beta.ppf(1 - a, x + 1, n - x))
    return lo, hi
