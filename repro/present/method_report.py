"""The skill methods side by side in the report: the REPORT.md table and its verdict, and
figures 5-7 with one line per method.

The section's text is ``repro/present/templates/methods.md.j2``; this module computes what it
says (`methods_context`), the verdict's counts with `repro.present.conclusions`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from repro.present import figures
from repro.present.conclusions import no_difference_at_any_n
from repro.present.render import render
from repro.skill.methods import LABELS
from repro.study.method_eval import headline_sizes, methods_best, point_at

__all__ = ["methods_context", "methods_figures", "methods_markdown"]

# The table's measures (metrics key, scale, digits): the first two at every headline size, the
# others at the largest; their names are in templates/methods.md.j2.
_TABLE = (
    ("distance_before_learning_m", 100.0, 0),
    ("updates_to_threshold", 1.0, 1),
    ("motion_error", 100.0, 1),
    ("param_error", 100.0, 0),
)


def cell(p: dict | None, scale: float, digits: int) -> str:
    if p is None or p["mean"] is None:
        return "-"
    text = f"{p['mean'] * scale:.{digits}f}"
    if p["ci_low"] is not None and p["ci_high"] is not None:
        text += f" [{p['ci_low'] * scale:.{digits}f}, {p['ci_high'] * scale:.{digits}f}]"
    return text


def methods_context(
    methods: Mapping[str, dict], sizes: Sequence[int], n_seeds: int, tests: Sequence[dict] = ()
) -> dict:
    """What ``templates/methods.md.j2`` says: the table's sizes (``cols``) and rows of formatted
    cells (method label first), the best method at each n per measure, and, per other method,
    the paired tests' counts (`_paired`)."""
    cols = headline_sizes(sizes)
    rows = []
    for m in methods:
        cells = [LABELS.get(m, m)]
        for key, scale, digits in _TABLE[:2]:
            cells += [cell(point_at(methods[m][key], n), scale, digits) for n in cols]
        for key, scale, digits in _TABLE[2:]:
            cells.append(cell(point_at(methods[m][key], cols[-1]), scale, digits))
        rows.append(cells)
    best = methods_best(methods)
    best_lines = []
    for key, _, _ in _TABLE:
        entries = best.get(key, [])
        best_lines.append(
            {
                "key": key,
                "nowhere": no_difference_at_any_n(entries),
                "entries": [(e["n"], _best_label(e["best"])) for e in entries],
            }
        )
    return {
        "n_seeds": n_seeds,
        "cols": cols,
        "rows": rows,
        "best": best_lines,
        "n_sizes": len(sizes),
        "paired": _paired(tests),
        "creps": creps_context(methods, tests),
    }


def _verdict(tests: Sequence[dict], a: str, n: int) -> dict | None:
    """The paired test of C-REPS against `a` at n on the distance before learning."""
    for t in tests:
        if (t["a"], t["b"], t["measure"], t["n"]) == (a, "creps", "distance_before_learning_m", n):
            return t
    return None


def _paired_text(t: dict | None) -> str:
    """A paired test's mean difference over seeds (cm) with its interval and Holm p; "-" when
    absent, the parts that could not be computed (e.g. from one seed) left out."""
    if not t or t.get("mean_diff") is None:
        return "-"
    point = {"mean": t["mean_diff"], "ci_low": t.get("ci_low"), "ci_high": t.get("ci_high")}
    text = cell(point, 100, 0)
    if t.get("p_holm") is not None:
        text += f", Holm p = {t['p_holm']:.3f}"
    return text


def creps_context(methods: Mapping[str, dict], tests: Sequence[dict] = ()) -> dict | None:
    """What REPORT.md says of C-REPS against the paper's skill at equal training rollouts
    (``templates/methods.md.j2``): per measured n the rollouts and the distances and updates of
    C-REPS, the paper's skill (plain and with hindsight reuse) and nearest neighbour, the paired
    tests, C-REPS beyond the skill's budgets, its CPU cost, and the answer (`answer`: "regress"
    when C-REPS lands farther than the paper's skill at every measured size by the paired test,
    "direct" when nearer at every one, "mixed" otherwise). None when C-REPS did not run."""
    creps = methods.get("creps")
    if not creps or "rollouts" not in creps:
        return None
    others = [m for m in ("paper", "paper_hindsight", "nearest_neighbour") if m in methods]
    rows = []
    for r in creps["rollouts"]:
        n = r["n"]
        if r["mean"] is None:
            continue
        rows.append(
            {
                "n": n,
                "rollouts": f"{r['mean']:.0f}",
                "creps": cell(point_at(creps["distance_before_learning_m"], n), 100.0, 0),
                "creps_updates": cell(point_at(creps["updates_to_threshold"], n), 1.0, 1),
                "others": [
                    (
                        LABELS.get(m, m),
                        cell(point_at(methods[m]["distance_before_learning_m"], n), 100.0, 0),
                        cell(point_at(methods[m]["updates_to_threshold"], n), 1.0, 1),
                    )
                    for m in others
                ],
                "vs_paper": _verdict(tests, "paper", n),
                "vs_hindsight": _verdict(tests, "paper_hindsight", n),
            }
        )
    for r in rows:
        r["paired"] = _paired_text(r["vs_paper"])
    verdicts = [r["vs_paper"]["verdict"] for r in rows if r["vs_paper"]]
    by_verdict = {
        against: {
            v: [r["n"] for r in rows if r[key] and r[key]["verdict"] == v]
            for v in ("b higher", "b lower")
        }
        for against, key in (("paper", "vs_paper"), ("hindsight", "vs_hindsight"))
    }
    if verdicts and all(v == "b higher" for v in verdicts):
        answer = "regress"
    elif verdicts and all(v == "b lower" for v in verdicts):
        answer = "direct"
    else:
        answer = "mixed"
    beyond = [
        {
            "rollouts": b["rollouts"],
            "distance": cell(b["distance_before_learning_m"], 100.0, 0),
            "updates": cell(b["updates"], 1.0, 1),
        }
        for b in creps.get("beyond_budget") or []
    ]
    cpu = creps.get("cpu_s_per_seed") or {}
    return {
        "rows": rows,
        "answer": answer,
        "higher": sum(v == "b higher" for v in verdicts),
        "lower": sum(v == "b lower" for v in verdicts),
        "tested": len(verdicts),
        "farther_n": by_verdict["paper"]["b higher"],
        "nearer_n": by_verdict["paper"]["b lower"],
        "hindsight_farther_n": by_verdict["hindsight"]["b higher"],
        "hindsight_nearer_n": by_verdict["hindsight"]["b lower"],
        "hindsight_tested": sum(1 for r in rows if r["vs_hindsight"]),
        "beyond": beyond,
        "cpu_train": cell(cpu.get("train"), 1.0, 1) if cpu else None,
        "cpu_total": cell(cpu.get("total"), 1.0, 1) if cpu else None,
    }


def _paired(tests: Sequence[dict]) -> list[dict]:
    """Per other method, (sizes where it is higher than the paper's skill, sizes where it is
    lower) for the distance and the updates, from the paired tests ``a = "paper"``."""
    out = []
    for other in dict.fromkeys(t["b"] for t in tests if t["a"] == "paper"):
        counts = {}
        for key, short in (
            ("distance_before_learning_m", "distance"),
            ("updates_to_threshold", "updates"),
        ):
            mine = [t for t in tests if (t["a"], t["b"], t["measure"]) == ("paper", other, key)]
            counts[short] = (
                sum(t["verdict"] == "b higher" for t in mine),
                sum(t["verdict"] == "b lower" for t in mine),
            )
        out.append({"label": LABELS.get(other, other), **counts})
    return out


def _best_label(best: str) -> str:
    return "intervals overlap" if best == "no difference" else LABELS.get(best, best)


def methods_markdown(methods: Mapping[str, dict], sizes: Sequence[int], n_seeds: int) -> str:
    """REPORT.md's methods section: one table (methods x headline numbers) and the verdicts
    (``templates/methods.md.j2``; "" when there are no methods)."""
    if not methods:
        return ""
    return render("methods.md.j2", methods=methods_context(methods, sizes, n_seeds))


def methods_figures(methods: Mapping[str, dict], out_dir, scratch: dict | None = None) -> list:
    """Figures 5-7 with one line (and its 95% band) per method, drawn as the paper's figures
    (`repro.present.figures.curve_figure`: PNG and SVG, legend below, bands clipped at 0, the
    from-scratch level on figure 7); returns the PNG names."""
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
        curves = {
            LABELS.get(m, m): [p for p in methods[m][key] if p["mean"] is not None] for m in methods
        }
        baseline = None
        if key == "updates_to_threshold" and scratch and scratch.get("mean") is not None:
            baseline = figures.Baseline(scratch, "from scratch")
        figures.curve_figure(
            Path(out_dir) / fname,
            {label: pts for label, pts in curves.items() if pts},
            ylabel=ylabel,
            title=f"{title}, one line per skill method (95% bands over seeds)",
            scale=scale,
            baseline=baseline,
            dashed=[LABELS.get("one_chart", "one_chart")],  # it often equals the paper's skill
            band_alpha=0.1,
        )
        written.append(fname)
    return written
