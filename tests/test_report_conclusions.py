"""REPORT.md's verdicts (repro.present.conclusions) on small hand-made data, and the template
pieces that say them (repro.present.render, templates/macros.md.j2).

Every test feeds a verdict data on both sides of its rule and checks that it flips.
"""

from __future__ import annotations

import math

import jinja2
import pytest

from repro.present import conclusions as cc
from repro.present.render import _ENV, TEMPLATES, cell, num, paragraph, render, seed_range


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


def test_reuse_goal_reads_the_distance_at_its_size():
    from repro.present.report_text import _reuse_goal

    sizes = [5, 10, 20]
    metrics = {
        "distance_before_learning_m": {
            "plain": curve(0.9, 0.6, 0.3, sizes=sizes),
            "reuse": curve(0.8, 0.30, 0.2, sizes=sizes),
        },
    }
    extra = {"samples": {"plain": {10: 10.0}, "reuse": {10: 25.0}}}
    goal = _reuse_goal(metrics, extra)
    assert cc.REUSE_GOAL["n"] == 10 and goal["n"] == 10 and goal["samples"] == (10.0, 25.0)
    assert goal["reused_per_task"] == 1.5 and goal["reuse"]["mean"] == 0.30
    metrics["distance_before_learning_m"]["reuse"][1]["mean"] = None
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


# -- the words that say them -------------------------------------------------------------------


def say(macro: str, *args) -> str:
    template = _ENV.from_string('{% import "macros.md.j2" as m %}{{ m.' + macro + "(*args) }}")
    return template.render(args=args)


def test_trend_says_the_curves_ends():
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
    assert cell({"value": 13.0, "ci_low": 8.0, "ci_high": None}, 1, 0) == "13 [8, unbounded]"
    assert cell(None) == "n/a" and cell(pt(2, None)) == "n/a"
    assert num(2.25) == "2.2" and num(None) == "n/a" and num(math.nan) == "n/a"
    assert paragraph("  one\n  two  \n\nthree ") == "one two three"


def test_seeds_read_in_numeric_order_and_as_a_range_when_consecutive():
    """Recording names sort as text (seed 10 before seed 2): the reader gets numbers."""
    assert seed_range([0, 1, 10, 11, 2, 3, 4, 5, 6, 7, 8, 9]) == "0-11"
    assert seed_range(["0", "10", "3"]) == "0, 3, 10"
    assert seed_range([2, 1]) == "1, 2" and seed_range([7]) == "7"
    text = _ENV.from_string("{{ s|seed_range }}").render(s=[10, 2, 100])
    assert text == "2, 10, 100"


def test_templates_fail_loudly_on_a_missing_name():
    assert (TEMPLATES / "REPORT.md.j2").is_file()
    with pytest.raises(jinja2.UndefinedError):
        render("methods.md.j2", methods={"cols": [2]})
