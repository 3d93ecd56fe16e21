"""The claims table of REPORT.md and metrics.json (pure functions): every quantitative claim of the
paper's section 6, and this reproduction's own, with its verdict.

A claim against a paper value is decided from our interval (the percentile-bootstrap interval
over seeds of `repro.study.statistics`) and the paper's value plus or minus a stated margin
(`MARGINS`); a share of seeds (how many show the paper's two charts) from its Clopper-Pearson
interval against the share needed; a claim comparing two variants or methods from the paired
test of `repro.study.inference.paired_tests`. Each verdict is one small function
(`claim_verdict`, `share_verdict`, `bound_verdict`, `test_claim_verdict`); the study computes the
table into metrics.json (``claims``, `claims_table`) and `repro.present.conclusions`, which
re-exports these functions, is where the report reads its verdicts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from repro.study.measures import nearest_point
from repro.study.paper import PAPER
from repro.study.statistics import clopper_pearson

__all__ = [
    "MARGINS",
    "REUSE_GOAL",
    "SPLIT_TOLERANCE",
    "VERDICTS",
    "bound_verdict",
    "claim_verdict",
    "claims_by_verdict",
    "claims_table",
    "own_claims",
    "paper_claims",
    "paper_like_split",
    "seed_dimension",
    "share_verdict",
    "test_claim_verdict",
]

SPLIT_TOLERANCE = 0.35
"""How far (rad) from straight above the arm (pi/2) a chart split may lie and still count as
the paper's split."""

REUSE_GOAL = {"n": 10, "distance_before_learning_m": 0.30, "updates_to_threshold": 1.0}
"""This reproduction's own goals for trajectory reuse at n = 10 training tasks: at most 30 cm
before learning and at most 1 update (the paper proposes reuse in its section 8 and gives no
numbers for it)."""


def paper_like_split(entry: Mapping, tolerance: float = SPLIT_TOLERANCE) -> bool:
    """2 charts, each holding targets on one side of the arm, split once, within `tolerance`
    rad of straight above the arm (pi/2): the paper's structure."""
    if entry.get("n_charts") != 2:
        return False
    one_side = all(min(ch["left_of_arm"], ch["right_of_arm"]) == 0 for ch in entry["charts"])
    near_top = [b for b in entry["boundaries"] if abs(b["angle"] - math.pi / 2) <= tolerance]
    return one_side and len(entry["boundaries"]) == 1 and bool(near_top)


# ----------------------------------------------------------------------------------------------
# The claims table: one row a quantitative claim, its verdict from an interval or a paired test

VERDICTS = ("consistent", "differs", "undecided")
"""The three verdicts of a claim."""

MARGINS: dict[str, float] = {
    "fig5_policy_error": 0.03,
    "fig5_motion_error": 0.03,
    "fig6_distance_n10": 0.25,
    "fig6_distance_n24": 0.15,
    "fig7_updates_n9": 2.0,
    "fig7_updates_n20": 1.5,
    "fig7_updates_from_scratch": 5.0,
    "fig7_speed_up": 4.0,
    "share": 0.5,
}
"""How far from the paper's value ours may lie and still agree with it (the claims' margins, by
claim id or id prefix): 3 percentage points of relative error; 25 cm of distance at n = 10 and
15 cm at n = 24 (about a third and a half of the paper's values); 2 and 1.5 updates at n = 9
and 20; 5 updates from scratch; a speed-up within 4 of the paper's 11; for the chart claims, a
share of seeds of at least 1/2 (the paper's one run showed them, so they must be the typical
outcome, not every seed's)."""


def claim_verdict(
    paper: float | None, lo: float | None, hi: float | None, margin: float | None
) -> str:
    """A claim's verdict from our interval [lo, hi] and the paper's value +- margin:
    "consistent" when the interval lies within [paper - margin, paper + margin], "differs" when
    it excludes the paper's value (and is not inside the margin), "undecided" otherwise (the
    paper's value inside an interval wider than the margin) or when anything is missing."""
    vals = (paper, lo, hi, margin)
    if any(v is None or not math.isfinite(v) for v in vals):
        return "undecided"
    assert paper is not None and lo is not None and hi is not None and margin is not None
    if paper - margin <= lo and hi <= paper + margin:
        return "consistent"
    if hi < paper or lo > paper:
        return "differs"
    return "undecided"


def share_verdict(lo: float | None, hi: float | None, least: float) -> str:
    """A share of seeds against "at least `least` of the seeds": "consistent" when the whole
    interval is at least that, "differs" when the whole interval is below it, else (or with no
    interval) "undecided"."""
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return "undecided"
    if lo >= least:
        return "consistent"
    return "differs" if hi < least else "undecided"


def bound_verdict(lo: float | None, hi: float | None, bound: float) -> str:
    """An interval against "at most `bound`": "consistent" when it lies at or below the bound,
    "differs" when it lies above, "undecided" otherwise or without an interval."""
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return "undecided"
    if hi <= bound:
        return "consistent"
    return "differs" if lo > bound else "undecided"


def test_claim_verdict(test_verdict: str | None, expect: str) -> str:
    """A claim that b is lower ("b lower") or higher ("b higher") than a, from the paired test's
    verdict: "consistent" when the test shows the expected direction, "differs" when it shows
    the opposite one, "undecided" when it shows neither (or was not run)."""
    if test_verdict not in ("b lower", "b higher"):
        return "undecided"
    return "consistent" if test_verdict == expect else "differs"


test_claim_verdict.__test__ = False  # type: ignore[attr-defined]  # not a pytest test


def _row(claim_id: str, paper, ours, lo, hi, margin, verdict: str, **more) -> dict[str, Any]:
    return {
        "id": claim_id,
        "paper": paper,
        "ours": ours,
        "ci_low": lo,
        "ci_high": hi,
        "margin": margin,
        "verdict": verdict,
        **more,
    }


def _margin(claim_id: str) -> float | None:
    return MARGINS.get(claim_id, MARGINS.get(claim_id.rsplit("_n", 1)[0]))


def _curve_claim(claim_id: str, points: list[dict], n: int, paper: float) -> dict:
    p, n_used = nearest_point(points, n)
    p = p or {"mean": None, "ci_low": None, "ci_high": None}
    margin = _margin(claim_id)
    v = claim_verdict(paper, p["ci_low"], p["ci_high"], margin)
    return _row(
        claim_id, paper, p["mean"], p["ci_low"], p["ci_high"], margin, v, n=n, n_used=n_used
    )


def _value_claim(claim_id: str, value: Mapping | None, paper: float, **more) -> dict:
    value = value or {}
    lo, hi = value.get("ci_low"), value.get("ci_high")
    margin = _margin(claim_id)
    v = claim_verdict(paper, lo, hi, margin)
    return _row(claim_id, paper, value.get("value"), lo, hi, margin, v, **more)


def _share_claim(claim_id: str, flags: Sequence[bool]) -> dict:
    k, x = len(flags), sum(bool(f) for f in flags)
    lo, hi = clopper_pearson(x, k) if k else (None, None)
    lo = None if lo is None or not math.isfinite(lo) else lo
    hi = None if hi is None or not math.isfinite(hi) else hi
    margin = MARGINS["share"]
    v = share_verdict(lo, hi, 1.0 - margin)
    return _row(claim_id, 1.0, x / k if k else None, lo, hi, margin, v, seeds=x, of=k)


def seed_dimension(entry: Mapping) -> int | None:
    """The intrinsic dimension a seed reads: that of its largest chart (the one holding most
    policies; the first of equal ones), None without a measured chart."""
    charts = [c for c in entry.get("charts", []) if c.get("intrinsic_dimension") is not None]
    if not charts:
        return None
    return int(max(charts, key=lambda c: c.get("size", 0))["intrinsic_dimension"])


def _nearest_test(tests: Sequence[Mapping], a: str, b: str, measure: str, n: int) -> Mapping | None:
    mine = [t for t in tests if (t["a"], t["b"], t["measure"]) == (a, b, measure)]
    return min(mine, key=lambda t: (abs(t["n"] - n), t["n"])) if mine else None


def _test_claim(claim_id: str, test: Mapping | None, expect: str, n: int, **more) -> dict:
    if test is None:
        return _row(claim_id, None, None, None, None, None, "undecided", n=n, n_used=None, **more)
    v = test_claim_verdict(test["verdict"], expect)
    return _row(
        claim_id,
        None,
        test["mean_diff"],
        test["ci_low"],
        test["ci_high"],
        0.0,
        v,
        n=n,
        n_used=test["n"],
        p_holm=test["p_holm"],
        pairs=test["pairs"],
        seeds=test["seeds"],
        expect=expect,
        **more,
    )


def paper_claims(metrics: Mapping, structure: Mapping, init_rule: str) -> list[dict]:
    """The paper's quantitative claims of section 6, one row each (`claims_table`)."""
    out = []
    for n, v in PAPER["param_error"]:
        out.append(_curve_claim(f"fig5_policy_error_n{n}", metrics["param_error"]["plain"], n, v))
    for n, v in PAPER["param_error"]:
        out.append(_curve_claim(f"fig5_motion_error_n{n}", metrics["motion_error"]["plain"], n, v))
    for n, v in PAPER["distance_before_learning_m"]:
        points = metrics["distance_before_learning_m"]["plain"]
        out.append(_curve_claim(f"fig6_distance_n{n}", points, n, v))
    km = metrics.get("updates_km", {}).get("plain", [])
    for n, v in PAPER["updates_to_threshold"]:
        e, n_used = nearest_point(km, n)
        claim_id = f"fig7_updates_n{n}"
        out.append(_value_claim(claim_id, (e or {}).get("rmst"), v, n=n, n_used=n_used))
    sc = metrics["updates_from_scratch"]
    out.append(
        _value_claim("fig7_updates_from_scratch", sc.get("rmst"), PAPER["updates_from_scratch"])
    )
    n_late, paper_late = PAPER["updates_to_threshold"][-1]
    sp, n_used = nearest_point(metrics.get("speed_up", {}).get("plain", []), n_late)
    paper_speed = PAPER["updates_from_scratch"] / paper_late
    out.append(
        _value_claim(
            "fig7_speed_up", (sp or {}).get("median_ratio"), paper_speed, n=n_late, n_used=n_used
        )
    )
    main = structure.get(init_rule, [])
    out.append(_share_claim("charts_two", [e["n_charts"] == PAPER["n_charts"] for e in main]))
    out.append(_share_claim("charts_split", [paper_like_split(e) for e in main]))
    paper_dim = PAPER["intrinsic_dimension"]
    out.append(
        _share_claim("intrinsic_dimension_2", [seed_dimension(e) == paper_dim for e in main])
    )
    return out


_PAIRED_MEASURES = (("distance_before_learning_m", "distance"), ("updates_to_threshold", "updates"))
"""The measures of the reuse and hindsight claims and the short names in their ids."""


def own_claims(metrics: Mapping) -> list[dict]:
    """This reproduction's own claims: trajectory reuse against the plain skill (paired tests at
    `REUSE_GOAL`'s n) and its goals there, the same for hindsight reuse (`_hindsight_claims`),
    and, when they ran, the paper's skill against each other method and active against uniform
    selection (paired tests)."""
    tests = metrics.get("tests", [])
    n = int(REUSE_GOAL["n"])
    out = []
    for key, short in _PAIRED_MEASURES:
        t = _nearest_test(tests, "plain", "reuse", key, n)
        out.append(_test_claim(f"reuse_{short}_n{n}", t, "b lower", n, measure=key))
    reuse_curve = metrics["distance_before_learning_m"].get("reuse", [])
    out += _goal_row(f"reuse_goal_distance_n{n}", reuse_curve, "distance_before_learning_m", n)
    out += _hindsight_claims(metrics, n)
    own = ("paper", "paper_reuse", "paper_hindsight")  # the paper's skill, with reuse or not
    for other in [m for m in metrics.get("methods", {}) if m not in own]:
        t = _nearest_test(tests, "paper", other, "distance_before_learning_m", n)
        out.append(_test_claim(f"method_{other}_distance_n{n}", t, "b higher", n, method=other))
    if metrics.get("selection"):
        t = _nearest_test(tests, "uniform", "active", "distance_before_learning_m", n)
        out.append(_test_claim(f"selection_distance_n{n}", t, "b lower", n))
    return out


def _hindsight_claims(metrics: Mapping, n: int) -> list[dict]:
    """Hindsight reuse (method ``paper_hindsight``) against the plain skill at n: paired tests of
    the distance and the updates (lower expected), and `REUSE_GOAL`'s bounds on both (the
    interval at most 30 cm, at most 1 update); [] when the method did not run."""
    curves = metrics.get("methods", {}).get("paper_hindsight")
    if not curves:
        return []
    tests = metrics.get("tests", [])
    out = []
    for key, short in _PAIRED_MEASURES:
        t = _nearest_test(tests, "paper", "paper_hindsight", key, n)
        out.append(_test_claim(f"hindsight_{short}_n{n}", t, "b lower", n, measure=key))
    for key, short in _PAIRED_MEASURES:
        out += _goal_row(f"hindsight_goal_{short}_n{n}", curves.get(key, []), key, n)
    return out


def _goal_row(claim_id: str, curve: list[dict], key: str, n: int) -> list[dict]:
    """The claim that `curve` (a measure's points over n) at the size nearest `n` meets the
    reuse goal `REUSE_GOAL[key]` (`bound_verdict` of its interval); [] when nothing was run."""
    p, n_used = nearest_point(curve, n)
    if p is None:
        return []
    goal = REUSE_GOAL[key]
    v = bound_verdict(p["ci_low"], p["ci_high"], goal)
    return [_row(claim_id, goal, p["mean"], p["ci_low"], p["ci_high"], 0.0, v, n=n, n_used=n_used)]


def claims_table(metrics: Mapping, structure: Mapping, init_rule: str) -> list[dict]:
    """metrics.json ``claims``: every quantitative claim of the paper (`paper_claims`), then this
    reproduction's own (`own_claims`), each ``{id, paper, ours, ci_low, ci_high, margin, verdict}``
    (and ``n`` / ``n_used`` where a training-set size applies: the nearest size run when the
    paper's was not)."""
    return [*paper_claims(metrics, structure, init_rule), *own_claims(metrics)]


def claims_by_verdict(claims: Sequence[Mapping]) -> dict[str, list[str]]:
    """The claims' ids under each verdict, in the table's order."""
    return {v: [c["id"] for c in claims if c["verdict"] == v] for v in VERDICTS}
