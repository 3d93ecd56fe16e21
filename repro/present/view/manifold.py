"""The charts and the skill: ``manifold/...`` and ``skill/...``.

``manifold/isomap`` (`_log_isomap`): the solved tasks' final policies in their per-chart ISOMAP
embeddings. ``manifold/task_space`` (`_log_task_space`): the tasks in the room coloured by chart,
with a skill its classifier's regions and the chart along the surface. ``manifold/params``
(`_log_params`): each plotted policy parameter against the target angle, the final policies as
points and, with a skill, its predicted curve. ``skill/...`` (`log_skill`): the skill sweep's
targets, hits, misses and flights. The charts and the sweep come computed
(`repro.skill.analysis`); nothing here fits or simulates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

import dmc_dart
from dmc_dart.geometry import flight_path
from repro.present.view.data import PreparedRun
from repro.present.view.log import ViewLog, crosses, log_z_up
from repro.present.view.style import (
    CHART_COLORS,
    GRID_COLOR,
    MISS_COLOR,
    PARAM_HEIGHT,
    UNSOLVED_COLOR,
    chart_color,
    param_name,
    plot_range,
    shade,
    translucent,
)
from repro.skill.analysis import SkillSweep, SolvedCharts


def log_manifold(
    log: ViewLog,
    run: PreparedRun,
    charts: SolvedCharts,
    sweep: SkillSweep | None,
    params: Sequence[int],
) -> None:
    """Everything under ``manifold/``: ISOMAP per chart, the task space, the parameter plots."""
    tasks = charts.tasks
    angle = dmc_dart.target_angle(run.targets)
    lab = charts.labels
    chart_col = (
        np.array([chart_color(c) for c in lab], dtype=np.uint8)
        if lab is not None
        else np.tile(np.array(CHART_COLORS[0], dtype=np.uint8), (len(tasks), 1))
    )
    ids = [run.rec.tasks[int(k)].task_id for k in tasks]
    task_labels = [f"task {i}, angle {angle[k]:.2f} rad" for i, k in zip(ids, tasks, strict=True)]
    _log_isomap(log, charts, angle, task_labels)
    _log_task_space(log, run, charts, sweep, chart_col, task_labels)
    _log_params(log, run, charts, sweep, params, angle, chart_col)


def _log_isomap(
    log: ViewLog, charts: SolvedCharts, angle: np.ndarray, task_labels: list[str]
) -> None:
    """ISOMAP embeddings, one entity per chart, each joined in the order of the target angle."""
    import rerun as rr

    tasks = charts.tasks
    for c, emb in enumerate(charts.embeddings):
        if emb is None:
            continue
        members = np.flatnonzero(~np.isnan(emb[:, 0]))
        pts = emb[members]
        path = f"manifold/isomap/chart_{c}"
        log.static(
            path,
            rr.Points2D(
                pts,
                colors=[chart_color(c)],
                radii=-4.0,
                labels=[task_labels[m] for m in members],
                show_labels=False,
            ),
        )
        order = np.argsort(angle[tasks[members]])
        log.static(
            f"{path}/by_angle", rr.LineStrips2D([pts[order]], colors=[(120, 120, 120)], radii=-1.0)
        )


def _log_task_space(
    log: ViewLog,
    run: PreparedRun,
    charts: SolvedCharts,
    sweep: SkillSweep | None,
    chart_col: np.ndarray,
    task_labels: list[str],
) -> None:
    """Task space: the room, the solved tasks coloured by chart, the classifier's regions."""
    import rerun as rr

    tasks, lab = charts.tasks, charts.labels
    log_z_up(log, "manifold/task_space")
    unsolved = np.flatnonzero(~run.solved)
    if len(tasks):
        log.static(
            "manifold/task_space/tasks",
            rr.Points2D(
                run.targets[tasks],
                colors=chart_col,
                radii=0.07,
                labels=[f"{t}, chart {c}" for t, c in zip(task_labels, lab, strict=True)]
                if lab is not None
                else task_labels,
                show_labels=False,
            ),
        )
    if len(unsolved):
        log.static(
            "manifold/task_space/unsolved",
            rr.Points2D(
                run.targets[unsolved],
                colors=[UNSOLVED_COLOR],
                radii=0.05,
                labels=[f"task {run.rec.tasks[k].task_id} (unsolved)" for k in unsolved],
                show_labels=False,
            ),
        )
    if sweep is not None:
        log.static(
            "manifold/task_space/regions",
            rr.Points2D(  # small and under everything else, the room's labels included
                sweep.region_points,
                colors=[shade(chart_color(c)) for c in sweep.region_charts],
                radii=0.018,
                draw_order=-20.0,
            ),
        )
        log.static(
            "manifold/task_space/surface_chart",
            _chart_segments(dmc_dart.surface_point(sweep.fine_u), sweep.fine_charts, 0.04, False),
        )


def _log_params(
    log: ViewLog,
    run: PreparedRun,
    charts: SolvedCharts,
    sweep: SkillSweep | None,
    params: Sequence[int],
    angle: np.ndarray,
    chart_col: np.ndarray,
) -> None:
    """Parameters against the target angle, each scaled into a box of height PARAM_HEIGHT."""
    log_z_up(log, "manifold/params")
    fine_angle = (
        dmc_dart.target_angle(dmc_dart.surface_point(sweep.fine_u)) if sweep is not None else None
    )
    for p in params:
        finals = np.array([run.rec.tasks[int(k)].final_policy[p] for k in charts.tasks])
        fine = sweep.fine_thetas[:, p] if sweep is not None else np.zeros(0)
        lo, hi = plot_range(np.concatenate([finals, fine]))
        base = f"manifold/params/{param_name(p)}"
        if len(charts.tasks):
            _log_param_points(log, base, p, run, charts.tasks, angle, finals, chart_col, (lo, hi))
        if fine_angle is not None and sweep is not None:
            log.static(
                f"{base}/skill",
                _chart_segments(
                    np.stack([fine_angle, _scaled(fine, lo, hi)], axis=1),
                    sweep.fine_charts,
                    -2.0,
                    False,
                ),
            )
        _log_param_grid(log, base, param_name(p), lo, hi)


def _scaled(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Parameter values mapped into the plot box: lo -> 0, hi -> PARAM_HEIGHT."""
    return (np.asarray(v) - lo) / (hi - lo) * PARAM_HEIGHT


def _log_param_points(
    log: ViewLog,
    base: str,
    p: int,
    run: PreparedRun,
    tasks: np.ndarray,
    angle: np.ndarray,
    finals: np.ndarray,
    chart_col: np.ndarray,
    lohi: tuple[float, float],
) -> None:
    """The solved tasks' final values of parameter ``p`` against their target angle (``tasks``:
    positions in ``run.rec.tasks``)."""
    import rerun as rr

    name = param_name(p)
    log.static(
        base,
        rr.Points2D(
            np.stack([angle[tasks], _scaled(finals, *lohi)], axis=1),
            colors=chart_col,
            radii=-4.0,
            labels=[
                f"task {run.rec.tasks[k].task_id}: {name} = {v:.4g} at angle {angle[k]:.2f} rad"
                for k, v in zip(tasks, finals, strict=True)
            ],
            show_labels=False,
        ),
    )


def _log_param_grid(log: ViewLog, base: str, name: str, lo: float, hi: float) -> None:
    """The hand-drawn axes of one parameter plot: wall/ceiling lines, three labelled values."""
    import rerun as rr

    a0, a1 = (float(a) for a in dmc_dart.target_angle(np.array([[-2.0, 0.0], [2.0, 0.0]])))
    corners = [float(a) for a in dmc_dart.target_angle(np.array([[-2.0, 3.0], [2.0, 3.0]]))]
    ticks = np.array([lo + (hi - lo) * f for f in (0.1, 0.5, 0.9)])
    lines = [[[a, 0.0], [a, PARAM_HEIGHT]] for a in corners]
    lines += [[[a0, float(t)], [a1, float(t)]] for t in _scaled(ticks, lo, hi)]
    # the hand-drawn axes: thin, under the data (draw order), labels outside the data box
    log.static(
        f"{base}/grid",
        rr.LineStrips2D(lines, colors=[GRID_COLOR], radii=-0.5, draw_order=-10.0),
    )
    mids = [(a0 + corners[0]) / 2, (corners[0] + corners[1]) / 2, (corners[1] + a1) / 2]
    log.static(
        f"{base}/grid/labels",
        rr.Points2D(
            [[m, -0.25] for m in mids] + [[a0 - 0.75, float(t)] for t in _scaled(ticks, lo, hi)],
            radii=-0.5,
            colors=[GRID_COLOR],
            labels=["left wall", "ceiling", "right wall"] + [f"{name} {t:.3g}" for t in ticks],
            show_labels=True,
        ),
    )


def _chart_segments(
    points: np.ndarray, chart: np.ndarray, radius: float, show_labels: bool = True
) -> Any:
    """A polyline split where the chart changes, each piece in its chart's colour."""
    import rerun as rr

    strips, colors, labels = [], [], []
    start = 0
    for i in range(1, len(points) + 1):
        if i == len(points) or chart[i] != chart[start]:
            strips.append(points[start : max(i, start + 1)])
            colors.append(chart_color(int(chart[start])))
            labels.append(f"chart {int(chart[start])}")
            start = i
    return rr.LineStrips2D(
        strips, colors=colors, radii=radius, labels=labels, show_labels=show_labels
    )


def log_skill(log: ViewLog, sweep: SkillSweep) -> None:
    """``skill/...``: the sweep's targets, hits, miss segments, hit crosses and flights."""
    import rerun as rr

    cols = np.array([chart_color(c) for c in sweep.charts], dtype=np.uint8)
    log.static(
        "skill/targets",
        rr.Points2D(
            sweep.targets,
            colors=cols,
            radii=0.06,
            labels=[
                f"u = {u:.2f} m, chart {c}" for u, c in zip(sweep.u, sweep.charts, strict=True)
            ],
            show_labels=False,
        ),
    )
    log.static(
        "skill/hits",
        rr.Points2D(
            sweep.hits,
            colors=cols,
            radii=0.03,
            labels=[f"{100 * d:.1f} cm" for d in sweep.distances],
            show_labels=False,
        ),
    )
    log.static(
        "skill/errors",
        rr.LineStrips2D(
            np.stack([sweep.targets, sweep.hits], axis=1), colors=[MISS_COLOR], radii=0.012
        ),
    )
    log.static(
        "skill/hit_marks",
        rr.LineStrips2D(list(crosses(sweep.hits)), colors=np.repeat(cols, 2, 0), radii=0.01),
    )
    flights = flight_path(sweep.release_pos, sweep.release_vel, sweep.flight_time)
    flights[:, -1] = sweep.hits
    log.static(
        "skill/flights",
        rr.LineStrips2D(
            list(flights), colors=[translucent(tuple(c)) for c in cols.tolist()], radii=0.006
        ),
    )
