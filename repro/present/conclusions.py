"""The report's conclusions: every verdict REPORT.md states, computed from the data.

A sentence of the report that states a conclusion ("consistent with the paper's 70 cm", "reuse
lands closer", "2 of 5 seeds show the paper's split") is never typed beside the number it is
about: one small function here decides it from the measured values, and the templates
(``repro/present/templates/``) only say what it decided. The verdicts against the paper's
values are the claims table's (`claims_table`): each from an interval (a bootstrap interval over
seeds, a Clopper-Pearson interval of a share of seeds) against the paper's value and a stated
margin (`MARGINS`), or from a paired test (`repro.study.inference.paired_tests`). Each
function has a unit test in ``tests/test_report_conclusions.py`` that feeds it hand-made data
and checks that the verdict flips when the data does.

The functions take plain values (metrics.json's curves, lists of points ``{"n", "mean",
"ci_low", "ci_high"}``, the chart-structure entries) and return booleans, counts or small
records; none of them formats text. The paper's values they compare with come from
`repro.study.paper.PAPER`, so a claim and the number it is compared with have one source.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from repro.study.claims import (
    MARGINS,
    REUSE_GOAL,
    SPLIT_TOLERANCE,
    VERDICTS,
    bound_verdict,
    claim_verdict,
    claims_by_verdict,
    claims_table,
    own_claims,
    paper_claims,
    paper_like_split,
    seed_dimension,
    share_verdict,
    test_claim_verdict,
)
from repro.study.paper import PAPER

__all__ = [
    "SPLIT_TOLERANCE",
    "MARGINS",
    "MIN_SEEDS",
    "REUSE_GOAL",
    "VERDICTS",
    "RuleSummary",
    "bound_verdict",
    "claim_verdict",
    "claims_by_verdict",
    "claims_table",
    "dimension_reading",
    "falls",
    "interval_separation",
    "mean_over",
    "no_difference_at_any_n",
    "own_claims",
    "paper_claims",
    "paper_like_split",
    "reaches_sooner",
    "rule_summary",
    "same_family_seeds",
    "scratch_paper_split",
    "seed_dimension",
    "share_verdict",
    "shrinks_while_error_stays",
    "test_claim_verdict",
    "too_few_seeds",
    "trend_ends",
]

MIN_SEEDS = 5
"""Seeds below which the report warns that the intervals are wide and most verdicts undecided."""

PAPER_LIKE_SEEDS = 4
"""Seeds (of the run's) that must show the paper's split for the report to agree with it."""

LARGE_ERROR = 2.0
"""The relative parameter error "stays large" above this multiple of the paper's value at its
largest n (3% at n = 15)."""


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
