"""REPORT.md's text: the numbers, table cells and conclusions of a reproduction, said by templates.

The prose lives in ``repro/present/templates/``: ``REPORT.md.j2`` (the paper's sections, in
order), ``differences.md.j2`` (the "Where we agree and where we do not" list), ``macros.md.j2``
(sentences said in several places, such as the summary's claims), ``methods.md.j2`` and
``selection.md.j2`` (the comparisons beyond the paper). To change a sentence, edit it there; the
names it uses are the context this module builds (`report_context`). A sentence that states a
conclusion (which claims hold, "lower with reuse at k of m sizes", "meets" / "misses", a trend)
says what a function of `repro.present.conclusions` decided from the data: change the rule
there, with its test in ``tests/test_report_conclusions.py``, never by typing a verdict into a
template.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from repro.core.commands import command
from repro.core.config import RunConfig
from repro.present import comparison_report
from repro.present import conclusions as cc
from repro.present.render import cell, render
from repro.skill.metrics import GROUPS, R2_GROUPS
from repro.study.jobs import VARIANTS
from repro.study.measures import _point
from repro.study.paper import PAPER

__all__ = ["FigureFacts", "report_context", "report_markdown"]

FigureFacts = Mapping[str, Any]
"""What `repro.present.report.draw_figures` drew that the text names: ``files`` (figure key ->
file), ``fig2_files`` (rule -> file), ``fig3_info`` (``note`` of chart 0's ISOMAP) and ``fig4``
(tasks ``a``, ``b``, ``c`` and the throws ``c_pred``, ``c_final`` of figure 4)."""


def report_markdown(
    ev: dict,
    metrics: dict,
    extra: dict,
    drawn: FigureFacts,
    config: RunConfig,
    rec_dir: str | os.PathLike,
    out: str | os.PathLike,
) -> str:
    """The text of REPORT.md (``templates/REPORT.md.j2`` filled by `report_context`)."""
    return render("REPORT.md.j2", **report_context(ev, metrics, extra, drawn, config, rec_dir, out))


def report_context(ev, metrics, extra, drawn, config, rec_dir, out) -> dict[str, Any]:
    """Every name ``REPORT.md.j2`` uses: from the evaluation file `ev`, metrics.json's values
    (`metrics`), `repro.study.results.compute_metrics`'s `extra`, the figures' facts (`drawn`)
    and the run's config."""
    speed = _speedups(metrics)
    return {
        **_header(ev, metrics, extra, config, rec_dir, out),
        **_tables(metrics, speed),
        **_figures(drawn, ev, config),
        "structure_rows": _structure_rows(extra["structure"]),
        **_differences(metrics, extra, ev, config, speed),
        **_protocol(metrics, extra, config),
        **_timing(ev),
        **comparison_report.context(metrics, extra["sizes"], len(ev["seeds"])),
    }


def _header(ev, metrics, extra, config, rec_dir, out) -> dict[str, Any]:
    seeds = metrics["seeds"]
    return {
        "n_tasks": config.experiment.n_tasks,
        "init_rule": ev["init_rule"],
        "n_test_tasks": config.reproduce.n_test_tasks,
        "sizes": extra["sizes"],
        "seeds": seeds,
        "few_seeds": cc.too_few_seeds(len(seeds)),
        "min_seeds": cc.MIN_SEEDS,
        "rec_dir": rec_dir,
        "redraw": command("repro", "report", rec_dir, "--out", out, "--force"),
        "paper": _paper(),
    }


def _paper() -> dict[str, Any]:
    """The paper's values the text says beside ours (`repro.study.paper.PAPER`)."""
    late = PAPER["updates_to_threshold"][-1][1]
    return {
        "scratch": PAPER["updates_from_scratch"],
        "late_updates": late,
        "speedup": PAPER["updates_from_scratch"] / late,
        "n_charts": PAPER["n_charts"],
        "dimension": PAPER["intrinsic_dimension"],
    }


# The paper's numbers (metrics key, scale, digits, unit, the paper's value's format).
_PAPER_ROWS = (
    ("param_error", 100.0, 1, "%", "{v:.0f}%"),
    ("distance_before_learning_m", 100.0, 0, " cm", "{v:.0f} cm"),
    ("updates_to_threshold", 1.0, 1, "", "{v:.0f}"),
)
# The scale-free measures (metrics key, scale, digits, unit), at n = 6 and 15.
_MEASURE_ROWS = (
    ("motion_error", 100, 1, "%"),
    ("param_error_abs", 1, 1, ""),
    ("param_error_vs_first_rollout", 100, 0, "%"),
)
_RELEASE_ROWS = (("position_m", 100, 1, " cm"), ("velocity_rel", 100, 1, "%"))
_SCALE_FREE_N = (6, 15)


def _pair(curves: Mapping, n: int, scale: float, digits: int, unit: str = "") -> dict:
    """The plain and reuse cells of one table row at n (nearest measured size)."""
    return {v: cell(_point(curves[v], n)[0], scale, digits, unit) for v in VARIANTS}


def _tables(metrics: dict, speed: dict | None) -> dict[str, Any]:
    """The two tables: the paper's numbers next to ours, and the scale-free measures."""
    paper_rows = []
    for key, scale, digits, unit, paper_fmt in _PAPER_ROWS:
        for n, v in PAPER[key]:
            n_used = _point(metrics[key]["plain"], n)[1]
            paper = paper_fmt.format(v=v * scale)
            row = {"key": key, "n": n, "n_used": n_used, "paper": paper}
            paper_rows.append(row | _pair(metrics[key], n, scale, digits, unit))
    rows = []
    for key, scale, digits, unit in _MEASURE_ROWS:
        rows += [
            {"kind": key, "n": n, **_pair(metrics[key], n, scale, digits, unit)}
            for n in _SCALE_FREE_N
        ]
    for key, scale, digits, unit in _RELEASE_ROWS:
        cur = metrics["release_state"][key]
        rows += [{"kind": key, "n": n, **_pair(cur, n, scale, digits, unit)} for n in _SCALE_FREE_N]
    for g in R2_GROUPS:
        cur = metrics["param_r2_by_group"][g]
        rows += [{"kind": "r2", "group": g, "n": n, **_pair(cur, n, 1, 2)} for n in _SCALE_FREE_N]
    for g in GROUPS:
        cur = metrics["param_error_by_group"][g]
        rows += [
            {"kind": "part", "group": g, "n": n, **_pair(cur, n, 100, 1, "%")}
            for n in _SCALE_FREE_N
        ]
    return {
        "paper_rows": paper_rows,
        "scratch": metrics["updates_from_scratch"],
        "speed": speed,
        "n_charts": metrics["n_charts"]["per_seed"],
        "dims": metrics["intrinsic_dimension"]["per_seed"],
        "scale_free_rows": rows,
    }


def _speedups(metrics: dict, n: int = 20) -> dict | None:
    """Figure 7's saving at n (nearest measured size): from-scratch updates over updates from
    the prediction, mean over mean for each variant and median over median for the plain one
    (None where not measured; the prediction's median beside it); None when a mean is
    missing."""
    sc = metrics["updates_from_scratch"]
    out: dict[str, Any] = {}
    for v in metrics["updates_to_threshold"]:
        p, n_used = _point(metrics["updates_to_threshold"][v], n)
        if p is None or p["mean"] is None or sc["mean"] is None:
            return None
        out["n"] = n_used
        out[f"{v}_mean"] = sc["mean"] / max(p["mean"], 1e-9)
    med = metrics.get("updates_to_threshold_median", {}).get("plain")
    pm = next((p for p in med or [] if p["n"] == out["n"]), None)
    out["prediction_median"] = pm["median"] if pm else None
    out["plain_median"] = (
        sc["median"] / max(pm["median"], 1e-9)
        if pm and pm["median"] is not None and sc.get("median") is not None
        else None
    )
    out.setdefault("reuse_mean", None)
    return out


def _figures(drawn: FigureFacts, ev: dict, config: RunConfig) -> dict[str, Any]:
    fig4 = drawn["fig4"]
    return {
        "figures": drawn["files"],
        "fig2_files": drawn["fig2_files"],
        "fig3_note": drawn["fig3_info"].get("note"),
        "fig4": {
            "a": fig4["a"],
            "b": fig4["b"],
            "c": fig4["c"],
            "n": ev["figure4"]["n"],
            "predicted": fig4["c_pred"],
            "final": fig4["c_final"],
            "threshold": config.experiment.threshold,
        },
    }


def _structure_rows(structure: Mapping[str, list[dict]]) -> list[dict]:
    """The chart-structure table: one row a rule and seed."""
    return [
        {
            "rule": rule,
            "seed": e["seed"],
            "solved": e["solved"],
            "tasks": e["tasks"],
            "n_charts": e["n_charts"],
            "sizes": e.get("sizes", []),
            "charts": e["charts"],
            "boundaries": e["boundaries"],
        }
        for rule, entries in structure.items()
        for e in entries
    ]


# ----------------------------------------------------------------------------------------------
# "Where we agree and where we do not"


def _differences(metrics, extra, ev, config, speed) -> dict[str, Any]:
    structure = extra["structure"]
    return {
        "claims": cc.summary_claims(metrics, structure, ev["init_rule"]),
        "fig5": _figure5(metrics, extra, config),
        "fig6": _figure6(metrics),
        "fig7": _figure7(metrics, config, speed),
        "reuse_effects": cc.reuse_effects(
            metrics, ("param_error", "distance_before_learning_m", "updates_to_threshold")
        ),
        "reuse_goal": _reuse_goal(metrics, extra),
        "charts": {
            "per_seed": metrics["n_charts"]["per_seed"],
            "by_rule": [(rule, cc.rule_summary(e)) for rule, e in structure.items()],
            "scratch_paper_split": cc.scratch_paper_split(structure),
            "same_family": cc.same_family_seeds(structure[ev["init_rule"]]),
        },
        "dimension": _dimension(metrics["intrinsic_dimension"]),
    }


def _figure5(metrics, extra, config) -> dict[str, Any]:
    """Figure 5's claims (the paper's 6% at n = 6, 3% at n = 15) under each measure."""

    def at(curve, n):
        return _point(curve["plain"], n)[0]

    def mean(p):
        return None if p is None else p["mean"]

    out: dict[str, Any] = {}
    for end, (n, bound) in zip(("first", "last"), PAPER["param_error"], strict=True):
        rel, mot = at(metrics["param_error"], n), at(metrics["motion_error"], n)
        out[end] = {
            "n": n,
            "bound": bound,
            "rel": rel,
            "rel_holds": cc.holds(mean(rel), bound),
            "motion": mot,
            "motion_holds": cc.holds(mean(mot), bound),
            "abs": at(metrics["param_error_abs"], n),
        }
    n_last = PAPER["param_error"][-1][0]
    r2 = {g: at(metrics["param_r2_by_group"][g], n_last) for g in R2_GROUPS}
    parts = {g: at(metrics["param_error_by_group"][g], n_last) for g in GROUPS}
    moved = extra["theta_star_moved"]
    out |= {
        "motion_falls": cc.falls(metrics["motion_error"]["plain"]),
        "r2": [(g, p) for g, p in r2.items() if p is not None],
        "parts": [(g, p) for g, p in parts.items() if p is not None],
        "theta_star": config.reproduce.theta_star,
        "moved": float(np.median(moved)) if moved else None,
        "moved_updates": float(np.median(extra["theta_star_updates"])) if moved else None,
    }
    return out


def _figure6(metrics) -> dict[str, Any]:
    curves = metrics["distance_before_learning_m"]
    at = []
    for n, v in PAPER["distance_before_learning_m"]:
        p, n_used = _point(curves["plain"], n)
        r, _ = _point(curves["reuse"], n)
        versus = cc.versus(p["mean"] if p else None, v)
        at.append({"n": n, "n_used": n_used, "plain": p, "reuse": r, "paper": v, "versus": versus})
    return {
        "falls": cc.falls(curves["plain"]),
        "ends": cc.trend_ends(curves["plain"]),
        "at": at,
        "shrinks_while_error_stays": cc.shrinks_while_error_stays(metrics),
    }


def _reuse_goal(metrics, extra) -> dict[str, Any] | None:
    """Trajectory reuse at `conclusions.REUSE_GOAL`'s n (nearest measured size): each goal's
    plain and reuse means, whether reuse meets it, the mean training-set sizes and the reused
    policies per training task."""
    n = int(cc.REUSE_GOAL["n"])
    out: dict[str, Any] = {}
    for key in ("distance_before_learning_m", "updates_to_threshold"):
        p, n_used = _point(metrics[key]["plain"], n)
        r, _ = _point(metrics[key]["reuse"], n)
        if p is None or r is None or r.get("mean") is None:
            return None
        goal = cc.REUSE_GOAL[key]
        out[key] = {"plain": p, "reuse": r, "goal": goal, "meets": cc.holds(r["mean"], goal)}
    out["n"] = n_used
    plain, reuse = extra["samples"]["plain"].get(n_used), extra["samples"]["reuse"].get(n_used)
    out["samples"] = None if plain is None or reuse is None else (plain, reuse)
    out["reused_per_task"] = None if out["samples"] is None else (reuse - plain) / plain
    return out


def _figure7(metrics, config, speed) -> dict[str, Any]:
    sc = metrics["updates_from_scratch"]
    at = []
    for n, v in PAPER["updates_to_threshold"]:
        p, n_used = _point(metrics["updates_to_threshold"]["plain"], n)
        at.append({"n": n, "n_used": n_used, "plain": p, "paper": v})
    n_late = PAPER["updates_to_threshold"][-1][0]
    return {
        "scratch": sc,
        "versus": cc.versus(sc["mean"], PAPER["updates_from_scratch"]),
        "at": at,
        "n_late": n_late,
        "late": cc.mean_over(metrics["updates_to_threshold"]["plain"], n_late),
        "paper_late": PAPER["updates_to_threshold"][-1][1],
        "speed": speed,
        "median_saving": (
            cc.median_saving(sc["median"], speed["prediction_median"]) if speed else None
        ),
        "sigma_g": config.power.sigma_g,
    }


def _dimension(idim: Mapping) -> dict[str, Any]:
    flat = [d for ds in idim["per_seed"] for d in ds if d is not None]
    return {
        "per_seed": idim["per_seed"],
        "most": idim["most_common"],
        "reading": cc.dimension_reading(idim["most_common"]),
        "spread": (min(flat), max(flat)) if flat else None,
        "paper": PAPER["intrinsic_dimension"],
    }


# ----------------------------------------------------------------------------------------------
# Protocol, calibrations, time


def _protocol(metrics, extra, config) -> dict[str, Any]:
    n_last = PAPER["param_error"][-1][0]
    return {
        "config": config,
        "counts": metrics["counts"],
        "rel_n": n_last,
        "rel_first": _point(metrics["param_error_vs_first_rollout"]["plain"], n_last)[0],
        "rel_star": _point(metrics["param_error"]["plain"], n_last)[0],
        "samples": [
            (n, extra["samples"]["plain"][n], extra["samples"]["reuse"][n]) for n in extra["sizes"]
        ],
    }


def _timing(ev) -> dict[str, Any]:
    machine = ev.get("machine", {})
    return {
        "workers": ev["workers"],
        "cpus": machine.get("cpus", "?"),
        "load": machine.get("load_average_1min_at_start"),
        "stages": ev["elapsed_s"],
    }
