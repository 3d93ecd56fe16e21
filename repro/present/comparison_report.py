"""The comparisons in the report: the methods and selection tables of REPORT.md, their verdicts
and figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from repro.core.safeio import atomic_output
from repro.present.method_report import _cell, methods_figures, methods_markdown
from repro.study.comparisons import TASKS_TO_DISTANCE
from repro.study.method_eval import (
    _point,
    headline_sizes,
)

__all__ = ["draw", "markdown"]


# ----------------------------------------------------------------------------------------------
# REPORT.md and figures


def _fmt_tasks(t: dict) -> str:
    per = ", ".join("never" if v is None else str(v) for v in t["per_seed"])
    if t["mean"] is not None:
        ci = "" if t["ci_low"] is None else f" [{t['ci_low']:.1f}, {t['ci_high']:.1f}]"
        head = f"{t['mean']:.1f}{ci}"
    else:
        head = f"not reached by every seed ({t['reached']} of {len(t['per_seed'])})"
    curve = t["n_for_mean_curve"]
    return f"{head}; per seed {per}; mean curve at n = {curve if curve is not None else 'never'}"


def markdown(metrics: dict, sizes: Sequence[int], n_seeds: int) -> str:
    """The REPORT.md sections of the comparisons ("" when none ran)."""

    parts = []
    if metrics.get("methods"):
        parts.append(methods_markdown(metrics["methods"], sizes, n_seeds))
    sel = metrics.get("selection") or {}
    if sel:
        cols = headline_sizes(sizes)
        lines = [
            "## Uniform vs active task selection (beyond the paper)",
            "",
            "The paper's skill fitted on the first n training tasks, learned in the paper's "
            "uniform "
            "order or in the order `repro.learning.selection`'s expected-improvement criterion "
            "chose "
            "(`train-active-s<seed>.mcap`); the same held-out tasks. Figure "
            "`selection_figure.png`.",
            "",
            "| selection | "
            + " | ".join(f"distance before learning (cm), n = {n}" for n in cols)
            + " | "
            + " | ".join(f"updates, n = {n}" for n in cols)
            + " | training tasks to reach 30 cm (mean [95%]) |",
            "|" + "---|" * (2 + 2 * len(cols)),
        ]
        for name in ("uniform", "active"):
            s = sel[name]
            cells = [name]
            cells += [_cell(_point(s["distance_before_learning_m"], n), 100.0, 0) for n in cols]
            cells += [_cell(_point(s["updates_to_threshold"], n), 1.0, 1) for n in cols]
            cells.append(_fmt_tasks(s["tasks_to_30cm"]))
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", _selection_verdict(sel, metrics.get("selection_tasks_saved") or {}), ""]
        parts.append("\n".join(lines))
    return "\n".join(parts)


def _selection_verdict(sel: dict, saved: dict) -> str:
    u, a = sel["uniform"], sel["active"]
    tu, ta = u["tasks_to_30cm"], a["tasks_to_30cm"]
    better = worse = 0
    for p, q in zip(a["distance_before_learning_m"], u["distance_before_learning_m"], strict=True):
        if None in (p["ci_high"], q["ci_low"], p["ci_low"], q["ci_high"]):
            continue
        better += p["ci_high"] < q["ci_low"]
        worse += q["ci_high"] < p["ci_low"]
    n = len(u["distance_before_learning_m"])
    paired = ""
    if saved.get("mean") is not None:
        ci = (
            ""
            if saved["ci_low"] is None
            else f" [95%: {saved['ci_low']:.1f}, {saved['ci_high']:.1f}]"
        )
        paired = (
            f" Paired by seed, active selection needs {saved['mean']:.1f}{ci} fewer training "
            f"tasks to reach 30 cm (uniform minus active per seed: "
            f"{', '.join(str(v) for v in saved['per_seed'])})."
        )
    fewer = (
        "fewer"
        if (ta["n_for_mean_curve"] or 10**9) < (tu["n_for_mean_curve"] or 10**9)
        else "not fewer"
    )
    return (
        f"Does active selection reach 30 cm with fewer tasks? On the mean curve: {fewer} "
        f"(active at n = {ta['n_for_mean_curve']}, uniform at n = {tu['n_for_mean_curve']}). "
        f"The distance before learning is separately lower (95% intervals apart) with active "
        f"selection at {better} and separately higher at {worse} of {n} sizes." + paired
    )


def draw(metrics: dict, out: Path) -> list[str]:
    """methods_figure5-7.png and selection_figure.png; returns the files written."""

    files = []
    methods = metrics.get("methods") or {}
    if methods:
        files += methods_figures(methods, out, metrics.get("updates_from_scratch"))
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
                        [p["ci_low"] * scale for p in pts],
                        [p["ci_high"] * scale for p in pts],
                        alpha=0.15,
                    )
            if key == "distance_before_learning_m":
                ax.axhline(100 * TASKS_TO_DISTANCE, color="k", ls=":", lw=1, label="30 cm")
            ax.set_xlabel("training tasks n")
            ax.set_ylabel(ylabel)
            ax.legend(fontsize=8)
        fig.suptitle("Uniform vs active task selection (paper's skill, 95% bands over seeds)")
        fig.tight_layout()
        with atomic_output(out / "selection_figure.png", force=True) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
        plt.close(fig)
        files.append("selection_figure.png")
    return files
