"""PoWER's progress and the policy: time series per rollout, update and task; the policy PCA.

``progress/...`` and ``tasks/...`` (`_log_progress`): distance and return of every rollout, best
distance so far and mean return of every update, updates used and best distance per task (also
as bars against the task). ``policy/...`` (`_log_policy`): the mean policy theta_k of every
update per plotted parameter, and each task's path through parameter space in the first two
principal components of all theta_k (`policy_pca`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from repro.present.view.data import _Run
from repro.present.view.log import _Log, _series_style
from repro.present.view.style import (
    _GRID_COLOR,
    TIMELINE_ROLLOUT,
    TIMELINE_TASK,
    TIMELINE_UPDATE,
    _param_name,
    _task_name,
)


def _log_progress(log: _Log, run: _Run) -> None:
    """Per rollout, per update and per task plots."""
    import rerun as rr

    rec, ro = run.rec, run.rec.rollouts
    upd_global = {(u.task_id, u.update): g for g, u in enumerate(rec.updates)}
    for k, t in enumerate(rec.tasks):
        color, name = run.task_colors[k], f"task {k}"
        rows = slice(t.first_rollout, t.last_rollout + 1)
        idx = {
            TIMELINE_ROLLOUT: ro.rollout[rows],
            TIMELINE_TASK: np.full(t.last_rollout + 1 - t.first_rollout, t.task_id),
        }
        for what, values in (("distance", ro.distances[rows]), ("return", ro.returns[rows])):
            path = f"progress/{what}/{_task_name(k)}"
            log.columns(path, idx, rr.Scalars.columns(scalars=values))
            _series_style(log, path, color, name, "points")
        ups = [u for u in rec.updates if u.task_id == t.task_id]
        if not ups:
            continue
        uidx = {
            TIMELINE_UPDATE: [upd_global[(u.task_id, u.update)] for u in ups],
            TIMELINE_ROLLOUT: [u.rollout for u in ups],
            TIMELINE_TASK: [t.task_id] * len(ups),
        }
        for what, per_update in (
            ("best_distance", [u.best_distance_so_far for u in ups]),
            ("mean_return", [u.mean_return for u in ups]),
        ):
            path = f"progress/{what}/{_task_name(k)}"
            log.columns(path, uidx, rr.Scalars.columns(scalars=np.asarray(per_update)))
            _series_style(log, path, color, name, "lines")
    # The success threshold as a reference line over the whole run.
    ends = [0, max(run.n_rollouts - 1, 0)]
    log.columns(
        "progress/threshold",
        {
            TIMELINE_ROLLOUT: ends,
            TIMELINE_UPDATE: [0, max(len(rec.updates) - 1, 0)],
            TIMELINE_TASK: [0, max(run.n_tasks - 1, 0)],
        },
        rr.Scalars.columns(scalars=np.full(2, run.threshold)),
    )
    _series_style(log, "progress/threshold", _GRID_COLOR, f"{100 * run.threshold:.0f} cm", "lines")
    tidx = {
        TIMELINE_TASK: [t.task_id for t in rec.tasks],
        TIMELINE_ROLLOUT: [t.last_rollout for t in rec.tasks],
    }
    for what, per_task, color in (
        ("updates_used", [float(t.updates_used) for t in rec.tasks], (120, 200, 255)),
        ("best_distance", [t.best_distance for t in rec.tasks], (255, 160, 60)),
    ):
        path = f"tasks/{what}"
        log.columns(path, tidx, rr.Scalars.columns(scalars=np.asarray(per_task, dtype=float)))
        log.static(
            path,
            rr.SeriesLines(colors=[color], names=[what.replace("_", " ")]),
            rr.SeriesPoints(colors=[color], names=[what.replace("_", " ")], marker_sizes=[3.0]),
        )
    # the same counts as bars against the task (a bar chart's x is the task id)
    log.static(
        "tasks/updates_used_bars",
        rr.BarChart(
            np.array([t.updates_used for t in rec.tasks], dtype=np.int64), color=(120, 200, 255)
        ),
    )


def _log_policy(log: _Log, run: _Run, params: Sequence[int]) -> None:
    """theta_k of every update, per parameter and task."""
    import rerun as rr

    rec = run.rec
    upd_global = np.arange(len(rec.updates))
    task_of = np.array([u.task_id for u in rec.updates], dtype=np.int64)
    theta = np.array([u.theta for u in rec.updates]).reshape(len(rec.updates), -1)
    roll = np.array([u.rollout for u in rec.updates], dtype=np.int64)
    for k in range(run.n_tasks):
        rows = task_of == rec.tasks[k].task_id
        if not rows.any():
            continue
        idx = {
            TIMELINE_UPDATE: upd_global[rows],
            TIMELINE_ROLLOUT: roll[rows],
            TIMELINE_TASK: task_of[rows],
        }
        for p in params:
            path = f"policy/{_param_name(p)}/{_task_name(k)}"
            log.columns(path, idx, rr.Scalars.columns(scalars=theta[rows, p]))
            _series_style(log, path, run.task_colors[k], f"task {k}", "lines")
    if len(theta) < 2:
        return
    xy, explained = policy_pca(theta)
    for k in range(run.n_tasks):
        tid = rec.tasks[k].task_id
        rows = np.flatnonzero(task_of == tid)
        if not len(rows):
            continue
        color = tuple(int(c) for c in run.task_colors[k])
        path = f"policy/pca/{_task_name(k)}"
        log.static(
            path,
            rr.LineStrips2D([xy[rows]], colors=[color], radii=-1.5, labels=[f"task {k}"]),
            rr.Points2D(
                xy[rows],
                colors=[color],
                radii=np.where(np.arange(len(rows)) == len(rows) - 1, -5.0, -2.5),
                labels=[f"task {k} update {u}" for u in range(len(rows))],
                show_labels=False,
            ),
        )
    log.static(
        "policy/pca/axes",
        rr.TextDocument(
            f"PC 1 explains {100 * explained[0]:.0f}% and PC 2 {100 * explained[1]:.0f}% of the "
            "variance of the standardised theta_k of all updates.",
        ),
    )


def policy_pca(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every theta_k projected on the first two principal components of all of them.

    Each parameter is standardised first (lambda, g and the weights have different scales).
    Returns (n, 2) coordinates and the fractions of variance the two components explain.
    """
    x = np.asarray(theta, dtype=float)
    sd = x.std(axis=0)
    z = (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)
    _, sv, vt = np.linalg.svd(z, full_matrices=False)
    total = float((sv**2).sum()) or 1.0
    comps = vt[:2]
    if comps.shape[0] < 2:
        comps = np.vstack([comps, np.zeros((2 - comps.shape[0], x.shape[1]))])
    var = np.zeros(2)
    var[: min(2, len(sv))] = (sv[:2] ** 2) / total
    for i in range(2):  # a deterministic sign: the largest loading positive
        if comps[i, np.argmax(np.abs(comps[i]))] < 0:
            comps[i] = -comps[i]
    return z @ comps.T, var
