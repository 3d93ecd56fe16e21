"""Rerun views of a recording: replay the throws, PoWER's progress, the charts and the skill.

`write_view` reads a recording (MCAP, see docs/RECORDING.md) and writes a Rerun ``.rrd`` file
with a default blueprint; `spawn_viewer`, `serve_web` and `screenshot` open it. The ``.rrd``
is a derived view, rebuilt from the recording at any time (``.rrd`` files have no
cross-version guarantee; the MCAP file is the archive). docs/RECORDING.md lists every entity path,
timeline and what it shows; this docstring explains how the module is built and why.

What is shown
-------------
* ``description``: a Markdown summary of the run and how to navigate the file.
* ``world/...``: the room (walls, ceiling, floor), every task's target board, and for every
  recorded rollout a still (the arm at release, the hand's path up to release, the dart's
  flight, the hit); the hit points of all rollouts; an animated replay of selected rollouts
  (arm, dart and flight over simulated time).
* ``progress/...``, ``tasks/...``: distance and return of every rollout, best distance so far
  and mean return of every update, updates (also as bars against the task) and best
  distance of every task.
* ``policy/...``: the mean policy theta_k of every update (lambda, g and a few weights), and
  each task's path through parameter space in the first two principal components of all
  theta_k (`policy_pca`).
* Misses read at a glance: hits are crosses (targets circles), target-to-hit segments magenta.
* ``manifold/...``: the solved tasks' final policies in their per-chart ISOMAP embeddings, the
  tasks in task space coloured by chart (with the skill's classifier regions), the policy
  parameters against the target angle (with the skill's predicted curves).
* ``skill/...`` (with a skill): a sweep of targets along the surface, the skill's predicted
  throw for each, replayed with the engine, and where it lands.

Timelines
---------
* ``rollout`` (sequence, the global rollout index): the master timeline. Every per-rollout
  entity is on it, and every per-update and per-task row too (at the update's / task's last
  rollout), so every plot and the still of any rollout can be scrubbed to on one axis.
* ``update`` (sequence, the global update index 0, 1, 2, ... over the whole run): the
  per-update rows again, one value per step.
* ``task`` (sequence, the task id): the per-task rows, every plot row again at its task, and
  ``world/final/**`` (each solved task's final throw, solved tasks only). The viewer opens on
  it, following, i.e. at its end: the Overview shows the last solved task's final throw
  (Rerun 0.41's blueprint has no way to place the cursor on ``rollout``).
* ``replay_time`` (duration, seconds): a film of the animated rollouts one after the other,
  each in its own time slot (swing to release, flight to the hit, a short hold), then the skill
  sweep's throws. One global duration timeline (rather than one ``sim_time`` restarting at 0
  for every rollout) keeps rollouts from overlapping: on a shared ``sim_time`` axis Rerun's
  latest-at query would mix frames of different rollouts.
Entities of one timeline are invisible on the others (Rerun shows data only on the timelines
it was logged with, plus static data), so the ``world`` view shows stills on ``rollout`` and
the film on ``replay_time``.

Choices
-------
* **Volume.** A paper-size run has thousands to tens of thousands of rollouts; animating every
  one (50 frames a second of simulated time, swing plus flight, about 40 frames a throw)
  would take hundreds of thousands to millions of rows. By default
  (``animate="default"``) the film holds, for every task, each update's rollout 0 (PoWER's
  mean policy theta_k when ``power.include_mean`` is on) and the rollout of the task's final
  policy (the solving throw, or the best one), plus every rollout of ``task`` when given.
  ``"final"``: only the final-policy rollouts (+ ``task``); ``"all"``: every rollout;
  ``"none"``: no film (+ ``task``). Every rollout still gets its still and its hit point.
* **Up is up.** Rerun's 2-D view has y pointing down. Positions are logged in the room's true
  (x, z) metres and the roots ``world``, ``skill``, ``manifold/task_space`` and
  ``manifold/params`` carry a static ``Transform3D(scale=(1, -1, 1))``: z points up on screen
  and the logged data (what the selection panel shows) keeps the true coordinates.
* **Colours.** A task's colour encodes where its target is: the turbo colour map over the
  surface coordinate u in [0, 10] m (left wall bottom = dark blue, ceiling = green/yellow,
  right wall bottom = dark red); the target board, the throws, the hit points and the task's
  curves in every plot share it. Charts use a categorical palette (chart 0 blue, 1 orange,
  2 green, ...).
* **Charts.** The charts shown are found on this recording's solved tasks with
  `repro.skill.charts.analyze_charts` (the skill's defaults). With a skill, its own chart indices
  (classifier regions, predicted curves, sweep) are matched to those charts by the best
  one-to-one overlap on the recorded targets, so equal colours mean the same family.
* **Parameter plots.** Rerun's 2-D view has equal axis scales and no axis ticks, so each
  parameter (x: the target angle in radians, `dmc_dart.target_angle`) is scaled into a box
  about half as high as it is wide; three labelled grid lines give the true values, and
  hovering a point shows its task and value.
* **Reproducible content.** Wall-clock log time and log ticks are disabled, recording
  properties are not sent, and the recording id is derived from the recording's content:
  the same recording gives the same decoded ``.rrd`` content (`rrd_digest`). The blueprint's
  view ids are random (Rerun draws them), so the digest covers the recording store only.
* **Interrupted runs.** A truncated (interrupted) recording is viewed up to its last completed
  task, with a warning (`ViewSummary.warnings`, also in the description): the unfinished
  task has no /task message, hence no target, and is left out. A file that is not a
  readable recording raises `repro.recording.RecordingError` (a ValueError) with one line.
* **Pure helpers, I/O at the edge.** `forward_kinematics`, `flight_path`, `select_animated`
  take and return arrays; only `write_view` talks to Rerun.
"""

from __future__ import annotations

import errno
import hashlib
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
import urllib.parse
import urllib.request
import uuid
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from dmc_dart.geometry import (
    GRAVITY,
    ArmGeometry,
    arm_geometry,
    flight_path,
    forward_kinematics,
)
from repro.core import safeio
from repro.learning.dmp import param_index
from repro.learning.engine import Engine
from repro.recording import Recording, RecordingError, read_recording
from repro.skill.charts import DEFAULT_N_NEIGHBORS, analyze_charts
from repro.skill.estimator import load_skill

__all__ = [
    "ANIMATE_CHOICES",
    "DEFAULT_PARAMS",
    "TIMELINE_REPLAY",
    "TIMELINE_ROLLOUT",
    "TIMELINE_TASK",
    "TIMELINE_UPDATE",
    "ArmGeometry",
    "RrdEntity",
    "ViewSummary",
    "ViewWarning",
    "ViewerError",
    "WebViewer",
    "arm_geometry",
    "display_available",
    "flight_path",
    "forward_kinematics",
    "param_index",
    "read_rrd",
    "rerun_executable",
    "rrd_digest",
    "screenshot",
    "select_animated",
    "serve_web",
    "spawn_viewer",
    "write_view",
]

TIMELINE_ROLLOUT = "rollout"
TIMELINE_UPDATE = "update"
TIMELINE_TASK = "task"
TIMELINE_REPLAY = "replay_time"

ANIMATE_CHOICES = ("default", "final", "all", "none")
DEFAULT_PARAMS = ("lambda", "g", "w01", "w12", "w24", "w35")
"""Policy parameters plotted by default: the release phase, the goal and four DMP weights."""

APPLICATION_ID = "repro"

_FPS = 50.0  # (frames per simulated second) of the replay film
_HOLD = 0.4  # (seconds) the last frame of a throw stays this long before the next one
_HAND_PATH_POINTS = 12  # samples of the hand's path in a still
_FLIGHT_POINTS = 16  # samples of a flight parabola
_COMET_POINTS = 6  # frames of the hand's recent path drawn during the swing
_PARAM_HEIGHT = 2.2  # (display units) height of a parameter plot; its x span is ~4.4 rad
_SWEEP_FINE = 200  # targets along the surface for the skill's predicted curves and regions

_ROOM_COLOR = (200, 200, 200)
_FLOOR_COLOR = (110, 110, 110)
_ARM_COLOR = (205, 145, 85)
_MISS_COLOR = (230, 30, 150)  # target-to-hit error segments: magenta, unlike walls or targets
_CROSS = 0.07  # (m) half-size of the cross drawn at a hit
_DART_COLOR = (235, 40, 40)
_GRID_COLOR = (90, 90, 90)
_UNSOLVED_COLOR = (140, 140, 140)
_CHART_COLORS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
)


class ViewWarning(UserWarning):
    """Something was left out of a view (e.g. the unfinished task of an interrupted run)."""


# ----------------------------------------------------------------------------------------------
# Pure geometry
# ----------------------------------------------------------------------------------------------


def _param_name(index: int) -> str:
    return "lambda" if index == 0 else "g" if index == 1 else f"w{index - 1:02d}"


def select_animated(
    task_id: np.ndarray,
    index: np.ndarray,
    final_rollouts: np.ndarray,
    *,
    animate: str = "default",
    task: int | None = None,
) -> np.ndarray:
    """Global indices of the rollouts the replay film animates (sorted, unique).

    Parameters
    ----------
    task_id, index : int arrays of shape (n,)
        Per rollout (row = global index): its task and its position in its update's batch.
    final_rollouts : int array
        The rollout of each task's final policy.
    animate : {"default", "final", "all", "none"}
        "default": each update's rollout 0 and every final-policy rollout; "final": only
        the final-policy rollouts; "all": every rollout; "none": none.
    task : int or None
        Also animate every rollout of this task.
    """
    if animate not in ANIMATE_CHOICES:
        raise ValueError(
            f"unknown animate {animate!r}; expected one of {', '.join(ANIMATE_CHOICES)}"
        )
    n = len(task_id)
    keep = np.zeros(n, dtype=bool)
    if animate == "all":
        keep[:] = True
    elif animate in ("default", "final"):
        keep[np.asarray(final_rollouts, dtype=np.int64)] = True
        if animate == "default":
            keep |= np.asarray(index) == 0
    if task is not None:
        keep |= np.asarray(task_id) == task
    return np.flatnonzero(keep)


# ----------------------------------------------------------------------------------------------
# Summary of what was written
# ----------------------------------------------------------------------------------------------


@dataclass
class ViewSummary:
    """What `write_view` wrote (for the CLI's summary line: `line`)."""

    path: Path
    tasks: int
    updates: int
    rollouts: int
    """Rollouts with a still and a hit point (all of the completed tasks)."""
    animated: int
    """Recorded rollouts in the replay film."""
    frames: int
    """Frames of the replay film (recorded rollouts and skill sweep)."""
    charts: int | None
    """Charts found on the solved tasks (None: too few solved tasks)."""
    sweep: int
    """Skill sweep throws (0 without a skill)."""
    sweep_within_threshold: int
    entities: int
    bytes: int
    seconds: float
    warnings: list[str] = field(default_factory=list)

    def line(self) -> str:
        """One line: counts, size and time."""
        parts = [
            f"{self.tasks} tasks",
            f"{self.updates} updates",
            f"{self.rollouts} rollouts ({self.animated} animated, {self.frames} frames)",
        ]
        if self.charts is not None:
            parts.append(f"{self.charts} chart{'s' if self.charts != 1 else ''}")
        if self.sweep:
            parts.append(f"skill sweep {self.sweep_within_threshold}/{self.sweep} within threshold")
        return (
            ", ".join(parts)
            + f"; {self.entities} entities, {self.bytes / 1e6:.1f} MB in {self.seconds:.1f} s"
            + f" -> {self.path}"
        )


# ----------------------------------------------------------------------------------------------
# Preparing the data (no Rerun here)
# ----------------------------------------------------------------------------------------------


@dataclass
class _Run:
    """A recording's arrays as the logging functions need them."""

    rec: Recording
    n_tasks: int
    n_rollouts: int
    targets: np.ndarray  # (n_tasks, 2)
    target_u: np.ndarray
    solved: np.ndarray  # (n_tasks,) bool
    task_colors: np.ndarray  # (n_tasks, 3) uint8
    final_rollout: np.ndarray  # (n_tasks,) global index of the final-policy rollout
    threshold: float
    flight_time: np.ndarray  # (n_rollouts,)
    traj_len: np.ndarray  # (n_rollouts,) joint samples per rollout
    warnings: list[str]


def _turbo(x: np.ndarray) -> np.ndarray:
    """RGB (uint8) of the turbo colour map at x in [0, 1] (clipped to 0.05..0.95)."""
    from matplotlib import colormaps

    rgba = colormaps["turbo"](0.05 + 0.9 * np.clip(np.asarray(x, dtype=float), 0.0, 1.0))
    return np.round(np.asarray(rgba)[..., :3] * 255).astype(np.uint8)


def _chart_color(c: int) -> tuple[int, int, int]:
    return _CHART_COLORS[int(c) % len(_CHART_COLORS)]


def _config_threshold(config_toml: str) -> float:
    """The success threshold (m) of a run's config (the paper's 5 cm when absent)."""
    try:
        data = tomllib.loads(config_toml)
    except tomllib.TOMLDecodeError:
        return dmc_dart.SUCCESS_RADIUS
    return float(data.get("experiment", {}).get("threshold", dmc_dart.SUCCESS_RADIUS))


def _completed(rec: Recording) -> tuple[Recording, list[str]]:
    """The recording restricted to its completed tasks, and a warning if anything was cut."""
    notes = []
    n_roll = rec.tasks[-1].last_rollout + 1 if rec.tasks else 0
    done = {t.task_id for t in rec.tasks}
    updates = [u for u in rec.updates if u.task_id in done]
    dropped_rollouts = len(rec.rollouts) - n_roll
    if not rec.complete or dropped_rollouts or len(updates) != len(rec.updates):
        where = rec.path if rec.path is not None else "recording"
        notes.append(
            f"{where}: {'interrupted run' if not rec.complete else 'unfinished task'} "
            f"({rec.status}); showing the {len(rec.tasks)} completed tasks of "
            f"{rec.run_info.n_tasks}, leaving out {dropped_rollouts} rollouts of the "
            "unfinished task"
        )
    if not notes:
        return rec, notes
    return (
        Recording(
            run_info=rec.run_info,
            provenance=rec.provenance,
            attachments=rec.attachments,
            tasks=rec.tasks,
            updates=updates,
            rollouts=rec.rollouts.head(n_roll),
            complete=rec.complete,
            status=rec.status,
            path=rec.path,
        ),
        notes,
    )


def _prepare(rec: Recording) -> _Run:
    rec, notes = _completed(rec)
    if not rec.tasks:
        raise RecordingError(f"{rec.path or 'recording'}: no completed task to view ({rec.status})")
    ro = rec.rollouts
    if not ro.trajectories_loaded:
        raise ValueError(
            "the recording was read without joint trajectories; read it with load_trajectories=True"
        )
    n_tasks = len(rec.tasks)
    targets = np.array([[t.target_x, t.target_z] for t in rec.tasks])
    target_u = np.array([t.target_u for t in rec.tasks])
    final = np.empty(n_tasks, dtype=np.int64)
    for k, t in enumerate(rec.tasks):
        rows = slice(t.first_rollout, t.last_rollout + 1)
        match = np.flatnonzero(np.all(ro.thetas[rows] == t.final_policy, axis=1))
        if match.size:
            final[k] = t.first_rollout + int(match[0])
        else:  # not an executed policy (should not happen): the task's closest rollout
            final[k] = t.first_rollout + int(np.argmin(ro.distances[rows]))
    threshold = _config_threshold(rec.run_info.config_toml)
    _, _, flight = dmc_dart.ballistic_hit(ro.release_pos, ro.release_vel, GRAVITY)
    assert ro.joint_offsets is not None
    return _Run(
        rec=rec,
        n_tasks=n_tasks,
        n_rollouts=len(ro),
        targets=targets,
        target_u=target_u,
        solved=np.array([t.solved for t in rec.tasks]),
        task_colors=_turbo(target_u / dmc_dart.SURFACE_LENGTH),
        final_rollout=final,
        threshold=threshold,
        flight_time=np.asarray(flight, dtype=np.float64),
        traj_len=np.diff(ro.joint_offsets),
        warnings=notes,
    )


@dataclass
class _Charts:
    """Charts of the solved tasks, and the skill's predictions (aligned to those charts)."""

    tasks: np.ndarray  # (m,) task ids of the solved tasks
    labels: np.ndarray | None  # (m,) chart of each solved task, None if not computed
    n_charts: int | None
    embeddings: list[np.ndarray | None]
    note: str
    skill_map: dict[int, int]  # skill chart -> displayed chart


def _charts(run: _Run, skill: Any) -> _Charts:

    tasks = np.flatnonzero(run.solved)
    finals = np.array([run.rec.tasks[int(k)].final_policy for k in tasks]).reshape(len(tasks), -1)
    labels, n_charts, embeddings, note = None, None, [], ""
    if len(tasks) < 4:
        note = f"only {len(tasks)} solved tasks: too few to find charts"
    else:
        k = DEFAULT_N_NEIGHBORS
        if skill is not None and getattr(skill, "n_neighbors", None):
            k = int(skill.n_neighbors)
        k = max(1, min(k, len(tasks) - 2))
        analysis = analyze_charts(finals, n_neighbors=k)
        labels = np.asarray(analysis.labels, dtype=np.int64)
        n_charts = int(analysis.n_charts)
        for geo in analysis.charts:
            emb = geo.embedding
            if emb is not None:
                emb = np.asarray(emb, dtype=float)
                if emb.shape[1] == 1:
                    emb = np.hstack([emb, np.zeros_like(emb)])
                full = np.full((len(tasks), 2), np.nan)
                full[np.asarray(geo.members, dtype=int)] = emb[:, :2]
                emb = full
            embeddings.append(emb)
        note = (
            f"{n_charts} chart{'s' if n_charts != 1 else ''} ({analysis.n_components} kNN "
            f"components, k = {k}) among {len(tasks)} solved tasks"
        )
    skill_map: dict[int, int] = {}
    if skill is not None:
        n_skill = int(skill.n_charts_)
        predicted = (
            np.asarray(skill.predict_chart(run.targets[tasks]), dtype=int)
            if len(tasks)
            else np.zeros(0, dtype=int)
        )
        skill_map = _align(predicted, labels, n_skill, n_charts or 0)
    return _Charts(tasks, labels, n_charts, embeddings, note, skill_map)


def _align(pred: np.ndarray, labels: np.ndarray | None, n_pred: int, n_lab: int) -> dict[int, int]:
    """Map predicted chart ids to displayed ones by maximum overlap (unmatched: new ids)."""
    from scipy.optimize import linear_sum_assignment

    mapping: dict[int, int] = {}
    if labels is not None and n_lab and len(pred):
        overlap = np.zeros((n_pred, n_lab))
        np.add.at(overlap, (pred, labels), 1)
        rows, cols = linear_sum_assignment(-overlap)
        mapping = {int(r): int(c) for r, c in zip(rows, cols, strict=True)}
    nxt = max([n_lab - 1, *mapping.values()]) + 1
    for c in range(n_pred):
        if c not in mapping:
            mapping[c] = nxt
            nxt += 1
    return mapping


@dataclass
class _Sweep:
    """The skill's predicted throws for targets along the surface."""

    u: np.ndarray
    targets: np.ndarray
    charts: np.ndarray  # displayed chart ids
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


def _sweep(skill: Any, n: int, chart_map: dict[int, int], engine: Any) -> _Sweep:
    u = (np.arange(n) + 0.5) * dmc_dart.SURFACE_LENGTH / n
    targets = dmc_dart.surface_point(u)
    thetas = np.asarray(skill.predict(targets), dtype=float)
    charts = np.array([chart_map[int(c)] for c in skill.predict_chart(targets)], dtype=int)
    own = engine is None
    if own:
        engine = Engine(nthread=0)
    try:
        res = engine.simulate(thetas, targets[0], trajectories=True, traj_stride=5)
    finally:
        if own:
            engine.close()
    fine_u = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, _SWEEP_FINE)
    fine_targets = dmc_dart.surface_point(fine_u)
    fine_charts = np.array([chart_map[int(c)] for c in skill.predict_chart(fine_targets)])
    return _Sweep(
        u=u,
        targets=targets,
        charts=charts,
        hits=np.asarray(res.hits),
        distances=np.linalg.norm(np.asarray(res.hits) - targets, axis=1),
        release_pos=np.asarray(res.release_pos),
        release_vel=np.asarray(res.release_vel),
        flight_time=np.asarray(res.flight_times),
        joint_traj=[np.asarray(q, dtype=np.float64) for q in res.joint_traj or []],
        traj_dt=float(res.traj_dt),
        fine_u=fine_u,
        fine_charts=fine_charts,
        fine_thetas=np.asarray(skill.predict(fine_targets), dtype=float),
    )


# ----------------------------------------------------------------------------------------------
# Logging: one function per thing shown
# ----------------------------------------------------------------------------------------------


class _Log:
    """A RecordingStream plus the set of entity paths written (for the summary)."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.entities: set[str] = set()

    def static(self, path: str, *archetypes: Any) -> None:
        self.entities.add(path)
        self.stream.log(path, *archetypes, static=True)

    def columns(self, path: str, indexes: dict[str, Any], columns: Any) -> None:
        """send_columns; replay_time values are nanoseconds, the other timelines sequences."""
        import rerun as rr

        self.entities.add(path)
        cols = []
        for name, values in indexes.items():
            values = np.asarray(values, dtype=np.int64)
            if name == TIMELINE_REPLAY:
                cols.append(rr.TimeColumn(name, duration=values.astype("timedelta64[ns]")))
            else:
                cols.append(rr.TimeColumn(name, sequence=values))
        self.stream.send_columns(path, indexes=cols, columns=columns)


def _task_name(k: int) -> str:
    return f"task_{k:03d}"


def _log_description(
    log: _Log,
    run: _Run,
    charts: _Charts,
    sweep: _Sweep | None,
    animated: np.ndarray,
    task: int | None,
    animate: str,
) -> None:
    import rerun as rr

    rec = run.rec
    info = rec.run_info
    n_upd = len(rec.updates)
    per_task = np.array([t.updates_used for t in rec.tasks])
    name = rec.path.name if rec.path is not None else "recording"
    lines = [
        f"# repro: {name}",
        "",
        "PoWER learning dart throws, one target (task) after another "
        "(da Silva, Konidaris & Barto, *Learning Parameterized Skills*, ICML 2012).",
        "",
        f"* **{run.n_tasks}** tasks ({int(run.solved.sum())} solved within "
        f"{100 * run.threshold:.0f} cm), **{n_upd}** policy updates "
        f"(per task: median {np.median(per_task):.0f}, max {per_task.max()}), "
        f"**{run.n_rollouts}** rollouts; root seed {info.root_seed}.",
        f"* Charts: {charts.note}.",
    ]
    if sweep is not None:
        ok = int((sweep.distances <= run.threshold).sum())
        lines.append(
            f"* Skill: {len(sweep.u)} targets along the surface, predicted throws land "
            f"median {100 * np.median(sweep.distances):.1f} cm from the target, "
            f"{ok}/{len(sweep.u)} within {100 * run.threshold:.0f} cm."
        )
    for w in run.warnings:
        lines.append(f"* **Warning**: {w}.")
    what = {
        "default": "each update's rollout 0 (the mean policy) and each task's final throw",
        "final": "each task's final throw",
        "all": "every rollout",
        "none": "no rollout",
    }[animate]
    if task is not None:
        what += f", and every rollout of task {task}"
    lines += [
        "",
        "## How to look at it",
        "",
        "* Timeline **task** (it opens here, at the end): the *Throw* view shows the last "
        "solved task's final throw up to the cursor, *Hits* every hit up to that task, the "
        "plots every rollout and update at its task.",
        "* Timeline **rollout**: scrub to any rollout; the *Throw* view shows it (arm at "
        "release, hand path, flight, the hit as a cross, the miss as a magenta segment), "
        "*Hits* shows every hit up to it. A task's colour is where its target is (blue: left "
        "wall, green-yellow: ceiling, red: right wall).",
        f"* Timeline **replay_time**: press play to watch {len(animated)} throws ({what}) "
        "swing and fly in simulated time" + (", then the skill's sweep." if sweep else "."),
        "* Timeline **update**: one step per policy update.",
        "* Tabs: *PoWER* (distance, return, updates per task), *Policy* (each task's path "
        "through parameter space, PCA; theta over updates), *Manifold* (charts, ISOMAP, "
        "parameters vs target angle)"
        + (", *Skill* (the fitted skill's predicted throws)." if sweep else "."),
        "* 2-D views show the room's (x, z) with z up; entity paths: docs/RECORDING.md.",
    ]
    log.static("description", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))


def _log_z_up(log: _Log, root: str) -> None:
    """The static flip that makes z point up in Rerun's y-down 2-D views, at ``root``."""
    import rerun as rr

    log.static(root, rr.Transform3D(scale=[1.0, -1.0, 1.0]))


def _log_room(log: _Log) -> None:
    """The room: walls and ceiling (the target surfaces), floor, the arm's base."""
    import rerun as rr

    w, h = dmc_dart.ROOM_HALF_WIDTH, dmc_dart.ROOM_HEIGHT
    _log_z_up(log, "world")
    log.static(
        "world/room/walls",
        rr.LineStrips2D(
            [[[-w, 0.0], [-w, h]], [[-w, h], [w, h]], [[w, h], [w, 0.0]]],
            colors=[_ROOM_COLOR],
            radii=0.03,
            labels=["left wall", "ceiling", "right wall"],
        ),
    )
    log.static(
        "world/room/floor",
        rr.LineStrips2D(
            [[[-w, 0.0], [w, 0.0]]], colors=[_FLOOR_COLOR], radii=0.03, labels=["floor"]
        ),
    )
    log.static(
        "world/room/base",
        rr.Points2D([dmc_dart.BASE_POSITION], colors=[_ARM_COLOR], radii=0.05, labels=["arm base"]),
    )


def _boards(targets: np.ndarray, half: float) -> np.ndarray:
    """Segments (n, 2, 2) of length 2*half along the surface at each target."""
    out = np.empty((len(targets), 2, 2))
    for i, (x, z) in enumerate(targets):
        on_wall = abs(abs(x) - dmc_dart.ROOM_HALF_WIDTH) < 1e-6 and z < dmc_dart.ROOM_HEIGHT - 1e-6
        d = np.array([0.0, half]) if on_wall else np.array([half, 0.0])
        out[i] = [[x, z] - d, [x, z] + d]
    return out


def _log_targets(log: _Log, run: _Run) -> None:
    import rerun as rr

    labels = [
        f"task {t.task_id}: ({t.target_x:+.2f}, {t.target_z:.2f}) m, "
        f"{'solved' if t.solved else 'unsolved'} after {t.updates_used} updates"
        + (
            f", chosen by active selection (expected improvement {100 * t.acquisition:.1f} cm)"
            if t.selection_rule == "active"
            else ""
        )
        for t in run.rec.tasks
    ]
    log.static(
        "world/targets",
        rr.LineStrips2D(
            _boards(run.targets, dmc_dart.SUCCESS_RADIUS),
            colors=run.task_colors,
            radii=0.04,
            labels=labels,
            show_labels=False,
        ),
    )
    if any(t.selection_rule == "active" for t in run.rec.tasks) and len(run.targets) > 1:
        # the order in which the tasks were picked (repro.learning.selection): a numbered path
        log.static(
            "world/selection_order",
            rr.Points2D(
                run.targets,
                colors=run.task_colors,
                radii=0.05,
                labels=[f"{i + 1}" for i in range(len(run.targets))],
                show_labels=True,
            ),
        )
        log.static(
            "world/selection_order/path",
            rr.LineStrips2D([run.targets], colors=[(120, 120, 120, 160)], radii=0.01),
        )


def _log_stills(log: _Log, run: _Run) -> None:
    """The still of every rollout on the rollout timeline, and every hit point."""
    import rerun as rr

    ro = run.rec.rollouts
    n = run.n_rollouts
    assert ro.joint_offsets is not None and ro.joint_samples is not None
    idx = {TIMELINE_ROLLOUT: ro.rollout}
    task_of = ro.task_id
    colors = run.task_colors[task_of]
    has = run.traj_len > 0
    start = ro.joint_offsets[:-1]
    last = np.where(has, start + run.traj_len - 1, 0)
    q = ro.joint_samples.astype(np.float64)
    if len(q) == 0:
        q = np.zeros((1, 3))
    arm = forward_kinematics(q[last])  # (n, 4, 2)
    arm_rows = has.astype(int)
    log.columns(
        "world/throw/arm",
        idx,
        rr.LineStrips2D.columns(strips=_strips(arm[has])).partition(arm_rows),
    )
    log.static("world/throw/arm", rr.LineStrips2D.from_fields(colors=[_ARM_COLOR], radii=0.03))
    frac = np.linspace(0.0, 1.0, _HAND_PATH_POINTS)
    sel = start[:, None] + np.round(frac[None] * np.maximum(run.traj_len - 1, 0)[:, None]).astype(
        np.int64
    )
    hand = forward_kinematics(q[np.where(has[:, None], sel, 0)])[..., 3, :]  # (n, P, 2)
    log.columns(
        "world/throw/hand_path",
        idx,
        rr.LineStrips2D.columns(strips=_strips(hand[has])).partition(arm_rows),
    )
    log.static(
        "world/throw/hand_path",
        rr.LineStrips2D.from_fields(colors=[(230, 200, 150)], radii=0.008),
    )
    flight = flight_path(ro.release_pos, ro.release_vel, run.flight_time)
    flight[:, -1] = ro.hits
    log.columns(
        "world/throw/flight",
        idx,
        rr.LineStrips2D.columns(strips=_strips(flight), colors=colors).partition(np.ones(n, int)),
    )
    log.static("world/throw/flight", rr.LineStrips2D.from_fields(radii=0.012))
    labels = [
        f"task {a} · update {b} · #{c} · {100 * d:.1f} cm"
        for a, b, c, d in zip(task_of, ro.update, ro.rollout, ro.distances, strict=True)
    ]
    log.columns(
        "world/throw/hit",
        idx,
        rr.Points2D.columns(positions=ro.hits, colors=colors, labels=labels).partition(
            np.ones(n, int)
        ),
    )
    log.static("world/throw/hit", rr.Points2D.from_fields(radii=0.05, show_labels=True))
    log.columns(
        "world/throw/target",
        idx,
        rr.Points2D.columns(positions=run.targets[task_of], colors=colors).partition(
            np.ones(n, int)
        ),
    )
    log.static("world/throw/target", rr.Points2D.from_fields(radii=0.09))
    log.columns(
        "world/throw/hit_mark",
        idx,
        rr.LineStrips2D.columns(
            strips=_strips(_crosses(ro.hits)), colors=np.repeat(colors, 2, 0)
        ).partition(np.full(n, 2)),
    )
    log.static("world/throw/hit_mark", rr.LineStrips2D.from_fields(radii=0.012))
    log.columns(
        "world/throw/miss",
        idx,
        rr.LineStrips2D.columns(
            strips=_strips(np.stack([run.targets[task_of], ro.hits], axis=1))
        ).partition(np.ones(n, int)),
    )
    log.static("world/throw/miss", rr.LineStrips2D.from_fields(colors=[_MISS_COLOR], radii=0.01))
    # every hit point, also on the task timeline (all of a task's rollouts at its id)
    log.columns(
        "world/hits",
        {**idx, TIMELINE_TASK: task_of},
        rr.Points2D.columns(positions=ro.hits, colors=colors).partition(np.ones(n, int)),
    )
    log.static("world/hits", rr.Points2D.from_fields(radii=0.025))
    _log_finals(log, run, arm, hand, flight)


def _crosses(points: np.ndarray, half: float = _CROSS) -> np.ndarray:
    """Two strips (2n, 2, 2) per point: an x-shaped cross of half-size `half` (m)."""
    p = np.asarray(points, dtype=float).reshape(-1, 1, 2)
    d1 = np.array([[-half, -half], [half, half]])
    d2 = np.array([[-half, half], [half, -half]])
    out = np.empty((len(p), 2, 2, 2))
    out[:, 0], out[:, 1] = p + d1, p + d2
    return out.reshape(-1, 2, 2)


def _log_finals(
    log: _Log, run: _Run, arm: np.ndarray, hand: np.ndarray, flight: np.ndarray
) -> None:
    """Each solved task's final (solving) throw on the task timeline, at the task's id.

    The viewer opens on the task timeline at its end, so the Overview's throw view shows the
    last solved task's final throw (not the last explored rollout of the run).
    """
    import rerun as rr

    ro = run.rec.rollouts
    solved = np.flatnonzero(run.solved)
    if not len(solved):
        return
    rows = run.final_rollout[solved]
    tid = np.array([run.rec.tasks[k].task_id for k in solved], dtype=np.int64)
    idx = {TIMELINE_TASK: tid}
    colors = run.task_colors[solved]
    has = run.traj_len[rows] > 0
    log.columns(
        "world/final/arm",
        idx,
        rr.LineStrips2D.columns(strips=_strips(arm[rows][has])).partition(has.astype(int)),
    )
    log.static("world/final/arm", rr.LineStrips2D.from_fields(colors=[_ARM_COLOR], radii=0.03))
    log.columns(
        "world/final/hand_path",
        idx,
        rr.LineStrips2D.columns(strips=_strips(hand[rows][has])).partition(has.astype(int)),
    )
    log.static(
        "world/final/hand_path", rr.LineStrips2D.from_fields(colors=[(230, 200, 150)], radii=0.008)
    )
    ones = np.ones(len(rows), int)
    log.columns(
        "world/final/flight",
        idx,
        rr.LineStrips2D.columns(strips=_strips(flight[rows]), colors=colors).partition(ones),
    )
    log.static("world/final/flight", rr.LineStrips2D.from_fields(radii=0.012))
    log.columns(
        "world/final/hit_mark",
        idx,
        rr.LineStrips2D.columns(
            strips=_strips(_crosses(ro.hits[rows])), colors=np.repeat(colors, 2, 0)
        ).partition(np.full(len(rows), 2)),
    )
    log.static("world/final/hit_mark", rr.LineStrips2D.from_fields(radii=0.014))
    labels = [
        f"task {t}: final throw, #{r}, {100 * ro.distances[r]:.1f} cm"
        for t, r in zip(tid, rows, strict=True)
    ]
    log.columns(
        "world/final/target",
        idx,
        rr.Points2D.columns(positions=run.targets[solved], colors=colors, labels=labels).partition(
            ones
        ),
    )
    log.static("world/final/target", rr.Points2D.from_fields(radii=0.09, show_labels=True))


def _strips(points: np.ndarray) -> np.ndarray:
    """Equal-length strips (n, P, 2) as one contiguous float32 array: rerun-sdk converts a 3-D
    array in one go, a list of n arrays one by one (about 30x slower)."""
    return np.ascontiguousarray(points, dtype=np.float32).reshape(len(points), -1, 2)


@dataclass
class _Throw:
    """One throw of the film: joint samples, release state, flight and labels."""

    q: np.ndarray  # (T, 3)
    traj_dt: float
    release_pos: np.ndarray
    release_vel: np.ndarray
    flight_time: float
    hit: np.ndarray
    target: np.ndarray
    color: tuple[int, int, int]
    label: str


def _film(log: _Log, root: str, throws: Sequence[_Throw], t0_ns: int) -> tuple[int, int]:
    """Animate ``throws`` one after another on replay_time from ``t0_ns``.

    Returns (frames written, end time in ns).
    """
    import rerun as rr

    if not throws:
        return 0, t0_ns
    frame_dt = 1.0 / _FPS
    times: list[np.ndarray] = []
    arms: list[np.ndarray] = []
    darts: list[np.ndarray] = []
    trails: list[np.ndarray] = []  # (F, P, 2), empty rows for swing frames
    trail_on: list[np.ndarray] = []
    comets: list[np.ndarray] = []
    slot_start, hit_time = [], []
    t = t0_ns
    for th in throws:
        T = len(th.q)
        if T:
            step = max(1, int(round(frame_dt / th.traj_dt))) if th.traj_dt > 0 else 1
            keep = np.unique(np.append(np.arange(0, T, step), T - 1))
            pts = forward_kinematics(th.q[keep])  # (S, 4, 2)
            swing_t = keep * th.traj_dt
            release_t = (T - 1) * th.traj_dt
        else:
            pts = np.zeros((0, 4, 2))
            swing_t = np.zeros(0)
            release_t = 0.0
        n_fl = max(1, int(math.ceil(th.flight_time / frame_dt)))
        fl_t = np.minimum(np.arange(1, n_fl + 1) * frame_dt, th.flight_time)
        path = flight_path(th.release_pos[None], th.release_vel[None], fl_t[None])[0]  # (F,P,2)
        path[-1, -1] = th.hit
        rel_arm = pts[-1] if len(pts) else np.full((4, 2), np.nan)
        S, F = len(pts), n_fl
        ft = np.concatenate([swing_t, release_t + fl_t])
        times.append(t + np.round(ft * 1e9).astype(np.int64))
        arms.append(
            np.concatenate([pts, np.repeat(rel_arm[None], F, axis=0)])
            if S
            else np.full((F, 4, 2), np.nan)
        )
        darts.append(np.concatenate([pts[:, 3] if S else np.zeros((0, 2)), path[:, -1]]))
        trails.append(np.concatenate([np.zeros((S, _FLIGHT_POINTS, 2)), path]))
        trail_on.append(np.concatenate([np.zeros(S, bool), np.ones(F, bool)]))
        comet = np.zeros((S + F, _COMET_POINTS, 2))
        for j in range(S):
            k = np.arange(j - _COMET_POINTS + 1, j + 1).clip(0)
            comet[j] = pts[k, 3]
        comets.append(comet)
        slot_start.append(t)
        hit_time.append(int(times[-1][-1]))
        t = int(times[-1][-1]) + int(_HOLD * 1e9)
    tt = np.concatenate(times)
    arm = np.concatenate(arms)
    ok = ~np.isnan(arm[:, 0, 0])
    n_frames = len(tt)
    idx = {TIMELINE_REPLAY: tt}
    log.columns(
        f"{root}/replay/arm",
        idx,
        rr.LineStrips2D.columns(strips=_strips(arm[ok])).partition(ok.astype(int)),
    )
    log.static(f"{root}/replay/arm", rr.LineStrips2D.from_fields(colors=[_ARM_COLOR], radii=0.035))
    log.columns(
        f"{root}/replay/dart",
        idx,
        rr.Points2D.columns(positions=np.concatenate(darts)).partition(np.ones(n_frames, int)),
    )
    log.static(f"{root}/replay/dart", rr.Points2D.from_fields(colors=[_DART_COLOR], radii=0.04))
    on = np.concatenate(trail_on)
    trail = np.concatenate(trails)
    log.columns(
        f"{root}/replay/trail",
        idx,
        rr.LineStrips2D.columns(strips=_strips(trail[on])).partition(on.astype(int)),
    )
    log.static(
        f"{root}/replay/trail", rr.LineStrips2D.from_fields(colors=[(255, 215, 90)], radii=0.012)
    )
    comet_on = ~on
    log.columns(
        f"{root}/replay/hand_trail",
        idx,
        rr.LineStrips2D.columns(strips=_strips(np.concatenate(comets)[comet_on])).partition(
            comet_on.astype(int)
        ),
    )
    log.static(
        f"{root}/replay/hand_trail",
        rr.LineStrips2D.from_fields(colors=[(230, 200, 150)], radii=0.01),
    )
    # Per slot: the target with a label (at the start), the hit (cleared at the start, set at
    # the landing frame).
    starts = np.asarray(slot_start, dtype=np.int64)
    log.columns(
        f"{root}/replay/target",
        {TIMELINE_REPLAY: starts},
        rr.Points2D.columns(
            positions=np.array([th.target for th in throws]),
            colors=np.array([th.color for th in throws], dtype=np.uint8),
            labels=[th.label for th in throws],
        ).partition(np.ones(len(throws), int)),
    )
    log.static(f"{root}/replay/target", rr.Points2D.from_fields(radii=0.09, show_labels=True))
    hit_t = np.empty(2 * len(throws), dtype=np.int64)
    hit_t[0::2], hit_t[1::2] = starts, np.asarray(hit_time)
    hit_n = np.tile([0, 1], len(throws))
    log.columns(
        f"{root}/replay/hit",
        {TIMELINE_REPLAY: hit_t},
        rr.Points2D.columns(
            positions=np.array([th.hit for th in throws]),
            colors=np.array([th.color for th in throws], dtype=np.uint8),
        ).partition(hit_n),
    )
    log.static(f"{root}/replay/hit", rr.Points2D.from_fields(radii=0.06))
    return n_frames, t


def _recorded_throws(run: _Run, rows: np.ndarray) -> list[_Throw]:
    ro = run.rec.rollouts
    finals = set(run.final_rollout.tolist())
    out = []
    for i in rows.tolist():
        k = int(ro.task_id[i])
        kind = "final policy" if i in finals else "mean policy" if ro.index[i] == 0 else "explored"
        out.append(
            _Throw(
                q=ro.joint_traj(i).astype(np.float64),
                traj_dt=float(ro.traj_dt[i]),
                release_pos=ro.release_pos[i],
                release_vel=ro.release_vel[i],
                flight_time=float(run.flight_time[i]),
                hit=ro.hits[i],
                target=run.targets[k],
                color=tuple(int(c) for c in run.task_colors[k]),  # type: ignore[arg-type]
                label=f"task {k} · update {ro.update[i]} · #{i} ({kind}) · "
                f"{100 * ro.distances[i]:.1f} cm",
            )
        )
    return out


def _sweep_throws(sweep: _Sweep) -> list[_Throw]:
    out = []
    for j in range(len(sweep.u)):
        out.append(
            _Throw(
                q=sweep.joint_traj[j],
                traj_dt=sweep.traj_dt,
                release_pos=sweep.release_pos[j],
                release_vel=sweep.release_vel[j],
                flight_time=float(sweep.flight_time[j]),
                hit=sweep.hits[j],
                target=sweep.targets[j],
                color=_chart_color(int(sweep.charts[j])),
                label=f"skill: u = {sweep.u[j]:.2f} m, chart {sweep.charts[j]} · "
                f"{100 * sweep.distances[j]:.1f} cm",
            )
        )
    return out


def _series_style(log: _Log, path: str, color: Any, name: str, kind: str) -> None:
    import rerun as rr

    c = [tuple(int(v) for v in color)]
    if kind == "points":
        log.static(path, rr.SeriesPoints(colors=c, names=[name], marker_sizes=[2.0]))
    else:
        log.static(path, rr.SeriesLines(colors=c, names=[name], widths=[1.5]))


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


def _log_manifold(
    log: _Log, run: _Run, charts: _Charts, sweep: _Sweep | None, skill: Any, params: Sequence[int]
) -> None:
    import rerun as rr

    tasks = charts.tasks
    angle = dmc_dart.target_angle(run.targets)
    lab = charts.labels
    chart_col = (
        np.array([_chart_color(c) for c in lab], dtype=np.uint8)
        if lab is not None
        else np.tile(np.array(_CHART_COLORS[0], dtype=np.uint8), (len(tasks), 1))
    )
    task_labels = [f"task {k}, angle {angle[k]:.2f} rad" for k in tasks]
    # ISOMAP embeddings, one entity per chart.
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
                colors=[_chart_color(c)],
                radii=-4.0,
                labels=[task_labels[m] for m in members],
                show_labels=False,
            ),
        )
        order = np.argsort(angle[tasks[members]])
        log.static(
            f"{path}/by_angle", rr.LineStrips2D([pts[order]], colors=[(120, 120, 120)], radii=-1.0)
        )
    # Task space: the room, the solved tasks coloured by chart, the classifier's regions.
    _log_z_up(log, "manifold/task_space")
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
                colors=[_UNSOLVED_COLOR],
                radii=0.05,
                labels=[f"task {k} (unsolved)" for k in unsolved],
                show_labels=False,
            ),
        )
    if skill is not None:
        gx, gz = np.meshgrid(np.linspace(-1.95, 1.95, 40), np.linspace(0.05, 2.95, 30))
        grid = np.stack([gx.ravel(), gz.ravel()], axis=1)
        pred = [charts.skill_map[int(c)] for c in skill.predict_chart(grid)]
        log.static(
            "manifold/task_space/regions",
            rr.Points2D(grid, colors=[_dim(_chart_color(c)) for c in pred], radii=0.03),
        )
        assert sweep is not None
        log.static(
            "manifold/task_space/surface_chart",
            _chart_segments(dmc_dart.surface_point(sweep.fine_u), sweep.fine_charts, 0.04, False),
        )
    # Parameters against the target angle, each scaled into a box of height _PARAM_HEIGHT.
    _log_z_up(log, "manifold/params")
    a0, a1 = (float(a) for a in dmc_dart.target_angle(np.array([[-2.0, 0.0], [2.0, 0.0]])))
    corners = [float(a) for a in dmc_dart.target_angle(np.array([[-2.0, 3.0], [2.0, 3.0]]))]
    fine_angle = (
        dmc_dart.target_angle(dmc_dart.surface_point(sweep.fine_u)) if sweep is not None else None
    )
    for p in params:
        name = _param_name(p)
        base = f"manifold/params/{name}"
        finals = np.array([run.rec.tasks[int(k)].final_policy[p] for k in tasks])
        fine = sweep.fine_thetas[:, p] if sweep is not None else np.zeros(0)
        lo, hi = _range(np.concatenate([finals, fine]))

        def y(v: np.ndarray, lo: float = lo, hi: float = hi) -> np.ndarray:
            return (np.asarray(v) - lo) / (hi - lo) * _PARAM_HEIGHT

        if len(tasks):
            log.static(
                base,
                rr.Points2D(
                    np.stack([angle[tasks], y(finals)], axis=1),
                    colors=chart_col,
                    radii=-4.0,
                    labels=[
                        f"task {k}: {name} = {v:.4g} at angle {angle[k]:.2f} rad"
                        for k, v in zip(tasks, finals, strict=True)
                    ],
                    show_labels=False,
                ),
            )
        if fine_angle is not None and sweep is not None:
            log.static(
                f"{base}/skill",
                _chart_segments(
                    np.stack([fine_angle, y(fine)], axis=1), sweep.fine_charts, -2.0, False
                ),
            )
        ticks = np.array([lo + (hi - lo) * f for f in (0.1, 0.5, 0.9)])
        lines = [[[a, 0.0], [a, _PARAM_HEIGHT]] for a in corners]
        lines += [[[a0, float(t)], [a1, float(t)]] for t in y(ticks)]
        # the hand-drawn axes: thin, under the data (draw order), labels outside the data box
        log.static(
            f"{base}/grid",
            rr.LineStrips2D(lines, colors=[_GRID_COLOR], radii=-0.5, draw_order=-10.0),
        )
        mids = [(a0 + corners[0]) / 2, (corners[0] + corners[1]) / 2, (corners[1] + a1) / 2]
        log.static(
            f"{base}/grid/labels",
            rr.Points2D(
                [[m, -0.25] for m in mids] + [[a0 - 0.75, float(t)] for t in y(ticks)],
                radii=-0.5,
                colors=[_GRID_COLOR],
                labels=["left wall", "ceiling", "right wall"] + [f"{name} {t:.3g}" for t in ticks],
                show_labels=True,
            ),
        )


def _dim(color: tuple[int, int, int]) -> tuple[int, int, int, int]:
    return (color[0], color[1], color[2], 90)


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
            colors.append(_chart_color(int(chart[start])))
            labels.append(f"chart {int(chart[start])}")
            start = i
    return rr.LineStrips2D(
        strips, colors=colors, radii=radius, labels=labels, show_labels=show_labels
    )


def _log_skill(log: _Log, sweep: _Sweep) -> None:
    import rerun as rr

    cols = np.array([_chart_color(c) for c in sweep.charts], dtype=np.uint8)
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
            np.stack([sweep.targets, sweep.hits], axis=1), colors=[_MISS_COLOR], radii=0.012
        ),
    )
    log.static(
        "skill/hit_marks",
        rr.LineStrips2D(list(_crosses(sweep.hits)), colors=np.repeat(cols, 2, 0), radii=0.01),
    )
    flights = flight_path(sweep.release_pos, sweep.release_vel, sweep.flight_time)
    flights[:, -1] = sweep.hits
    log.static(
        "skill/flights",
        rr.LineStrips2D(list(flights), colors=[_dim(tuple(c)) for c in cols.tolist()], radii=0.006),
    )


# ----------------------------------------------------------------------------------------------
# Blueprint
# ----------------------------------------------------------------------------------------------


def _range(
    values: Any, *, floor: float | None = None, quantile: float = 1.0
) -> tuple[float, float]:
    """A padded (lo, hi) plot range for ``values`` (``floor`` fixes the lower end)."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (0.0, 1.0)
    lo = float(v.min()) if floor is None else floor
    hi = float(np.quantile(v, quantile))
    pad = 0.05 * (hi - lo) if hi > lo else 0.5
    return (lo - (pad if floor is None else 0.0), hi + pad)


def _blueprint(
    run: _Run, charts: _Charts, params: Sequence[int], with_skill: bool, active_tab: int = 0
) -> Any:
    """The default layout: tabs Overview, PoWER, Policy, Manifold (and Skill).

    Rerun allows a view in one container only, so views shown in two tabs are built twice by
    the small factories below.
    """
    import rerun.blueprint as rrb

    rec, ro = run.rec, run.rec.rollouts
    w, h = dmc_dart.ROOM_HALF_WIDTH, dmc_dart.ROOM_HEIGHT
    legend = rrb.PlotLegend(visible=run.n_tasks <= 8)

    def room_bounds() -> Any:
        return rrb.VisualBounds2D(x_range=[-w - 0.15, w + 0.15], y_range=[-h - 0.15, 0.15])

    def plot(name: str, contents: Any, y: tuple[float, float]) -> Any:
        return rrb.TimeSeriesView(
            name=name,
            origin="/",
            contents=contents,
            plot_legend=legend,
            axis_x=rrb.TimeAxis(
                view_range=rrb.TimeRange(
                    start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
                )
            ),
            axis_y=rrb.ScalarAxis(range=y),
        )

    def throw_view() -> Any:
        return rrb.Spatial2DView(
            name="Throw at the cursor",
            origin="/",
            contents=["+ world/**", "- world/hits"],
            visual_bounds=room_bounds(),
        )

    def hits_view() -> Any:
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

    def distance_view(zoom: bool = False) -> Any:
        return plot(
            "Distance (m): rollouts, best so far" + (" (0-1 m)" if zoom else ""),
            ["+ progress/distance/**", "+ progress/best_distance/**", "+ progress/threshold"],
            (0.0, 1.0) if zoom else _range(ro.distances, floor=0.0, quantile=0.99),
        )

    def best_view() -> Any:
        return plot(
            "Best distance per task (m)",
            ["+ tasks/best_distance", "+ progress/threshold"],
            _range([t.best_distance for t in rec.tasks] + [run.threshold], floor=0.0),
        )

    def updates_view() -> Any:
        return rrb.BarChartView(
            name="Updates used per task (x: task)",
            origin="/tasks/updates_used_bars",
            plot_legend=rrb.PlotLegend(visible=False),
        )

    def param_view(p: int) -> Any:
        return rrb.Spatial2DView(
            name=f"{_param_name(p)} vs target angle",
            origin="/",
            contents=[f"+ manifold/params/{_param_name(p)}/**"],
        )

    overview = rrb.Horizontal(
        rrb.Vertical(throw_view(), hits_view(), row_shares=[3, 2]),
        rrb.Vertical(
            rrb.TextDocumentView(name="About this recording", origin="description"),
            best_view(),
            updates_view(),
            row_shares=[3, 2, 2],
        ),
        column_shares=[3, 2],
        name="Overview",
    )
    power = rrb.Grid(
        distance_view(),
        plot(
            "Return: rollouts, update means",
            ["+ progress/return/**", "+ progress/mean_return/**"],
            (0.0, 1.05),
        ),
        updates_view(),
        best_view(),
        distance_view(zoom=True),
        grid_columns=2,
        name="PoWER",
    )
    thetas = np.array([u.theta for u in rec.updates]).reshape(len(rec.updates), -1)
    pca = rrb.Spatial2DView(
        name="Policy paths: PCA of theta_k",
        origin="/policy/pca",
        contents=["+ $origin/**", "- $origin/axes"],
    )
    policy = rrb.Horizontal(
        rrb.Vertical(
            pca,
            rrb.TextDocumentView(name="PCA axes", origin="policy/pca/axes"),
            row_shares=[5, 1],
        ),
        rrb.Grid(
            *[
                plot(
                    f"theta_k: {_param_name(p)}",
                    [f"+ policy/{_param_name(p)}/**"],
                    _range(thetas[:, p]),
                )
                for p in params
            ],
            grid_columns=2,
        ),
        column_shares=[1, 1],
        name="Policy",
    )
    iso = [
        rrb.Spatial2DView(
            name=f"ISOMAP, chart {c}",
            origin="/",
            contents=[f"+ manifold/isomap/chart_{c}/**"],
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
    manifold = rrb.Vertical(
        rrb.Horizontal(task_space, *iso) if iso else task_space,
        rrb.Grid(*[param_view(p) for p in params], grid_columns=3),
        name="Manifold",
    )
    tabs: list[Any] = [overview, power, policy, manifold]
    if with_skill:
        skill_world = rrb.Spatial2DView(
            name="Skill: predicted throws along the surface",
            origin="/",
            contents=["+ world/room/**", "+ skill/**"],
            visual_bounds=room_bounds(),
        )
        tabs.append(
            rrb.Horizontal(
                skill_world,
                rrb.Grid(*[param_view(p) for p in params], grid_columns=2),
                column_shares=[3, 2],
                name="Skill",
            )
        )
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=active_tab),
        # opens on the task timeline at its end: the last solved task's final throw
        rrb.TimePanel(timeline=TIMELINE_TASK, state="collapsed", play_state="following"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


# ----------------------------------------------------------------------------------------------
# Main entry point
# ----------------------------------------------------------------------------------------------


def _recording_id(run: _Run) -> str:
    h = hashlib.sha256()
    info = run.rec.run_info
    h.update(info.config_toml.encode())
    h.update(str((info.root_seed, info.n_tasks, run.n_tasks, run.n_rollouts)).encode())
    h.update(np.ascontiguousarray(run.rec.rollouts.distances).tobytes())
    return str(uuid.UUID(hex=h.hexdigest()[:32]))


def _load_skill(skill: Any) -> Any:
    if skill is None or hasattr(skill, "predict_chart"):
        return skill

    p = Path(skill)
    if not p.is_file():
        raise FileNotFoundError(f"no such skill file: {p}")
    return load_skill(p)[0]


def write_view(
    recording: Recording | str | os.PathLike[str],
    out_rrd: str | os.PathLike[str],
    *,
    skill: Any = None,
    task: int | None = None,
    animate: str = "default",
    params: Iterable[str] = DEFAULT_PARAMS,
    sweep: int = 40,
    engine: Any = None,
    overwrite: bool = True,
) -> ViewSummary:
    """Write a Rerun recording (``.rrd``) of a run, with its default blueprint.

    Parameters
    ----------
    recording : Recording or path
        A recording read with ``load_trajectories=True``, or the path of an MCAP file.
    out_rrd : path
        The ``.rrd`` file to write.
    skill : ParameterizedSkill, path or None
        A fitted skill (or its skops file): adds the classifier regions, the predicted
        parameter curves and the sweep of predicted throws.
    task : int or None
        Also animate every rollout of this task.
    animate : {"default", "final", "all", "none"}
        Which rollouts the replay film animates (see `select_animated`).
    params : iterable of str
        Policy parameters to plot ("lambda", "g", "w1".."w35").
    sweep : int
        Targets along the surface for the skill's predicted throws (ignored without a skill).
    engine : repro.learning.engine.Engine or None
        Simulator for the sweep; None creates one.
    overwrite : bool
        If False, refuse to replace an existing ``out_rrd``.

    Returns
    -------
    ViewSummary

    Raises
    ------
    RecordingError
        ``recording`` is not a readable recording (not MCAP, damaged, no completed task).
    ValueError
        Bad arguments (unknown task, parameter or animate choice).
    """
    t_start = time.perf_counter()
    out = Path(out_rrd)
    inputs = [p for p in (recording, skill) if isinstance(p, str | os.PathLike)]
    safeio.check_output(out, force=overwrite, inputs=inputs)
    param_ids = [param_index(p) for p in params]
    if animate not in ANIMATE_CHOICES:
        raise ValueError(
            f"unknown animate {animate!r}; expected one of {', '.join(ANIMATE_CHOICES)}"
        )
    if sweep < 0:
        raise ValueError(f"sweep must be >= 0, got {sweep}")
    if not isinstance(recording, Recording):
        path = Path(recording)
        if not path.is_file():
            raise FileNotFoundError(f"no such recording: {path}")
        recording = read_recording(path, load_trajectories=True)
    run = _prepare(recording)
    if task is not None and not 0 <= task < run.n_tasks:
        raise ValueError(f"task {task} is not in the recording (tasks 0..{run.n_tasks - 1})")
    for note in run.warnings:
        warnings.warn(note, ViewWarning, stacklevel=2)
    fitted = _load_skill(skill)
    charts = _charts(run, fitted)
    swept = (
        _sweep(fitted, sweep, charts.skill_map, engine) if fitted is not None and sweep else None
    )
    ro = run.rec.rollouts
    animated = select_animated(ro.task_id, ro.index, run.final_rollout, animate=animate, task=task)

    import rerun as rr

    stream = rr.RecordingStream(
        APPLICATION_ID, recording_id=_recording_id(run), send_properties=False
    )
    stream.set_log_time_enabled(False)
    stream.set_log_tick_enabled(False)
    # written to a temporary file beside OUT, renamed into place only once complete
    with safeio.atomic_output(out, force=overwrite, inputs=inputs) as tmp:
        blueprint = _blueprint(run, charts, param_ids, swept is not None)
        stream.save(tmp, default_blueprint=blueprint)
        log = _Log(stream)
        _log_description(log, run, charts, swept, animated, task, animate)
        _log_room(log)
        _log_targets(log, run)
        _log_stills(log, run)
        frames, t_end = _film(log, "world", _recorded_throws(run, animated), 0)
        _log_progress(log, run)
        _log_policy(log, run, param_ids)
        _log_manifold(log, run, charts, swept, fitted, param_ids)
        if swept is not None:
            _log_z_up(log, "skill")
            _log_skill(log, swept)
            more, _ = _film(log, "skill", _sweep_throws(swept), t_end + int(0.5e9))
            frames += more
        stream.flush()
        stream.disconnect()
        if tmp.stat().st_size == 0:
            raise OSError(errno.EIO, "rerun wrote nothing", str(out))
    return ViewSummary(
        path=out,
        tasks=run.n_tasks,
        updates=len(run.rec.updates),
        rollouts=run.n_rollouts,
        animated=len(animated),
        frames=frames,
        charts=charts.n_charts,
        sweep=0 if swept is None else len(swept.u),
        sweep_within_threshold=0
        if swept is None
        else int((swept.distances <= run.threshold).sum()),
        entities=len(log.entities),
        bytes=out.stat().st_size,
        seconds=time.perf_counter() - t_start,
        warnings=list(run.warnings),
    )


# ----------------------------------------------------------------------------------------------
# Reading an .rrd back (tests, summaries)
# ----------------------------------------------------------------------------------------------


@dataclass
class RrdEntity:
    """What one entity of an ``.rrd`` holds (merged over its chunks)."""

    path: str
    static_rows: int = 0
    rows: int = 0
    timelines: set[str] = field(default_factory=set)
    components: set[str] = field(default_factory=set)
    times: dict[str, list[int]] = field(default_factory=dict)


def read_rrd(path: str | os.PathLike[str]) -> dict[str, RrdEntity]:
    """Entities of an ``.rrd`` file's (first) recording: rows, timelines, components, times.

    Times are the raw index values (sequence numbers, or nanoseconds for durations).
    """
    from rerun.chunk import RrdReader

    out: dict[str, RrdEntity] = {}
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        ent = out.setdefault(chunk.entity_path, RrdEntity(chunk.entity_path))
        batch = chunk.to_record_batch()
        if chunk.is_static:
            ent.static_rows += chunk.num_rows
        else:
            ent.rows += chunk.num_rows
        for name in chunk.timeline_names:
            ent.timelines.add(name)
            col = batch.column(name).cast("int64").to_pylist()
            ent.times.setdefault(name, []).extend(col)
        for name in batch.schema.names:
            if name != "rerun.controls.RowId" and name not in chunk.timeline_names:
                ent.components.add(name)
    return out


def rrd_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 of an ``.rrd`` recording's decoded content, ignoring ids and chunk order.

    Each chunk is reduced to its entity path, static flag and columns (sorted by name, the
    random row ids and all Arrow metadata, which holds the random chunk id, dropped), written
    as an Arrow IPC stream and hashed; the sorted chunk hashes are hashed again. `write_view`
    chunks deterministically (one chunk per ``send_columns`` call, one per static log), so the
    same recording gives the same digest. The blueprint store is not included.
    """
    import pyarrow as pa
    from rerun.chunk import RrdReader

    digests: list[bytes] = []
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = sorted(n for n in batch.schema.names if n != "rerun.controls.RowId")
        plain = pa.record_batch([batch.column(n) for n in names], names=names)
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, plain.schema) as writer:
            writer.write_batch(plain)
        h = hashlib.sha256(f"{chunk.entity_path}\0{chunk.is_static}\0".encode())
        h.update(sink.getvalue().to_pybytes())
        digests.append(h.digest())
    total = hashlib.sha256()
    for d in sorted(digests):
        total.update(d)
    return total.hexdigest()


# ----------------------------------------------------------------------------------------------
# Opening a viewer
# ----------------------------------------------------------------------------------------------


def rerun_executable() -> str:
    """The ``rerun`` viewer binary of the installed rerun-sdk (else a ``rerun`` on PATH).

    The binary itself, not the ``.venv/bin/rerun`` Python wrapper: the wrapper runs the binary
    as a child process, so stopping the wrapper would leave the viewer running.
    """
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).resolve().parent / "rerun"
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    except ImportError:
        pass
    here = Path(sys.executable).parent / "rerun"
    if here.is_file():
        return str(here)
    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def _check_rrd(rrd: str | os.PathLike[str]) -> Path:
    p = Path(rrd)
    if not p.is_file():
        raise FileNotFoundError(f"no such .rrd file: {p}")
    return p


NO_DISPLAY = (
    "no display for the native viewer (DISPLAY and WAYLAND_DISPLAY are not set); use --serve "
    "for the web viewer, or open the .rrd on a machine with a display"
)


class ViewerError(RuntimeError):
    """The Rerun viewer could not start or serve (one line saying why)."""


def display_available() -> bool:
    """Whether a native window can open (an X11 or Wayland display, or macOS / Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


def _last_line(log: Any) -> str:
    log.seek(0)
    text = log.read().decode(errors="replace")
    text = re.sub(r"\x1b\[[0-9;]*m", "", text)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("Error")]
    return (errors or lines or ["no output"])[-1]


def _start(cmd: list[str]) -> tuple[subprocess.Popen[bytes], Any]:
    log = tempfile.TemporaryFile()
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env)
    return proc, log


def _exited(proc: subprocess.Popen[bytes], log: Any) -> ViewerError:
    return ViewerError(f"the rerun viewer exited with code {proc.returncode}: {_last_line(log)}")


def spawn_viewer(rrd: str | os.PathLike[str], *, startup: float = 3.0) -> subprocess.Popen[bytes]:
    """Open the native viewer on ``rrd``; returns the process once it has run ``startup`` s.

    The viewer's own gRPC server listens on 127.0.0.1 on a free port (never 0.0.0.0, and never
    an existing viewer's port 9876, which would receive the recording instead).

    Raises
    ------
    ViewerError
        No display is available, or the viewer exited during start-up (its error line).
    """
    src = _check_rrd(rrd)
    if not display_available():
        raise ViewerError(NO_DISPLAY)
    cmd = [rerun_executable(), str(src), "--bind", "127.0.0.1", "--port", str(_free_port())]
    proc, log = _start(cmd)
    deadline = time.monotonic() + startup
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise _exited(proc, log)
        time.sleep(0.1)
    log.close()
    return proc


@dataclass
class WebViewer:
    """A running ``rerun --serve-web`` process and the address it serves."""

    process: subprocess.Popen[bytes]
    url: str
    web_port: int
    grpc_port: int

    def terminate(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def serve_web(
    rrd: str | os.PathLike[str],
    bind: str = "127.0.0.1",
    *,
    web_port: int | None = None,
    grpc_port: int | None = None,
    timeout: float = 30.0,
) -> WebViewer:
    """Serve ``rrd`` to a browser: ``rerun --serve-web FILE.rrd --bind BIND``, checked.

    Rerun binds 0.0.0.0 unless told, hence the explicit loopback default; ports default to free
    ones (rerun's 9090 and 9876 may be taken). Returns once the web viewer answers HTTP; stop
    it with ``terminate()``.

    Raises
    ------
    ViewerError
        The viewer exited (a busy port, ...) or did not answer within ``timeout`` seconds.
    """
    src = _check_rrd(rrd)
    web_port = _free_port() if web_port is None else int(web_port)
    grpc_port = _free_port() if grpc_port is None else int(grpc_port)
    cmd = [rerun_executable(), "--serve-web", str(src), "--bind", bind]
    cmd += ["--web-viewer-port", str(web_port), "--port", str(grpc_port)]
    proc, log = _start(cmd)
    host = f"[{bind}]" if ":" in bind else bind
    base = f"http://{host}:{web_port}"
    proxy = urllib.parse.quote(f"rerun+http://{host}:{grpc_port}/proxy", safe="")
    deadline = time.monotonic() + timeout
    try:
        while True:
            if proc.poll() is not None:
                raise _exited(proc, log)
            try:
                with urllib.request.urlopen(base + "/", timeout=2) as response:
                    if response.status == 200 and proc.poll() is None:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise ViewerError(f"the rerun web viewer did not answer at {base} in {timeout:g} s")
            time.sleep(0.2)
    except BaseException:
        if proc.poll() is None:
            proc.terminate()
            proc.wait()
        log.close()
        raise
    log.close()
    return WebViewer(proc, f"{base}/?url={proxy}", web_port, grpc_port)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def screenshot(
    rrd: str | os.PathLike[str],
    png: str | os.PathLike[str],
    *,
    size: tuple[int, int] = (1600, 1000),
    timeout: float = 120.0,
    settle: float = 0.0,
    at: tuple[str, float] | None = None,
) -> Path:
    """Render the viewer with the file's default blueprint, headlessly, and save a PNG.

    Starts ``rerun --headless`` (its gRPC server bound to 127.0.0.1 on a free port), opens
    ``rrd`` through `rerun.experimental.ViewerClient` (which waits for the initial load; the
    CLI's ``--screenshot-to`` fires before a larger file has loaded and shows empty views),
    moves the time cursor to ``at`` = (timeline, value) if given (a sequence number, or
    seconds on ``replay_time``), waits ``settle`` seconds and then until two screenshots half a
    second apart are identical (the viewer fetches chunks lazily, so the first frames can be
    half drawn), saves the last one and stops the viewer. Needs a Vulkan
    driver; on a machine without a GPU, Mesa's CPU driver (Debian/Ubuntu package
    ``mesa-vulkan-drivers``). The ViewerClient API is marked experimental in rerun-sdk 0.41.

    Raises
    ------
    RuntimeError
        The viewer failed to start, timed out or wrote no image (the message says which).
    """
    from rerun.experimental import ViewerClient

    src, out = _check_rrd(rrd).resolve(), Path(png).resolve()
    port = _free_port()
    cmd = [
        rerun_executable(),
        "--headless",
        "--port",
        str(port),
        "--bind",
        "127.0.0.1",
        "--hide-welcome-screen",
        "--window-size",
        f"{size[0]}x{size[1]}",
    ]
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    deadline = time.monotonic() + timeout
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True
    )
    try:
        client = None
        while client is None:
            if proc.poll() is not None:
                err = (proc.stderr.read() if proc.stderr else "").strip().splitlines()
                raise RuntimeError(
                    "rerun viewer exited with code "
                    f"{proc.returncode}: {err[-1] if err else 'no output'}"
                )
            if time.monotonic() > deadline:
                raise RuntimeError(f"rerun viewer did not start within {timeout:.0f} s")
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                client.get_state()
            except Exception:  # not listening yet
                client = None
                time.sleep(0.2)
        client.open(str(src))
        while not client.get_state().recordings:
            if time.monotonic() > deadline:
                raise RuntimeError(f"rerun viewer did not load {src} within {timeout:.0f} s")
            time.sleep(0.2)
        if at is not None:
            timeline, value = at
            if timeline == TIMELINE_REPLAY:
                client.set_time(timeline, duration=float(value), play_state="paused")
            else:
                client.set_time(timeline, sequence=int(value), play_state="paused")
        if settle > 0:
            time.sleep(settle)
        # The viewer fetches chunks lazily after `open` returns: wait until two consecutive
        # frames are identical (everything drawn, loading indicators gone).
        previous, image = b"", client.take_screenshot()
        while image != previous:
            if time.monotonic() > deadline:
                raise RuntimeError(f"rerun viewer kept changing for {timeout:.0f} s")
            time.sleep(0.5)
            previous, image = image, client.take_screenshot()
        with safeio.atomic_output(out, force=True, inputs=[src]) as tmp:
            tmp.write_bytes(image)
    except (RuntimeError, OSError):
        raise
    except Exception as exc:
        raise RuntimeError(f"rerun screenshot failed: {str(exc).strip().splitlines()[0]}") from exc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()
    if not out.is_file():
        raise RuntimeError(f"rerun screenshot failed: the viewer wrote no {out}")
    return out
