"""repro.study.inference on hand-made evaluation rows: censored counts, the speed-up and the
paired tests that metrics.json holds."""

from __future__ import annotations

import pytest

from repro.study import inference as inf


def row(seed, n, variant="plain", updates=(1, 2), improved=None, distance=None):
    improved = [True] * len(updates) if improved is None else list(improved)
    return {
        "seed": seed,
        "n": n,
        "variant": variant,
        "updates": list(updates),
        "improved": improved,
        "distance_m": list(distance if distance is not None else [0.5] * len(updates)),
    }


def test_censored_counts_mark_unimproved_tasks_and_skip_unmeasured_ones():
    rows = [row(0, 2, updates=(3, 100, None), improved=(True, False, None)), row(1, 2)]
    assert inf.censored_counts(rows, [0, 1, 2]) == [
        ([3, 100], [False, True]),
        ([1, 2], [False, False]),
        ([], []),
    ]


def test_km_entry_keeps_the_plain_mean_as_a_lower_bound():
    per_seed = [([10, 100], [False, True]), ([20, 100], [False, True]), ([30, 40], [False] * 2)]
    e = inf.km_entry(per_seed, 100)
    assert e["censored"] == 2 and e["total"] == 6 and e["cap"] == 100
    assert e["mean_lower_bound"]["value"] == pytest.approx(50.0)
    assert e["rmst"]["value"] == pytest.approx(50.0)  # censored only at the cap: the same
    assert e["km_median"]["value"] == 30.0
    assert 0 <= e["km_median"]["ci_low"] <= 30.0 <= e["km_median"]["ci_high"]


def test_speed_up_ratios_and_their_cap():
    scratch = [([20, 100], [False, True]), ([30, 40], [False, False])]
    rows = [row(s, n, updates=(2, 4)) for s in (0, 1) for n in (5, 10)]
    out = inf.speed_up(scratch, rows, ["plain"], [5, 10], [0, 1], 100)
    p = out["plain"][0]
    assert out["cap"] == 100 and p["n"] == 5
    assert p["mean_ratio"]["value"] == pytest.approx(47.5 / 3)
    assert p["median_ratio"]["value"] == pytest.approx(30 / 2)
    at_50 = out["recensored"]["50"]["plain"][0]
    assert at_50["mean_ratio"]["value"] == pytest.approx(35.0 / 3)  # (20 + 50 + 30 + 40) / 4
    zero = inf.speed_up(scratch[:1], [row(0, 5, updates=(0, 0))], ["plain"], [5], [0], 100)
    assert zero["plain"][0]["median_ratio"]["value"] is None
    assert zero["plain"][0]["median_ratio"]["unbounded"] is True


def test_paired_tests_decide_with_holm_across_sizes():
    seeds = list(range(8))
    a = [row(s, n, distance=[0.5] * 6, updates=(1,) * 6) for s in seeds for n in (2, 4)]
    b = [row(s, 2, "reuse", distance=[0.5] * 6, updates=(1,) * 6) for s in seeds]
    b += [
        row(s, 4, "reuse", distance=[0.1, 0.2, 0.15, 0.3, 0.25, 0.05], updates=(1,) * 6)
        for s in seeds
    ]
    tests = inf.paired_tests(a, b, "plain", "reuse", seeds, [2, 4], {"d": "distance_m"})
    assert [(t["n"], t["verdict"]) for t in tests] == [(2, "undecided"), (4, "b lower")]
    t4 = tests[1]
    assert t4["pairs"] == 48 and t4["seeds"] == 8
    assert t4["p"] == pytest.approx(2 / 2**8)  # every seed lower: the exact signed-rank p
    assert t4["p_holm"] == pytest.approx(min(1.0, 2 * t4["p"]))
    assert t4["mean_diff"] == pytest.approx(-0.325) and t4["ci_high"] < 0
    assert t4["median_diff"] == pytest.approx(-0.325)
    assert tests[0]["p"] == 1.0 and tests[0]["mean_diff"] == 0.0
    flipped = inf.paired_tests(b, a, "reuse", "plain", seeds, [4], {"d": "distance_m"})
    assert flipped[0]["verdict"] == "b higher"


def test_the_seed_is_the_unit_of_the_paired_test():
    """Many tasks of few seeds are not many observations: 5 seeds whose every task is lower
    give 150 pairs but only 5 per-seed means, and the signed-rank test of 5 values cannot go
    below p = 2/32, so the comparison stays undecided."""
    seeds = list(range(5))
    a = [row(s, 2, distance=[0.5] * 30, updates=(1,) * 30) for s in seeds]
    b = [row(s, 2, "reuse", distance=[0.2] * 30, updates=(1,) * 30) for s in seeds]
    (t,) = inf.paired_tests(a, b, "plain", "reuse", seeds, [2], {"d": "distance_m"})
    assert t["pairs"] == 150 and t["seeds"] == 5
    assert t["p"] == pytest.approx(2 / 2**5) and t["verdict"] == "undecided"


def test_a_verdict_needs_its_interval_off_zero():
    """15 seeds a little lower and one far higher: the signed-rank p is small, but the mean
    difference's interval over seeds straddles 0, so no direction is claimed."""
    seeds = list(range(16))
    a = [row(s, 2, distance=[1.0], updates=(1,)) for s in seeds]
    b = [row(s, 2, "reuse", distance=[0.0 if s else 13.0], updates=(1,)) for s in seeds]
    (t,) = inf.paired_tests(a, b, "plain", "reuse", seeds, [2], {"d": "distance_m"})
    assert t["p_holm"] < inf.ALPHA
    assert t["ci_low"] < 0 < t["ci_high"] and t["verdict"] == "undecided"
