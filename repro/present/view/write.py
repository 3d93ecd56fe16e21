"""`write_view`: a recording and the analysis handed to it -> a Rerun ``.rrd`` with its blueprint.

The entry point of the view. It prepares the recording (`repro.present.view.data`), opens a
Rerun stream with a content-derived recording id and no wall-clock timelines (the same inputs
give the same `rrd_digest`), stores the default blueprint, logs every part in turn (description,
scene, film, plots, manifold, skill) into a temporary file beside the output, renames it into
place once complete, and returns a `ViewSummary`. It computes nothing the analysis owns: the
charts and the skill's predicted throws come from `repro.skill.analysis`.
"""

from __future__ import annotations

import errno
import os
import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from repro.core import safeio
from repro.learning.dmp import param_index
from repro.present.view.blueprint import default_blueprint
from repro.present.view.data import PreparedRun, ViewWarning, prepare_run, select_animated
from repro.present.view.film import log_film, recorded_throws, sweep_throws
from repro.present.view.log import ViewLog, content_id, log_z_up, new_stream
from repro.present.view.manifold import log_manifold, log_skill
from repro.present.view.plots import log_learning, log_policy, log_progress
from repro.present.view.scene import log_room, log_stills, log_targets
from repro.present.view.style import ANIMATE_CHOICES, DEFAULT_PARAMS
from repro.recording import Recording
from repro.skill.analysis import SkillSweep, SolvedCharts, view_recording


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
    """Time `write_view` took (reading a recording path, preparing, writing; not the analysis
    handed to it, which its caller computed)."""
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


def no_charts(run: PreparedRun) -> SolvedCharts:
    """The solved tasks without charts: what the view shows when no chart analysis is given."""
    tasks = np.flatnonzero(run.solved)
    return SolvedCharts(tasks, None, None, [], "not computed (no chart analysis was given)")


def log_description(
    log: ViewLog,
    run: PreparedRun,
    charts: SolvedCharts,
    sweep: SkillSweep | None,
    animated: np.ndarray,
    task: int | None,
    animate: str,
    live: str | None = None,
) -> None:
    """``description``: a Markdown summary of the run and how to navigate the file (``live``:
    the run's progress, first, when it is streamed as it learns: `LiveView`)."""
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
        *([f"**{live}**", ""] if live else []),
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


def _recording_id(run: PreparedRun) -> str:
    """A recording id derived from the recording's content (same recording, same id)."""
    info = run.rec.run_info
    return content_id(
        info.config_toml.encode(),
        str((info.root_seed, info.n_tasks, run.n_tasks, run.n_rollouts)).encode(),
        np.ascontiguousarray(run.rec.rollouts.distances).tobytes(),
    )


def write_view(
    recording: Recording | str | os.PathLike[str],
    out_rrd: str | os.PathLike[str],
    *,
    charts: SolvedCharts | None = None,
    skill_sweep: SkillSweep | None = None,
    task: int | None = None,
    animate: str = "default",
    params: Iterable[str] = DEFAULT_PARAMS,
    inputs: Iterable[str | os.PathLike[str]] = (),
    overwrite: bool = True,
) -> ViewSummary:
    """Write a Rerun recording (``.rrd``) of a run, with its default blueprint.

    Parameters
    ----------
    recording : Recording or path
        A recording read with ``load_trajectories=True``, or the path of an MCAP file.
    out_rrd : path
        The ``.rrd`` file to write.
    charts : SolvedCharts or None
        The charts of the recording's solved tasks (`repro.skill.analysis.solved_charts`):
        the ISOMAP views and the chart colours. None: the solved tasks are shown without
        charts.
    skill_sweep : SkillSweep or None
        A fitted skill's predictions (`repro.skill.analysis.skill_sweep`, with the same
        ``charts``): adds the classifier regions, the predicted parameter curves, the sweep of
        predicted throws and the Skill tab.
    task : int or None
        Also animate every rollout of this task.
    animate : {"default", "final", "all", "none"}
        Which rollouts the replay film animates (see `select_animated`).
    params : iterable of str
        Policy parameters to plot ("lambda", "g", "w1".."w35").
    inputs : iterable of paths
        Further files the view is derived from (the skill file): ``out_rrd`` may not be one of
        them, nor the recording's file.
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
        Bad arguments (unknown task, parameter or animate choice; charts of another recording).
    """
    t_start = time.perf_counter()
    out = Path(out_rrd)
    sources = [*inputs, *_source(recording)]
    safeio.check_output(out, force=overwrite, inputs=sources)
    param_ids = [param_index(p) for p in params]
    if animate not in ANIMATE_CHOICES:
        raise ValueError(
            f"unknown animate {animate!r}; expected one of {', '.join(ANIMATE_CHOICES)}"
        )
    run = prepare_run(view_recording(recording))
    if task is not None and not 0 <= task < run.n_tasks:
        raise ValueError(f"task {task} is not in the recording (tasks 0..{run.n_tasks - 1})")
    for note in run.warnings:
        warnings.warn(note, ViewWarning, stacklevel=2)
    charts = _checked(charts, run)
    ro = run.rec.rollouts
    animated = select_animated(ro.task_id, ro.index, run.final_rollout, animate=animate, task=task)
    parts = _Parts(run, charts, skill_sweep, animated, task, animate, param_ids)
    with safeio.atomic_output(out, force=overwrite, inputs=sources) as tmp:
        frames, log = _write_rrd(tmp, out, parts)
    return _summary(out, parts, frames, len(log.entities), time.perf_counter() - t_start)


def _source(recording: Recording | str | os.PathLike[str]) -> list[str | os.PathLike[str]]:
    """The file ``recording`` is (or was read from), if known: the view may not overwrite it."""
    if isinstance(recording, Recording):
        return [] if recording.path is None else [recording.path]
    return [recording]


def _checked(charts: SolvedCharts | None, run: PreparedRun) -> SolvedCharts:
    """``charts``, checked to be of this recording's solved tasks (None: no charts)."""
    if charts is None:
        return no_charts(run)
    if not np.array_equal(charts.tasks, np.flatnonzero(run.solved)):
        raise ValueError(
            "the charts are not of this recording's solved tasks "
            f"({len(charts.tasks)} charted, {int(run.solved.sum())} solved)"
        )
    return charts


@dataclass
class _Parts:
    """What one view shows: the prepared run, the analysis handed over, and the options."""

    run: PreparedRun
    charts: SolvedCharts
    sweep: SkillSweep | None
    animated: np.ndarray
    task: int | None
    animate: str
    params: list[int]


def _write_rrd(tmp: Path, out: Path, parts: _Parts) -> tuple[int, ViewLog]:
    """Log every part of the view into the ``.rrd`` at ``tmp``; returns (film frames, log)."""

    run, sweep = parts.run, parts.sweep
    stream = new_stream(_recording_id(run))
    blueprint = default_blueprint(run, parts.charts, parts.params, sweep is not None)
    stream.save(tmp, default_blueprint=blueprint)
    log = ViewLog(stream)
    log_description(log, run, parts.charts, sweep, parts.animated, parts.task, parts.animate)
    log_room(log)
    log_targets(log, run)
    log_stills(log, run)
    frames, t_end = log_film(log, "world", recorded_throws(run, parts.animated), 0)
    log_progress(log, run)
    log_learning(log, run)
    log_policy(log, run, parts.params)
    log_manifold(log, run, parts.charts, sweep, parts.params)
    if sweep is not None:
        log_z_up(log, "skill")
        log_skill(log, sweep)
        more, _ = log_film(log, "skill", sweep_throws(sweep), t_end + int(0.5e9))
        frames += more
    try:
        stream.flush()
    except RuntimeError as exc:  # rerun's file writer stopped (disk full, ulimit -f...)
        raise safeio.failed_write(out, exc) from None
    stream.disconnect()
    if tmp.stat().st_size == 0:
        raise OSError(errno.EIO, "rerun wrote nothing", str(out))
    return frames, log


def _summary(out: Path, parts: _Parts, frames: int, entities: int, seconds: float) -> ViewSummary:
    """The `ViewSummary` of a written view."""
    run, sweep = parts.run, parts.sweep
    return ViewSummary(
        path=out,
        tasks=run.n_tasks,
        updates=len(run.rec.updates),
        rollouts=run.n_rollouts,
        animated=len(parts.animated),
        frames=frames,
        charts=parts.charts.n_charts,
        sweep=0 if sweep is None else len(sweep.u),
        sweep_within_threshold=0
        if sweep is None
        else int((sweep.distances <= run.threshold).sum()),
        entities=entities,
        bytes=out.stat().st_size,
        seconds=seconds,
        warnings=list(run.warnings),
    )
