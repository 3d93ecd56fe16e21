"""metrics.json's censored-count and paired-test families, from the evaluation rows (pure).

``updates_km``
    Per variant and training-set size n, the Kaplan-Meier median and the restricted mean (up to
    the cap) of the updates to the threshold from the prediction, with bootstrap intervals over
    seeds (`repro.study.statistics`): an improvement that reached ``reproduce.improve_max_updates``
    without a throw within the threshold (``improved`` False) is censored at that cap.
``speed_up``
    Per variant and n, learning from scratch over learning from the prediction: the ratio of the
    Kaplan-Meier medians, of the restricted means and of the plain means (censored counts as the
    cap), each ``{value, ci_low, ci_high}`` with scratch and the variant resampled with the same
    seeds; at the stated cap and re-censored at every smaller cap of `OTHER_CAPS`.
``tests``
    Paired comparisons of two methods on the same held-out tasks of the same seeds. The seed is
    the unit of replication (its training set is shared by its held-out tasks, whose paired
    differences are therefore not independent), so each seed gives one number, the mean of its
    tasks' paired differences b - a, and the test is the Wilcoxon signed-rank test of those
    per-seed means (Pratt's zero handling), with Holm's correction across the training-set
    sizes of one comparison (a, b, measure). The effect is their mean over seeds with a
    percentile-bootstrap interval over seeds; the verdict is a direction only when the Holm p
    is below `ALPHA` and that interval excludes 0 on the same side. With k seeds the smallest
    two-sided p is 2 / 2^k (0.0625 for 5 seeds): fewer than 6 seeds never decide a comparison.
    The pooled median of the (seed, task) differences is kept beside it as a descriptor. Update
    counts are compared as recorded, a censored improvement counting as the cap on either side:
    both sides share the cap, so the test compares min(T, cap), which is defined for every pair.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from repro.study.measures import json_number
from repro.study.statistics import (
    bootstrap,
    bootstrap_mean,
    holm,
    km_histograms,
    km_summary,
    recensor,
    wilcoxon_p,
)

__all__ = [
    "ALPHA",
    "OTHER_CAPS",
    "PAIRED_MEASURES",
    "censored_counts",
    "km_entry",
    "paired_tests",
    "speed_up",
    "updates_km",
]

ALPHA = 0.05
"""Level of the paired tests (after Holm's correction)."""

OTHER_CAPS = (50,)
"""Smaller caps the speed-up is re-censored at, to show how it moves with the cap."""

PAIRED_MEASURES = {
    "distance_before_learning_m": "distance_m",
    "updates_to_threshold": "updates",
    "param_error": "param_error",
    "motion_error": "motion_error",
}
"""Measures compared pair by pair (metrics.json key -> evaluation row field)."""

PerSeed = list[tuple[list[int], list[bool]]]
"""(counts, censored) of every seed, in the evaluation's seed order."""


def _value(est: float, lo: float, hi: float) -> dict[str, Any]:
    """``{value, ci_low, ci_high}`` for JSON (None where undefined or unbounded), with
    ``unbounded: True`` when the estimate itself is infinite (a ratio over a median of 0)."""
    out: dict[str, Any] = {
        "value": json_number(est),
        "ci_low": json_number(lo),
        "ci_high": json_number(hi),
    }
    if est == math.inf:
        out["unbounded"] = True
    return out


def censored_counts(rows: Sequence[Mapping], seeds: Sequence[int]) -> PerSeed:
    """Per seed, the improvements' (counts, censored) of the rows (one per seed); an unmeasured
    task (None) is left out, a seed without a row has no counts."""
    by_seed = {r["seed"]: r for r in rows}
    out: PerSeed = []
    for s in seeds:
        r = by_seed.get(s)
        pairs = (
            [
                (int(u), ok is False)
                for u, ok in zip(r["updates"], r["improved"], strict=True)
                if u is not None
            ]
            if r is not None
            else []
        )
        out.append(([c for c, _ in pairs], [z for _, z in pairs]))
    return out


def _stats(per_seed: PerSeed, cap: int):
    """Functions of seed weights: (KM median, restricted mean, plain mean) up to `cap`."""
    ev, ce = km_histograms(per_seed, cap)
    capped = [recensor(c, z, cap)[0] for c, z in per_seed]
    sums = np.array([float(np.sum(c)) for c in capped])
    sizes = np.array([float(len(c)) for c in capped])

    def median(w):
        return km_summary(w @ ev, w @ ce, cap)[0]

    def rmst(w):
        return km_summary(w @ ev, w @ ce, cap)[1]

    def mean(w):
        with np.errstate(divide="ignore", invalid="ignore"):
            return (w @ sums) / (w @ sizes)

    return median, rmst, mean


def km_entry(per_seed: PerSeed, cap: int) -> dict[str, Any]:
    """``{km_median, rmst, mean_lower_bound, censored, total, cap}`` of one set of counts, each
    estimate ``{value, ci_low, ci_high}`` (bootstrap over seeds). The median is None when it
    lies beyond the cap."""
    k = len(per_seed)
    median, rmst, mean = _stats(per_seed, cap)
    return {
        "km_median": _value(*bootstrap(median, k)),
        "rmst": _value(*bootstrap(rmst, k)),
        "mean_lower_bound": _value(*bootstrap(mean, k)),
        "censored": int(sum(sum(z) for _, z in per_seed)),
        "total": int(sum(len(c) for c, _ in per_seed)),
        "cap": int(cap),
    }


def updates_km(table_rows: Sequence[Mapping], variants, sizes, seeds, cap: int) -> dict:
    """metrics.json ``updates_km``: per variant, one `km_entry` (with its n) per size."""
    return {
        v: [
            {
                "n": int(n),
                **km_entry(
                    censored_counts(
                        [r for r in table_rows if r["variant"] == v and r["n"] == n], seeds
                    ),
                    cap,
                ),
            }
            for n in sizes
        ]
        for v in variants
    }


def _ratio(f, g):
    def r(w):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.asarray(f(w), dtype=float) / np.asarray(g(w), dtype=float)

    return r


def _speed_points(scratch: PerSeed, by_n: Mapping[int, PerSeed], cap: int) -> list[dict]:
    k = len(scratch)
    s_med, s_rmst, s_mean = _stats(scratch, cap)
    out = []
    for n, per_seed in by_n.items():
        v_med, v_rmst, v_mean = _stats(per_seed, cap)
        out.append(
            {
                "n": int(n),
                "median_ratio": _value(*bootstrap(_ratio(s_med, v_med), k)),
                "rmst_ratio": _value(*bootstrap(_ratio(s_rmst, v_rmst), k)),
                "mean_ratio": _value(*bootstrap(_ratio(s_mean, v_mean), k)),
            }
        )
    return out


def speed_up(
    scratch: PerSeed, table_rows: Sequence[Mapping], variants, sizes, seeds, cap: int
) -> dict[str, Any]:
    """metrics.json ``speed_up``: ``{cap, <variant>: [points], recensored: {cap: {<variant>:
    [points]}}}``, a point ``{n, median_ratio, rmst_ratio, mean_ratio}``. A ratio is None where
    it is undefined (a median beyond the cap, or 0 updates below it) and an interval end None
    where it is unbounded."""
    by_variant = {
        v: {
            n: censored_counts([r for r in table_rows if r["variant"] == v and r["n"] == n], seeds)
            for n in sizes
        }
        for v in variants
    }
    out: dict[str, Any] = {"cap": int(cap)}
    out.update({v: _speed_points(scratch, by_n, cap) for v, by_n in by_variant.items()})
    out["recensored"] = {
        str(c): {v: _speed_points(scratch, by_n, c) for v, by_n in by_variant.items()}
        for c in OTHER_CAPS
        if c < cap
    }
    return out


# ----------------------------------------------------------------------------------------------
# Paired tests


def _diffs(row_a: Mapping | None, row_b: Mapping | None, field: str) -> list[float]:
    """b - a for every held-out task measured in both rows (same task order in both)."""
    if row_a is None or row_b is None:
        return []
    return [
        float(b) - float(a)
        for a, b in zip(row_a[field], row_b[field], strict=True)
        if a is not None and b is not None
    ]


def paired_tests(
    rows_a: Sequence[Mapping],
    rows_b: Sequence[Mapping],
    a: str,
    b: str,
    seeds: Sequence[int],
    sizes: Sequence[int],
    measures: Mapping[str, str] = PAIRED_MEASURES,
) -> list[dict]:
    """The paired tests of b against a, one per measure and size n: ``{a, b, measure, n, seeds,
    pairs, mean_diff, ci_low, ci_high, median_diff, p, p_holm, verdict}`` (see the module
    docstring: one mean paired difference per seed, tested and averaged over seeds). The
    verdict is "b lower" / "b higher" (Holm-adjusted p below `ALPHA` and the interval of
    ``mean_diff`` on that side of 0) or "undecided"."""
    index_a = {(r["seed"], int(r["n"])): r for r in rows_a}
    index_b = {(r["seed"], int(r["n"])): r for r in rows_b}
    out = []
    for key, field in measures.items():
        family: list[dict[str, Any]] = []
        for n in sizes:
            per_seed = [
                _diffs(index_a.get((s, int(n))), index_b.get((s, int(n))), field) for s in seeds
            ]
            seed_means = [float(np.mean(ds)) for ds in per_seed if ds]
            flat = [d for ds in per_seed for d in ds]
            mean, lo, hi = bootstrap_mean(seed_means)
            family.append(
                {
                    "a": a,
                    "b": b,
                    "measure": key,
                    "n": int(n),
                    "seeds": len(seed_means),
                    "pairs": len(flat),
                    "mean_diff": json_number(mean),
                    "ci_low": json_number(lo),
                    "ci_high": json_number(hi),
                    "median_diff": json_number(float(np.median(flat)) if flat else math.nan),
                    "p": wilcoxon_p(seed_means),
                }
            )
        for t, p_holm in zip(family, holm([t["p"] for t in family]), strict=True):
            t["p_holm"] = p_holm
            t["verdict"] = _verdict(t)
        out += family
    return out


def _verdict(test: Mapping) -> str:
    """ "b lower" / "b higher" when the Holm p is below `ALPHA` and the mean difference's interval
    lies on one side of 0; otherwise "undecided" (also without an interval: one seed)."""
    p_holm, lo, hi = test["p_holm"], test["ci_low"], test["ci_high"]
    if p_holm is None or p_holm >= ALPHA or lo is None or hi is None:
        return "undecided"
    if hi < 0:
        return "b lower"
    if lo > 0:
        return "b higher"
    return "undecided"
