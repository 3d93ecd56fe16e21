"""The claims table's verdicts (repro.present.conclusions) on hand-made inputs, edge cases
included, and the words the report says them with."""

from __future__ import annotations

import math

from repro.present import conclusions as cc
from repro.present.render import _ENV


def test_claim_verdict_from_the_interval_and_the_margin():
    assert cc.claim_verdict(0.70, 0.60, 0.80, 0.25) == "consistent"
    assert cc.claim_verdict(0.70, 0.45, 0.95, 0.25) == "consistent"  # the band's edges count
    assert cc.claim_verdict(0.70, 0.13, 1.16, 0.25) == "undecided"  # wider than the margin
    assert cc.claim_verdict(0.70, 0.71, 1.00, 0.25) == "differs"  # excludes 70, not inside
    assert cc.claim_verdict(0.70, 0.10, 0.40, 0.25) == "differs"
    assert cc.claim_verdict(0.06, 0.014, 0.125, 0.03) == "undecided"  # the 6.9% [1.4, 12.5]
    assert cc.claim_verdict(0.70, 0.72, 0.90, 0.25) == "consistent"  # excludes it, but close
    for missing in ((None, 0.5, 0.8, 0.25), (0.7, None, 0.8, 0.25), (0.7, 0.5, None, 0.25)):
        assert cc.claim_verdict(*missing) == "undecided"
    assert cc.claim_verdict(0.7, 0.5, 0.8, None) == "undecided"
    assert cc.claim_verdict(0.7, math.nan, 0.8, 0.25) == "undecided"


def test_share_verdict_needs_the_whole_interval_on_one_side():
    assert cc.share_verdict(0.55, 1.0, 0.5) == "consistent"
    assert cc.share_verdict(0.0, 0.45, 0.5) == "differs"
    assert cc.share_verdict(0.29, 1.0, 0.5) == "undecided"
    assert cc.share_verdict(None, None, 0.5) == "undecided"


def test_bound_verdict_against_an_upper_bound():
    assert cc.bound_verdict(0.1, 0.3, 0.3) == "consistent"
    assert cc.bound_verdict(0.31, 0.5, 0.3) == "differs"
    assert cc.bound_verdict(0.2, 0.5, 0.3) == "undecided"
    assert cc.bound_verdict(None, 0.5, 0.3) == "undecided"


def test_test_claim_verdict_follows_the_paired_test():
    assert cc.test_claim_verdict("b lower", "b lower") == "consistent"
    assert cc.test_claim_verdict("b higher", "b lower") == "differs"
    assert cc.test_claim_verdict("undecided", "b lower") == "undecided"
    assert cc.test_claim_verdict(None, "b higher") == "undecided"


def pt(n, mean, lo, hi):
    return {"n": n, "mean": mean, "ci_low": lo, "ci_high": hi}


def est(value, lo, hi):
    return {"value": value, "ci_low": lo, "ci_high": hi}


def _metrics(distance_10=(0.65, 0.13, 1.16)):
    flat = [pt(n, 0.5, 0.4, 0.6) for n in (6, 10, 15, 20)]
    return {
        "param_error": {"plain": [pt(6, 0.77, 0.69, 0.83), pt(15, 0.04, 0.02, 0.05)]},
        "motion_error": {"plain": flat},
        "distance_before_learning_m": {
            "plain": [pt(10, *distance_10), pt(20, 0.28, 0.2, 0.35)],
            "reuse": [pt(10, 0.5, 0.4, 0.6), pt(20, 0.25, 0.2, 0.3)],
        },
        "updates_km": {
            "plain": [{"n": 10, "rmst": est(2.4, 1.6, 3.9)}, {"n": 20, "rmst": est(1.0, 0.9, 1.2)}]
        },
        "updates_from_scratch": {"rmst": est(24.7, 13.5, 44.1)},
        "speed_up": {"plain": [{"n": 20, "median_ratio": est(13.0, 8.0, None)}]},
        "tests": [
            {
                "a": "plain",
                "b": "reuse",
                "measure": "distance_before_learning_m",
                "n": 10,
                "pairs": 30,
                "seeds": 10,
                "mean_diff": -0.05,
                "ci_low": -0.1,
                "ci_high": -0.01,
                "p": 0.001,
                "p_holm": 0.007,
                "verdict": "b lower",
            }
        ],
    }


def _entry(n_charts, dims=(1, 2), sizes=(5, 9)):
    charts = [
        {"size": s, "intrinsic_dimension": d, "left_of_arm": s, "right_of_arm": 0}
        for s, d in zip(sizes, dims, strict=True)
    ]
    return {"n_charts": n_charts, "charts": charts, "boundaries": []}


def test_a_seed_reads_the_dimension_of_its_largest_chart():
    assert cc.seed_dimension(_entry(2, (1, 2), (5, 9))) == 2
    assert cc.seed_dimension(_entry(2, (1, 2), (9, 5))) == 1
    assert cc.seed_dimension(_entry(2, (1, 2), (5, 5))) == 1  # equal sizes: the first
    assert cc.seed_dimension(_entry(1, (None,), (5,))) is None
    assert cc.seed_dimension({"n_charts": None, "charts": []}) is None


def test_claims_table_rows_and_verdicts():
    claims = cc.claims_table(_metrics(), {"nearest": [_entry(2)] * 6}, "nearest")
    by_id = {c["id"]: c for c in claims}
    assert list(by_id)[:4] == [
        "fig5_policy_error_n6",
        "fig5_policy_error_n15",
        "fig5_motion_error_n6",
        "fig5_motion_error_n15",
    ]
    for c in claims:
        assert {"id", "paper", "ours", "ci_low", "ci_high", "margin", "verdict"} <= set(c)
        assert c["verdict"] in cc.VERDICTS
    assert by_id["fig5_policy_error_n6"]["verdict"] == "differs"
    assert by_id["fig5_policy_error_n15"]["verdict"] == "consistent"
    assert by_id["fig6_distance_n10"]["verdict"] == "undecided"  # 65 cm [13, 116]
    d24 = by_id["fig6_distance_n24"]
    assert (d24["n"], d24["n_used"], d24["verdict"]) == (24, 20, "consistent")
    assert by_id["fig7_updates_n9"]["n_used"] == 10
    assert by_id["fig7_speed_up"]["verdict"] == "undecided"  # unbounded above
    assert by_id["charts_two"]["seeds"] == 6 and by_id["charts_two"]["verdict"] == "consistent"
    three = cc.claims_table(_metrics(), {"nearest": [_entry(2)] * 3}, "nearest")
    assert {c["id"]: c for c in three}["charts_two"]["verdict"] == "undecided"  # 3 of 3: [29, 100]%
    assert by_id["charts_split"]["verdict"] == "differs"  # 0 of 6 split: [0, 46]% < 50%
    assert by_id["intrinsic_dimension_2"]["seeds"] == 6  # every largest chart is 2-D
    assert by_id["reuse_distance_n10"]["verdict"] == "consistent"
    assert by_id["reuse_updates_n10"]["verdict"] == "undecided"  # no test: undecided
    assert by_id["reuse_goal_distance_n10"]["verdict"] == "differs"  # [40, 60] cm above 30
    shifted = cc.claims_table(_metrics((0.7, 0.6, 0.8)), {"nearest": []}, "nearest")
    assert {c["id"]: c for c in shifted}["fig6_distance_n10"]["verdict"] == "consistent"
    assert {c["id"]: c for c in shifted}["charts_two"]["verdict"] == "undecided"  # no seeds


def say(macro: str, *args) -> str:
    template = _ENV.from_string('{% import "macros.md.j2" as m %}{{ m.' + macro + "(*args) }}")
    return template.render(args=args)


def test_the_verdict_words_follow_the_table():
    claims = cc.claims_table(_metrics(), {"nearest": [_entry(2)] * 3}, "nearest")
    by_id = {c["id"]: c for c in claims}
    assert say("verdict", by_id["fig5_policy_error_n6"]) == "differs from the paper"
    assert say("verdict", by_id["fig5_policy_error_n15"]) == "consistent with the paper"
    assert say("verdict", by_id["fig6_distance_n10"]) == "undecided"
    assert say("verdict", by_id["reuse_distance_n10"]) == "consistent with the claim"
    assert say("verdict", by_id["reuse_goal_distance_n10"]) == "differs from the goal"
    assert say("verdict", None) == "not measured"
    from repro.present.report_text import _claim_row

    for c in claims:
        row = _claim_row(c)
        assert say("claim_label", row) and say("claim_rule", row) and row["ours_cell"]


def _with_hindsight(metrics: dict, distance=(0.2, 0.15, 0.26), updates=(0.8, 0.5, 1.2)) -> dict:
    """`_metrics` with the ``paper_hindsight`` method measured at n = 10 and its paired test
    against the paper's skill (lower distance)."""
    test = {**metrics["tests"][0], "a": "paper", "b": "paper_hindsight"}
    return {
        **metrics,
        "methods": {
            "paper": {},
            "paper_hindsight": {
                "distance_before_learning_m": [pt(10, *distance)],
                "updates_to_threshold": [pt(10, *updates)],
            },
        },
        "tests": [*metrics["tests"], test],
    }


def test_hindsight_reuse_is_claimed_lower_than_plain_and_held_to_the_goal():
    by_id = {c["id"]: c for c in cc.claims_table(_with_hindsight(_metrics()), {}, "nearest")}
    assert by_id["hindsight_distance_n10"]["verdict"] == "consistent"  # the test: b lower
    assert by_id["hindsight_distance_n10"]["expect"] == "b lower"
    assert by_id["hindsight_updates_n10"]["verdict"] == "undecided"  # not tested
    assert by_id["hindsight_goal_distance_n10"]["verdict"] == "consistent"  # [15, 26] <= 30 cm
    assert by_id["hindsight_goal_updates_n10"]["verdict"] == "undecided"  # [0.5, 1.2] vs 1
    assert not any(i.startswith("method_paper_") for i in by_id)  # not "the paper's skill beats it"
    far = _with_hindsight(_metrics(), distance=(0.5, 0.4, 0.6), updates=(0.5, 0.2, 0.9))
    far_ids = {c["id"]: c for c in cc.claims_table(far, {}, "nearest")}
    assert far_ids["hindsight_goal_distance_n10"]["verdict"] == "differs"
    assert far_ids["hindsight_goal_updates_n10"]["verdict"] == "consistent"
    assert not any(i.startswith("hindsight") for i in {c["id"] for c in cc.own_claims(_metrics())})
