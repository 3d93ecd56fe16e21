"""Skill methods side by side: the paper's skill and simpler ways to map a task to a policy.

Every method is a :class:`repro.skill.ParameterizedSkill` (a scikit-learn regressor from task
parameters (x, z) to the 37 policy parameters, with the same ``fit`` / ``predict`` /
``predict_chart`` interface, saved and loaded the same way), configured by name
(:func:`make_method`):

``paper``
    The paper's skill (`repro.fitting.make_skill`): charts from the kNN graph of the solutions,
    a linear classifier task -> chart, one Gaussian SVR (gamma 5) per chart and policy parameter.
``paper_reuse``
    The same skill trained with PoWER's intermediate policies reused (`repro.dataset.ReuseRules`
    from ``[reproduce]``): the "reuse" curves of `repro reproduce`.
``nearest_neighbour``
    The solution of the nearest solved training task, by target distance in metres
    (``KNeighborsRegressor(n_neighbors=1)``, one chart). It is what the run protocol's "nearest"
    initialisation does, so it is the baseline a skill has to beat to be worth fitting.
``one_chart``
    The paper's SVRs (gamma 5 on room-scaled inputs, standardized outputs) with no chart
    discovery and no classifier: one chart for all tasks. Measures what the charts buy.
``gp``
    The paper's charts and classifier, with one Gaussian process per chart instead of the SVRs
    (``GaussianProcessRegressor``: a constant times an RBF kernel on the room-scaled task plus a
    white-noise kernel, outputs normalised, hyperparameters fitted by maximising the log marginal
    likelihood, shared by the 37 outputs of a chart). Gives a predictive standard deviation per
    policy parameter (:func:`predict_std`).
``linear``
    The simple parametric baseline: one linear map task -> policy over all tasks (ridge
    regression on the room-scaled task with a tiny penalty, alpha = 1e-3, so that two training
    tasks still give a unique least-norm fit).

Why these four: nearest neighbour is the no-model baseline (and the protocol's own warm start),
``one_chart`` isolates the charts, ``gp`` replaces the SVRs by the standard Bayesian regressor
(and gives the uncertainty an active learner would want), ``linear`` is the simplest parametric
model.

`repro reproduce` (``[reproduce] methods``) evaluates every listed method on the same held-out
tasks, seeds and training-set sizes (:func:`evaluate_job`) and reports them side by side
(:func:`methods_metrics`, :func:`methods_markdown`, :func:`methods_figures`); `repro fit
--method NAME` fits one. Unknown names are refused by :func:`check_method` with one line.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from sklearn.linear_model import Ridge
from sklearn.neighbors import KNeighborsRegressor

from repro.charts import DEFAULT_N_NEIGHBORS
from repro.config import METHOD_NAMES, RunConfig
from repro.skill import ParameterizedSkill

__all__ = [
    "METHOD_NAMES",
    "CHART_METHODS",
    "check_method",
    "make_method",
    "fit_method",
    "predict_std",
    "evaluate_job",
    "methods_metrics",
    "best_at_each_n",
    "methods_markdown",
    "methods_figures",
    "LABELS",
]

#: Methods that use the paper's charts (found on the training solutions) and its classifier.
CHART_METHODS = ("paper", "paper_reuse", "gp")

#: Display names.
LABELS = {
    "paper": "paper (charts + SVR)",
    "paper_reuse": "paper + trajectory reuse",
    "nearest_neighbour": "nearest neighbour",
    "one_chart": "one chart (SVR, no charts)",
    "gp": "GP per chart",
    "linear": "linear (ridge)",
}

#: Measures compared across methods (metrics.json keys) and the evaluation row field of each.
MEASURES = {
    "param_error": "param_error",
    "distance_before_learning_m": "distance_m",
    "updates_to_threshold": "updates",
    "motion_error": "motion_error",
}


def check_method(name: str) -> str:
    """The name itself, or a one-line ValueError naming the known methods."""
    if name not in METHOD_NAMES:
        raise ValueError(f"unknown skill method {name!r} (known: {', '.join(METHOD_NAMES)})")
    return name


def gp_regressor() -> GaussianProcessRegressor:
    """The GP of one chart: C * RBF(task) + white noise, normalised outputs, ML-II fitted."""
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(0.3, (1e-2, 1e2)) + WhiteKernel(
        1e-2, (1e-6, 1.0)
    )
    return GaussianProcessRegressor(kernel=kernel, normalize_y=True, random_state=0)


def make_method(
    name: str, n_neighbors: int = DEFAULT_N_NEIGHBORS, config: RunConfig | None = None
) -> ParameterizedSkill:
    """An unfitted skill of the named method (task scaling from the config, as the paper's)."""
    from repro.fitting import chart_scales, make_skill, task_settings

    check_method(name)
    if name in ("paper", "paper_reuse"):
        return make_skill(n_neighbors, config)
    tasks = task_settings(config)
    if name == "gp":
        return ParameterizedSkill(
            n_neighbors=n_neighbors,
            group_scales=chart_scales(config),
            regressor=gp_regressor(),
            **tasks,
        )
    if name == "one_chart":
        return ParameterizedSkill(charting="none", **tasks)
    if name == "linear":
        return ParameterizedSkill(charting="none", regressor=Ridge(alpha=1e-3), **tasks)
    # nearest_neighbour: by distance in metres, whatever the config's scaling
    return ParameterizedSkill(
        charting="none", regressor=KNeighborsRegressor(n_neighbors=1), task_scaling="none"
    )


def fit_method(
    name: str,
    dataset,
    n_neighbors: int = DEFAULT_N_NEIGHBORS,
    config: RunConfig | None = None,
) -> tuple[ParameterizedSkill, Any]:
    """Fits the named method on a `repro.dataset.SkillDataset`: (skill, ChartAnalysis or None).

    Chart methods find the charts on the tasks' solutions exactly as `repro.fitting.fit_dataset`
    does (the paper's skill is that function's result); the one-chart methods skip the charts.
    """
    from repro.fitting import fit_dataset, sample_charts

    check_method(name)
    if name in ("paper", "paper_reuse"):
        return fit_dataset(dataset, n_neighbors, config)
    finals = np.flatnonzero(dataset.source == "final")
    if finals.size < 2:
        raise ValueError(
            f"need at least 2 solved tasks to fit a skill, the recordings hold {finals.size}"
        )
    k = min(n_neighbors, finals.size - 1)
    if name == "gp":
        from repro import charts as charts_mod
        from repro.fitting import chart_scales

        analysis = charts_mod.analyze_charts(
            dataset.policies[finals], n_neighbors=k, group_scales=chart_scales(config)
        )
        labels = sample_charts(dataset, analysis)
        with warnings.catch_warnings():  # a hyperparameter at its bound is not an error here
            warnings.simplefilter("ignore", category=ConvergenceWarning)
            skill = make_method(name, k, config).fit(dataset.tasks, dataset.policies, charts=labels)
        return skill, analysis
    return make_method(name, k, config).fit(dataset.tasks, dataset.policies), None


def predict_std(skill: ParameterizedSkill, X) -> np.ndarray:
    """The GP method's predictive standard deviation of every policy parameter, (n, N).

    Each task is answered by the GP of its predicted chart (in policy units: the GPs normalise
    their outputs and scale the deviation back). ValueError for a skill without GP regressors.
    """
    Xs = skill._scaled(X)
    chart = skill.predict_chart(X)
    out = np.empty((Xs.shape[0], skill.n_outputs_))
    for c in np.unique(chart):
        model = skill.regressors_[int(c)]
        rows = chart == c
        if isinstance(model, GaussianProcessRegressor):
            _, std = model.predict(Xs[rows], return_std=True)
            out[rows] = np.asarray(std, dtype=float).reshape(int(rows.sum()), -1)
        elif int(c) in set(skill.constant_charts_.tolist()):
            out[rows] = np.nan  # a one-sample chart has no model of its uncertainty
        else:
            raise ValueError("predict_std needs a skill of the 'gp' method")
    return out


# ----------------------------------------------------------------------------------------------
# `repro reproduce`: one evaluation job per (seed, method, n)


def evaluate_job(
    config: RunConfig,
    seed: int,
    method: str,
    n: int,
    train_path: str,
    test_path: str,
    label: str | None = None,
) -> dict:
    """Fits `method` on the first n tasks of `train_path` and measures it on the held-out tasks.

    The same measures, from the same held-out tasks, seeds and PoWER cap, as
    `repro.reproduce`'s evaluation of the paper's skill; the row has the same per-task fields.
    ``label`` names the row's group (default: the method).
    """
    from repro.dataset import ReuseRules, training_set
    from repro.experiment import learn_task
    from repro.reproduce import (
        _engine,
        _improve_config,
        _policy_measures,
        _read,
        landing_distances,
    )

    t0 = time.process_time()
    train = _read(train_path)
    test = _read(test_path)
    targets = np.array([[t.target_x, t.target_z] for t in test.tasks])
    seeds = [int(t.seed) for t in test.tasks]
    rp = config.reproduce
    reuse = (
        ReuseRules(source=rp.reuse_source, solved_only=True, max_per_task=rp.reuse_max_per_task)
        if method == "paper_reuse"
        else None
    )
    dataset = training_set([train], max_tasks=n, reuse=reuse)
    k = len(test.tasks)
    fields = (
        "param_error",
        "param_error_rollout",
        "param_error_abs",
        "param_error_by_group",
        "sq_error_by_group",
        "motion_error",
        "release_pos_error_m",
        "release_vel_error",
        "distance_m",
        "hit",
        "updates",
        "improved",
        "predicted_chart",
    )
    row: dict[str, Any] = {
        "seed": seed,
        "method": label or method,
        "n": n,
        "n_samples": len(dataset),
        "n_charts": None,
        **{key: [None] * k for key in fields},
        "note": "",
    }
    n_final = int(np.sum(dataset.source == "final"))
    if n_final < 2:
        row["note"] = f"only {n_final} solved training tasks: no skill"
        row["cpu_s"] = time.process_time() - t0
        return row
    skill, _ = fit_method(method, dataset, config=config)
    pred = skill.predict(targets)
    row["n_charts"] = int(skill.n_charts_)
    row["predicted_chart"] = [int(c) for c in skill.predict_chart(targets)]
    engine = _engine()
    _policy_measures(row, pred, test, dataset, engine, config.experiment.threshold)
    result = engine.simulate(pred, targets[0])
    row["distance_m"] = landing_distances(result.hits, targets).tolist()
    row["hit"] = result.hits.tolist()
    improve = _improve_config(config)
    outcomes = [
        learn_task(engine, targets[i], pred[i], improve, np.random.default_rng(seeds[i]))
        for i in range(k)
    ]
    row["updates"] = [int(o.updates_used) for o in outcomes]
    row["improved"] = [bool(o.solved) for o in outcomes]
    row["cpu_s"] = time.process_time() - t0
    return row


# ----------------------------------------------------------------------------------------------
# Metrics and the report


def _seed_mean(row: dict, field: str) -> float:
    vals = [v for v in row[field] if v is not None]
    return float(np.mean(vals)) if vals else float("nan")


def method_curves(rows: Sequence[dict], sizes: Sequence[int], seeds: Sequence[int]) -> dict:
    """``{measure: curve}`` of one method's rows (`repro.reproduce.curve`: mean over seeds of
    the per-seed mean over held-out tasks, 95% t-interval over seeds)."""
    from repro.reproduce import curve

    out: dict[str, Any] = {}
    for key, field in MEASURES.items():
        by_n: dict[int, list[float]] = {int(n): [] for n in sizes}
        for r in rows:
            if r["seed"] in seeds and int(r["n"]) in by_n:
                by_n[int(r["n"])].append(_seed_mean(r, field))
        out[key] = curve(by_n)
    out["improvements_censored_at_cap"] = sum(
        1 for r in rows for ok in r["improved"] if ok is False
    )
    out["skills_not_fitted"] = sum(1 for r in rows if r["n_charts"] is None)
    return out


def best_at_each_n(methods: Mapping[str, dict], key: str) -> list[dict]:
    """Per n, the method with the lowest mean of ``key`` if its 95% interval lies entirely below
    every other method's interval ("separate"); otherwise ``best: "no difference"``."""
    names = list(methods)
    if not names:
        return []
    out = []
    for i, point in enumerate(methods[names[0]][key]):
        n = point["n"]
        pts = {m: methods[m][key][i] for m in names if methods[m][key][i]["mean"] is not None}
        if len(pts) < 2:
            out.append({"n": n, "best": "no difference", "mean": None})
            continue
        best = min(pts, key=lambda m: pts[m]["mean"])
        hi = pts[best]["ci_high"]
        separate = hi is not None and all(
            p["ci_low"] is not None and hi < p["ci_low"] for m, p in pts.items() if m != best
        )
        out.append(
            {
                "n": n,
                "best": best if separate else "no difference",
                "lowest_mean": best,
                "mean": pts[best]["mean"],
            }
        )
    return out


def methods_metrics(
    evaluation: dict, plain_reuse: Mapping[str, dict], sizes: Sequence[int]
) -> dict:
    """metrics.json ``methods``: per method the curves of `MEASURES` (`methods_best` names the
    best method at each n).

    `plain_reuse` maps "plain" / "reuse" to `method_curves` of the paper's own rows (the same
    numbers as the top-level curves): those are the ``paper`` and ``paper_reuse`` entries.
    """
    wanted = evaluation.get("methods") or []
    rows = evaluation.get("methods_results") or []
    seeds = evaluation["seeds"]
    out: dict[str, Any] = {}
    for name in wanted:
        if name == "paper" and "plain" in plain_reuse:
            out[name] = plain_reuse["plain"]
        elif name == "paper_reuse" and "reuse" in plain_reuse:
            out[name] = plain_reuse["reuse"]
        else:
            mine = [r for r in rows if r["method"] == name]
            if mine:
                out[name] = method_curves(mine, sizes, seeds)
    return out


def _point(points: list[dict], n: int) -> dict | None:
    for p in points:
        if p["n"] == n:
            return p
    return None


def _cell(p: dict | None, scale: float, digits: int) -> str:
    if p is None or p["mean"] is None:
        return "-"
    text = f"{p['mean'] * scale:.{digits}f}"
    if p["ci_low"] is not None and p["ci_high"] is not None:
        text += f" [{p['ci_low'] * scale:.{digits}f}, {p['ci_high'] * scale:.{digits}f}]"
    return text


def headline_sizes(sizes: Sequence[int]) -> list[int]:
    """The sizes of the table: those of the paper's headline numbers that were run (6, 10, 20,
    24), else the smallest, middle and largest."""
    chosen = [n for n in (6, 10, 20, 24) if n in sizes]
    if len(chosen) >= 2:
        return chosen
    s = sorted(sizes)
    return sorted({s[0], s[len(s) // 2], s[-1]})


def methods_best(methods: Mapping[str, dict]) -> dict:
    """metrics.json ``methods_best``: `best_at_each_n` for every measure."""
    return {key: best_at_each_n(methods, key) for key in MEASURES} if methods else {}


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
        "t-interval over seeds). `repro.methods` describes each method. Figures "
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

    from repro.safeio import atomic_output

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
