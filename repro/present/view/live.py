"""The live view of `repro run --spawn` / ``--connect URL``: the run streamed to Rerun as it
learns.

`LiveView` is handed each task's records once `repro.runs.run.TaskRecorder` has written them
(a `repro.runs.run.TaskListener`): it draws the task as `write_view` draws a whole recording
(the same entity paths, timelines and blueprint), on a stream connected to a viewer instead of
a file. Per task it logs the task's own rows (stills, hits, finals, the film, the progress and
learning plots, theta_k), which the viewer appends to the earlier ones, and redraws what is
drawn once per run from all the tasks so far (target boards, updates per task, the policy
PCA, the manifold's task space, the description with the run's progress: at most once every
``redraw_every`` seconds, and after the last task, as redrawing them costs more the longer the
run). The blueprint is
sent with the first task (its plot ranges are the first task's); the learning panels keep the
first task's distance scale. No charts are drawn (they are found on a finished run: `repro
view`).

The live view is a side channel: it reads the records the recording was written from and never
writes to it, so the MCAP file is the same with or without it (tests/test_view_live.py). A
failure to draw (a bug, a viewer gone) stops the live view with one warning line; the run goes
on.
"""

from __future__ import annotations

import socket
import sys
import time
import urllib.parse
import uuid
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from repro.learning.dmp import param_index
from repro.present.view.blueprint import default_blueprint
from repro.present.view.data import PreparedRun, prepare_run, select_animated
from repro.present.view.film import log_film, recorded_throws
from repro.present.view.log import ViewLog, new_stream
from repro.present.view.manifold import log_manifold
from repro.present.view.plots import (
    learning_scale,
    log_learning_frame,
    log_learning_tasks,
    log_policy_pca,
    log_policy_series,
    log_progress_rows,
    log_task_bars,
)
from repro.present.view.scene import log_room, log_stills, log_targets
from repro.present.view.style import DEFAULT_PARAMS
from repro.present.view.viewer import ViewerError, spawn_live_viewer
from repro.present.view.write import log_description, no_charts
from repro.recording import (
    Recording,
    RolloutBatch,
    RolloutTable,
    RunInfo,
    TaskRecord,
    UpdateRecord,
)

__all__ = ["LiveView", "check_grpc_url"]

_SCHEMES = ("rerun", "rerun+http", "rerun+https")


def check_grpc_url(url: str, *, timeout: float = 3.0) -> str:
    """``url`` if it is a Rerun gRPC URL (``rerun+http://HOST:PORT/proxy``) with something
    listening at HOST:PORT; a ViewerError naming the problem otherwise (before the run starts)."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in _SCHEMES or not parts.hostname or parts.path != "/proxy":
        raise ViewerError(
            f"--connect {url!r} is not a Rerun gRPC URL (rerun+http://HOST:PORT/proxy)"
        )
    try:
        port = parts.port or (443 if parts.scheme == "rerun+https" else 9876)
    except ValueError:
        raise ViewerError(f"--connect {url!r}: the port is not a number in 1..65535") from None
    try:
        with socket.create_connection((parts.hostname, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ViewerError(
            f"no Rerun viewer answers at {url} ({exc.strerror or exc}); start one with "
            f"`rerun --port {port}`, or use --spawn"
        ) from None
    return url


def _table(batches: Sequence[RolloutBatch], trajectories: bool = True) -> RolloutTable:
    """The rows of ``batches`` as a `RolloutTable` (as `repro.recording.read_recording` gives
    them); without ``trajectories``, every rollout has an empty joint trajectory."""
    rows = [np.arange(len(b.returns)) for b in batches]
    cat = np.concatenate

    def ints(per_batch: Iterable[Any]) -> np.ndarray:
        return np.array(cat(list(per_batch)) if batches else [], dtype=np.int64)

    trajs = [q for b in batches for q in (b.joint_traj or [])] if trajectories else []
    n = sum(len(r) for r in rows)
    lengths = [len(q) for q in trajs] if trajectories else [0] * n
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    dim = batches[0].thetas.shape[1] if batches else 0
    return RolloutTable(
        task_id=ints(np.full(len(r), b.task_id) for r, b in zip(rows, batches, strict=True)),
        update=ints(np.full(len(r), b.update) for r, b in zip(rows, batches, strict=True)),
        index=ints(rows),
        rollout=ints(b.first_rollout + r for r, b in zip(rows, batches, strict=True)),
        thetas=cat([b.thetas for b in batches]) if batches else np.zeros((0, dim)),
        returns=cat([b.returns for b in batches]),
        hits=cat([b.hits for b in batches]),
        distances=cat([b.distances for b in batches]),
        surfaces=ints(b.surfaces for b in batches),
        release_steps=ints(b.release_steps for b in batches),
        release_times=cat([b.release_times for b in batches]),
        release_pos=cat([b.release_pos for b in batches]),
        release_vel=cat([b.release_vel for b in batches]),
        traj_dt=cat([np.full(len(r), b.traj_dt) for r, b in zip(rows, batches, strict=True)]),
        joint_offsets=offsets,
        joint_samples=cat(trajs).astype(np.float32) if trajs else np.zeros((0, 3), np.float32),
    )


def _part(
    info: RunInfo, tasks: list[TaskRecord], updates: list[UpdateRecord], rollouts: RolloutTable
) -> Recording:
    return Recording(
        run_info=info,
        provenance={},
        attachments={},
        tasks=tasks,
        updates=updates,
        rollouts=rollouts,
        complete=False,
        status="live",
    )


class LiveView:
    """Streams a run to a Rerun viewer, task by task (`task`, a `TaskListener`); `close` ends.

    Parameters
    ----------
    stream : rerun.RecordingStream
        Connected to a viewer (`connect`, `spawn`).
    params : iterable of str
        The policy parameters plotted (as `write_view`).
    animate : {"default", "final", "all", "none"}
        The rollouts of each task the replay film animates (`select_animated`).
    warn : callable
        Told the one line when the live view stops on an error (default: stderr).
    redraw_every : float
        Seconds between two redraws of what is drawn from all the tasks so far (each task's
        own rows are drawn as it arrives).
    """

    def __init__(
        self,
        stream: Any,
        *,
        params: Iterable[str] = DEFAULT_PARAMS,
        animate: str = "default",
        warn: Any = None,
        redraw_every: float = 1.0,
    ) -> None:
        self.stream = stream
        self.redraw_every = redraw_every
        self.log = ViewLog(stream)
        self.params = [param_index(p) for p in params]
        self.animate = animate
        self.warn = warn or (lambda line: print(line, file=sys.stderr))
        self.failed: str | None = None
        self.tasks: list[TaskRecord] = []
        self.updates: list[UpdateRecord] = []
        self._tables: list[RolloutTable] = []
        self._d_max = 1.0
        self._film_end = 0
        self._animated = 0
        self._info: RunInfo | None = None
        self._drawn_whole = -float("inf")  # time.monotonic() of the last redraw
        self._stale = False  # tasks arrived since the last redraw
        self._closed = False

    @classmethod
    def connect(cls, url: str, **kwargs: Any) -> LiveView:
        """A live view on the viewer (or gRPC server) at ``url`` (`check_grpc_url` first)."""
        stream = _stream()
        stream.connect_grpc(url)
        return cls(stream, **kwargs)

    @classmethod
    def spawn(cls, **kwargs: Any) -> LiveView:
        """A live view on a new native viewer (`spawn_live_viewer`: a ViewerError without a
        display); the viewer stays open after the run."""
        _, url = spawn_live_viewer()
        return cls.connect(url, **kwargs)

    def task(
        self,
        info: RunInfo,
        task: TaskRecord,
        updates: list[UpdateRecord],
        batches: list[RolloutBatch],
    ) -> None:
        """Draw one recorded task (a `repro.runs.run.TaskListener`); never raises."""
        if self.failed is not None:
            return
        try:
            self._draw(info, task, updates, batches)
        except Exception as exc:  # the run goes on without its live view
            first_line = (str(exc).strip().splitlines() or [""])[0]
            self.failed = f"{type(exc).__name__}: {first_line}"
            self.warn(f"warning: the live view stopped ({self.failed}); the run goes on")

    def _draw(
        self,
        info: RunInfo,
        task: TaskRecord,
        updates: list[UpdateRecord],
        batches: list[RolloutBatch],
    ) -> None:
        log = self.log
        part = prepare_run(_part(info, [task], updates, _table(batches)), update0=len(self.updates))
        first = not self.tasks
        self.tasks.append(task)
        self.updates += updates
        self._tables.append(_table(batches, trajectories=False))
        self._info, self._stale = info, True
        if first:
            whole = self._whole()
            charts = no_charts(whole)
            self.stream.send_blueprint(
                default_blueprint(whole, charts, self.params, False, live=True),
                make_active=True,
                make_default=True,
            )
            log_room(log)
            self._d_max = learning_scale(part)
            log_learning_frame(log, part, self._d_max)
        log_stills(log, part)
        ro = part.rec.rollouts
        rows = select_animated(ro.task_id, ro.index, part.final_rollout, animate=self.animate)
        _, self._film_end = log_film(log, "world", recorded_throws(part, rows), self._film_end)
        self._animated += len(rows)
        log_progress_rows(log, part)
        log_learning_tasks(log, part, self._d_max)
        log_policy_series(log, part, self.params)
        if first or self._finished() or time.monotonic() - self._drawn_whole >= self.redraw_every:
            self._draw_whole()

    def _finished(self) -> bool:
        """Whether the run's last planned task has arrived."""
        info = self._info
        return bool(self.tasks) and info is not None and self.tasks[-1].task_id >= info.n_tasks - 1

    def _whole(self) -> PreparedRun:
        """Every task so far, prepared for drawing (without trajectories)."""
        assert self._info is not None
        return prepare_run(
            _part(self._info, list(self.tasks), list(self.updates), _joined(self._tables))
        )

    def _draw_whole(self) -> None:
        """What is drawn once per run, redrawn from every task so far."""
        whole = self._whole()
        self._drawn_whole, self._stale = time.monotonic(), False
        log, charts = self.log, no_charts(whole)
        log_targets(log, whole)
        log_task_bars(log, whole)
        log_policy_pca(log, whole)
        log_manifold(log, whole, charts, None, self.params)
        last = self.tasks[-1]
        n, planned = last.task_id + 1, whole.rec.run_info.n_tasks  # (a resumed run: all so far)
        done = (
            "the run has finished"
            if self._finished()
            else "the run has stopped"
            if self._closed
            else "the run is learning"
        )
        log_description(
            log,
            whole,
            charts,
            None,
            np.arange(self._animated),
            None,
            self.animate,
            live=f"Live: {n} of {planned} tasks learned, {done}; task {last.task_id} "
            f"{'solved' if last.solved else 'unsolved'} after {last.updates_used} updates",
        )

    def close(self, timeout: float = 10.0) -> None:
        """Draw what is left to redraw (and, for a run stopped early, that it stopped), send
        what is buffered (waiting at most ``timeout`` s) and disconnect."""
        self._closed = True
        if self.tasks and (self._stale or not self._finished()) and self.failed is None:
            try:
                self._draw_whole()
            except Exception:  # the run is over: nothing left to warn about
                pass
        try:
            self.stream.flush(timeout_sec=timeout)
        except Exception:  # a viewer gone: nothing left to show it
            pass
        self.stream.disconnect()


def _joined(tables: Sequence[RolloutTable]) -> RolloutTable:
    """Consecutive tables (without trajectories) as one."""
    if len(tables) == 1:
        return tables[0]
    cols: dict[str, Any] = {}
    for name in RolloutTable.__dataclass_fields__:
        if name in ("joint_offsets", "joint_samples"):
            continue
        cols[name] = np.concatenate([getattr(t, name) for t in tables])
    n = len(cols["rollout"])
    return RolloutTable(
        **cols,
        joint_offsets=np.zeros(n + 1, dtype=np.int64),
        joint_samples=np.zeros((0, 3), dtype=np.float32),
    )


def _stream() -> Any:
    """A recording stream like `write_view`'s, with the batcher's default chunks and a new
    recording id for every run (two runs of one config are two recordings in the viewer)."""
    return new_stream(str(uuid.uuid4()), chunk_per_row=False)
