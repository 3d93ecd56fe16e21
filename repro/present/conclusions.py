"""The report's conclusions: every verdict REPORT.md states, computed from the data.

A sentence of the report that states a conclusion ("the policy error falls as n grows", "lower
with reuse at 3 of 7 sizes", "meets the 6%", "2 of 5 seeds show the paper's split") is never
typed beside the number it is about: one small function here decides it from the measured
values, and the templates (``repro/present/templates/``) only say what it decided. Each
function has a unit test in ``tests/test_report_conclusions.py`` that feeds it hand-made data
and checks that the verdict flips when the data does.

The functions take plain values (metrics.json's curves, lists of points ``{"n", "mean",
"ci_low", "ci_high"}``, the chart-structure entries) and return booleans, counts or small
records; none of them formats text. The paper's values they compare with come from
`repro.study.paper.PAPER`, so a claim and the number it is compared with have one source.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from repro.study.measures import _point
from repro.study.paper import PAPER

__all__ = [
    "MIN_SEEDS",
    "REUSE_GOAL",
    "Claim",
    "RuleSummary",
    "Versus",
    "dimension_reading",
    "falls",
    "holds",
    "interval_separation",
    "mean_over",
    "median_saving",
    "no_difference_at_any_n",
    "paper_like_split",
    "reaches_sooner",
    "reuse_effects",
    "rule_summary",
    "same_family_seeds",
    "scratch_paper_split",
    "shrinks_while_error_stays",
    "summary_claims",
    "too_few_seeds",
    "trend_ends",
    "versus",
]

MIN_SEEDS = 5
"""Seeds the issue asks for: with fewer the report warns that the intervals are wide."""

CLOSE = (0.8, 1.25)
"""A value whose ratio to the paper's lies in this range is "close to the paper's"."""

SPLIT_TOLERANCE = 0.35
"""How far (rad) from straight above the arm (pi/2) a chart split may lie and still count as
the paper's split."""

PAPER_LIKE_SEEDS = 4
"""Seeds (of the run's) that must show the paper's split for the report to agree with it."""

LARGE_ERROR = 2.0
"""The relative parameter error "stays large" above this multiple of the paper's value at its
largest n (3% at n = 15)."""

SAVING_SHORTFALL = 1.5
"""The saving of updates "is not the paper's" when it is below the paper's factor divided by
this."""


def too_few_seeds(n_seeds: int, wanted: int = MIN_SEEDS) -> bool:
    """True when fewer seeds than `wanted` were run (the report then warns)."""
    return n_seeds < wanted


def falls(points: Sequence[Mapping]) -> bool | None:
    """Whether a curve's last measured mean is below its first (None: fewer than 2 measured)."""
    pts = [p["mean"] for p in points if p["mean"] is not None]
    return None if len(pts) < 2 else pts[-1] < pts[0]


def trend_ends(points: Sequence[Mapping]) -> tuple[Mapping, Mapping] | None:
    """The first and last measured points of a curve (None: fewer than 2 measured)."""
    pts = [p for p in points if p["mean"] is not None]
    return None if len(pts) < 2 else (pts[0], pts[-1])


def mean_over(points: Sequence[Mapping], n_min: int) -> float | None:
    """The mean of a curve's measured means at n >= `n_min` (None: none measured there)."""
    vals = [p["mean"] for p in points if p["n"] >= n_min and p["mean"] is not None]
    return float(np.mean(vals)) if vals else None


@dataclass(frozen=True)
class Versus:
    """How a value of ours compares with the paper's: `verdict` is "not measured", "paper is
    0" (no ratio), "close" (the ratio lies in `CLOSE`) or "apart"."""

    verdict: str
    ours: float | None
    ratio: float | None


def versus(ours: float | None, paper: float) -> Versus:
    """Our value against the paper's (see `Versus`)."""
    if ours is None or not math.isfinite(ours):
        return Versus("not measured", ours, None)
    if paper == 0:
        return Versus("paper is 0", ours, None)
    r = ours / paper
    return Versus("close" if CLOSE[0] <= r <= CLOSE[1] else "apart", ours, r)


def median_saving(scratch_median: float | None, prediction_median: float | None) -> str:
    """What the median-over-median saving of updates is: "ratio" (both medians measured, the
    prediction's above 0), "unbounded" (the prediction's median is 0 updates) or "unmeasured"
    (a median is missing)."""
    if scratch_median is None or prediction_median is None:
        return "unmeasured"
    return "unbounded" if prediction_median == 0 else "ratio"


REUSE_GOAL = {"n": 10, "distance_before_learning_m": 0.30, "updates_to_threshold": 1.0}
"""This reproduction's own goals for trajectory reuse at n = 10 training tasks: at most 30 cm
before learning and at most 1 update (the paper proposes reuse in its section 8 and gives no
numbers for it)."""


def holds(value: float | None, bound: float) -> bool | None:
    """Whether a measured value meets a paper bound (at most it); None: not measured."""
    return None if value is None else value <= bound


def paper_like_split(entry: Mapping, tolerance: float = SPLIT_TOLERANCE) -> bool:
    """2 charts, each holding targets on one side of the arm, split once, within `tolerance`
    rad of straight above the arm (pi/2): the paper's structure."""
    if entry.get("n_charts") != 2:
        return False
    one_side = all(min(ch["left_of_arm"], ch["right_of_arm"]) == 0 for ch in entry["charts"])
    near_top = [b for b in entry["boundaries"] if abs(b["angle"] - math.pi / 2) <= tolerance]
    return one_side and len(entry["boundaries"]) == 1 and bool(near_top)


def scratch_paper_split(structure: Mapping[str, Sequence[Mapping]]) -> bool:
    """Whether every seed learned from scratch (the "scratch" rule) shows the paper's two charts
    (`paper_like_split`); False when that rule was not run."""
    scratch = structure.get("scratch") or []
    return bool(scratch) and all(paper_like_split(e) for e in scratch)


def same_family_seeds(entries: Sequence[Mapping]) -> tuple[int, int] | None:
    """(seeds whose charts all share one g-family, seeds with several charts), or None when
    no seed has several charts."""
    multi = [e for e in entries if (e["n_charts"] or 0) > 1]
    if not multi:
        return None
    same = sum(1 for e in multi if len({ch["family"] for ch in e["charts"]}) == 1)
    return same, len(multi)


@dataclass(frozen=True)
class RuleSummary:
    """The charts one initialisation rule produced over the seeds: charts per seed; of the
    `seeds`, how many had 2 charts and how many of those held targets on one side of the arm
    each; the range of their split angles (None: no 2-chart seed split); the g-families of all
    charts with their counts, sorted by family."""

    charts_per_seed: list
    seeds: int
    two: int
    one_sided: int
    split: tuple[float, float] | None
    families: list[tuple[str, int]]


def rule_summary(entries: Sequence[Mapping]) -> RuleSummary:
    """The `RuleSummary` of one rule's chart-structure entries (one a seed)."""
    two = [e for e in entries if e["n_charts"] == 2]
    one_sided = [
        e for e in two if all(min(ch["left_of_arm"], ch["right_of_arm"]) == 0 for ch in e["charts"])
    ]
    splits = [b["angle"] for e in two for b in e["boundaries"]]
    fams = Counter(ch["family"] for e in entries for ch in e["charts"])
    return RuleSummary(
        charts_per_seed=[e["n_charts"] for e in entries],
        seeds=len(entries),
        two=len(two),
        one_sided=len(one_sided),
        split=(min(splits), max(splits)) if splits else None,
        families=sorted(fams.items()),
    )


def reuse_effects(metrics: Mapping, keys: Sequence[str]) -> list[tuple[str, int, int]]:
    """(key, sizes at which the mean is lower with trajectory reuse, sizes where both variants
    were measured) for each metrics key that has such a size."""
    out = []
    for key in keys:
        plain = [p["mean"] for p in metrics[key]["plain"]]
        reuse = [p["mean"] for p in metrics[key]["reuse"]]
        pairs = [(a, b) for a, b in zip(plain, reuse, strict=True) if None not in (a, b)]
        if pairs:
            out.append((key, sum(1 for a, b in pairs if b < a), len(pairs)))
    return out


def interval_separation(ours: Sequence[Mapping], other: Sequence[Mapping]) -> tuple[int, int]:
    """(sizes at which our 95% interval lies entirely below the other curve's, sizes at which it
    lies entirely above), over the sizes where both intervals are defined."""
    below = above = 0
    for p, q in zip(ours, other, strict=True):
        if None in (p["ci_high"], q["ci_low"], p["ci_low"], q["ci_high"]):
            continue
        below += p["ci_high"] < q["ci_low"]
        above += q["ci_high"] < p["ci_low"]
    return below, above


def no_difference_at_any_n(entries: Sequence[Mapping]) -> bool:
    """Whether a measure's best-method entries (one an n) name no best method anywhere."""
    return bool(entries) and all(e["best"] == "no difference" for e in entries)


def reaches_sooner(n_a: int | None, n_b: int | None) -> bool:
    """Whether a curve that first reaches a level at n = `n_a` does so with fewer tasks than
    one reaching it at `n_b` (None: never reached)."""
    return (n_a or 10**9) < (n_b or 10**9)


def dimension_reading(most_common: int | None) -> str:
    """What the most common intrinsic dimension says: "curve" (1, the 1-D target surface),
    "unmeasured" (None: ISOMAP could not run) or "more" (more than the surface suggests)."""
    if most_common == 1:
        return "curve"
    return "unmeasured" if most_common is None else "more"


def shrinks_while_error_stays(metrics: Mapping) -> bool:
    """Whether the landing distance before learning falls with n while the relative parameter
    error stays large (`param_error_stays`): landing near the target without being near theta*."""
    return bool(falls(metrics["distance_before_learning_m"]["plain"])) and (
        param_error_stays(metrics) is not None
    )


def param_error_stays(metrics: Mapping) -> float | None:
    """The plain relative parameter error's mean over n >= the paper's largest n (15) when it
    is above `LARGE_ERROR` times the paper's value there (3%), else None."""
    n_last, paper_last = PAPER["param_error"][-1]
    late = mean_over(metrics["param_error"]["plain"], n_last)
    return late if late is not None and late > LARGE_ERROR * paper_last else None


# ----------------------------------------------------------------------------------------------
# "In short": the claims of the report's first paragraph


@dataclass(frozen=True)
class Claim:
    """One statement of the report's summary: `kind` names the sentence the template says
    (``templates/macros.md.j2``, macro ``claim``), `agrees` whether it agrees with the paper,
    `data` the values it states."""

    kind: str
    agrees: bool
    data: dict[str, Any] = field(default_factory=dict)


def _mean(p: Mapping | None) -> float | None:
    return None if p is None else p["mean"]


def curve_claims(metrics: Mapping) -> list[Claim]:
    """Whether the policy error and the distance before learning fall as n grows."""
    out = []
    for key in ("param_error", "distance_before_learning_m"):
        f = falls(metrics[key]["plain"])
        if f is not None:
            out.append(Claim("falls", f, {"key": key}))
    return out


def update_claims(metrics: Mapping) -> list[Claim]:
    """Whether starting from the prediction saves updates over learning from scratch (mean over
    n >= the paper's last n of figure 7), and whether the saving falls short of the paper's."""
    n_last, paper_late = PAPER["updates_to_threshold"][-1]
    paper_factor = PAPER["updates_from_scratch"] / paper_late
    sc = metrics["updates_from_scratch"]["mean"]
    late_u = mean_over(metrics["updates_to_threshold"]["plain"], n_last)
    out = []
    if sc is not None and late_u is not None:
        out.append(Claim("fewer_updates", late_u < sc))
    short = paper_factor / SAVING_SHORTFALL
    if sc is not None and late_u is not None and late_u > 0 and sc / late_u < short:
        out.append(Claim("saving", False, {"factor": sc / late_u, "paper": paper_factor}))
    return out


def level_claims(metrics: Mapping) -> list[Claim]:
    """Where our levels differ from the paper's: the landing distance at the paper's last n of
    figure 6, the relative parameter error late in figure 5, and whether the predicted motion
    meets the paper's 6% / 3% (figure 5's bounds)."""
    out = []
    n_d, paper_d = PAPER["distance_before_learning_m"][-1]
    p, _ = _point(metrics["distance_before_learning_m"]["plain"], n_d)
    if p is not None and p["mean"] is not None and versus(p["mean"], paper_d).verdict != "close":
        out.append(Claim("distance", False, {"n": p["n"], "mean": p["mean"], "paper": paper_d}))
    late = param_error_stays(metrics)
    if late is not None:
        paper = PAPER["param_error"][-1][1]
        out.append(Claim("param_error", False, {"mean": late, "paper": paper}))
    for n, bound in PAPER["param_error"]:
        p, _ = _point(metrics["motion_error"]["plain"], n)
        if p is not None and p["mean"] is not None:
            data = {"n": n, "mean": p["mean"], "bound": bound}
            out.append(Claim("motion", p["mean"] <= bound, data))
    return out


def chart_claims(metrics: Mapping, structure: Mapping, init_rule: str) -> list[Claim]:
    """The chart structure: the paper's two charts when learned from scratch (said only when
    every such seed shows them), and how many seeds of the protocol's rule show the paper's
    split (agrees from `PAPER_LIKE_SEEDS`)."""
    out = []
    if scratch_paper_split(structure):
        out.append(Claim("scratch_charts", True))
    main = structure.get(init_rule, [])
    like = sum(1 for e in main if paper_like_split(e))
    out.append(
        Claim(
            "paper_split",
            like >= PAPER_LIKE_SEEDS,
            {
                "rule": init_rule,
                "seeds": like,
                "of": len(main),
                "per_seed": metrics["n_charts"]["per_seed"],
            },
        )
    )
    return out


def summary_claims(metrics: Mapping, structure: Mapping, init_rule: str) -> list[Claim]:
    """Every claim of the summary, in the order the report says them (the agreeing ones, then
    the differing ones, each in this order)."""
    return [
        *curve_claims(metrics),
        *update_claims(metrics),
        *level_claims(metrics),
        *chart_claims(metrics, structure, init_rule),
    ]
