"""REPORT.md's verdicts (repro.present.conclusions) on small hand-made data, and the template
pieces that say them (repro.present.render, templates/macros.md.j2).

Every test feeds a verdict data on both sides of its rule and checks that it flips.
"""

from __future__ import annotations

import math

import jinja2
import pytest

from repro.present import conclusions as cc
from repro.present.render import _ENV, TEMPLATES, cell, num, paragraph, render


def pt(n, mean, lo=None, hi=None):
    """A curve point as metrics.json holds it."""
    return {"n": n, "mean": mean, "ci_low": lo, "ci_high": hi}


def curve(*means, sizes=None):
    sizes = sizes or list(range(2, 2 + len(means)))
    return [pt(n, m) for n, m in zip(sizes, means, strict=True)]


def chart(left, right, family="g>0", dim=1):
    return {
        "left_of_arm": left,
        "right_of_arm": right,
        "family": family,
        "intrinsic_dimension": dim,
    }


def entry(charts, angles=()):
    return {
        "n_charts": len(charts),
        "charts": charts,
        "boundaries": [{"angle": a, "x": 0.0, "z": 3.0} for a in angles],
    }


PAPER_SPLIT = entry([chart(5, 0), chart(0, 5, "g<0")], [math.pi / 2])


# -- single verdicts ---------------------------------------------------------------------------


def test_too_few_seeds_flips_at_the_wanted_count():
    assert cc.too_few_seeds(cc.MIN_SEEDS - 1) and not cc.too_few_seeds(cc.MIN_SEEDS)
    assert cc.too_few_seeds(2, wanted=3) and not cc.too_few_seeds(3, wanted=3)


def test_falls_compares_the_last_measured_mean_with_the_first():
    assert cc.falls(curve(0.9, 0.5, 0.4)) is True
    assert cc.falls(curve(0.4, 0.5, 0.9)) is False
    assert cc.falls(curve(0.4, 0.1, 0.4)) is False  # equal ends: not a fall
    assert cc.falls(curve(0.9, None, 0.4)) is True  # unmeasured sizes are skipped
    assert cc.falls(curve(0.9, None)) is None and cc.falls([]) is None


def test_trend_ends_are_the_first_and_last_measured_points():
    points = [pt(2, None), pt(4, 0.8), pt(6, 0.5), pt(8, None)]
    first, last = cc.trend_ends(points)
    assert (first["n"], last["n"]) == (4, 6)
    assert cc.trend_ends(points[:2]) is None


def test_mean_over_counts_only_sizes_from_n_min():
    points = curve(10.0, 4.0, 2.0, sizes=[6, 20, 24])
    assert cc.mean_over(points, 20) == 3.0
    assert cc.mean_over(points, 6) == pytest.approx(16 / 3)
    assert cc.mean_over(points, 25) is None
    assert cc.mean_over([pt(20, None)], 20) is None


def test_versus_is_close_only_inside_the_band():
    assert cc.versus(0.30, 0.30).verdict == "close"
    assert cc.versus(0.30 * 1.24, 0.30).verdict == "close"
    assert cc.versus(0.30 * 1.3, 0.30).verdict == "apart"
    assert cc.versus(0.30 * 0.7, 0.30).verdict == "apart"
    assert cc.versus(0.60, 0.30).ratio == pytest.approx(2.0)
    assert cc.versus(None, 0.30).verdict == "not measured"
    assert cc.versus(math.inf, 0.30).verdict == "not measured"
    assert cc.versus(1.0, 0.0).verdict == "paper is 0"


def test_holds_means_at_most_the_bound():
    assert cc.holds(0.05, 0.06) is True and cc.holds(0.06, 0.06) is True
    assert cc.holds(0.07, 0.06) is False
    assert cc.holds(None, 0.06) is None


def test_median_saving_is_unbounded_only_at_a_zero_median():
    assert cc.median_saving(12.0, 1.0) == "ratio"
    assert cc.median_saving(12.0, 0.0) == "unbounded"
    assert cc.median_saving(12.0, None) == "unmeasured"
    assert cc.median_saving(None, 1.0) == "unmeasured"


def test_paper_like_split_needs_two_one_sided_charts_split_once_near_the_top():
    assert cc.paper_like_split(PAPER_SPLIT)
    assert not cc.paper_like_split(entry([chart(5, 0), chart(0, 5)], [math.pi / 2 + 0.5]))
    assert not cc.paper_like_split(entry([chart(5, 1), chart(0, 5)], [math.pi / 2]))  # mixed
    assert not cc.paper_like_split(entry([chart(5, 0), chart(0, 5)], [1.5, 1.6]))  # two splits
    assert not cc.paper_like_split(entry([chart(5, 5)]))
    assert cc.paper_like_split(entry([chart(5, 0), chart(0, 5)], [1.9]), tolerance=0.4)


def test_scratch_paper_split_needs_every_scratch_seed_with_the_papers_charts():
    assert cc.scratch_paper_split({"scratch": [PAPER_SPLIT, PAPER_SPLIT]})
    two_elsewhere = entry([chart(3, 0), chart(0, 3)], [0.5])  # 2 charts, split far from the top
    assert not cc.scratch_paper_split({"scratch": [PAPER_SPLIT, two_elsewhere]})
    assert not cc.scratch_paper_split({"scratch": [PAPER_SPLIT, entry([chart(3, 3)])]})
    assert not cc.scratch_paper_split({"nearest": [PAPER_SPLIT]})  # the rule was not run
    assert not cc.scratch_paper_split({"scratch": []})


def test_same_family_seeds_counts_multi_chart_seeds_with_one_family():
    same = entry([chart(3, 0, "g>0"), chart(0, 3, "g>0")])
    mixed = entry([chart(3, 0, "g>0"), chart(0, 3, "g<0")])
    one = entry([chart(3, 3)])
    assert cc.same_family_seeds([same, mixed, one]) == (1, 2)
    assert cc.same_family_seeds([mixed, mixed]) == (0, 2)
    assert cc.same_family_seeds([one]) is None


def test_rule_summary_counts_two_chart_seeds_sides_splits_and_families():
    s = cc.rule_summary(
        [PAPER_SPLIT, entry([chart(4, 2), chart(0, 3)], [1.2]), entry([chart(6, 6)])]
    )
    assert s.charts_per_seed == [2, 2, 1] and s.seeds == 3
    assert (s.two, s.one_sided) == (2, 1)
    assert s.split == pytest.approx((1.2, math.pi / 2))
    assert s.families == [("g<0", 1), ("g>0", 4)]
    none = cc.rule_summary([entry([chart(6, 6)])])
    assert (none.two, none.split) == (0, None)


def test_reuse_effects_count_the_sizes_where_reuse_is_lower():
    metrics = {
        "a": {"plain": curve(1.0, 1.0, 1.0), "reuse": curve(0.5, 2.0, None)},
        "b": {"plain": curve(None), "reuse": curve(1.0)},
    }
    assert cc.reuse_effects(metrics, ("a", "b")) == [("a", 1, 2)]
    metrics["a"]["reuse"] = curve(0.5, 0.5, 0.5)
    assert cc.reuse_effects(metrics, ("a",)) == [("a", 3, 3)]


def test_reuse_goal_meets_only_at_most_its_bounds_at_its_size():
    from repro.present.report_text import _reuse_goal

    sizes = [5, 10, 20]
    metrics = {
        "distance_before_learning_m": {
            "plain": curve(0.9, 0.6, 0.3, sizes=sizes),
            "reuse": curve(0.8, 0.30, 0.2, sizes=sizes),
        },
        "updates_to_threshold": {
            "plain": curve(3.0, 2.0, 1.0, sizes=sizes),
            "reuse": curve(3.0, 1.5, 0.5, sizes=sizes),
        },
    }
    extra = {"samples": {"plain": {10: 10.0}, "reuse": {10: 25.0}}}
    goal = _reuse_goal(metrics, extra)
    assert cc.REUSE_GOAL["n"] == 10 and goal["n"] == 10 and goal["samples"] == (10.0, 25.0)
    assert goal["reused_per_task"] == 1.5
    assert goal["distance_before_learning_m"]["meets"] is True  # 30 cm: at most the bound
    assert goal["updates_to_threshold"]["meets"] is False  # 1.5 > 1
    metrics["updates_to_threshold"]["reuse"][1]["mean"] = None
    assert _reuse_goal(metrics, extra) is None  # not measured: no sentence


def test_interval_separation_counts_only_disjoint_intervals():
    ours = [pt(2, 1, 0.0, 1.0), pt(3, 5, 4.0, 6.0), pt(4, 2, 1.0, 3.0), pt(5, 1, None, None)]
    other = [pt(2, 3, 2.0, 4.0), pt(3, 1, 0.0, 2.0), pt(4, 2, 1.5, 3.5), pt(5, 9, 8.0, 10.0)]
    assert cc.interval_separation(ours, other) == (1, 1)
    assert cc.interval_separation(other, ours) == (1, 1)
    assert cc.interval_separation(ours[:1], other[:1]) == (1, 0)
    assert cc.interval_separation(other[:1], ours[:1]) == (0, 1)


def test_no_difference_at_any_n_needs_every_entry_undecided():
    nod = {"n": 2, "best": "no difference"}
    assert cc.no_difference_at_any_n([nod, nod])
    assert not cc.no_difference_at_any_n([nod, {"n": 3, "best": "gp"}])
    assert not cc.no_difference_at_any_n([])


def test_reaches_sooner_treats_never_as_last():
    assert cc.reaches_sooner(4, 6) and not cc.reaches_sooner(6, 4)
    assert not cc.reaches_sooner(4, 4)
    assert cc.reaches_sooner(10, None) and not cc.reaches_sooner(None, 10)
    assert not cc.reaches_sooner(None, None)


def test_dimension_reading_follows_the_most_common_dimension():
    assert cc.dimension_reading(1) == "curve"
    assert cc.dimension_reading(2) == "more"
    assert cc.dimension_reading(None) == "unmeasured"


def _metrics(param=(0.5, 0.4), distance=(0.9, 0.3), updates=(3.0, 1.0), motion=(0.1, 0.02)):
    """metrics.json's curves at the paper's sizes (figure 5: 6, 15; 6: 10, 24; 7: 9, 20)."""
    return {
        "param_error": {"plain": curve(*param, sizes=[6, 15])},
        "motion_error": {"plain": curve(*motion, sizes=[6, 15])},
        "distance_before_learning_m": {"plain": curve(*distance, sizes=[10, 24])},
        "updates_to_threshold": {"plain": curve(*updates, sizes=[9, 20])},
        "updates_from_scratch": {"mean": 22.0},
        "n_charts": {"per_seed": [2, 2]},
    }


def test_the_distance_shrinks_while_the_parameter_error_stays_large():
    assert cc.param_error_stays(_metrics(param=(0.5, 0.4))) == pytest.approx(0.4)
    assert cc.param_error_stays(_metrics(param=(0.05, 0.04))) is None  # below 2 x 3%
    assert cc.shrinks_while_error_stays(_metrics())
    assert not cc.shrinks_while_error_stays(_metrics(distance=(0.3, 0.9)))
    assert not cc.shrinks_while_error_stays(_metrics(param=(0.05, 0.04)))


# -- the summary's claims ----------------------------------------------------------------------


def kinds(claims, agrees):
    return [c.kind for c in claims if c.agrees is agrees]


def test_curve_claims_flip_with_the_curves():
    claims = cc.curve_claims(_metrics())
    assert [(c.data["key"], c.agrees) for c in claims] == [
        ("param_error", True),
        ("distance_before_learning_m", True),
    ]
    claims = cc.curve_claims(_metrics(param=(0.4, 0.5), distance=(0.3, 0.9)))
    assert [c.agrees for c in claims] == [False, False]


def test_update_claims_flip_with_the_saving():
    assert [(c.kind, c.agrees) for c in cc.update_claims(_metrics(updates=(3.0, 2.0)))] == [
        ("fewer_updates", True)
    ]
    # 22 / 4 = 5.5 < 11 / 1.5: fewer updates, but not the paper's saving
    claims = cc.update_claims(_metrics(updates=(5.0, 4.0)))
    assert [(c.kind, c.agrees) for c in claims] == [("fewer_updates", True), ("saving", False)]
    assert claims[1].data == {"factor": 5.5, "paper": 11.0}
    claims = cc.update_claims(_metrics(updates=(30.0, 30.0)))
    assert [(c.kind, c.agrees) for c in claims] == [("fewer_updates", False), ("saving", False)]


def test_level_claims_flip_with_the_levels():
    claims = cc.level_claims(
        _metrics(distance=(0.7, 0.31), param=(0.05, 0.03), motion=(0.05, 0.02))
    )
    assert kinds(claims, False) == [] and kinds(claims, True) == ["motion", "motion"]
    claims = cc.level_claims(_metrics(distance=(0.7, 0.6), param=(0.5, 0.4), motion=(0.1, 0.02)))
    assert kinds(claims, False) == ["distance", "param_error", "motion"]
    assert kinds(claims, True) == ["motion"]
    assert claims[0].data == {"n": 24, "mean": 0.6, "paper": 0.30}


def test_chart_claims_flip_with_the_structure():
    structure = {"nearest": [PAPER_SPLIT] * 4, "scratch": [PAPER_SPLIT]}
    claims = cc.chart_claims(_metrics(), structure, "nearest")
    assert [(c.kind, c.agrees) for c in claims] == [("scratch_charts", True), ("paper_split", True)]
    assert claims[1].data["seeds"] == 4 and claims[1].data["of"] == 4
    structure = {
        "nearest": [PAPER_SPLIT] * 3 + [entry([chart(5, 5)])],
        "scratch": [entry([chart(5, 0), chart(0, 5)], [0.5])],  # 2 charts, not the paper's split
    }
    claims = cc.chart_claims(_metrics(), structure, "nearest")
    assert [(c.kind, c.agrees) for c in claims] == [("paper_split", False)]


def test_summary_claims_keep_the_reports_order():
    structure = {"nearest": [PAPER_SPLIT] * 5}
    claims = cc.summary_claims(_metrics(distance=(0.9, 0.6)), structure, "nearest")
    assert [c.kind for c in claims] == [
        "falls",
        "falls",
        "fewer_updates",
        "distance",
        "param_error",
        "motion",
        "motion",
        "paper_split",
    ]


# -- the words that say them -------------------------------------------------------------------


def say(macro: str, *args) -> str:
    template = _ENV.from_string('{% import "macros.md.j2" as m %}{{ m.' + macro + "(*args) }}")
    return template.render(args=args)


def test_every_claim_is_said_and_its_words_follow_the_verdict():
    structure = {"nearest": [PAPER_SPLIT] * 5, "scratch": [PAPER_SPLIT]}
    good = cc.summary_claims(_metrics(updates=(5.0, 4.0)), structure, "nearest")
    bad = cc.summary_claims(
        _metrics(param=(0.4, 0.5), distance=(0.3, 0.9), updates=(30.0, 30.0)), {}, "nearest"
    )
    said = {c.kind: say("claim", c) for c in good + bad if c.agrees}
    assert said["falls"].endswith(" falls as n grows")
    assert said["fewer_updates"] == (
        "starting from the prediction needs fewer updates than from scratch"
    )
    assert said["paper_split"].startswith("under the protocol's `nearest` rule, 5 of 5 seeds")
    differ = [say("claim", c) for c in bad if not c.agrees]
    assert "the policy error (figure 5) does not fall as n grows" in differ
    assert "starting from the prediction does not save updates over learning from scratch" in differ
    assert say("claim", good[3]) == "the prediction saves a factor 5.5 of updates, not 11"
    for c in good + bad:
        assert say("claim", c), c  # every kind has its sentence


def test_meets_versus_and_trend_say_the_verdicts():
    assert [say("meets", v) for v in (True, False, None)] == ["meets", "misses", "was not measured"]
    assert say("versus", cc.versus(0.31, 0.30)) == "close to the paper's (1.03 times)"
    assert say("versus", cc.versus(0.60, 0.30)) == "2 times the paper's"
    assert say("versus", cc.versus(None, 0.30)) == "not measured"
    assert say("trend", cc.trend_ends(curve(0.8, 0.3)), 100, " cm") == (
        "from 80 cm at n = 2 to 30 cm at n = 3"
    )
    assert say("trend", None, 100, " cm") == "n/a"


def test_rule_summary_is_said_from_its_counts():
    s = cc.rule_summary([PAPER_SPLIT, entry([chart(6, 6)])])
    assert say("rule_summary", "nearest", s) == (
        "`nearest`: charts per seed [2, 1]; 2 charts in 1 of 2 seeds, each holding targets on one "
        "side of the arm only in 1 of those, split at 1.57-1.57 rad; families of all charts: "
        "1 x g<0, 2 x g>0"
    )
    s = cc.rule_summary([entry([chart(6, 6)])])
    assert say("rule_summary", "scratch", s) == (
        "`scratch`: charts per seed [1]; families of all charts: 1 x g>0"
    )


def test_number_filters_and_paragraphs():
    assert cell(pt(2, 0.123, 0.1, 0.2), 100, 1, "%") == "12.3% [10.0, 20.0]"
    assert cell(pt(2, 0.123), 100, 0, " cm") == "12 cm"
    assert cell(None) == "n/a" and cell(pt(2, None)) == "n/a"
    assert num(2.25) == "2.2" and num(None) == "n/a" and num(math.nan) == "n/a"
    assert paragraph("  one\n  two  \n\nthree ") == "one two three"


def test_templates_fail_loudly_on_a_missing_name():
    assert (TEMPLATES / "REPORT.md.j2").is_file()
    with pytest.raises(jinja2.UndefinedError):
        render("methods.md.j2", methods={"cols": [2]})
