"""Skill methods side by side: the paper's skill and simpler ways to map a task to a policy.

Every method is a :class:`repro.skill.estimator.ParameterizedSkill` (a scikit-learn regressor from
task
parameters (x, z) to the 37 policy parameters, with the same ``fit`` / ``predict`` /
``predict_chart`` interface, saved and loaded the same way), configured by name
(:func:`make_method`):

``paper``
    The paper's skill (`repro.skill.fitting.make_skill`): charts from the kNN graph of the
    solutions,
    a linear classifier task -> chart, one Gaussian SVR (gamma 5) per chart and policy parameter.
``paper_reuse``
    The same skill trained with PoWER's intermediate policies reused
    (`repro.skill.dataset.ReuseRules`
    from ``[reproduce]``): the "reuse" curves of `repro reproduce`.
``paper_hindsight``
    The same skill trained with *every executed rollout* of the solved training tasks reused,
    each relabelled in hindsight with the target where its dart actually landed (reuse source
    "rollouts", `repro.skill.dataset`; only darts that hit a wall or the ceiling count, at most
    ``reproduce.hindsight_max_per_task`` per task).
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

import warnings
from typing import Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from sklearn.linear_model import Ridge
from sklearn.neighbors import KNeighborsRegressor

from repro.core.config import METHOD_NAMES, RunConfig
from repro.skill.charts import DEFAULT_N_NEIGHBORS
from repro.skill.estimator import ParameterizedSkill
from repro.skill.fitting import (
    chart_scales,
    fit_dataset,
    make_skill,
    sample_charts,
    solution_charts,
    task_settings,
)

__all__ = [
    "CHART_METHODS",
    "LABELS",
    "PAPER_METHODS",
    "check_method",
    "fit_method",
    "make_method",
    "predict_std",
]

#: Methods that use the paper's charts (found on the training solutions) and its classifier.
CHART_METHODS = ("paper", "paper_reuse", "paper_hindsight", "gp")

#: The paper's own skill, with or without reused samples (fitted by `fit_dataset` itself).
PAPER_METHODS = ("paper", "paper_reuse", "paper_hindsight")

#: Display names.
LABELS = {
    "paper": "paper (charts + SVR)",
    "paper_reuse": "paper + trajectory reuse",
    "paper_hindsight": "paper + hindsight reuse",
    "creps": "C-REPS (contextual policy search)",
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

    check_method(name)
    if name in PAPER_METHODS:
        return make_skill(n_neighbors, config)
    tasks = task_settings(config)
    if name == "gp":
        return ParameterizedSkill(
            n_neighbors=n_neighbors,
            group_scales=None if config is None else chart_scales(config),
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
    """Fits the named method on a `repro.skill.dataset.SkillDataset`: (skill, ChartAnalysis or
    None).

    Chart methods find the charts on the tasks' solutions exactly as
    `repro.skill.fitting.fit_dataset`
    does (the paper's skill is that function's result); the one-chart methods skip the charts.
    """

    check_method(name)
    if name in PAPER_METHODS:
        return fit_dataset(dataset, n_neighbors, config)
    finals = np.flatnonzero(dataset.source == "final")
    if finals.size < 2:
        raise ValueError(
            f"need at least 2 solved tasks to fit a skill, the recordings hold {finals.size}"
        )
    k = min(n_neighbors, finals.size - 1)
    if name == "gp":
        analysis = solution_charts(dataset.policies[finals], n_neighbors, config)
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
