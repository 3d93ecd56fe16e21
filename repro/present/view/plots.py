"""PoWER's progress and the policy: time series per rollout, update and task; the policy PCA.

``progress/...`` and ``tasks/...`` (`log_progress`): distance and return of every rollout, best
distance so far and mean return of every update, updates used and best distance per task (also
as bars against the task). ``policy/...`` (`log_policy`): the mean policy theta_k of every
update per plotted parameter, and each task's path through parameter space in the first two
principal components of all theta_k (`policy_pca`). ``learning/...`` (`log_learning`): the
task at the cursor learning, four small plots of one 2-D view redrawn at each task's id on the
task timeline (and at its first rollout on the rollout timeline): distance and return of each
of its rollouts against the rollout index within the task, and per update the mean policy's
distance and the batch's mean return against the update index within the task.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from repro.present.view.data import PreparedRun
from repro.present.view.log import ViewLog, series_style
from repro.present.view.style import (
    GRID_COLOR,
    ROOM_COLOR,
    TIMELINE_ROLLOUT,
    TIMELINE_TASK,
    TIMELINE_UPDATE,
    UNSOLVED_COLOR,
    param_name,
    plot_range,
    task_name,
)


def log_progress(log: ViewLog, run: PreparedRun) -> None:
    """Per rollout, per update and per task plots."""
    log_progress_rows(log, run)
    log_task_bars(log, run)


def log_progress_rows(log: ViewLog, run: PreparedRun) -> None:
    """The plots' rows of ``run``'s rollouts, updates and tasks (a part of a run adds its own:
    `LiveView`), and the threshold line over them."""
    import rerun as rr

    rec, ro, r0 = run.rec, run.rec.rollouts, run.rollout0
    upd_global = {(u.task_id, u.update): run.update0 + g for g, u in enumerate(rec.updates)}
    for k, t in enumerate(rec.tasks):
        color, name = run.task_colors[k], f"task {t.task_id}"
        rows = slice(t.first_rollout - r0, t.last_rollout + 1 - r0)
        idx = {
            TIMELINE_ROLLOUT: ro.rollout[rows],
            TIMELINE_TASK: np.full(t.last_rollout + 1 - t.first_rollout, t.task_id),
        }
        for what, values in (("distance", ro.distances[rows]), ("return", ro.returns[rows])):
            path = f"progress/{what}/{task_name(t.task_id)}"
            log.columns(path, idx, rr.Scalars.columns(scalars=values))
            series_style(log, path, color, name, "points")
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
            path = f"progress/{what}/{task_name(t.task_id)}"
            log.columns(path, uidx, rr.Scalars.columns(scalars=np.asarray(per_update)))
            series_style(log, path, color, name, "lines")
    # The success threshold as a reference line over the whole run (or the part).
    t0, u0 = rec.tasks[0].task_id, run.update0
    log.columns(
        "progress/threshold",
        {
            TIMELINE_ROLLOUT: [r0, r0 + max(run.n_rollouts - 1, 0)],
            TIMELINE_UPDATE: [u0, u0 + max(len(rec.updates) - 1, 0)],
            TIMELINE_TASK: [t0, t0 + max(run.n_tasks - 1, 0)],
        },
        rr.Scalars.columns(scalars=np.full(2, run.threshold)),
    )
    series_style(log, "progress/threshold", GRID_COLOR, f"{100 * run.threshold:.0f} cm", "lines")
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


def log_task_bars(log: ViewLog, run: PreparedRun) -> None:
    """The updates each task used, as bars against the task (a bar chart's x is the task id)."""
    import rerun as rr

    rec = run.rec
    log.static(
        "tasks/updates_used_bars",
        rr.BarChart(
            np.array([t.updates_used for t in rec.tasks], dtype=np.int64), color=(120, 200, 255)
        ),
    )


#: The four plots of ``learning/`` side by side (display units, y up): name -> x of its left
#: edge; each is `_PANEL` wide and high, its bottom at y = 0.
_PANEL = (4.2, 2.6)
_PANELS = {
    "distance_rollouts": 0.0,
    "distance_updates": 5.6,
    "return_rollouts": 11.2,
    "return_updates": 16.8,
}
_TITLES = {
    "distance_rollouts": "distance (m) of each rollout",
    "distance_updates": "mean policy's distance (m), per update",
    "return_rollouts": "return of each rollout",
    "return_updates": "mean return of the batch, per update",
}
#: Where the learning view frames ``learning/`` (x, then y in Rerun's y-down 2-D space).
LEARNING_BOUNDS = ((-1.0, 21.6), (-4.0, 0.7))


def _panel_xy(panel: str, x: np.ndarray, y: np.ndarray, y_max: float) -> np.ndarray:
    """Points of one `_PANELS` plot: x already in 0..1, y in 0..`y_max` (clipped)."""
    x0, (w, h) = _PANELS[panel], _PANEL
    yy = np.clip(np.asarray(y, dtype=float) / y_max, 0.0, 1.02)
    return np.stack([x0 + w * np.asarray(x, dtype=float), h * yy], axis=1)


def log_learning(log: ViewLog, run: PreparedRun) -> None:
    """The task at the cursor learning: ``learning/<panel>/...`` at each task's id (task
    timeline) and first rollout (rollout timeline); the frames, titles and the threshold are
    static. Distances are drawn on one scale for every task (up to the 99th percentile of all
    rollouts, larger ones at the top edge: `learning_scale`), the x axis fits each task (its
    end is labelled). The mean policy of an update is its own throw in the batch (row 0 when
    ``power.include_mean``), else the batch's best."""
    d_max = learning_scale(run)
    log_learning_frame(log, run, d_max)
    log_learning_tasks(log, run, d_max)


def learning_scale(run: PreparedRun) -> float:
    """The distance (m) at the top of the learning panels: the 99th percentile of ``run``'s."""
    ro = run.rec.rollouts
    return plot_range(ro.distances, floor=0.0, quantile=0.99)[1] if len(ro) else 1.0


def log_learning_frame(log: ViewLog, run: PreparedRun, d_max: float) -> None:
    """The static part of ``learning/``: the panels' frames, titles, scale and threshold."""
    import rerun as rr

    w, h = _PANEL
    frames, labels, label_pos = [], [], []
    for panel, x0 in _PANELS.items():
        frames.append([[x0, h], [x0, 0.0], [x0 + w, 0.0]])
        labels += [_TITLES[panel], "0"]
        label_pos += [[x0 + 0.5 * w, h + 0.35], [x0 - 0.3, 0.0]]
        labels.append(f"{d_max:.2g}" if panel.startswith("distance") else "1")
        label_pos.append([x0 - 0.3, h])
    log.static("learning", rr.Transform3D(scale=[1.0, -1.0, 1.0]))
    log.static("learning/frames", rr.LineStrips2D(frames, colors=[GRID_COLOR], radii=-1.0))
    log.static(
        "learning/labels",
        rr.Points2D(label_pos, labels=labels, radii=0.0, colors=[ROOM_COLOR]),
    )
    thr = [
        _panel_xy(p, np.array([0.0, 1.0]), np.full(2, run.threshold), d_max)
        for p in ("distance_rollouts", "distance_updates")
    ]
    log.static("learning/threshold", rr.LineStrips2D(thr, colors=[UNSOLVED_COLOR], radii=-1.0))


def log_learning_tasks(log: ViewLog, run: PreparedRun, d_max: float) -> None:
    """Each of ``run``'s tasks learning, at its id and first rollout, distances up to ``d_max``."""
    import rerun as rr

    rec, ro, r0 = run.rec, run.rec.rollouts, run.rollout0
    w, h = _PANEL
    for k, t in enumerate(rec.tasks):
        times = {TIMELINE_TASK: t.task_id, TIMELINE_ROLLOUT: t.first_rollout}
        color = tuple(int(c) for c in run.task_colors[k])
        rows = slice(t.first_rollout - r0, t.last_rollout + 1 - r0)
        n = t.last_rollout + 1 - t.first_rollout
        x = np.arange(n) / max(n - 1, 1)
        for what, values, y_max in (
            ("distance", ro.distances[rows], d_max),
            ("return", ro.returns[rows], 1.0),
        ):
            pts = _panel_xy(f"{what}_rollouts", x, values, y_max)
            log.at(f"learning/{what}_rollouts", times, rr.Points2D(pts, colors=[color], radii=-2.0))
        ups = [u for u in rec.updates if u.task_id == t.task_id]
        mean_d = []
        for u in ups:
            batch = np.flatnonzero((ro.task_id[rows] == t.task_id) & (ro.update[rows] == u.update))
            own = [i for i in batch if np.array_equal(ro.thetas[rows][i], u.theta)]
            mean_d.append(ro.distances[rows][own[0]] if own else u.best_distance)
        xu = np.arange(len(ups)) / max(len(ups) - 1, 1)
        for what, values, y_max in (
            ("distance", np.asarray(mean_d, dtype=float), d_max),
            ("return", np.array([u.mean_return for u in ups], dtype=float), 1.0),
        ):
            pts = _panel_xy(f"{what}_updates", xu, values, y_max)
            log.at(
                f"learning/{what}_updates",
                times,
                rr.LineStrips2D([pts], colors=[color], radii=-1.5),
                rr.Points2D(pts, colors=[color], radii=-3.0),
            )
        ends, texts = [], []
        for panel, x0 in _PANELS.items():
            per_rollout = panel.endswith("rollouts")
            last = n - 1 if per_rollout else len(ups) - 1
            ends += [[x0 + w - 0.2, -0.3]]
            texts += [f"{'rollout' if per_rollout else 'update'} {last}"]
        status = "solved" if t.solved else "unsolved"
        ends.append([0.5 * (LEARNING_BOUNDS[0][0] + LEARNING_BOUNDS[0][1]), h + 1.0])
        plural = "" if t.updates_used == 1 else "s"
        texts.append(
            f"task {t.task_id} at the cursor: {status} after {t.updates_used} update{plural}"
        )
        log.at(
            "learning/axes", times, rr.Points2D(ends, labels=texts, radii=0.0, colors=[ROOM_COLOR])
        )


def log_policy(log: ViewLog, run: PreparedRun, params: Sequence[int]) -> None:
    """theta_k of every update, per parameter and task; each task's path in the policy PCA."""
    log_policy_series(log, run, params)
    log_policy_pca(log, run)


def _update_arrays(run: PreparedRun) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per update of ``run``: its task, theta_k (n, D) and last rollout."""
    ups = run.rec.updates
    task_of = np.array([u.task_id for u in ups], dtype=np.int64)
    theta = np.array([u.theta for u in ups]).reshape(len(ups), -1)
    roll = np.array([u.rollout for u in ups], dtype=np.int64)
    return task_of, theta, roll


def log_policy_series(log: ViewLog, run: PreparedRun, params: Sequence[int]) -> None:
    """``policy/<param>/task_NNN``: theta_k of each of ``run``'s updates, per parameter."""
    import rerun as rr

    rec = run.rec
    upd_global = run.update0 + np.arange(len(rec.updates))
    task_of, theta, roll = _update_arrays(run)
    for k in range(run.n_tasks):
        tid = rec.tasks[k].task_id
        rows = task_of == tid
        if not rows.any():
            continue
        idx = {
            TIMELINE_UPDATE: upd_global[rows],
            TIMELINE_ROLLOUT: roll[rows],
            TIMELINE_TASK: task_of[rows],
        }
        for p in params:
            path = f"policy/{param_name(p)}/{task_name(tid)}"
            log.columns(path, idx, rr.Scalars.columns(scalars=theta[rows, p]))
            series_style(log, path, run.task_colors[k], f"task {tid}", "lines")


def log_policy_pca(log: ViewLog, run: PreparedRun) -> None:
    """``policy/pca/...`` (static): each task's path in the first two principal components of
    all of ``run``'s theta_k, and what the components explain."""
    import rerun as rr

    rec = run.rec
    task_of, theta, _ = _update_arrays(run)
    if len(theta) < 2:
        return
    xy, explained = policy_pca(theta)
    for k in range(run.n_tasks):
        tid = rec.tasks[k].task_id
        rows = np.flatnonzero(task_of == tid)
        if not len(rows):
            continue
        color = tuple(int(c) for c in run.task_colors[k])
        path = f"policy/pca/{task_name(tid)}"
        log.static(
            path,
            rr.LineStrips2D([xy[rows]], colors=[color], radii=-1.5, labels=[f"task {tid}"]),
            rr.Points2D(
                xy[rows],
                colors=[color],
                radii=np.where(np.arange(len(rows)) == len(rows) - 1, -5.0, -2.5),
                labels=[f"task {tid} update {u}" for u in range(len(rows))],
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
