"""What `repro sweep` writes about its cells besides their own folders: the headline numbers
of each cell's metrics.json (`HEADLINE`, `sweep_headline`, kept in sweep.json), what SWEEP.md
says of them (`sensitivity`, `goal_score`; the text is `repro.present.summaries.sweep_markdown`'s)
and the ``sweep_<key>.png`` figures. Everything here reads sweep.json's content only; running the
cells is `repro.study.sweep`'s.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from repro.core import safeio
from repro.study.measures import nearest_point
from repro.study.statistics import bootstrap_mean

__all__ = [
    "HEADLINE",
    "Metric",
    "safe_name",
    "sensitivity",
    "sweep_figures",
    "entry_text",
    "goal_score",
    "sweep_headline",
    "value_text",
]


@dataclass(frozen=True)
class Metric:
    """One headline metric: its key in `sweep_headline`'s result, its label in SWEEP.md, the
    factor and decimals it is shown with, the paper's value and which direction is best."""

    key: str
    label: str
    scale: float
    digits: int
    paper: float | None
    goal: str
    """"low" (lower is better), "high", or "paper" (closest to the paper's value is best)."""


HEADLINE: tuple[Metric, ...] = (
    Metric("param_error_6", "policy error, n = 6 (%)", 100, 1, 0.06, "low"),
    Metric("param_error_15", "policy error, n = 15 (%)", 100, 1, 0.03, "low"),
    Metric("motion_error_15", "motion error, n = 15 (%)", 100, 1, 0.03, "low"),
    Metric("distance_10_m", "distance before learning, n = 10 (cm)", 100, 0, 0.70, "low"),
    Metric("distance_24_m", "distance before learning, n = 24 (cm)", 100, 0, 0.30, "low"),
    Metric("updates_9", "updates, n = 9", 1, 1, 4.0, "low"),
    Metric("updates_20", "updates, n = 20", 1, 1, 2.0, "low"),
    Metric("updates_from_scratch", "updates from scratch", 1, 1, 22.0, "paper"),
    Metric("speedup_20", "speed-up over scratch, n = 20 (ratio of medians)", 1, 1, 11.0, "high"),
    Metric("n_charts", "charts per seed", 1, 1, 2.0, "paper"),
)
"""The sweep's headline metrics (plain skill). Each curve metric is read at the paper's n or the
nearest measured training-set size (``n`` in its entry says which)."""

_CURVES = {
    "param_error_6": ("param_error", 6),
    "param_error_15": ("param_error", 15),
    "motion_error_15": ("motion_error", 15),
    "distance_10_m": ("distance_before_learning_m", 10),
    "distance_24_m": ("distance_before_learning_m", 24),
    "updates_9": ("updates_to_threshold", 9),
    "updates_20": ("updates_to_threshold", 20),
}


def _entry(mean, lo=None, hi=None, n=None) -> dict[str, Any]:
    def num(x):
        return None if x is None or not math.isfinite(float(x)) else float(x)

    out: dict[str, Any] = {"mean": num(mean), "ci_low": num(lo), "ci_high": num(hi)}
    if n is not None:
        out["n"] = int(n)
    return out


def sweep_headline(metrics: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The `HEADLINE` numbers of one metrics.json: each ``{mean, ci_low, ci_high}`` (None where
    not measured), curve points with the ``n`` they were read at.

    The speed-up at n = 20 (nearest size) is metrics.json's ``speed_up`` ratio of Kaplan-Meier
    medians, with its bootstrap interval (None where unbounded); a metrics.json without
    ``speed_up`` falls back to the mean updates from scratch over the mean from the prediction,
    banded by the range of that ratio over the two intervals. Charts per seed: mean and
    bootstrap interval over seeds of the protocol rule's chart count.
    """

    out: dict[str, dict[str, Any]] = {}
    for key, (curve, n) in _CURVES.items():
        p, n_used = nearest_point(metrics[curve]["plain"], n)
        out[key] = (
            _entry(None) if p is None else _entry(p["mean"], p["ci_low"], p["ci_high"], n_used)
        )
    sc = metrics["updates_from_scratch"]
    out["updates_from_scratch"] = _entry(sc["mean"], sc["ci_low"], sc["ci_high"])
    speed = metrics.get("speed_up", {}).get("plain")
    p, n_used = nearest_point(metrics["updates_to_threshold"]["plain"], 20)
    if speed:
        point, n_used = nearest_point(speed, 20)
        r = (point or {}).get("median_ratio") or {}
        out["speedup_20"] = _entry(r.get("value"), r.get("ci_low"), r.get("ci_high"), n_used)
    elif p is None or p["mean"] is None or sc["mean"] is None:
        out["speedup_20"] = _entry(None)
    else:
        mean = sc["mean"] / max(p["mean"], 1e-9)
        lo = hi = None
        if None not in (sc["ci_low"], sc["ci_high"], p["ci_low"], p["ci_high"]):
            lo = max(sc["ci_low"], 0.0) / max(p["ci_high"], 1e-9)
            hi = sc["ci_high"] / max(p["ci_low"], 1e-9) if p["ci_low"] > 0 else None
        out["speedup_20"] = _entry(mean, lo, hi, n_used)
    per_seed = [c for c in metrics["n_charts"]["per_seed"] if c is not None]
    m, lo, hi = bootstrap_mean(per_seed)
    out["n_charts"] = _entry(m, lo, hi)
    return out


def safe_name(text: str) -> str:
    """`text` as part of a file name: every character but letters, digits and ``._-=+`` an
    underscore."""
    return "".join(c if c.isalnum() or c in "._-=+" else "_" for c in text)


# ----------------------------------------------------------------------------------------------
# What SWEEP.md and the figures read


def entry_text(e: Mapping[str, Any] | None, m: Metric) -> str:
    """A headline entry as ``mean [ci_low, ci_high]`` in `m`'s scale and decimals ("n/a" when
    not measured, "inf" for an open upper end)."""
    if e is None or e.get("mean") is None:
        return "n/a"
    s = f"{e['mean'] * m.scale:.{m.digits}f}"
    if e.get("ci_low") is not None and e.get("ci_high") is not None:
        s += f" [{e['ci_low'] * m.scale:.{m.digits}f}, {e['ci_high'] * m.scale:.{m.digits}f}]"
    elif e.get("ci_low") is not None:
        s += f" [{e['ci_low'] * m.scale:.{m.digits}f}, inf]"
    return s


def goal_score(e: Mapping[str, Any], m: Metric) -> float | None:
    """How good an entry is by `m`'s goal (lower is better; None when not measured)."""
    v = e.get("mean")
    if v is None:
        return None
    if m.goal == "low":
        return v
    if m.goal == "high":
        return -v
    return abs(v - (m.paper or 0.0))


def value_text(v: Any) -> str:
    """A swept value as SWEEP.md and the figures write it (a string as is, else JSON)."""
    return json.dumps(v) if not isinstance(v, str) else v


def sensitivity(doc: Mapping[str, Any]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per swept key and headline metric: how far the metric's mean moves across the key's
    values (the others held fixed, the largest move over their combinations), and whether two
    of those values give disjoint 95 % intervals (``sensitive``: True, False, or None when the
    intervals are unknown, e.g. with one seed)."""
    cells = doc["cells"]
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for key in doc["grid"]:
        others = [k for k in doc["grid"] if k != key]
        groups: dict[str, list[dict]] = {}
        for c in cells:
            g = json.dumps([c["overrides"][k] for k in others])
            groups.setdefault(g, []).append(c)
        out[key] = {}
        for m in HEADLINE:
            move, low_at, high_at, sensitive = 0.0, None, None, False
            unknown = False
            for members in groups.values():
                pts = [(c["overrides"][key], c["headline"][m.key]) for c in members]
                pts = [(v, e) for v, e in pts if e.get("mean") is not None]
                if len(pts) < 2:
                    continue
                lo_v, lo_e = min(pts, key=lambda p: p[1]["mean"])
                hi_v, hi_e = max(pts, key=lambda p: p[1]["mean"])
                if hi_e["mean"] - lo_e["mean"] >= move:
                    move = hi_e["mean"] - lo_e["mean"]
                    low_at, high_at = (lo_v, lo_e["mean"]), (hi_v, hi_e["mean"])
                for (_, a), (_, b) in itertools.combinations(pts, 2):
                    if None in (a["ci_low"], a["ci_high"], b["ci_low"], b["ci_high"]):
                        unknown = True
                    elif a["ci_low"] > b["ci_high"] or b["ci_low"] > a["ci_high"]:
                        sensitive = True
            out[key][m.key] = {
                "move": move if low_at else None,
                "lowest": low_at,
                "highest": high_at,
                "sensitive": True if sensitive else (None if unknown else False),
            }
    return out


def sweep_figures(doc: Mapping[str, Any], out: Path) -> list[Path]:
    """``sweep_<key>.png`` per swept key: every headline metric against the key's values."""
    if not doc["grid"] or len(doc["cells"]) < 2:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for key, values in doc["grid"].items():
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        pos = {json.dumps(v): (float(v) if numeric else float(i)) for i, v in enumerate(values)}
        others = [k for k in doc["grid"] if k != key]
        ncols = 5
        nrows = math.ceil(len(HEADLINE) / ncols)
        fig, axes = plt.subplots(nrows, ncols, figsize=(4 * ncols, 3.2 * nrows), squeeze=False)
        for ax, m in zip(axes.flat, HEADLINE, strict=False):
            groups: dict[str, list[dict]] = {}
            for c in doc["cells"]:
                name = ", ".join(
                    f"{k.split('.', 1)[1]}={value_text(c['overrides'][k])}" for k in others
                )
                groups.setdefault(name, []).append(c)
            for name, members in groups.items():
                pts = sorted(
                    (
                        (pos[json.dumps(c["overrides"][key])], c["headline"][m.key])
                        for c in members
                        if c["headline"][m.key].get("mean") is not None
                    ),
                    key=lambda p: p[0],
                )
                if not pts:
                    continue
                x = [p[0] for p in pts]
                y = [p[1]["mean"] * m.scale for p in pts]
                (line,) = ax.plot(x, y, "o-", label=name or None)
                band = [
                    (xi, p["ci_low"] * m.scale, p["ci_high"] * m.scale)
                    for xi, (_, p) in zip(x, pts, strict=True)
                    if p["ci_low"] is not None and p["ci_high"] is not None
                ]
                if band:
                    bx, lo, hi = zip(*band, strict=True)
                    ax.fill_between(bx, lo, hi, alpha=0.2, color=line.get_color())
            if m.paper is not None:
                ax.axhline(m.paper * m.scale, ls="--", color="0.4", lw=1, label="paper")
            ax.set_title(m.label, fontsize=9)
            ax.set_xlabel(key)
            if not numeric:
                ax.set_xticks(list(pos.values()), [value_text(v) for v in values])
        for ax in list(axes.flat)[len(HEADLINE) :]:
            ax.axis("off")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=8)
        fig.suptitle(f"Headline metrics against {key} (mean over seeds, 95 % band)")
        fig.tight_layout(rect=(0, 0.06, 1, 0.96))
        path = out / f"sweep_{safe_name(key)}.png"
        with safeio.atomic_output(path, force=True) as tmp:
            fig.savefig(tmp, format="png", dpi=90)
        plt.close(fig)
        written.append(path)
    return written
