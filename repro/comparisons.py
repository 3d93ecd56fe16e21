"""`repro reproduce` beyond the paper: skill methods side by side, uniform vs active selection.

Both are additional evaluations on the same held-out tasks, seeds and training-set sizes as the
paper's study (`repro.reproduce`); the paper's own numbers are not touched.

``methods`` (``[reproduce] methods``)
    For every method other than ``paper`` / ``paper_reuse`` (which are the study's own "plain"
    and "reuse" rows), one job per (seed, method, n): `repro.methods.evaluate_job` on the first
    n tasks of ``train-s<seed>.mcap``.
``selection`` (``[reproduce] compare_selection``)
    Each seed's training tasks learned again with ``experiment.selection = "active"``
    (``train-active-s<seed>.mcap``, without joint trajectories), and the paper's skill fitted on
    the first n of them, measured like the uniform one ("uniform" is the study's "plain" rows).
    ``tasks_to_30cm``: per seed, the smallest n (among ``reproduce.train_sizes``) at which the
    seed's mean distance before learning over its held-out tasks is at most 30 cm (None if no
    size reaches it); the mean and 95% interval over seeds when every seed reaches it; and
    ``n_for_mean_curve``, the smallest n at which the mean over seeds is at most 30 cm.
    ``selection_tasks_saved`` (top level): uniform minus active per seed, paired, with its 95%
    interval over the seeds where both reached 30 cm.

Cost (paper config, 5 seeds, 2 cores): see README ("Beyond the paper").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["study_jobs", "collect", "comparison_metrics", "markdown", "draw", "TASKS_TO_DISTANCE"]

#: The landing distance before learning that `tasks_to_30cm` asks for (m).
TASKS_TO_DISTANCE = 0.30


def _active_name(seed: int) -> str:
    from repro.reproduce import train_name

    return train_name(seed, "active")


def study_jobs(study, job: Callable[..., Any]) -> list:
    """The comparisons' jobs in the study's graph (`repro.reproduce.study_jobs` adds them):
    the actively selected training runs (stage ``train_active``), then every other method and
    the skill of the active runs evaluated on the same held-out tasks (``evaluate_beyond``).
    ``job(key, label, stage, fn, args, needs, inputs, outputs)`` makes a `repro.executors.Job`
    of the study (its key prefix, label and folder)."""
    from repro.executors import FileRef
    from repro.methods import evaluate_job
    from repro.reproduce import _job_train, _with_experiment, test_name
    from repro.reproduce import train_name as tn

    config, p = study.config, study.prefix
    rp = config.reproduce
    extra_methods = [m for m in rp.methods if m not in ("paper", "paper_reuse")]
    out = []
    args: tuple
    if rp.compare_selection:
        cfg_a = dataclasses.replace(
            _with_experiment(config, selection="active"),
            recording=dataclasses.replace(config.recording, trajectories=False),
        )
        for s in study.seeds:
            name = _active_name(s)
            args = (cfg_a, s, FileRef(name), study.command_line)
            out.append(
                job(
                    name[:-5],
                    f"seed {s}, train (active)",
                    "train_active",
                    _job_train,
                    args,
                    (),
                    (),
                    (name,),
                )
            )
    for s in study.seeds:
        tr, te = tn(s), test_name(s)
        for n in sorted(rp.train_sizes, reverse=True):
            for m in extra_methods:
                args = (config, s, m, n, FileRef(tr), FileRef(te))
                out.append(
                    job(
                        f"beyond-s{s}-{m}-n{n}",
                        f"seed {s}, evaluate ({m}, n = {n})",
                        "evaluate_beyond",
                        evaluate_job,
                        args,
                        (p + tr[:-5], p + te[:-5]),
                        (tr, te),
                    )
                )
            if rp.compare_selection:
                act = _active_name(s)
                args = (config, s, "paper", n, FileRef(act), FileRef(te), "active")
                out.append(
                    job(
                        f"beyond-s{s}-active-n{n}",
                        f"seed {s}, evaluate (active, n = {n})",
                        "evaluate_beyond",
                        evaluate_job,
                        args,
                        (p + act[:-5], p + te[:-5]),
                        (act, te),
                    )
                )
    return out


def collect(study, jobs: Sequence, results: Mapping[str, Any]) -> dict:
    """The evaluation file's extra keys from the comparisons' finished jobs."""
    rp = study.config.reproduce
    seeds = list(study.seeds)
    rows = [dict(results[j.key].value) for j in jobs if j.stage == "evaluate_beyond"]
    clean = [{k: v for k, v in r.items() if k != "cpu_s"} for r in rows]
    clean.sort(key=lambda r: (seeds.index(r["seed"]), r["method"], r["n"]))
    return {
        "methods": list(rp.methods),
        "methods_results": [r for r in clean if r["method"] != "active"],
        "compare_selection": bool(rp.compare_selection),
        "selection_results": [r for r in clean if r["method"] == "active"],
    }


# ----------------------------------------------------------------------------------------------
# metrics.json


def _plain_rows_as_method(rows: Sequence[dict], variant: str) -> list[dict]:
    return [{**r, "method": variant} for r in rows if r["variant"] == variant]


def _tasks_to(rows: Sequence[dict], seeds: Sequence[int], sizes: Sequence[int]) -> dict:
    from repro.methods import _seed_mean
    from repro.reproduce import _num, t_interval

    per_seed: list[int | None] = []
    mean_curve: dict[int, list[float]] = {int(n): [] for n in sizes}
    for s in seeds:
        by_n = {int(r["n"]): _seed_mean(r, "distance_m") for r in rows if r["seed"] == s}
        reached = [n for n in sorted(by_n) if np.isfinite(by_n[n]) and by_n[n] <= TASKS_TO_DISTANCE]
        per_seed.append(reached[0] if reached else None)
        for n, v in by_n.items():
            mean_curve.setdefault(n, []).append(v)
    curve_n = [
        n
        for n in sorted(mean_curve)
        if mean_curve[n] and float(np.nanmean(mean_curve[n])) <= TASKS_TO_DISTANCE
    ]
    out: dict[str, Any] = {
        "distance_m": TASKS_TO_DISTANCE,
        "per_seed": per_seed,
        "reached": sum(v is not None for v in per_seed),
        "n_for_mean_curve": curve_n[0] if curve_n else None,
        "mean": None,
        "ci_low": None,
        "ci_high": None,
    }
    if per_seed and all(v is not None for v in per_seed):
        m, lo, hi = t_interval([float(v) for v in per_seed if v is not None])
        out.update(mean=_num(m), ci_low=_num(lo), ci_high=_num(hi))
    return out


def comparison_metrics(evaluation: dict) -> dict:
    """metrics.json's ``methods`` and ``selection`` (empty dicts when not run)."""
    from repro.methods import method_curves, methods_best, methods_metrics

    seeds = evaluation["seeds"]
    rows = evaluation["results"]
    sizes = sorted({int(r["n"]) for r in rows})
    if "methods" not in evaluation:
        return {"methods": {}, "methods_best": {}, "selection": {}, "selection_tasks_saved": {}}
    own = {
        v: method_curves(_plain_rows_as_method(rows, v), sizes, seeds)
        for v in ("plain", "reuse")
        if any(r["variant"] == v for r in rows)
    }
    methods = methods_metrics(evaluation, own, sizes)
    out: dict[str, Any] = {
        "methods": methods,
        "methods_best": methods_best(methods),
        "selection": {},
        "selection_tasks_saved": {},
    }
    active = evaluation.get("selection_results") or []
    if evaluation.get("compare_selection") and active and "plain" in own:
        uniform_rows = _plain_rows_as_method(rows, "plain")
        sel = {}
        for name, rs in (("uniform", uniform_rows), ("active", active)):
            curves = method_curves(rs, sizes, seeds)
            sel[name] = {
                "distance_before_learning_m": curves["distance_before_learning_m"],
                "updates_to_threshold": curves["updates_to_threshold"],
                "tasks_to_30cm": _tasks_to(rs, seeds, sizes),
            }
        # paired over seeds (the same seed's uniform and active runs share held-out tasks)
        pu, pa = (
            sel["uniform"]["tasks_to_30cm"]["per_seed"],
            sel["active"]["tasks_to_30cm"]["per_seed"],
        )
        out["selection"] = sel
        out["selection_tasks_saved"] = _paired(pu, pa)
    return out


def _paired(uniform: Sequence[int | None], active: Sequence[int | None]) -> dict:
    """Training tasks saved by active selection, uniform minus active per seed, with a 95%
    t-interval over the seeds where both reached 30 cm."""
    from repro.reproduce import _num, t_interval

    per_seed: list[int | None] = [
        u - a if u is not None and a is not None else None
        for u, a in zip(uniform, active, strict=True)
    ]
    diffs = [float(d) for d in per_seed if d is not None]
    m, lo, hi = t_interval(diffs) if diffs else (float("nan"),) * 3
    return {
        "per_seed": per_seed,
        "mean": _num(m),
        "ci_low": _num(lo),
        "ci_high": _num(hi),
        "seeds": len(diffs),
    }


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
    from repro.methods import _cell, _point, headline_sizes, methods_markdown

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
            "order or in the order `repro.selection`'s expected-improvement criterion chose "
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
    from repro.methods import methods_figures

    files = []
    methods = metrics.get("methods") or {}
    if methods:
        files += methods_figures(methods, out, metrics.get("updates_from_scratch"))
    sel = metrics.get("selection") or {}
    if sel:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from repro.safeio import atomic_output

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
