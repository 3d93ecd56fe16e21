"""The default layout (Rerun blueprint) stored in the ``.rrd``: tabs and their views.

Tabs Overview, PoWER, Policy, Manifold and, with a skill sweep, Skill (`default_blueprint`);
the time panel opens on the ``task`` timeline, following (at its end). Rerun allows a view in one
container only, so the views shown in two tabs are built twice by the small factories below.
The blueprint's view ids are random (Rerun draws them): `rrd_digest` leaves the blueprint out.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

import dmc_dart
from repro.present.view.data import PreparedRun
from repro.present.view.plots import LEARNING_BOUNDS, policy_pca
from repro.present.view.style import TIMELINE_ROLLOUT, TIMELINE_TASK, param_name, plot_range
from repro.skill.analysis import SolvedCharts


def room_bounds() -> Any:
    """The room (walls, ceiling, floor) with a small margin, in the z-up 2-D views."""
    import rerun.blueprint as rrb

    w, h = dmc_dart.ROOM_HALF_WIDTH, dmc_dart.ROOM_HEIGHT
    return rrb.VisualBounds2D(x_range=[-w - 0.15, w + 0.15], y_range=[-h - 0.15, 0.15])


def _plot(run: PreparedRun, name: str, contents: Any, y: tuple[float, float] | None) -> Any:
    """A time series view over the whole timeline with a fixed y range (None: the viewer's)."""
    import rerun.blueprint as rrb

    return rrb.TimeSeriesView(
        name=name,
        origin="/",
        contents=contents,
        plot_legend=rrb.PlotLegend(visible=run.n_tasks <= 8),
        axis_x=rrb.TimeAxis(
            view_range=rrb.TimeRange(
                start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
            )
        ),
        axis_y=rrb.ScalarAxis(range=y) if y is not None else None,
    )


def _throw_view() -> Any:
    """*Throw at the cursor*: everything under ``world/`` but the hit points."""
    import rerun.blueprint as rrb

    return rrb.Spatial2DView(
        name="Throw at the cursor",
        origin="/",
        contents=["+ world/**", "- world/hits"],
        visual_bounds=room_bounds(),
    )


def _hits_view() -> Any:
    """*Hits up to the cursor*: every hit point from the start to the time cursor."""
    import rerun.blueprint as rrb

    return rrb.Spatial2DView(
        name="Hits up to the cursor",
        origin="/",
        contents=["+ world/room/**", "+ world/targets", "+ world/hits"],
        visual_bounds=room_bounds(),
        time_ranges=[
            rrb.VisibleTimeRange(
                timeline,
                start=rrb.TimeRangeBoundary.infinite(),
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
            for timeline in (TIMELINE_ROLLOUT, TIMELINE_TASK)
        ],
    )


def _distance_view(run: PreparedRun, zoom: bool = False) -> Any:
    """Distance of every rollout and best distance so far (``zoom``: 0-1 m only)."""
    return _plot(
        run,
        "Distance (m): rollouts, best so far" + (" (0-1 m)" if zoom else ""),
        ["+ progress/distance/**", "+ progress/best_distance/**", "+ progress/threshold"],
        (0.0, 1.0) if zoom else plot_range(run.rec.rollouts.distances, floor=0.0, quantile=0.99),
    )


def _best_view(run: PreparedRun) -> Any:
    """Best distance per task, with the success threshold."""
    return _plot(
        run,
        "Best distance per task (m)",
        ["+ tasks/best_distance", "+ progress/threshold"],
        plot_range([t.best_distance for t in run.rec.tasks] + [run.threshold], floor=0.0),
    )


def _updates_view() -> Any:
    """Updates used per task, as bars against the task."""
    import rerun.blueprint as rrb

    return rrb.BarChartView(
        name="Updates used per task (x: task)",
        origin="/tasks/updates_used_bars",
        plot_legend=rrb.PlotLegend(visible=False),
    )


def _param_view(p: int) -> Any:
    """Policy parameter ``p`` against the target angle (``manifold/params``)."""
    import rerun.blueprint as rrb

    return rrb.Spatial2DView(
        name=f"{param_name(p)} vs target angle",
        origin="/",
        contents=[f"+ manifold/params/{param_name(p)}/**"],
    )


def _overview_tab(run: PreparedRun) -> Any:
    """Overview: the throw and the hits, the description, best distance and updates."""
    import rerun.blueprint as rrb

    return rrb.Horizontal(
        rrb.Vertical(_throw_view(), _hits_view(), row_shares=[3, 2]),
        rrb.Vertical(
            rrb.TextDocumentView(name="About this recording", origin="description"),
            _best_view(run),
            _updates_view(),
            row_shares=[3, 2, 2],
        ),
        column_shares=[3, 2],
        name="Overview",
    )


def _learning_view() -> Any:
    """*Task at the cursor: its learning*: the four plots of ``learning/`` (distance and return
    against the rollout and the update index within the task)."""
    import rerun.blueprint as rrb

    return rrb.Spatial2DView(
        name="Task at the cursor: its learning (x: rollout / update in the task)",
        origin="/",
        contents=["+ learning/**"],
        visual_bounds=rrb.VisualBounds2D(
            x_range=list(LEARNING_BOUNDS[0]), y_range=list(LEARNING_BOUNDS[1])
        ),
    )


def _power_tab(run: PreparedRun) -> Any:
    """PoWER: distance, return, updates and best distance per task, and the task at the cursor
    learning."""
    import rerun.blueprint as rrb

    return rrb.Vertical(
        rrb.Horizontal(
            _distance_view(run),
            _plot(
                run,
                "Return: rollouts, update means",
                ["+ progress/return/**", "+ progress/mean_return/**"],
                (0.0, 1.05),
            ),
        ),
        _learning_view(),
        rrb.Horizontal(_updates_view(), _best_view(run), _distance_view(run, zoom=True)),
        row_shares=[3, 3, 2],
        name="PoWER",
    )


def _policy_tab(run: PreparedRun, params: Sequence[int], fit: bool = True) -> Any:
    """Policy: the PCA of every theta_k beside one time series per parameter (``fit``: the PCA
    view and the plots' y ranges fitted to ``run``'s theta_k; else the viewer fits them)."""
    import rerun.blueprint as rrb

    rec = run.rec
    thetas = np.array([u.theta for u in rec.updates]).reshape(len(rec.updates), -1)
    pca = rrb.Spatial2DView(
        name="Policy paths: PCA of theta_k",
        origin="/policy/pca",
        contents=["+ $origin/**", "- $origin/axes"],
        # room for the task labels beside the outermost points
        visual_bounds=_points_bounds(policy_pca(thetas)[0], 0.12)
        if fit and len(thetas) > 1
        else None,
    )
    return rrb.Horizontal(
        rrb.Vertical(
            pca,
            rrb.TextDocumentView(name="PCA axes", origin="policy/pca/axes"),
            row_shares=[5, 1],
        ),
        rrb.Grid(
            *[
                _plot(
                    run,
                    f"theta_k: {param_name(p)}",
                    [f"+ policy/{param_name(p)}/**"],
                    plot_range(thetas[:, p]) if fit else None,
                )
                for p in params
            ],
            grid_columns=2,
        ),
        column_shares=[1, 1],
        name="Policy",
    )


def _points_bounds(points: np.ndarray, margin: float = 0.08) -> Any:
    """2-D points (NaN rows ignored) with a margin of ``margin`` times their larger extent:
    the viewer's own default bounds cut off the outlying points (and their labels) of a
    spread-out set."""
    import rerun.blueprint as rrb

    pts = points[~np.isnan(points[:, 0])]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = margin * max(float(np.max(hi - lo)), 1e-6)
    return rrb.VisualBounds2D(
        x_range=[float(lo[0]) - pad, float(hi[0]) + pad],
        y_range=[float(lo[1]) - pad, float(hi[1]) + pad],
    )


def _manifold_tab(charts: SolvedCharts, params: Sequence[int], with_skill: bool) -> Any:
    """Manifold: targets by chart and one ISOMAP view per chart; parameter plots."""
    import rerun.blueprint as rrb

    iso = [
        rrb.Spatial2DView(
            name=f"ISOMAP, chart {c}",
            origin="/",
            contents=[f"+ manifold/isomap/chart_{c}/**"],
            visual_bounds=_points_bounds(e),
        )
        for c, e in enumerate(charts.embeddings)
        if e is not None
    ]
    task_space = rrb.Spatial2DView(
        name="Targets by chart" + (" (shade: classifier)" if with_skill else ""),
        origin="/",
        contents=["+ world/room/**", "+ manifold/task_space/**"],
        visual_bounds=room_bounds(),
    )
    return rrb.Vertical(
        rrb.Horizontal(task_space, *iso) if iso else task_space,
        rrb.Grid(*[_param_view(p) for p in params], grid_columns=3),
        name="Manifold",
    )


def _skill_tab(params: Sequence[int]) -> Any:
    """Skill: the sweep's predicted throws in the room, and the parameter plots."""
    import rerun.blueprint as rrb

    skill_world = rrb.Spatial2DView(
        name="Skill: predicted throws along the surface",
        origin="/",
        contents=["+ world/room/**", "+ skill/**"],
        visual_bounds=room_bounds(),
    )
    return rrb.Horizontal(
        skill_world,
        rrb.Grid(*[_param_view(p) for p in params], grid_columns=2),
        column_shares=[3, 2],
        name="Skill",
    )


def default_blueprint(
    run: PreparedRun,
    charts: SolvedCharts,
    params: Sequence[int],
    with_skill: bool,
    active_tab: int = 0,
    live: bool = False,
) -> Any:
    """The default layout: tabs Overview, PoWER, Policy, Manifold (and Skill). ``live``: for a
    run still learning (`LiveView`): the Policy tab is not fitted to ``run``'s theta_k (its PCA
    is recomputed, its parameters move, as tasks arrive)."""
    import rerun.blueprint as rrb

    tabs: list[Any] = [
        _overview_tab(run),
        _power_tab(run),
        _policy_tab(run, params, fit=not live),
        _manifold_tab(charts, params, with_skill),
    ]
    if with_skill:
        tabs.append(_skill_tab(params))
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=active_tab),
        # opens on the task timeline at its end: the last solved task's final throw
        rrb.TimePanel(timeline=TIMELINE_TASK, state="collapsed", play_state="following"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
