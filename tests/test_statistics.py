"""repro.study.statistics on hand-made data: bootstrap intervals over seeds, Kaplan-Meier
summaries of censored counts (checked against scipy.stats.ecdf), paired tests and Holm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from repro.study import statistics as st


def test_seed_weights_are_deterministic_resamples_of_k_seeds():
    w = st.seed_weights(3, resamples=50)
    assert w.shape == (50, 3) and np.all(w.sum(axis=1) == 3)
    assert np.array_equal(w, st.seed_weights(3, resamples=50))
    assert not np.array_equal(w, st.seed_weights(3, resamples=50, seed=1))


def test_bootstrap_mean_stays_inside_the_range_of_non_negative_values():
    m, lo, hi = st.bootstrap_mean([0.05, 0.10, 1.50])
    assert m == pytest.approx(0.55)
    assert 0.05 <= lo < m < hi <= 1.50  # a t-interval here would go below 0
    t_lo = m - stats.t.ppf(0.975, 2) * np.std([0.05, 0.10, 1.50], ddof=1) / math.sqrt(3)
    assert t_lo < 0
    assert st.bootstrap_mean([0.3, 0.3, 0.3]) == (0.3, 0.3, 0.3)
    assert st.bootstrap_mean([1.0, math.nan, 3.0])[0] == 2.0
    one = st.bootstrap_mean([0.4])
    assert one[0] == 0.4 and math.isnan(one[1]) and math.isnan(one[2])
    assert all(math.isnan(x) for x in st.bootstrap_mean([]))


def test_percentile_interval_keeps_an_unbounded_end():
    lo, hi = st.percentile_interval([1.0, 2.0, 3.0, math.inf] * 10)
    assert lo == 1.0 and hi == math.inf
    lo, hi = st.percentile_interval([math.nan, 2.0, 2.0])
    assert lo == hi == 2.0
    assert all(math.isnan(x) for x in st.percentile_interval([math.nan]))


def _km(counts, censored, cap):
    ev, ce = st.km_histograms([(counts, censored)], cap)
    med, rmst = st.km_summary(ev, ce, cap)
    return float(med[0]), float(rmst[0])


def test_kaplan_meier_survival_matches_scipy_ecdf():
    counts = [0, 2, 2, 3, 5, 7, 7, 10, 10, 10]
    cens = [False, False, True, False, False, True, False, False, True, True]
    ev, ce = st.km_histograms([(counts, cens)], 10)
    s = st._km_survival(ev, ce)[0]
    c = np.asarray(counts)
    z = np.asarray(cens)
    ref = stats.ecdf(stats.CensoredData(uncensored=c[~z], right=c[z])).sf
    for t, p in zip(ref.quantiles, ref.probabilities, strict=True):
        assert s[int(t)] == pytest.approx(p)


def test_kaplan_meier_median_and_restricted_mean():
    # uncensored: the median is the smallest t with S(t) <= 1/2, the restricted mean the mean
    assert _km([1, 2, 3, 4], [False] * 4, 10) == (2.0, 2.5)
    # censored at the cap: the restricted mean is the mean of min(T, cap) ...
    counts, cens = [1, 2, 100, 100, 100], [False, False, True, True, True]
    med, rmst = _km(counts, cens, 100)
    assert rmst == pytest.approx(np.mean(counts))
    assert med == math.inf  # ... and the median lies beyond the cap
    # re-censored at 50, the restricted mean is that of min(T, 50)
    ev, ce = st.km_histograms([(counts, cens)], 50)
    assert st.km_summary(ev, ce, 50)[1][0] == pytest.approx(np.mean([1, 2, 50, 50, 50]))


def test_recensor_censors_counts_above_the_new_cap():
    c, z = st.recensor([3, 50, 70, 100, 50], [False, False, False, True, True], 50)
    assert c.tolist() == [3, 50, 50, 50, 50]
    assert z.tolist() == [False, False, True, True, True]


def test_km_summary_resamples_seeds_through_their_histograms():
    per_seed = [([1, 2], [False, False]), ([5, 6], [False, False]), ([9, 9], [False, True])]
    ev, ce = st.km_histograms(per_seed, 10)
    w = np.array([[1.0, 1.0, 1.0], [2.0, 1.0, 0.0]])
    med, rmst = st.km_summary(w @ ev, w @ ce, 10)
    pooled = st.km_histograms([([1, 2, 1, 2, 5, 6], [False] * 6)], 10)
    assert rmst[1] == pytest.approx(st.km_summary(*pooled, 10)[1][0])
    assert med[0] == 5.0


def test_wilcoxon_p_handles_ties_and_empty_input():
    assert st.wilcoxon_p([0, 0, 0]) == 1.0
    assert st.wilcoxon_p([]) is None
    assert st.wilcoxon_p([-1.0] * 12) < 0.01
    assert st.wilcoxon_p([-1.0, 1.0] * 6) > 0.5


def test_holm_adjusts_in_step_down_order():
    adj = st.holm([0.01, 0.04, None, 0.03])
    assert adj[0] == pytest.approx(0.03) and adj[2] is None
    assert adj[3] == pytest.approx(0.06) and adj[1] == pytest.approx(0.06)  # monotone
    assert st.holm([0.6, 0.6]) == [1.0, 1.0]


def test_clopper_pearson_covers_the_share():
    lo, hi = st.clopper_pearson(3, 3)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 3))
    lo, hi = st.clopper_pearson(0, 5)
    assert lo == 0.0 and 0 < hi < 0.6
    assert all(math.isnan(x) for x in st.clopper_pearson(0, 0))
