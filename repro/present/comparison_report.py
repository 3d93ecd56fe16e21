"""The comparisons in the report: the methods and selection tables of REPORT.md, their verdicts
and figures.

Their text is ``repro/present/templates/methods.md.j2`` and ``selection.md.j2``; this module
computes what they say (`context`), the verdicts with `repro.present.conclusions`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from repro.present.conclusions import interval_separation, reaches_sooner
from repro.present.figures import save_figure
from repro.present.method_report import cell, methods_context, methods_figures
from repro.skill.methods import LABELS
from repro.study.comparisons import TASKS_TO_DISTANCE
from repro.study.method_eval import (
    headline_sizes,
    point_at,
)

__all__ = ["context", "draw", "selection_context"]


# ----------------------------------------------------------------------------------------------
# REPORT.md


def context(metrics: dict, sizes: Sequence[int], n_seeds: int) -> dict:
    """The comparisons' part of REPORT.md's context: ``methods`` (``templates/methods.md.j2``)
    and ``selection`` (``templates/selection.md.j2``), each None when it did not run."""
    methods = metrics.get("methods")
    sel = metrics.get("selection") or {}
    return {
        "methods": (
            methods_context(methods, sizes, n_seeds, metrics.get("tests", [])) if methods else None
        ),
        "selection": (
            selection_context(
                sel, metrics.get("selection_tasks_saved") or {}, sizes, metrics.get("tests", [])
            )
            if sel
            else None
        ),
    }


def selection_context(
    sel: dict, saved: dict, sizes: Sequence[int], tests: Sequence[dict] = ()
) -> dict:
    """What ``templates/selection.md.j2`` says: the table's sizes and cells (uniform, then
    active), and the verdict: whether active selection's mean curve reaches 30 cm with fewer
    tasks, at how many sizes its distance interval lies below / above uniform's, and the
    paired saving (None when not measured), and the paired tests' sizes at which active
    selection's distance before learning is lower / higher than uniform's."""
    cols = headline_sizes(sizes)
    rows = []
    for name in ("uniform", "active"):
        s = sel[name]
        cells = [cell(point_at(s["distance_before_learning_m"], n), 100.0, 0) for n in cols]
        cells += [cell(point_at(s["updates_to_threshold"], n), 1.0, 1) for n in cols]
        rows.append({"name": name, "cells": cells, "tasks": s["tasks_to_30cm"]})
    u, a = sel["uniform"], sel["active"]
    lower, higher = interval_separation(
        a["distance_before_learning_m"], u["distance_before_learning_m"]
    )
    active_n = a["tasks_to_30cm"]["n_for_mean_curve"]
    uniform_n = u["tasks_to_30cm"]["n_for_mean_curve"]
    return {
        "level": TASKS_TO_DISTANCE,
        "cols": cols,
        "rows": rows,
        "sooner": reaches_sooner(active_n, uniform_n),
        "active_n": active_n,
        "uniform_n": uniform_n,
        "lower": lower,
        "higher": higher,
        "n_sizes": len(u["distance_before_learning_m"]),
        "saved": saved if saved.get("mean") is not None else None,
        "paired": _paired_sizes(tests, "uniform", "active", "distance_before_learning_m"),
    }


def _paired_sizes(tests: Sequence[dict], a: str, b: str, measure: str) -> dict | None:
    """The sizes at which the paired test of b against a found b lower / higher (None: not
    tested)."""
    mine = [t for t in tests if (t["a"], t["b"], t["measure"]) == (a, b, measure)]
    if not mine:
        return None
    return {
        "lower": [t["n"] for t in mine if t["verdict"] == "b lower"],
        "higher": [t["n"] for t in mine if t["verdict"] == "b higher"],
        "total": len(mine),
    }


# ----------------------------------------------------------------------------------------------
# Figures


ROLLOUTS_FIGURE = "rollouts_figure.png"
"""Distance before learning against the training rollouts spent (`rollouts_figure`)."""

#: The methods of the rollouts figure, in drawing order.
ROLLOUT_METHODS = ("paper", "paper_reuse", "paper_hindsight", "nearest_neighbour", "creps")


def rollout_series(
    methods: dict, x_key: str = "rollouts"
) -> dict[str, list[tuple[float, float, float, float, bool]]]:
    """Per method (of `ROLLOUT_METHODS` measured with rollout counts): points (rollouts,
    distance before learning, its 95% interval, beyond the equal budgets?) in metres, the
    rollouts those of `x_key` ("rollouts": training; "total_rollouts": training and the
    held-out tasks' learning); C-REPS's ``beyond_budget`` points last."""
    out = {}
    for m in ROLLOUT_METHODS:
        entry = methods.get(m) or {}
        if x_key not in entry:
            continue
        pts = []
        for r, d in zip(entry[x_key], entry["distance_before_learning_m"], strict=True):
            if r["mean"] is not None and d["mean"] is not None:
                pts.append((r["mean"], d["mean"], d["ci_low"], d["ci_high"], False))
        for b in entry.get("beyond_budget") or []:
            d = b["distance_before_learning_m"]
            x = b["rollouts"] if x_key == "rollouts" else (b.get(x_key) or {}).get("mean")
            if d["mean"] is not None and x is not None:
                pts.append((float(x), d["mean"], d["ci_low"], d["ci_high"], True))
        if pts:
            out[m] = pts
    return out


def _rollouts_panel(ax, series: dict, xlabel: str, bands: bool = True) -> None:
    """One panel of `rollouts_figure`: bands when x grows with n (training rollouts), else
    (total rollouts, not monotone in n) vertical interval bars."""
    for i, (m, pts) in enumerate(series.items()):
        color = f"C{i}"
        ax.plot([p[0] for p in pts], [100 * p[1] for p in pts], "-", color=color, lw=2)
        equal = [p for p in pts if not p[4]]
        beyond = [p for p in pts if p[4]]
        ax.plot(
            [p[0] for p in equal],
            [100 * p[1] for p in equal],
            "o",
            color=color,
            ms=5,
            label=LABELS.get(m, m),
        )
        if beyond:
            ax.plot(
                [p[0] for p in beyond],
                [100 * p[1] for p in beyond],
                "o",
                mfc="white",
                color=color,
                ms=6,
                label="C-REPS beyond the skill's budgets",
            )
        band = [p for p in pts if p[2] is not None and p[3] is not None]
        if band:
            xs = [p[0] for p in band]
            lows = [100 * max(0.0, p[2]) for p in band]
            highs = [100 * p[3] for p in band]
            if bands:
                ax.fill_between(xs, lows, highs, color=color, alpha=0.1, lw=0)
            else:
                ax.vlines(xs, lows, highs, color=color, alpha=0.5, lw=1.5)
    ax.axhline(100 * TASKS_TO_DISTANCE, color="k", ls=":", lw=1, label="30 cm")
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylim(bottom=0)
    ax.grid(True, which="both", alpha=0.3)


def rollouts_figure(methods: dict, out: Path) -> list[str]:
    """rollouts_figure.png (and SVG): distance before learning against the training rollouts
    spent (left) and against the total rollouts, training plus the held-out tasks' learning to
    the threshold from the prediction (right), log axes, one line per method with its 95% band
    over seeds; C-REPS's points beyond the skill's budgets hollow. [] when no method has
    rollout counts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = rollout_series(methods, "rollouts")
    if not train:
        return []
    total = rollout_series(methods, "total_rollouts")
    fig, (left, right) = plt.subplots(1, 2, figsize=(12.0, 5.2), sharey=True, layout="constrained")
    _rollouts_panel(left, train, "training rollouts (PoWER on the first n tasks; C-REPS as many)")
    _rollouts_panel(
        right, total, "total rollouts (training + PoWER on the held-out tasks)", bands=False
    )
    left.set_ylabel("distance before learning (cm)")
    left.legend(fontsize=9, loc="upper right")
    fig.suptitle("Solve then regress, or learn the context directly? (95% bands over seeds)")
    save_figure(fig, out / ROLLOUTS_FIGURE, dpi=110)  # PNG and SVG, as every figure
    plt.close(fig)
    return [ROLLOUTS_FIGURE]


def draw(metrics: dict, out: Path) -> list[str]:
    """methods_figure5-7.png, rollouts_figure.png and selection_figure.png; returns the files
    written."""

    files = []
    methods = metrics.get("methods") or {}
    if methods:
        files += methods_figures(methods, out, metrics.get("updates_from_scratch"))
        files += rollouts_figure(methods, out)
    sel = metrics.get("selection") or {}
    if sel:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, key, scale, ylabel in (
            (axes[0], "distance_before_learning_m", 100.0, "distance before learning (cm)"),
            (axes[1], "updates_to_threshold", 1.0, "PoWER updates to 5 cm"),
        ):
            for name in ("uniform", "active"):
                pts = [p for p in sel[name][key] if p["mean"] is not None]
                n = [p["n"] for p in pts]
                ax.plot(n, [p["mean"] * scale for p in pts], marker="o", ms=3, label=name)
                if pts and all(p["ci_low"] is not None for p in pts):
                    ax.fill_between(
                        n,
                        [max(0.0, p["ci_low"]) * scale for p in pts],  # the measures are >= 0
                        [p["ci_high"] * scale for p in pts],
                        alpha=0.15,
                    )
            if key == "distance_before_learning_m":
                ax.axhline(100 * TASKS_TO_DISTANCE, color="k", ls=":", lw=1, label="30 cm")
            ax.set_xlabel("training tasks n")
            ax.set_ylabel(ylabel)
            ax.set_ylim(bottom=0)
            ax.legend(fontsize=8, loc="best")
        fig.suptitle("Uniform vs active task selection (paper's skill, 95% bands over seeds)")
        fig.tight_layout()
        save_figure(fig, out / "selection_figure.png", dpi=110)  # PNG and SVG
        plt.close(fig)
        files.append("selection_figure.png")
    return files
