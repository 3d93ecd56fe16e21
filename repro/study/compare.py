"""`repro compare A B`: does reproduction B agree with reference A?

A and B are report folders holding a metrics.json (``results/paper`` committed with the
repository, ``reports/paper`` from your own `make reproduce`). Two kinds of numbers are compared:

* the claims of A's metrics.json (its ``claims`` list: one entry per claim of the paper, with our
  value and its interval), matched by ``id``;
* the headline quantities (`HEADLINE_KEYS`: the curve points, updates from scratch, speed-up and
  charts of `repro.study.sweep_summary.sweep_headline`, the plain skill), always.

A number agrees when B's value lies within A's interval (the 95% interval over A's seeds); a
number without an interval in A must be equal in B; a number neither measured agrees. B agrees
with A when every number does. A curve point read at a different training-set size in A and in
B (different configs) disagrees: the two reproductions did not measure the same thing.

Pure functions over the two parsed files (`compare`, `comparison_text`) and one reader
(`read_metrics`) whose failures are one-line `CompareError`s.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from repro.study.sweep_summary import HEADLINE, sweep_headline

__all__ = [
    "HEADLINE_KEYS",
    "REQUIRED_KEYS",
    "CompareError",
    "Comparison",
    "Row",
    "compare",
    "comparison_text",
    "read_metrics",
]

HEADLINE_KEYS: tuple[str, ...] = tuple(m.key for m in HEADLINE)
"""The headline quantities compared besides the claims, in the order they are listed."""

REQUIRED_KEYS = (
    "param_error",
    "motion_error",
    "distance_before_learning_m",
    "updates_to_threshold",
    "updates_from_scratch",
    "n_charts",
    "seeds",
)
"""What makes a JSON file a repro metrics.json: the keys the headline quantities are read from
(`repro report` writes every one of them)."""

_METRICS = {m.key: m for m in HEADLINE}


class CompareError(ValueError):
    """A folder that cannot be compared (one line naming it and why)."""


@dataclass(frozen=True)
class Row:
    """One compared number: A's value and interval, B's value, and whether B lies within."""

    kind: str
    """"claim" or "headline"."""
    key: str
    label: str
    a: float | None
    a_low: float | None
    a_high: float | None
    b: float | None
    agrees: bool
    note: str = ""
    """Why it disagrees when it is not plainly outside (a size or a claim missing), or the
    claims' verdicts in A and B."""
    scale: float = 1.0
    """The factor the number is shown with (100 for a fraction shown in %, or m shown in cm)."""


@dataclass(frozen=True)
class Comparison:
    rows: tuple[Row, ...]

    @property
    def differing(self) -> list[str]:
        return [r.key for r in self.rows if not r.agrees]

    @property
    def agrees(self) -> bool:
        return not self.differing

    def to_json(self) -> dict[str, Any]:
        return {
            "agrees": self.agrees,
            "differing": self.differing,
            "rows": [asdict(r) for r in self.rows],
        }


def read_metrics(folder: str | os.PathLike) -> dict[str, Any]:
    """The metrics.json of a report folder (or the file itself), checked to be one of ours."""
    path = Path(folder)
    if path.is_dir():
        path = path / "metrics.json"
    elif not path.exists():
        raise CompareError(f"{folder} does not exist")
    if not path.is_file():
        raise CompareError(f"{folder} holds no metrics.json (a folder `repro reproduce` wrote?)")
    try:
        data = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise CompareError(f"{path} is not a metrics.json (not text)") from None
    except json.JSONDecodeError as exc:
        raise CompareError(f"{path} is not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(data, dict) or any(k not in data for k in REQUIRED_KEYS):
        raise CompareError(
            f"{path} is not a repro metrics.json (it lacks {', '.join(REQUIRED_KEYS)})"
        )
    return data


def _num(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    return float(x) if math.isfinite(x) else None


def _within(b: float | None, a: float | None, low: float | None, high: float | None) -> bool:
    """Whether B's value agrees with A's: within A's interval (a missing bound is open), equal to
    A's value when A has no interval, or neither measured."""
    if a is None or b is None:
        return a is None and b is None
    if low is None and high is None:
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return (low is None or b >= low) and (high is None or b <= high)


def _claim_rows(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[Row]:
    ours_b = {c.get("id"): c for c in b.get("claims", []) if isinstance(c, Mapping)}
    rows = []
    for claim in a.get("claims", []):
        if not isinstance(claim, Mapping) or "id" not in claim:
            continue
        key = str(claim["id"])
        other = ours_b.get(claim["id"])
        va, lo, hi = (_num(claim.get(k)) for k in ("ours", "ci_low", "ci_high"))
        if other is None:
            rows.append(Row("claim", key, key, va, lo, hi, None, False, "not in B"))
            continue
        vb = _num(other.get("ours"))
        note = f"verdict {claim.get('verdict', '?')} / {other.get('verdict', '?')}"
        rows.append(Row("claim", key, key, va, lo, hi, vb, _within(vb, va, lo, hi), note))
    return rows


def _headline(metrics: Mapping[str, Any], which: str) -> dict[str, dict[str, Any]]:
    try:
        return sweep_headline(metrics)
    except (KeyError, TypeError, IndexError, AttributeError) as exc:
        raise CompareError(f"{which}'s metrics.json has no readable headline ({exc!r})") from None


def _headline_rows(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[Row]:
    ha, hb = _headline(a, "A"), _headline(b, "B")
    rows = []
    for key in HEADLINE_KEYS:
        ea, eb = ha[key], hb[key]
        va, lo, hi, vb = ea["mean"], ea["ci_low"], ea["ci_high"], eb["mean"]
        label, scale = _METRICS[key].label, _METRICS[key].scale
        if ea.get("n") != eb.get("n"):
            note = f"read at n = {ea.get('n')} in A, n = {eb.get('n')} in B"
            rows.append(Row("headline", key, label, va, lo, hi, vb, False, note, scale))
            continue
        nominal = "n" not in ea or re.search(rf"n = {ea['n']}\b", label)
        note = "" if nominal else f"read at n = {ea['n']}"
        agrees = _within(vb, va, lo, hi)
        rows.append(Row("headline", key, label, va, lo, hi, vb, agrees, note, scale))
    return rows


def compare(a: Mapping[str, Any], b: Mapping[str, Any]) -> Comparison:
    """Every claim of A (when A has a ``claims`` list) and every headline quantity, B against
    A's interval."""
    return Comparison(tuple(_claim_rows(a, b) + _headline_rows(a, b)))


def _fmt(x: float | None, scale: float = 1.0) -> str:
    return "-" if x is None else f"{x * scale:.4g}"


def _interval(r: Row) -> str:
    if r.a_low is None and r.a_high is None:
        return _fmt(r.a, r.scale)
    return f"{_fmt(r.a, r.scale)} [{_fmt(r.a_low, r.scale)}, {_fmt(r.a_high, r.scale)}]"


def comparison_text(c: Comparison, names: Sequence[str] = ("A", "B")) -> str:
    """The comparison as a table (one line a number) and a verdict line."""
    head = ("", "number", f"{names[0]} [95% interval]", names[1], "within", "")
    lines = [head] + [
        (r.kind, r.label, _interval(r), _fmt(r.b, r.scale), "yes" if r.agrees else "NO", r.note)
        for r in c.rows
    ]
    widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
    text = [
        "  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)).rstrip()
        for line in lines
    ]
    n = len(c.rows)
    if c.agrees:
        text.append(f"verdict: {names[1]} agrees with {names[0]} on all {n} numbers")
    else:
        text.append(
            f"verdict: {names[1]} differs from {names[0]} on {len(c.differing)} of {n} numbers: "
            + ", ".join(c.differing)
        )
    return "\n".join(text)
