"""Fitting a skill from recordings as `repro fit` does: the training set, task-grouped
cross-validation, the chosen method, the summary it prints and saves."""

from __future__ import annotations

import dataclasses

import numpy as np

from repro.core.config import RunConfig
from repro.skill import charts as charts_mod
from repro.skill.dataset import ReuseRules, SkillDataset, training_set
from repro.skill.estimator import ParameterizedSkill
from repro.skill.fitting import (
    DEFAULT_SWEEP,
    chart_report,
    chart_scales,
    fit_dataset,
    recording_config,
)
from repro.skill.methods import PAPER_METHODS, fit_method, make_method
from repro.skill.metrics import relative_error


def cross_validate(
    dataset: SkillDataset,
    labels: np.ndarray,
    n_neighbors: int,
    folds: int = 5,
    seed: int = 0,
    engine=None,
    config: RunConfig | None = None,
    method: str = "paper",
) -> dict:
    """Task-grouped K-fold CV of the skill (see the module docstring); `method` names a
    `repro.skill.methods` skill (the paper's by default)."""

    finals = np.flatnonzero(dataset.source == "final")
    if folds < 2:
        return {"folds": 0, "note": "cross-validation off"}
    if finals.size < 4:
        return {"folds": 0, "note": "fewer than 4 solved tasks: no cross-validation"}
    folds = min(folds, finals.size)
    rng = np.random.default_rng(seed)
    order = rng.permutation(finals)
    chart_ok, rel_err, dist = [], [], []
    for f in range(folds):
        held = order[f::folds]
        held_tasks = set(dataset.task_id[held].tolist())
        held_recs = set(dataset.recording[held].tolist())
        train = np.array(
            [
                i
                for i in range(len(dataset))
                if not (
                    int(dataset.task_id[i]) in held_tasks and int(dataset.recording[i]) in held_recs
                )
            ]
        )
        if train.size < 2:
            continue
        skill = make_method(method, min(n_neighbors, train.size - 1), config)
        skill.fit(dataset.tasks[train], dataset.policies[train], charts=labels[train])
        X, Y = dataset.tasks[held], dataset.policies[held]
        chart_ok.extend((skill.predict_chart(X) == labels[held]).tolist())
        pred = skill.predict(X)
        rel_err.extend(relative_error(pred, Y).tolist())
        if engine is not None:
            for x, p in zip(X, pred, strict=True):
                dist.append(float(engine.simulate(p, x).distances[0]))
    out = {
        "folds": folds,
        "classifier_accuracy": float(np.mean(chart_ok)),
        "param_relative_error_mean": float(np.mean(rel_err)),
        "param_relative_error_median": float(np.median(rel_err)),
    }
    if dist:
        out["distance_before_learning_mean_m"] = float(np.mean(dist))
        out["distance_before_learning_median_m"] = float(np.median(dist))
    return out


def fit_skill(
    recordings,
    *,
    reuse: ReuseRules | None = None,
    n_neighbors: int = charts_mod.DEFAULT_N_NEIGHBORS,
    max_tasks: int | None = None,
    sweep=DEFAULT_SWEEP,
    cv_folds: int = 5,
    engine=None,
    method: str = "paper",
) -> tuple[ParameterizedSkill, dict]:
    """Fits the skill on recordings and returns it with a JSON-able summary.

    `method` (`repro.skill.methods`): the paper's skill by default; the charts reported are always
    the paper's analysis of the solutions, whether or not the method uses them.
    """

    dataset = training_set(recordings, max_tasks=max_tasks, reuse=reuse)
    config = recording_config(recordings)
    skill, analysis = fit_dataset(dataset, n_neighbors, config)
    labels = skill.chart_ids_[skill.chart_labels_]  # the sample_charts labels it was fitted on
    if method not in PAPER_METHODS:
        skill, _ = fit_method(method, dataset, n_neighbors, config)
    finals = dataset.subset(dataset.source == "final")
    feats = charts_mod.policy_features(finals.policies, group_scales=chart_scales(config))
    sweep_rows = [
        {"n_neighbors": int(k), "n_charts": int(n), "sizes": [int(s) for s in sizes]}
        for k, n, sizes in charts_mod.chart_sweep(feats, [k for k in sweep if k < len(dataset)])
    ]
    summary = {
        "dataset": dataset.report,
        "n_samples": len(dataset),
        "n_neighbors": analysis.n_neighbors,
        "n_charts": analysis.n_charts,
        "raw_components": analysis.n_components,
        "strays": [
            {"members": [int(i) for i in s.members], "attached_to": int(s.attached_to)}
            for s in analysis.strays
        ],
        "charts": chart_report(analysis, finals),
        "chart_sweep": sweep_rows,
        "reuse": None if reuse is None else dataclasses.asdict(reuse),
        "method": method,
        "skill_charts": int(skill.n_charts_),
    }
    summary["cross_validation"] = cross_validate(
        dataset,
        labels,
        analysis.n_neighbors,
        cv_folds,
        engine=engine,
        config=config,
        method=method,
    )
    return skill, summary


def format_summary(summary: dict, out_path: str) -> str:
    """Human-readable lines for `repro fit`."""
    d = summary["dataset"]
    lines = [
        f"training set: {summary['n_samples']} samples from {d['recordings']} recording(s): "
        f"{d['solved']} solved tasks of {d['tasks']} ({d['unsolved_left_out']} unsolved left out)"
        + "".join(f", {v} from {k}" for k, v in d["samples"].items() if k != "final" and v),
        f"charts: {summary['n_charts']} (kNN graph, k = {summary['n_neighbors']}; "
        f"{summary['raw_components']} raw components, {len(summary['strays'])} stray attached)",
    ]
    for c in summary["charts"]:
        lo, hi = c["target_angle_range"]
        lines.append(
            f"  chart {c['chart']}: {c['size']} policies, intrinsic dimension "
            f"{c['intrinsic_dimension']}, targets at angles {lo:.2f}..{hi:.2f} rad, {c['family']}"
            + (f" ({c['note']})" if c["note"] else "")
        )
    sweep = ", ".join(f"k={r['n_neighbors']}: {r['n_charts']}" for r in summary["chart_sweep"])
    lines.append(f"charts for other neighbour counts: {sweep}")
    cv = summary["cross_validation"]
    if cv.get("folds"):
        text = (
            f"cross-validation ({cv['folds']} folds, by task): classifier accuracy "
            f"{100 * cv['classifier_accuracy']:.1f}%, policy error "
            f"{100 * cv['param_relative_error_mean']:.1f}% mean"
        )
        if "distance_before_learning_mean_m" in cv:
            text += (
                f", dart lands {100 * cv['distance_before_learning_mean_m']:.0f} cm from the "
                f"target on average (median {100 * cv['distance_before_learning_median_m']:.0f} cm)"
            )
        lines.append(text)
    else:
        lines.append(f"cross-validation: {cv.get('note', 'none')}")
    if summary.get("method", "paper") not in PAPER_METHODS:
        lines.append(
            f"method: {summary['method']} ({summary['skill_charts']} chart(s) in the fitted skill)"
        )
    lines.append(f"skill written to {out_path}")
    return "\n".join(lines)
