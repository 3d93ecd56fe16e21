"""What a run's view shows beyond the recording: its charts, and a fitted skill's predictions.

The Rerun view (`repro.present.view`) only draws; the numbers it draws that are not in the
recording are computed here, in the skill stage, and handed to it as plain dataclasses of
arrays:

* `solved_charts`: the charts of a recording's solved tasks (their final policies), found by
  the same analysis as `repro fit` and the report (`repro.skill.fitting.solution_charts`: the
  run's recorded exploration widths), each chart's 2-D ISOMAP embedding and a one-line note
  -> `SolvedCharts`.
* `skill_sweep`: a fitted skill's predicted throws for targets spread along the surface,
  simulated with `repro.learning.engine.Engine` (hits, release states, joint trajectories), its
  predicted parameter curves and classifier regions, with the skill's chart indices matched to
  the displayed charts (best one-to-one overlap on the recorded targets, so equal colours mean
  the same family) -> `SkillSweep`.
* `analyze_run`: both at once, for a recording (or its MCAP file) and an optional skill (or its
  skops file), as ``repro view`` needs them.

Chart indices in both results are the *displayed* ones: `SolvedCharts.labels` as
`analyze_charts` numbers them, and every chart id of a `SkillSweep` already mapped onto them.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

import dmc_dart
from repro.learning.engine import Engine
from repro.recording import Recording, read_recording
from repro.skill.charts import DEFAULT_N_NEIGHBORS
from repro.skill.estimator import load_skill
from repro.skill.fitting import recording_config, solution_charts

__all__ = [
    "DEFAULT_SWEEP",
    "SkillSweep",
    "SolvedCharts",
    "analyze_run",
    "match_charts",
    "skill_sweep",
    "solved_charts",
    "view_recording",
]

DEFAULT_SWEEP = 40
"""Targets along the surface for the skill's predicted throws (`skill_sweep`'s ``n``)."""

_FINE = 200  # targets along the surface for the skill's predicted curves and chart segments
_REGION_X = np.linspace(-1.95, 1.95, 40)  # (m) grid of the classifier regions in the room
_REGION_Z = np.linspace(0.05, 2.95, 30)
_MIN_SOLVED = 4  # fewer solved tasks than this: no charts


@dataclass(frozen=True, eq=False)
class SolvedCharts:
    """The charts found on a recording's solved tasks (`solved_charts`).

    Attributes
    ----------
    tasks : int array of shape (m,)
        Positions (in ``recording.tasks``) of the solved tasks, in order.
    labels : int array of shape (m,) or None
        The chart of each solved task; None when there were too few to look for charts.
    n_charts : int or None
        Charts found (None: too few solved tasks).
    embeddings : list of (m, 2) float arrays or None, one per chart
        Each chart's ISOMAP embedding, one row per solved task (NaN for the tasks outside the
        chart's core; a 1-D embedding gets a zero second column); None where ISOMAP could not
        run on the chart.
    note : str
        One line: how many charts, among how many solved tasks, with which k (or why none).
    """

    tasks: np.ndarray
    labels: np.ndarray | None
    n_charts: int | None
    embeddings: list[np.ndarray | None]
    note: str


@dataclass(frozen=True, eq=False)
class SkillSweep:
    """A fitted skill's predictions along the surface (`skill_sweep`); chart ids displayed ones.

    Attributes
    ----------
    chart_map : dict
        The skill's chart index -> the displayed chart (`SolvedCharts.labels`' numbering;
        skill charts without a match get new ids after those).
    u, targets : (n,) and (n, 2) float arrays
        The swept targets: surface coordinate u (m) and position (x, z).
    charts : (n,) int array
        The chart the skill's classifier picks for each swept target.
    hits, distances : (n, 2) and (n,) float arrays
        Where each predicted throw lands, and how far from its target (m).
    release_pos, release_vel, flight_time : (n, 2), (n, 2), (n,) float arrays
        The dart's state at release, and its flight time to the hit (s).
    joint_traj : list of (T_i, 3) float arrays
        Each throw's joint angles up to release, one sample every ``traj_dt`` seconds.
    traj_dt : float
    fine_u, fine_charts, fine_thetas : (F,), (F,) and (F, 37) arrays
        A finer sweep of the surface: the chart and the predicted policy at each point (the
        predicted parameter curves).
    region_points, region_charts : (R, 2) float and (R,) int arrays
        A grid over the room and the chart the classifier picks at each point (its regions).
    """

    chart_map: dict[int, int]
    u: np.ndarray
    targets: np.ndarray
    charts: np.ndarray
    hits: np.ndarray
    distances: np.ndarray
    release_pos: np.ndarray
    release_vel: np.ndarray
    flight_time: np.ndarray
    joint_traj: list[np.ndarray]
    traj_dt: float
    fine_u: np.ndarray
    fine_charts: np.ndarray
    fine_thetas: np.ndarray
    region_points: np.ndarray
    region_charts: np.ndarray


def _solved(recording: Recording) -> np.ndarray:
    """Positions of the solved tasks of ``recording``."""
    return np.flatnonzero(np.array([t.solved for t in recording.tasks]))


def _targets(recording: Recording) -> np.ndarray:
    return np.array([[t.target_x, t.target_z] for t in recording.tasks])


def _full_embedding(geo: Any, n: int) -> np.ndarray | None:
    """One chart's embedding as (n, 2) rows over all analysed tasks (NaN outside the chart)."""
    emb = geo.embedding
    if emb is None:
        return None
    emb = np.asarray(emb, dtype=float)
    if emb.shape[1] == 1:
        emb = np.hstack([emb, np.zeros_like(emb)])
    full = np.full((n, 2), np.nan)
    full[np.asarray(geo.members, dtype=int)] = emb[:, :2]
    return full


def solved_charts(recording: Recording, skill: Any = None) -> SolvedCharts:
    """The charts of ``recording``'s solved tasks (their final policies), with ISOMAP embeddings.

    `repro.skill.fitting.solution_charts`, as `repro fit` finds them: the exploration widths of
    the recording's own config (a recording without one is a ValueError), k the skill's
    ``n_neighbors`` when a fitted skill is given (else `DEFAULT_N_NEIGHBORS`), clipped to the
    number of solved tasks - 1. Fewer than 4 solved tasks: no charts (``labels`` and
    ``n_charts`` None, the note says why).
    """
    tasks = _solved(recording)
    if len(tasks) < _MIN_SOLVED:
        note = f"only {len(tasks)} solved tasks: too few to find charts"
        return SolvedCharts(tasks, None, None, [], note)
    finals = np.array([recording.tasks[int(k)].final_policy for k in tasks]).reshape(len(tasks), -1)
    k = DEFAULT_N_NEIGHBORS
    if skill is not None and getattr(skill, "n_neighbors", None):
        k = int(skill.n_neighbors)
    analysis = solution_charts(finals, k, recording_config([recording]))
    k = analysis.n_neighbors
    n_charts = int(analysis.n_charts)
    note = (
        f"{n_charts} chart{'s' if n_charts != 1 else ''} ({analysis.n_components} kNN "
        f"components, k = {k}) among {len(tasks)} solved tasks"
    )
    return SolvedCharts(
        tasks=tasks,
        labels=np.asarray(analysis.labels, dtype=np.int64),
        n_charts=n_charts,
        embeddings=[_full_embedding(geo, len(tasks)) for geo in analysis.charts],
        note=note,
    )


def match_charts(
    predicted: np.ndarray, labels: np.ndarray | None, n_predicted: int, n_labels: int
) -> dict[int, int]:
    """Map predicted chart ids to displayed ones by maximum overlap (unmatched: new ids).

    ``predicted`` and ``labels`` are two chartings of the same tasks; the one-to-one matching
    maximises the number of tasks both put in matched charts (`linear_sum_assignment`).
    """
    mapping: dict[int, int] = {}
    if labels is not None and n_labels and len(predicted):
        overlap = np.zeros((n_predicted, n_labels))
        np.add.at(overlap, (predicted, labels), 1)
        rows, cols = linear_sum_assignment(-overlap)
        mapping = {int(r): int(c) for r, c in zip(rows, cols, strict=True)}
    nxt = max([n_labels - 1, *mapping.values()]) + 1
    for c in range(n_predicted):
        if c not in mapping:
            mapping[c] = nxt
            nxt += 1
    return mapping


def _skill_chart_map(skill: Any, recording: Recording, charts: SolvedCharts) -> dict[int, int]:
    """The skill's chart ids matched to ``charts`` on the solved tasks' targets."""
    tasks = charts.tasks
    predicted = (
        np.asarray(skill.predict_chart(_targets(recording)[tasks]), dtype=int)
        if len(tasks)
        else np.zeros(0, dtype=int)
    )
    return match_charts(predicted, charts.labels, int(skill.n_charts_), charts.n_charts or 0)


def _displayed(chart_map: dict[int, int], skill_charts: Any) -> np.ndarray:
    return np.array([chart_map[int(c)] for c in skill_charts], dtype=int)


def skill_sweep(
    skill: Any,
    recording: Recording,
    charts: SolvedCharts,
    n: int = DEFAULT_SWEEP,
    engine: Engine | None = None,
) -> SkillSweep:
    """A fitted skill's predicted throws for ``n`` targets evenly along the surface, simulated.

    ``charts`` (from `solved_charts` on the same ``recording``) fixes the displayed chart ids.
    ``engine`` simulates the throws (joint trajectories every 5 control steps); None creates
    a single-threaded one and closes it afterwards.
    """
    if n < 1:
        raise ValueError(f"the skill sweep needs at least one target, got {n}")
    chart_map = _skill_chart_map(skill, recording, charts)
    u = (np.arange(n) + 0.5) * dmc_dart.SURFACE_LENGTH / n
    targets = dmc_dart.surface_point(u)
    thetas = np.asarray(skill.predict(targets), dtype=float)
    # a new engine only when none is given, closed once the sweep is thrown
    with Engine(nthread=0) if engine is None else contextlib.nullcontext(engine) as sim:
        res = sim.simulate(thetas, targets[0], trajectories=True, traj_stride=5)
    fine_u = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, _FINE)
    fine_targets = dmc_dart.surface_point(fine_u)
    gx, gz = np.meshgrid(_REGION_X, _REGION_Z)
    grid = np.stack([gx.ravel(), gz.ravel()], axis=1)
    return SkillSweep(
        chart_map=chart_map,
        u=u,
        targets=targets,
        charts=_displayed(chart_map, skill.predict_chart(targets)),
        hits=np.asarray(res.hits),
        distances=np.linalg.norm(np.asarray(res.hits) - targets, axis=1),
        release_pos=np.asarray(res.release_pos),
        release_vel=np.asarray(res.release_vel),
        flight_time=np.asarray(res.flight_times),
        joint_traj=[np.asarray(q, dtype=np.float64) for q in res.joint_traj or []],
        traj_dt=float(res.traj_dt),
        fine_u=fine_u,
        fine_charts=_displayed(chart_map, skill.predict_chart(fine_targets)),
        fine_thetas=np.asarray(skill.predict(fine_targets), dtype=float),
        region_points=grid,
        region_charts=_displayed(chart_map, skill.predict_chart(grid)),
    )


def analyze_run(
    recording: Recording | str | os.PathLike[str],
    skill: Any = None,
    *,
    sweep: int = DEFAULT_SWEEP,
    engine: Engine | None = None,
) -> tuple[Recording, SolvedCharts, SkillSweep | None]:
    """A recording, the charts of its solved tasks and, with a skill, its sweep: all a view draws.

    ``recording`` is a `Recording` or the path of an MCAP file (read here with its joint
    trajectories, so that the view can draw it without reading it again). ``skill`` is a
    fitted `repro.skill.estimator.ParameterizedSkill`, the path of its skops file, or None (no
    sweep; ``sweep`` = 0 also gives none). Returns (recording, `solved_charts`, `skill_sweep`).
    """
    if sweep < 0:
        raise ValueError(f"sweep must be >= 0, got {sweep}")
    rec = view_recording(recording)
    fitted = _load(skill)
    charts = solved_charts(rec, fitted)
    swept = (
        skill_sweep(fitted, rec, charts, sweep, engine) if fitted is not None and sweep else None
    )
    return rec, charts, swept


def view_recording(recording: Recording | str | os.PathLike[str]) -> Recording:
    """The recording itself, or read (with joint trajectories, as the view needs) from its MCAP
    file; FileNotFoundError naming a missing file."""
    if isinstance(recording, Recording):
        return recording
    path = Path(recording)
    if not path.is_file():
        raise FileNotFoundError(f"no such recording: {path}")
    return read_recording(path, load_trajectories=True)


def _load(skill: Any) -> Any:
    """A fitted skill as given, or loaded from its skops file."""
    if skill is None or hasattr(skill, "predict_chart"):
        return skill
    p = Path(os.fspath(skill))
    if not p.is_file():
        raise FileNotFoundError(f"no such skill file: {p}")
    return load_skill(p)[0]
