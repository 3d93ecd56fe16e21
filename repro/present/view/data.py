"""Preparing a recording for the view: the arrays the drawing functions need (no Rerun here).

`prepare_run` restricts a recording to its completed tasks (`_completed`, with a warning when
anything was cut), finds each task's final-policy rollout, the run's success threshold, the
flight time of every rollout and each task's colour (`PreparedRun`); `select_animated` picks the
rollouts the replay film animates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import dmc_dart
from dmc_dart.geometry import GRAVITY
from repro.core.config import ConfigError
from repro.present.view.style import ANIMATE_CHOICES, turbo
from repro.recording import Recording, RecordingError, recorded_config


class ViewWarning(UserWarning):
    """Something was left out of a view (e.g. the unfinished task of an interrupted run)."""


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


@dataclass
class PreparedRun:
    """A recording's arrays as the logging functions need them."""

    rec: Recording
    n_tasks: int
    n_rollouts: int
    targets: np.ndarray  # (n_tasks, 2)
    target_u: np.ndarray
    solved: np.ndarray  # (n_tasks,) bool
    task_colors: np.ndarray  # (n_tasks, 3) uint8
    final_rollout: np.ndarray  # (n_tasks,) row (in rec.rollouts) of the final-policy rollout
    threshold: float
    flight_time: np.ndarray  # (n_rollouts,)
    traj_len: np.ndarray  # (n_rollouts,) joint samples per rollout
    warnings: list[str]
    task_row: np.ndarray  # (n_rollouts,) position in rec.tasks of each rollout's task
    update0: int = 0
    """The run-wide index of ``rec.updates[0]`` (0 unless a part of a run: `LiveView`)."""

    @property
    def rollout0(self) -> int:
        """The run-wide index of the first rollout (row 0 of ``rec.rollouts``)."""
        return _first_rollout(self.rec)


def _config_threshold(rec: Recording) -> tuple[float, list[str]]:
    """The success threshold (m) of the run's config (`recorded_config`), and a warning when this
    version of repro cannot read that config (the paper's threshold is shown instead)."""
    try:
        return recorded_config(rec).experiment.threshold, []
    except ConfigError as err:
        where = rec.path if rec.path is not None else "recording"
        radius = dmc_dart.SUCCESS_RADIUS
        return radius, [f"{where}: {err}; showing the paper's {100 * radius:.0f} cm threshold"]


def _completed(rec: Recording) -> tuple[Recording, list[str]]:
    """The recording restricted to its completed tasks, and a warning if anything was cut."""
    notes = []
    n_roll = rec.tasks[-1].last_rollout + 1 - _first_rollout(rec) if rec.tasks else 0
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


def _first_rollout(rec: Recording) -> int:
    """The run-wide index of ``rec``'s first rollout: 0 for a whole run, more for a part of
    one (the tasks of a run as `LiveView` receives them)."""
    return int(rec.rollouts.rollout[0]) if len(rec.rollouts) else 0


def prepare_run(rec: Recording, update0: int = 0) -> PreparedRun:
    """The arrays of ``rec``'s completed tasks the drawing needs (`PreparedRun`); raises
    without any.

    ``rec`` is a whole run, or consecutive tasks of one (`LiveView`): their rollouts then start
    at a later run-wide index and their updates at the run-wide index ``update0``. Rows of
    ``rec.rollouts`` are indexed from 0 either way; timelines get the run-wide indices.
    """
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
    r0 = _first_rollout(rec)
    final = np.empty(n_tasks, dtype=np.int64)
    for k, t in enumerate(rec.tasks):
        rows = slice(t.first_rollout - r0, t.last_rollout + 1 - r0)
        match = np.flatnonzero(np.all(ro.thetas[rows] == t.final_policy, axis=1))
        if match.size:
            final[k] = rows.start + int(match[0])
        else:  # not an executed policy (should not happen): the task's closest rollout
            final[k] = rows.start + int(np.argmin(ro.distances[rows]))
    threshold, unread = _config_threshold(rec)
    _, _, flight = dmc_dart.ballistic_hit(ro.release_pos, ro.release_vel, GRAVITY)
    assert ro.joint_offsets is not None
    return PreparedRun(
        rec=rec,
        n_tasks=n_tasks,
        n_rollouts=len(ro),
        targets=targets,
        target_u=target_u,
        solved=np.array([t.solved for t in rec.tasks]),
        task_colors=turbo(target_u / dmc_dart.SURFACE_LENGTH),
        final_rollout=final,
        threshold=threshold,
        flight_time=np.asarray(flight, dtype=np.float64),
        traj_len=np.diff(ro.joint_offsets),
        warnings=notes + unread,
        task_row=ro.task_id - rec.tasks[0].task_id,
        update0=update0,
    )
