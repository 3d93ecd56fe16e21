"""SWEEP.md and ABLATION.md: the texts of `repro sweep` and `repro ablation`, from the templates
``SWEEP.md.j2`` and ``ABLATION.md.j2`` beside REPORT.md's (`repro.present.render`).

Each reads only its JSON document (sweep.json, ablation.json); the functions here turn it into
the templates' context (the numbers formatted, the best cells and the sensitivities chosen),
the templates hold every sentence. The CLI hands `sweep_markdown` and `ablation_markdown` to
the study (`repro.study.options.StudyOptions.summary`), which writes the file.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from repro.present.render import render
from repro.study.ablation import COLUMNS as ABLATION_COLUMNS
from repro.study.sweep_summary import (
    HEADLINE,
    Metric,
    entry_text,
    goal_score,
    safe_name,
    sensitivity,
    value_text,
)

__all__ = ["ablation_context", "ablation_markdown", "sweep_context", "sweep_markdown"]

_BEST = {"low": "lowest", "high": "highest", "paper": "closest to the paper's"}
"""How SWEEP.md names the best value of a metric of each `Metric.goal`."""


def _value(e: Mapping[str, Any], m: Metric) -> str:
    """One headline number of SWEEP.md's table, with the n it was read at when not the paper's."""
    text = entry_text(e, m)
    default_n = {"param_error_6": 6, "distance_10_m": 10, "updates_9": 9}.get(m.key)
    want = default_n or (15 if m.key.endswith("_15") else 24 if m.key.endswith("_24") else 20)
    if e.get("n") is not None and e["n"] != want:
        text += f" (n = {e['n']})"
    return text


def _best(cells: list[Mapping[str, Any]], keys: list[str]) -> list[dict[str, str]]:
    """Per headline metric, the best cell by its `Metric.goal` (metrics no cell measured left
    out)."""
    out = []
    for m in HEADLINE:
        scored = [(s, c) for c in cells if (s := goal_score(c["headline"][m.key], m)) is not None]
        if not scored:
            continue
        _, best = min(scored, key=lambda p: p[0])
        out.append(
            {
                "label": m.label,
                "what": _BEST[m.goal],
                "dir": best["dir"],
                "setting": ", ".join(f"{k}={value_text(best['overrides'][k])}" for k in keys),
                "value": entry_text(best["headline"][m.key], m),
            }
        )
    return out


def _moves(sens: Mapping[str, dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """One swept key's headline metrics by verdict ("beyond" the seed-to-seed spread, "within"
    it, "undecided"), each with its lowest and highest mean and the values they were at."""
    out: dict[str, list[dict[str, Any]]] = {"beyond": [], "within": [], "undecided": []}
    for m in HEADLINE:
        st = sens[m.key]
        if st["move"] is None:
            continue
        (lv, lm), (hv, hm) = st["lowest"], st["highest"]
        phrase = {
            "label": m.label,
            "unchanged": st["move"] == 0,
            "low": f"{lm * m.scale:.{m.digits}f}",
            "low_at": value_text(lv),
            "high": f"{hm * m.scale:.{m.digits}f}",
            "high_at": value_text(hv),
        }
        verdict = False if phrase["unchanged"] else st["sensitive"]
        out[{True: "beyond", None: "undecided", False: "within"}[verdict]].append(phrase)
    return out


def sweep_context(doc: Mapping[str, Any]) -> dict[str, Any]:
    """What SWEEP.md.j2 says, from sweep.json's content."""
    cells = list(doc["cells"])
    keys = list(doc["grid"])
    several = len(cells) > 1
    sens = sensitivity(doc) if keys and several else {}
    return {
        "executor": doc["executor"],
        "base_config": doc["base_config"],
        "sets": list(doc["sets"]),
        "seeds": list(doc["seeds"]),
        "grid": doc["grid"],
        "keys": keys,
        "n_cells": len(cells),
        "labels": [m.label for m in HEADLINE],
        "paper": ["" if m.paper is None else f"{m.paper * m.scale:.{m.digits}f}" for m in HEADLINE],
        "cells": [
            {
                "dir": c["dir"],
                "settings": [value_text(c["overrides"][k]) for k in keys],
                "numbers": [_value(c["headline"][m.key], m) for m in HEADLINE],
            }
            for c in cells
        ],
        "best": _best(cells, keys) if several else None,
        "sensitive": [{"key": k, **_moves(sens[k])} for k in keys] if sens else None,
        "figures": [f"sweep_{safe_name(k)}.png" for k in keys],
    }


def sweep_markdown(doc: Mapping[str, Any]) -> str:
    """SWEEP.md: one row a cell, the paper on top, the best cell per metric, what the results
    are sensitive to."""
    return render("SWEEP.md.j2", **sweep_context(doc))


def _ablation_cell(v: Any, scale: float, digits: int) -> str:
    """One number of ABLATION.md's table: a mean with its interval, a plain number, a list (the
    charts per seed), blank when the row has none."""
    if v is None:
        return ""
    if isinstance(v, list):
        return ", ".join(str(x) for x in v)
    if isinstance(v, int | float):
        return f"{v * scale:.{digits}f}"
    if v.get("mean") is None:
        return "n/a"
    text = f"{v['mean'] * scale:.{digits}f}"
    if v.get("ci_low") is not None:
        text += f" [{v['ci_low'] * scale:.{digits}f}, {v['ci_high'] * scale:.{digits}f}]"
    return text


def ablation_context(doc: Mapping[str, Any]) -> dict[str, Any]:
    """What ABLATION.md.j2 says, from ablation.json's content."""
    rows = [doc["paper"], *doc["steps"]]
    return {
        "base_config": doc["base_config"],
        "seeds": list(doc["seeds"]),
        "columns": [label for _, label, _, _ in ABLATION_COLUMNS],
        "rows": [
            {
                "name": row["name"],
                "paper": row is doc["paper"],
                "overrides": list(row.get("overrides", [])),
                "cells": [
                    _ablation_cell(row["headline"].get(k), scale, digits)
                    for k, _, scale, digits in ABLATION_COLUMNS
                ],
            }
            for row in rows
        ],
    }


def ablation_markdown(doc: Mapping[str, Any]) -> str:
    """ABLATION.md: one table, the paper's row on top (95 % bootstrap intervals over seeds)."""
    return render("ABLATION.md.j2", **ablation_context(doc))
