"""`repro fit`: the parameterized skill from recordings, with its charts and cross-validation.

Steps (paper, sections 3 and 5):

1. K from the recordings (`repro.dataset.training_set`), optionally with PoWER's trajectories
   reused (`--reuse-trajectories`);
2. charts: the kNN graph of the policies (`repro.charts`), its connected components counted
   explicitly, for the chosen neighbour count and for a sweep of others (is the count stable?);
   ISOMAP on each chart: residual variance against dimension, intrinsic dimension;
3. the skill: `repro.skill.ParameterizedSkill` fitted with those chart labels;
   (the charts are found on the tasks' solutions; reused samples inherit their task's chart);
4. cross-validation, grouped by task so that a held-out task's reused samples never train the
   model that predicts it: the classifier's accuracy on held-out tasks, the regressors' relative
   policy error ||theta_pred - theta*|| / ||theta*||, and where the predicted policy's dart
   actually lands (simulated), before any learning.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import dmc_dart
from repro import charts as charts_mod
from repro.config import RunConfig
from repro.config import from_dict as config_from_dict
from repro.dataset import ReuseRules, SkillDataset, training_set
from repro.metrics import relative_error
from repro.skill import ParameterizedSkill

DEFAULT_SWEEP = (3, 4, 5, 6, 8, 10, 12)


def chart_report(analysis: charts_mod.ChartAnalysis, dataset: SkillDataset) -> list[dict]:
    """Per chart: size, intrinsic dimension, the targets it holds, its throw family."""
    out = []
    angles = _angles(dataset.tasks)
    x = dataset.tasks[:, 0]
    for c in range(analysis.n_charts):
        m = analysis.labels == c
        geom = analysis.charts[c]
        g = dataset.policies[m, 1]
        out.append(
            {
                "chart": c,
                "size": int(m.sum()),
                "intrinsic_dimension": geom.intrinsic_dim,
                "residual_variance": [
                    None if not np.isfinite(v) else float(v) for v in geom.residual_variance
                ],
                "note": geom.note,
                "target_angle_range": [float(angles[m].min()), float(angles[m].max())],
                "target_x_range": [float(x[m].min()), float(x[m].max())],
                "goal_g_mean": float(g.mean()),
                "family": "g > 0" if np.all(g > 0) else "g < 0" if np.all(g < 0) else "mixed g",
            }
        )
    return out


def _angles(tasks):
    import dmc_dart

    return np.asarray(dmc_dart.target_angle(tasks), dtype=float)


def chart_scales(config: RunConfig | None) -> tuple[float, ...]:
    """Scales of the (lambda, g, weights) groups for chart discovery: the run's exploration.

    One unit is then one exploration step of that run in every group
    (`repro.charts.policy_features`). A group the run did not explore (sigma 0) keeps scale 1:
    its values are then the same in every solution and add nothing to a distance.
    """
    p = (config or RunConfig()).power
    return tuple(float(s) if s > 0 else 1.0 for s in (p.sigma_lambda, p.sigma_g, p.sigma_w))


def task_settings(config: RunConfig | None) -> dict:
    """ParameterizedSkill's task-input settings for a config's ``skill.task_scaling``."""
    scaling = (config or RunConfig()).skill.task_scaling
    if scaling == "room":
        width = 2 * dmc_dart.ROOM_HALF_WIDTH
        return {"task_scaling": "fixed", "task_lengths": (width, dmc_dart.ROOM_HEIGHT)}
    return {"task_scaling": scaling, "task_lengths": None}


def make_skill(
    n_neighbors: int = charts_mod.DEFAULT_N_NEIGHBORS, config: RunConfig | None = None
) -> ParameterizedSkill:
    """The paper's skill (linear classifier, one Gaussian SVR of gamma 5 per parameter).

    `config` (the recordings' own; None: the paper config's defaults) sets the task inputs'
    scaling (``skill.task_scaling``) and the chart features' group scales (`chart_scales`).
    """
    return ParameterizedSkill(
        n_neighbors=n_neighbors, group_scales=chart_scales(config), **task_settings(config)
    )


def recording_config(recordings) -> RunConfig | None:
    """The config of the first recording (None if it carries none that this version reads)."""
    import tomllib

    for rec in recordings:
        try:
            return config_from_dict(tomllib.loads(rec.run_info.config_toml))
        except (tomllib.TOMLDecodeError, ValueError):
            return None
    return None


def fit_dataset(
    dataset: SkillDataset,
    n_neighbors: int = charts_mod.DEFAULT_N_NEIGHBORS,
    config: RunConfig | None = None,
):
    """Charts and the fitted skill for one dataset: (skill, ChartAnalysis).

    The charts are found on the tasks' solutions (the "final" samples: K proper). A reused
    sample (a policy from PoWER's trajectory on some task, relabelled with where it landed)
    inherits the chart of its task's solution: it lies on the path PoWER took to that solution,
    and clustering the paths themselves would split every task's trajectory into its own chart.
    """
    finals = np.flatnonzero(dataset.source == "final")
    if finals.size < 2:
        raise ValueError(
            f"need at least 2 solved tasks to fit a skill, the recordings hold {finals.size}"
        )
    k = min(n_neighbors, finals.size - 1)
    analysis = charts_mod.analyze_charts(
        dataset.policies[finals], n_neighbors=k, group_scales=chart_scales(config)
    )
    labels = sample_charts(dataset, analysis)
    skill = make_skill(k, config).fit(dataset.tasks, dataset.policies, charts=labels)
    return skill, analysis


def sample_charts(dataset: SkillDataset, analysis: charts_mod.ChartAnalysis) -> np.ndarray:
    """Chart of every sample: the analysis' label for solutions, the task's chart for reuse."""
    finals = np.flatnonzero(dataset.source == "final")
    labels = np.empty(len(dataset), dtype=np.int64)
    labels[finals] = analysis.labels
    chart_of_task = {
        (int(dataset.recording[i]), int(dataset.task_id[i])): int(analysis.labels[j])
        for j, i in enumerate(finals)
    }
    for i in np.flatnonzero(dataset.source != "final"):
        key = (int(dataset.recording[i]), int(dataset.task_id[i]))
        if key not in chart_of_task:
            raise ValueError(f"reused sample of task {key[1]} has no solved task to inherit from")
        labels[i] = chart_of_task[key]
    return labels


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
    `repro.methods` skill (the paper's by default)."""
    from repro.methods import make_method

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

    `method` (`repro.methods`): the paper's skill by default; the charts reported are always
    the paper's analysis of the solutions, whether or not the method uses them.
    """
    from repro.methods import fit_method

    dataset = training_set(recordings, max_tasks=max_tasks, reuse=reuse)
    config = recording_config(recordings)
    skill, analysis = fit_dataset(dataset, n_neighbors, config)
    labels = skill.chart_ids_[skill.chart_labels_]  # the sample_charts labels it was fitted on
    if method not in ("paper", "paper_reuse"):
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
    if summary.get("method", "paper") not in ("paper", "paper_reuse"):
        lines.append(
            f"method: {summary['method']} ({summary['skill_charts']} chart(s) in the fitted skill)"
        )
    lines.append(f"skill written to {out_path}")
    return "\n".join(lines)
