"""The skill methods side by side in the report: the REPORT.md table and its verdict, and
figures 5-7 with one line per method."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from repro.core.safeio import atomic_output
from repro.skill.methods import LABELS
from repro.study.method_eval import _point, headline_sizes, methods_best

__all__ = ["methods_figures", "methods_markdown"]


def _cell(p: dict | None, scale: float, digits: int) -> str:
    if p is None or p["mean"] is None:
        return "-"
    text = f"{p['mean'] * scale:.{digits}f}"
    if p["ci_low"] is not None and p["ci_high"] is not None:
        text += f" [{p['ci_low'] * scale:.{digits}f}, {p['ci_high'] * scale:.{digits}f}]"
    return text


def methods_markdown(methods: Mapping[str, dict], sizes: Sequence[int], n_seeds: int) -> str:
    """REPORT.md's methods section: one table (methods x headline numbers) and the verdicts."""
    names = list(methods)
    if not names:
        return ""
    cols = headline_sizes(sizes)
    spec = [
        ("distance_before_learning_m", "distance before learning (cm)", 100.0, 0),
        ("updates_to_threshold", "updates to 5 cm", 1.0, 1),
        ("motion_error", "motion error (%)", 100.0, 1),
        ("param_error", "policy error (%)", 100.0, 0),
    ]
    head = ["method"] + [f"{label}, n = {n}" for key, label, _, _ in spec[:2] for n in cols]
    head += [f"{spec[2][1]}, n = {cols[-1]}", f"{spec[3][1]}, n = {cols[-1]}"]
    lines = [
        "## Skill methods side by side (beyond the paper)",
        "",
        f"Every method is fitted on the same first n training tasks of each seed and measured on "
        f"the same held-out tasks ({n_seeds} seeds; mean over seeds of the per-seed mean, 95% "
        "t-interval over seeds). `repro.skill.methods` describes each method. Figures "
        "`methods_figure5.png`, `methods_figure6.png` and `methods_figure7.png` draw every "
        "curve.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for m in names:
        cells = [LABELS.get(m, m)]
        for key, _, scale, digits in spec[:2]:
            cells += [_cell(_point(methods[m][key], n), scale, digits) for n in cols]
        cells.append(_cell(_point(methods[m][spec[2][0]], cols[-1]), 100.0, 1))
        cells.append(_cell(_point(methods[m][spec[3][0]], cols[-1]), 100.0, 0))
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Best method at each n (lowest mean, named only where its 95% interval lies below "
        'every other method\'s; otherwise "no difference"):',
        "",
    ]
    best = methods_best(methods)
    for key, label, _, _ in spec:
        entries = best.get(key, [])
        if entries and all(e["best"] == "no difference" for e in entries):
            lines.append(f"- {label}: no difference at any n")
            continue
        text = ", ".join(
            f"n = {e['n']}: {LABELS.get(e['best'], e['best'])}"
            if e["best"] != "no difference"
            else f"n = {e['n']}: no difference"
            for e in entries
        )
        lines.append(f"- {label}: {text}")
    lines.append("")
    lines.append(_verdict(methods, sizes))
    lines.append("")
    return "\n".join(lines)


def _verdict(methods: Mapping[str, dict], sizes: Sequence[int]) -> str:
    """One paragraph answering: does charts + SVR beat nearest neighbour and a GP here?"""
    if "paper" not in methods:
        return ""
    parts = []
    for other in ("nearest_neighbour", "gp", "one_chart", "linear"):
        if other not in methods:
            continue
        counts = []
        for key, label in (
            ("distance_before_learning_m", "distance"),
            ("updates_to_threshold", "updates"),
        ):
            better = worse = 0
            for p, q in zip(methods["paper"][key], methods[other][key], strict=True):
                if None in (p["ci_high"], q["ci_low"], p["ci_low"], q["ci_high"]):
                    continue
                better += p["ci_high"] < q["ci_low"]
                worse += q["ci_high"] < p["ci_low"]
            counts.append(f"{label} better at {better}, worse at {worse}")
        parts.append(f"vs {LABELS[other]}: " + ", ".join(counts))
    return (
        "Does chart discovery plus SVR beat the others? Sizes (of "
        f"{len(sizes)}) at which the paper's skill's 95% interval lies entirely below (better) "
        "or above (worse) the other method's: " + "; ".join(parts) + "."
    )


def methods_figures(methods: Mapping[str, dict], out_dir, scratch: dict | None = None) -> list:
    """Figures 5-7 with one line (and its 95% band) per method; returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(methods)
    spec = [
        ("methods_figure5.png", "param_error", 100.0, "relative policy error (%)", "Figure 5"),
        (
            "methods_figure6.png",
            "distance_before_learning_m",
            100.0,
            "distance before learning (cm)",
            "Figure 6",
        ),
        ("methods_figure7.png", "updates_to_threshold", 1.0, "PoWER updates to 5 cm", "Figure 7"),
    ]
    written = []
    for fname, key, scale, ylabel, title in spec:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for m in names:
            pts = [p for p in methods[m][key] if p["mean"] is not None]
            if not pts:
                continue
            n = [p["n"] for p in pts]
            ax.plot(  # dashed: one_chart often equals paper (a single chart found)
                n,
                [p["mean"] * scale for p in pts],
                marker="o",
                ms=3,
                ls="--" if m == "one_chart" else "-",
                label=LABELS.get(m, m),
            )
            lo = [p["ci_low"] for p in pts]
            hi = [p["ci_high"] for p in pts]
            if all(v is not None for v in lo + hi):
                ax.fill_between(n, [v * scale for v in lo], [v * scale for v in hi], alpha=0.12)
        if key == "updates_to_threshold" and scratch and scratch.get("mean") is not None:
            ax.axhline(scratch["mean"], color="k", ls="--", lw=1, label="from scratch")
        ax.set_xlabel("training tasks n")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title}, one line per skill method (95% bands over seeds)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        with atomic_output(out_dir / fname, force=True) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
        plt.close(fig)
        written.append(fname)
    return written
