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
from pathlib import Path
from typing import Any

import numpy as np

from repro.core.commands import command
from repro.core.config import RunConfig
from repro.present import comparison_report
from repro.present import conclusions as cc
from repro.present.render import cell, render, seed_range
from repro.skill.methods import LABELS
from repro.skill.metrics import GROUPS, R2_GROUPS
from repro.study.inference import ALPHA
from repro.study.jobs import VARIANTS
from repro.study.measures import nearest_point
from repro.study.options import VARIANT_METHODS
from repro.study.paper import PAPER, REUSE_QUOTES

__all__ = ["FigureFacts", "report_context", "report_markdown", "stopped_improvements"]

FigureFacts = Mapping[str, Any]
"""What `repro.present.report.draw_figures` drew that the text names: ``files`` (figure key ->
file), ``fig2_files`` (rule -> file), ``fig3_info`` (``note`` of chart 0's ISOMAP) and ``fig4``
(tasks ``a``, ``b``, ``c`` and the throws ``c_pred``, ``c_final`` of figure 4), ``fig7b`` (figure
7b's ``cap``, ``sources`` and the seeds of each recorded ``prediction_seeds``)."""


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
    claims = metrics.get("claims") or cc.claims_table(metrics, extra["structure"], ev["init_rule"])
    speed = _speedups(metrics)
    rows = [_claim_row(c) for c in claims]  # the table and the summary name claims alike
    return {
        **_header(ev, metrics, extra, config, rec_dir, out),
        "claims": claims,
        "claim_rows": rows,
        "by_verdict": cc.claims_by_verdict(claims),
        "margins": cc.MARGINS,
        **_tables(metrics, speed),
        **_figures(drawn, ev, config),
        "structure_rows": _structure_rows(extra["structure"]),
        **_differences(metrics, extra, ev, config, speed, {r["id"]: r for r in rows}),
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
        "seeds_text": seed_range(seeds),
        "few_seeds": cc.too_few_seeds(len(seeds)),
        "min_seeds": cc.MIN_SEEDS,
        "interval_method": metrics.get("interval_method", ""),
        "alpha": ALPHA,
        "calibration": _calibration(metrics.get("calibration"), seeds),
        "theta_star_source": metrics.get("theta_star"),
        "ablation": (Path(out) / ".." / "ablation" / "ABLATION.md").is_file(),
        "reach": (Path(out) / ".." / "reach" / "REPORT.md").is_file(),
        "rec_dir": rec_dir,
        "redraw": command("repro", "report", rec_dir, "--out", out, "--force"),
        "paper": _paper(),
    }


def _calibration(cal: Mapping | None, seeds) -> dict[str, Any] | None:
    """What the report says of the calibration metrics.json records (None: none recorded): its
    parameter, value and seeds, and whether those seeds are disjoint from the reported ones."""
    if not cal:
        return None
    used = list(cal.get("seeds") or [])
    return {
        **cal,
        "seeds": used,
        "seeds_text": seed_range(used),
        "disjoint": not set(used) & set(seeds),
    }


_CLAIM_FORMAT = (
    ("fig5_", 100.0, 1, "%"),
    ("fig6_", 100.0, 0, " cm"),
    ("reuse_distance", 100.0, 0, " cm"),
    ("reuse_goal", 100.0, 0, " cm"),
    ("hindsight_distance", 100.0, 0, " cm"),
    ("hindsight_goal_distance", 100.0, 0, " cm"),
    ("method_", 100.0, 0, " cm"),
    ("selection_", 100.0, 0, " cm"),
    ("charts_", 100.0, 0, "% of seeds"),
    ("intrinsic_", 100.0, 0, "% of seeds"),
    ("", 1.0, 1, ""),
)
"""How each claim's numbers are shown (id prefix, scale, digits, unit): the first match."""


def _claim_row(c: Mapping) -> dict[str, Any]:
    """One row of the claims table: the claim and its numbers formatted for the report."""
    _, scale, digits, unit = next(f for f in _CLAIM_FORMAT if c["id"].startswith(f[0]))

    def fmt(x):
        return "n/a" if x is None else f"{x * scale:.{digits}f}{unit}"

    ours = fmt(c["ours"])
    if c["ours"] is None and c.get("unbounded"):
        ours = "unbounded"
    if c["ci_low"] is not None or c["ci_high"] is not None:
        lo = "n/a" if c["ci_low"] is None else f"{c['ci_low'] * scale:.{digits}f}"
        hi = "unbounded" if c["ci_high"] is None else f"{c['ci_high'] * scale:.{digits}f}"
        ours += f" [{lo}, {hi}]"
    margin = c["margin"]
    return {
        **c,
        "method_label": LABELS.get(c.get("method", ""), c.get("method")),
        "paper_cell": fmt(c["paper"]),
        "ours_cell": ours,
        "margin_cell": "n/a" if margin is None else f"{margin * scale:.{digits}f}{unit}",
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
    return {v: cell(nearest_point(curves[v], n)[0], scale, digits, unit) for v in VARIANTS}


def _tables(metrics: dict, speed: dict | None) -> dict[str, Any]:
    """The diagnostics table (the scale-free measures, R^2 and the error's parts) and the
    numbers the text quotes beside it."""
    rows = []
    measure_rows = list(_MEASURE_ROWS)
    if "motion_error_clipped" in metrics:
        measure_rows.insert(1, ("motion_error_clipped", 100, 1, "%"))
    for key, scale, digits, unit in measure_rows:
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
        "scratch": metrics["updates_from_scratch"],
        "speed": speed,
        "n_charts": metrics["n_charts"]["per_seed"],
        "dims": metrics["intrinsic_dimension"]["per_seed"],
        "scale_free_rows": rows,
    }


def _speedups(metrics: dict, n: int = 20) -> dict | None:
    """Figure 7's speed-up at n (nearest measured size), from metrics.json ``speed_up``: per
    cap (the stated one, then the re-censored ones), the plain and reuse points ``{n,
    median_ratio, rmst_ratio, mean_ratio}``; None when not measured."""
    sp = metrics.get("speed_up")
    if not sp or not sp.get("plain"):
        return None
    caps = [(sp["cap"], sp)] + [(int(c), v) for c, v in sp.get("recensored", {}).items()]
    out: dict[str, Any] = {"caps": []}
    for cap, points in caps:
        p, n_used = nearest_point(points["plain"], n)
        r = nearest_point(points["reuse"], n)[0] if points.get("reuse") else None
        out["n"] = n_used
        out["caps"].append({"cap": cap, "plain": p, "reuse": r})
    return out


def _figures(drawn: FigureFacts, ev: dict, config: RunConfig) -> dict[str, Any]:
    fig4 = drawn["fig4"]
    return {
        "figures": drawn["files"],
        "fig2_files": drawn["fig2_files"],
        "fig3_note": drawn["fig3_info"].get("note"),
        "fig7b": drawn.get("fig7b"),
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


def _differences(metrics, extra, ev, config, speed, claims: Mapping[str, dict]) -> dict[str, Any]:
    structure = extra["structure"]
    return {
        "claim": claims,
        "fig5": _figure5(metrics, extra, config),
        "fig6": _figure6(metrics),
        "fig7": _figure7(metrics, config, speed),
        "reuse_tests": _test_counts(metrics.get("tests", []), "plain", "reuse"),
        "reuse_goal": _reuse_goal(metrics, extra),
        "reuse_sources": _reuse_sources(metrics, ev, config),
        "charts": {
            "per_seed": metrics["n_charts"]["per_seed"],
            "by_rule": [(rule, cc.rule_summary(e)) for rule, e in structure.items()],
            "scratch_paper_split": cc.scratch_paper_split(structure),
            "same_family": cc.same_family_seeds(structure[ev["init_rule"]]),
        },
        "dimension": _dimension(metrics["intrinsic_dimension"]),
    }


def _test_counts(tests, a: str, b: str) -> list[dict[str, Any]]:
    """Per measure, the sizes at which the paired test of b against a found b lower, b higher,
    or neither (`repro.study.inference.paired_tests`' verdicts)."""
    out = []
    for key in dict.fromkeys(t["measure"] for t in tests if (t["a"], t["b"]) == (a, b)):
        mine = [t for t in tests if (t["a"], t["b"], t["measure"]) == (a, b, key)]
        out.append(
            {
                "key": key,
                "lower": [t["n"] for t in mine if t["verdict"] == "b lower"],
                "higher": [t["n"] for t in mine if t["verdict"] == "b higher"],
                "total": len(mine),
            }
        )
    return out


def _figure5(metrics, extra, config) -> dict[str, Any]:
    """Figure 5's numbers (the paper's 6% at n = 6, 3% at n = 15) under each measure."""

    def at(curve, n):
        return nearest_point(curve["plain"], n)[0]

    out: dict[str, Any] = {}
    for end, (n, bound) in zip(("first", "last"), PAPER["param_error"], strict=True):
        out[end] = {
            "n": n,
            "bound": bound,
            "rel": at(metrics["param_error"], n),
            "motion": at(metrics["motion_error"], n),
            "clipped": (
                at(metrics["motion_error_clipped"], n)
                if "motion_error_clipped" in metrics
                else None
            ),
            "abs": at(metrics["param_error_abs"], n),
        }
    n_last = PAPER["param_error"][-1][0]
    r2 = {g: at(metrics["param_r2_by_group"][g], n_last) for g in R2_GROUPS}
    parts = {g: at(metrics["param_error_by_group"][g], n_last) for g in GROUPS}
    moved = extra["theta_star_moved"]
    out |= {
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
        p, n_used = nearest_point(curves["plain"], n)
        r, _ = nearest_point(curves["reuse"], n)
        at.append({"n": n, "n_used": n_used, "plain": p, "reuse": r, "paper": v})
    return {
        "ends": cc.trend_ends(curves["plain"]),
        "at": at,
        "shrinks_while_error_stays": cc.shrinks_while_error_stays(metrics),
    }


def _reuse_goal(metrics, extra) -> dict[str, Any] | None:
    """Trajectory reuse at `conclusions.REUSE_GOAL`'s n (nearest measured size): the distance's
    plain and reuse points and goal, the mean training-set sizes and the reused policies per
    training task (None when reuse was not measured there)."""
    n = int(cc.REUSE_GOAL["n"])
    key = "distance_before_learning_m"
    p, n_used = nearest_point(metrics[key]["plain"], n)
    r, _ = nearest_point(metrics[key].get("reuse", []), n)
    if p is None or r is None or r.get("mean") is None:
        return None
    out: dict[str, Any] = {"plain": p, "reuse": r, "goal": cc.REUSE_GOAL[key], "n": n_used}
    plain, reuse = extra["samples"]["plain"].get(n_used), extra["samples"]["reuse"].get(n_used)
    out["samples"] = None if plain is None or reuse is None else (plain, reuse)
    out["reused_per_task"] = None if out["samples"] is None else (reuse - plain) / plain
    return out


def _reuse_sources(metrics, ev, config) -> dict[str, Any] | None:
    """The two ways of reusing PoWER's trajectory side by side at `conclusions.REUSE_GOAL`'s n
    (nearest measured size), each with the paper's sentence it follows
    (`repro.study.paper.REUSE_QUOTES`), against the plain skill: per method its distance,
    updates and policy error points and its mean training-set size; None without the
    ``paper_hindsight`` method."""
    methods = metrics.get("methods") or {}
    if "paper_hindsight" not in methods:
        return None
    n = int(cc.REUSE_GOAL["n"])
    rows = []
    for name in ("paper", "paper_reuse", "paper_hindsight"):
        curves = methods.get(name)
        if curves is None:
            continue
        p, n_used = nearest_point(curves["distance_before_learning_m"], n)
        samples = _mean_samples(ev, name, n_used)
        rows.append(
            {
                "name": name,
                "label": LABELS.get(name, name),
                "quote": REUSE_QUOTES.get(name),
                "distance": p,
                "updates": nearest_point(curves["updates_to_threshold"], n)[0],
                "param_error": nearest_point(curves["param_error"], n)[0],
                "samples": samples,
            }
        )
    n_used = nearest_point(methods["paper_hindsight"]["distance_before_learning_m"], n)[1]
    return {
        "n": n_used,
        "rows": rows,
        "stopped": stopped_improvements(metrics, ev, "paper_hindsight", n_used),
        "source": config.reproduce.reuse_source,
        "reuse_cap": config.reproduce.reuse_max_per_task,
        "hindsight_cap": config.reproduce.hindsight_max_per_task,
        "goal_distance": cc.REUSE_GOAL["distance_before_learning_m"],
        "goal_updates": cc.REUSE_GOAL["updates_to_threshold"],
    }


def stopped_improvements(metrics, ev, method: str, n: int | None) -> dict[str, Any] | None:
    """The improvements of `method` at n that stopped at the cap (metrics.json ``censored``,
    `repro.study.censored`): how many of how many, their share of all the updates counted at
    n (the restricted mean's numerator), and per task its seed, target angle, where the
    prediction landed, and whether scratch and the plain skill fared the same; None when the
    metrics do not list them."""
    censored = metrics.get("censored")
    if censored is None or n is None:
        return None
    rows = [r for r in ev.get("methods_results", []) if r["method"] == method and r["n"] == n]
    total = sum(u for r in rows for u in r["updates"] if u is not None)
    tasks = [t for t in censored["tasks"] if t["method"] == method and t["n"] == n]
    return {
        "count": len(tasks),
        "of": sum(len(r["updates"]) for r in rows),
        "cap": censored["cap"],
        "share": (sum(t["updates"] for t in tasks) / total) if total else None,
        "tasks": tasks,
        "seeds": sorted({t["seed"] for t in tasks}),
        "all_floor": bool(tasks) and all(t["hit_surface"] == "floor" for t in tasks),
        "scratch_solved": sum(1 for t in tasks if t["scratch_solved"]),
        "plain_censored": sum(1 for t in tasks if t["plain_censored"]),
    }


def _mean_samples(ev, method: str, n: int | None) -> float | None:
    """The mean training-set size (samples) of one of the paper's methods at n, over seeds:
    the study's own rows for "paper" (plain) and "paper_reuse" (reuse), the comparisons' rows
    for the others; None when not measured."""
    own = {m: v for v, m in VARIANT_METHODS.items()}
    if method in own:
        rows = [r for r in ev["results"] if r["variant"] == own[method]]
        sizes = [r["n_samples"] for r in rows if r["n"] == n]
    else:
        rows = [r for r in ev.get("methods_results") or [] if r["method"] == method]
        sizes = [r["n_samples"] for r in rows if r["n"] == n]
    return float(np.mean(sizes)) if sizes else None


def _figure7(metrics, config, speed) -> dict[str, Any]:
    at = []
    km = metrics.get("updates_km", {}).get("plain", [])
    for n, v in PAPER["updates_to_threshold"]:
        p, n_used = nearest_point(metrics["updates_to_threshold"]["plain"], n)
        e, _ = nearest_point(km, n)
        at.append({"n": n, "n_used": n_used, "plain": p, "km": e, "paper": v})
    return {
        "scratch": metrics["updates_from_scratch"],
        "at": at,
        "speed": speed,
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
        "rel_first": nearest_point(metrics["param_error_vs_first_rollout"]["plain"], n_last)[0],
        "rel_star": nearest_point(metrics["param_error"]["plain"], n_last)[0],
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
