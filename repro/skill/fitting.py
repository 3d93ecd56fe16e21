"""`repro fit`: the parameterized skill from recordings, with its charts and cross-validation.

Steps (paper, sections 3 and 5):

1. K from the recordings (`repro.skill.dataset.training_set`), optionally with PoWER's trajectories
   reused (`--reuse-trajectories`);
2. charts: the kNN graph of the policies (`repro.skill.charts`), its connected components counted
   explicitly, for the chosen neighbour count and for a sweep of others (is the count stable?);
   ISOMAP on each chart: residual variance against dimension, intrinsic dimension;
3. the skill: `repro.skill.estimator.ParameterizedSkill` fitted with those chart labels;
   (the charts are found on the tasks' solutions; reused samples inherit their task's chart);
4. cross-validation, grouped by task so that a held-out task's reused samples never train the
   model that predicts it: the classifier's accuracy on held-out tasks, the regressors' relative
   policy error ||theta_pred - theta*|| / ||theta*||, and where the predicted policy's dart
   actually lands (simulated), before any learning.
"""

from __future__ import annotations

import numpy as np

import dmc_dart
from repro.core.config import ConfigError, RunConfig
from repro.recording import recorded_config
from repro.skill import charts as charts_mod
from repro.skill.dataset import SkillDataset
from repro.skill.estimator import ParameterizedSkill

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

    return np.asarray(dmc_dart.target_angle(tasks), dtype=float)


def chart_scales(config: RunConfig | None) -> tuple[float, ...]:
    """Scales of the (lambda, g, weights) groups for chart discovery: the run's exploration.

    One unit is then one exploration step of that run in every group
    (`repro.skill.charts.policy_features`). A group the run did not explore (sigma 0) keeps scale 1:
    its values are then the same in every solution and add nothing to a distance. ``config`` is
    the recordings' own (`recording_config`); None (recordings without a config this version
    reads) is a ValueError: the charts depend on the widths, and no default is right for every
    run.
    """
    if config is None:
        raise ValueError(
            "the recordings carry no run config this version reads, so their exploration "
            "widths (power.sigma_*), which chart discovery scales the policies by, are unknown"
        )
    p = config.power
    return tuple(float(s) if s > 0 else 1.0 for s in (p.sigma_lambda, p.sigma_g, p.sigma_w))


def solution_charts(
    policies: np.ndarray, n_neighbors: int, config: RunConfig | None
) -> charts_mod.ChartAnalysis:
    """The charts of tasks' solutions (one policy a row): the one chart analysis `repro fit`,
    the report, the evaluation and `repro view` all use.

    `repro.skill.charts.analyze_charts` with the run's exploration widths (`chart_scales` of
    ``config``, the recordings' own) and ``n_neighbors`` clipped to ``len(policies) - 1``.
    """
    k = max(1, min(int(n_neighbors), len(policies) - 1))
    return charts_mod.analyze_charts(policies, n_neighbors=k, group_scales=chart_scales(config))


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

    `config` (the recordings' own) sets the task inputs' scaling (``skill.task_scaling``; None:
    the paper config's) and the chart features' group scales (`chart_scales`; None: none, so the
    skill can be fitted only with given charts, as `fit_dataset` does, or on policies that are
    not dart policies).
    """
    scales = None if config is None else chart_scales(config)
    return ParameterizedSkill(n_neighbors=n_neighbors, group_scales=scales, **task_settings(config))


def recording_config(recordings) -> RunConfig | None:
    """The config of the first recording (`repro.recording.recorded_config`; None if there is
    none or it carries none that this version reads)."""
    for rec in recordings:
        try:
            return recorded_config(rec)
        except ConfigError:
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
    analysis = solution_charts(dataset.policies[finals], n_neighbors, config)
    k = analysis.n_neighbors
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
