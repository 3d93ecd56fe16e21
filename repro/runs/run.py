"""A recorded run: `repro run`'s learning loop (`repro.learning.experiment.learn_tasks`) written to
MCAP.

`run_experiment` owns the output file: a new recording is its own crash-safe journal (written in
place, flushed at every task); ``--force`` and ``--resume`` write a temporary file beside it and
replace the old one only when complete (or, interrupted during a resume, when it holds more
tasks); an exclusive lock keeps a second process off the file for the whole run. `TaskRecorder`
turns the loop's batches and outcomes into the recording's records (docs/RECORDING.md).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from repro import recording as rec
from repro.core import safeio
from repro.core.config import RunConfig
from repro.learning.engine import Engine, RolloutResult
from repro.learning.experiment import BatchCallback, RunPlan, TaskOutcome, learn_tasks
from repro.runs.progress import Progress

__all__ = [
    "RunFailed",
    "RunInterrupted",
    "TaskListener",
    "TaskRecorder",
    "open_writer",
    "run_experiment",
]

TaskListener = Callable[
    [rec.RunInfo, rec.TaskRecord, list[rec.UpdateRecord], list[rec.RolloutBatch]], None
]
"""Called with each task's records once they are written and flushed (a side channel: the live
view of `repro run --spawn`); what it does cannot change the recording."""


def mjcf_bytes() -> bytes:
    xml, _ = dmc_dart.get_model_and_assets()
    return xml.encode()


def open_writer(
    path,
    config: RunConfig,
    root_seed: int,
    task_seeds,
    *,
    command_line: str,
    overwrite: bool,
    provenance: dict | None = None,
):
    """A RecordingWriter for a run of `config`: run info, provenance and the MJCF attached."""
    mjcf = mjcf_bytes()
    info = rec.RunInfo(
        config_toml=config.to_toml(),
        root_seed=int(root_seed),
        task_seeds=[int(s) for s in task_seeds],
        versions=rec.library_versions(),
        n_tasks=len(task_seeds),
        mjcf_sha256=hashlib.sha256(mjcf).hexdigest(),
    )
    prov = {**rec.make_provenance(), "command_line": command_line, **(provenance or {})}
    return rec.RecordingWriter(
        path, info, provenance=prov, attachments={rec.MJCF_ATTACHMENT: mjcf}, overwrite=overwrite
    )


@contextlib.contextmanager
def engine_for(config: RunConfig, engine: Engine | None = None) -> Iterator[Engine]:
    """`engine`, or when None a new engine of the config's domain variant, closed (its rollout
    threads stopped) however the block ends; refuses an engine of another variant (its throws
    would not be the ones the config describes)."""
    if engine is None:
        with Engine(variant=config.domain.variant) as made:
            yield made
        return
    if engine.variant.name != config.domain.variant:
        raise ValueError(
            f"the engine simulates domain variant {engine.variant.name!r}, the config "
            f"{config.domain.variant!r}"
        )
    yield engine


class TaskRecorder:
    """Turns `learn_task`'s batches and outcome into recording records (see docs/RECORDING.md),
    and reports them to the run's `Progress` when it has one.

    Keeps the run's global rollout counter. Without a writer it only counts, so the same loop
    serves recorded and unrecorded runs.

    A task's batches are queued as they come and written together by `finish`, just before
    the task's message and the flush that makes the task crash-safe. Until that flush a task
    is not on disk either way; writing its batches in one go keeps the encoder and the MCAP
    writer warm in the CPU caches instead of running them cold between two simulations (it
    measured about 2x faster per batch). The messages and their order are exactly those of
    writing each batch at once (the digest and resume tests check the content).
    """

    def __init__(
        self,
        writer=None,
        next_rollout: int = 0,
        progress: Progress | None = None,
        on_task: TaskListener | None = None,
    ):
        self.writer = writer
        self.on_task = on_task
        self.next_rollout = next_rollout
        self.progress = progress
        self._task_id = -1
        self._first = next_rollout
        self._max_updates = 0
        self._pending: list[tuple] = []
        self.tasks_written = 0

    def start(self, task_id: int, max_updates: int) -> BatchCallback:
        """Begins a task; returns the `on_batch` callback for `learn_task`."""
        self._task_id, self._first, self._max_updates = task_id, self.next_rollout, max_updates
        self._pending = []
        return self._on_batch

    def _on_batch(self, update, theta_k, policies, result, best) -> None:
        first = self.next_rollout
        self.next_rollout += policies.shape[0]
        if self.writer is not None:
            self._pending.append((update, theta_k, first, policies, result, best))
        if self.progress is not None:
            self.progress.batch(self._task_id, update, self._max_updates, best)

    def _write_pending(self) -> tuple[list, list]:
        """Writes the queued batches' /rollout and /update messages, in order; returns them."""
        batches, updates = [], []
        for update, theta_k, first, policies, result, best in self._pending:
            batches.append(_batch(self._task_id, update, first, policies, result))
            self.writer.write_rollouts(batches[-1])
            updates.append(
                rec.UpdateRecord(
                    task_id=self._task_id,
                    update=update,
                    theta=theta_k,
                    best_distance=float(result.distances.min()),
                    mean_distance=float(result.distances.mean()),
                    best_distance_so_far=best,
                    mean_return=float(result.returns.mean()),
                    best_return=float(result.returns.max()),
                    rollout=first + policies.shape[0] - 1,
                )
            )
            self.writer.write_update(updates[-1])
        self._pending = []
        return batches, updates

    def finish(
        self,
        target,
        seed: int,
        init_rule: str,
        source: int,
        theta0,
        outcome,
        selection: tuple[str, float] = ("uniform", float("nan")),
    ) -> None:
        """Writes the task's /task message (and flushes: the task is now safe on disk), hands it
        to the live view's listener if any, then reports the finished task to the progress."""
        if self.writer is not None:
            batches, updates = self._write_pending()
            task = rec.TaskRecord(
                task_id=self._task_id,
                target_x=float(target[0]),
                target_z=float(target[1]),
                target_u=float(dmc_dart.surface_coordinate(target)),
                seed=int(seed),
                init_rule=init_rule,
                init_source_task=int(source),
                initial_policy=np.asarray(theta0, dtype=float),
                final_policy=outcome.final_policy,
                solved=outcome.solved,
                updates_used=outcome.updates_used,
                rollouts_used=outcome.rollouts_used,
                best_distance=outcome.best_distance,
                first_rollout=self._first,
                last_rollout=self.next_rollout - 1,
                selection_rule=selection[0],
                acquisition=selection[1],
            )
            self.writer.write_task(task)
            self.tasks_written += 1
            if self.on_task is not None:
                self.on_task(self.writer.run_info, task, updates, batches)
        if self.progress is not None:
            self.progress.task_done(self._task_id, target, outcome)


@dataclass
class _Output:
    """The output file of a run, once opened (`_open_output`)."""

    writer: Any
    mode: str  # "none"; "new": writes the final path itself; "force" / "resume": a temporary
    write_path: Path | None
    start_task: int = 0
    next_rollout: int = 0


def _open_output(stack, final_path: Path, config, root_seed: int, plan, resume, force, cl):
    """Locks and opens the run's output (see the module docstring), its context on `stack`."""
    seeds = plan.seeds
    if not (final_path.exists() or final_path.is_symlink()):
        # A new recording is its own crash-safe journal: written in place, flushed at every
        # task, so a kill leaves every completed task for --resume.
        safeio.check_output(final_path)
        final_path.parent.mkdir(parents=True, exist_ok=True)
        stack.enter_context(safeio.create_locked(final_path))
        try:
            writer = open_writer(
                final_path, config, root_seed, seeds, command_line=cl, overwrite=True
            )
        except BaseException:
            final_path.unlink(missing_ok=True)
            raise
        return _Output(writer, "new", final_path)
    safeio.check_output(final_path, force=True)
    stack.enter_context(safeio.exclusive_lock(final_path))  # for the whole run
    if not resume and not force:
        raise FileExistsError(
            f"{final_path} exists; pass --force to overwrite it or --resume to continue it"
        )
    safeio.remove_stale_temporaries(final_path)
    if resume and _started_only(final_path):
        # nothing to continue and nothing to lose: a new journal in place, under the lock
        writer = open_writer(final_path, config, root_seed, seeds, command_line=cl, overwrite=True)
        return _Output(writer, "new", final_path)
    prefix = rec.completed_prefix(final_path) if resume else None
    if prefix is not None:
        if prefix.run_info.config_toml != config.to_toml():
            raise ValueError(f"cannot resume {final_path}: it was recorded with a different config")
        if prefix.run_info.root_seed != root_seed:
            raise ValueError(
                f"cannot resume {final_path}: it was recorded with seed "
                f"{prefix.run_info.root_seed}, not {root_seed}"
            )
    write_path = stack.enter_context(safeio.temporary_beside(final_path))
    if prefix is None:
        writer = open_writer(write_path, config, root_seed, seeds, command_line=cl, overwrite=True)
        return _Output(writer, "force", write_path)
    writer = open_writer(
        write_path,
        config,
        root_seed,
        seeds,
        command_line=prefix.provenance.get("command_line", ""),
        overwrite=True,
        provenance={**prefix.provenance, "resumed_by": cl},
    )
    try:
        writer.copy_from(prefix)
    except BaseException:
        with contextlib.suppress(OSError):
            writer.abort()
        raise
    plan.resume_from(prefix.tasks)
    next_rollout = max((t.last_rollout + 1 for t in prefix.tasks), default=0)
    return _Output(writer, "resume", write_path, len(prefix.tasks), next_rollout)


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _started_only(path: Path) -> bool:
    """Whether ``path`` is what a run killed during its start-up leaves: an empty file, the
    beginning of the MCAP magic, or the beginning of a repro recording without a completed task
    (`repro.recording.summarize` reads it as truncated, with no task)."""
    with open(path, "rb") as f:
        head = f.read(len(_MCAP_MAGIC))
    if len(head) < len(_MCAP_MAGIC):
        return _MCAP_MAGIC.startswith(head)
    try:
        summary = rec.summarize(path)
    except rec.RecordingError:  # not MCAP, not repro's
        return False
    return summary["status"] == "truncated" and summary["tasks"] == 0


def _identity(path: Path) -> tuple[int, int]:
    st = os.stat(path)
    return st.st_dev, st.st_ino


def _check_written(path: Path, identity: tuple[int, int], n_tasks: int) -> None:
    """Raises `RunFailed` unless ``path`` still names the file the run wrote (``identity``):
    a file removed, or its folder, during the run leaves nothing on disk, though every write
    succeeded."""
    try:
        same = _identity(path) == identity
    except OSError:
        same = False
    if not same:
        raise RunFailed(
            f"{path} was removed or replaced during the run (or its folder was): the run's "
            f"{n_tasks} tasks are not recorded there"
        )


def run_experiment(
    config: RunConfig,
    root_seed: int,
    out: str | os.PathLike | None,
    *,
    resume: bool = False,
    force: bool = False,
    quiet: bool = True,
    command_line: str = "",
    engine: Engine | None = None,
    on_task: TaskListener | None = None,
) -> dict:
    """Runs the experiment and records it to `out` (None: no recording, for benchmarks);
    ``on_task`` sees each task once it is recorded (`TaskListener`); without `engine`, on one
    of its own (`engine_for`).

    Returns a summary dict: tasks, solved, updates per task, rollouts, elapsed seconds, path.
    """
    exp = config.experiment
    record = out is not None and config.recording.trajectories
    outcomes: list[TaskOutcome] = []
    final_path = Path(out) if out is not None else None
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        engine = stack.enter_context(engine_for(config, engine))
        plan = RunPlan(config, root_seed, engine)  # uniform: the drawn targets; or active
        opened = _Output(writer=None, mode="none", write_path=final_path)
        if final_path is not None:
            opened = _open_output(
                stack, final_path, config, root_seed, plan, resume, force, command_line
            )
        writer, mode, write_path = opened.writer, opened.mode, opened.write_path
        identity = None if write_path is None else _identity(write_path)
        start_task, next_rollout = opened.start_task, opened.next_rollout
        progress = Progress(exp.n_tasks, quiet=quiet)
        progress.done = start_task
        recorder = TaskRecorder(writer, next_rollout, progress, on_task)
        try:
            outcomes = learn_tasks(
                engine,
                config,
                plan,
                range(start_task, exp.n_tasks),
                recorder,
                trajectories=record,
            )
            progress.close()
            if writer is not None:
                writer.close()
                writer = None
                if mode in ("force", "resume"):
                    assert write_path is not None and final_path is not None
                    safeio.commit(write_path, final_path, force=True)
        except BaseException as exc:
            progress.close()
            if writer is not None:
                # leave the file as a kill would: no footer, every completed task readable
                with contextlib.suppress(OSError):
                    writer.abort()
            written = recorder.tasks_written  # tasks learned and recorded by this process
            raise _stopped(
                exc, mode, final_path, write_path, start_task + written, written, exp.n_tasks
            ) from exc
        if final_path is not None and identity is not None:
            _check_written(final_path, identity, exp.n_tasks)
    elapsed = time.perf_counter() - t0
    updates = [o.updates_used for o in outcomes]
    return {
        "path": None if final_path is None else str(final_path),
        "tasks": exp.n_tasks,
        "learned_now": len(outcomes),
        "resumed_from_task": start_task,
        "solved": len(plan.solved),
        "rollouts": recorder.next_rollout,
        "updates_mean": float(np.mean(updates)) if updates else 0.0,
        "updates_median": float(np.median(updates)) if updates else 0.0,
        "updates_max": int(max(updates)) if updates else 0,
        "elapsed_s": elapsed,
    }


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) during `run_experiment`; ``message`` says what was kept."""

    def __init__(self, message: str, exit_code: int = 130) -> None:
        super().__init__(message)
        self.message = message
        self.exit_code = exit_code


class RunFailed(ValueError):
    """`run_experiment` failed (disk full, ...); the message says why and what was kept."""


def _stopped(exc, mode, final_path, write_path, done, written, n_tasks) -> BaseException:
    """What `run_experiment` raises when stopped by ``exc``; settles the output file first.

    new: the recording keeps its completed tasks (resumable), or is removed if it has none.
    resume: interrupted, a temporary file that holds more completed tasks than the original
    replaces it (still resumable); failed, the original is kept as it was. force: the old file
    is kept as it was. Temporary files are removed by their context managers.
    """
    interrupted = isinstance(exc, KeyboardInterrupt)
    if final_path is None:
        return exc
    if mode == "new":
        if written == 0:
            final_path.unlink(missing_ok=True)
            kept = f"nothing was recorded, {final_path} was removed"
        else:
            kept = (
                f"{done} of {n_tasks} tasks are recorded in {final_path}; run the same command "
                "with --resume to continue"
            )
    elif mode == "resume" and interrupted and written > 0:
        try:
            safeio.commit(write_path, final_path, force=True)
            kept = (
                f"{done} of {n_tasks} tasks are recorded in {final_path}; run the same "
                "command again to continue"
            )
        except OSError:
            kept = f"{final_path} is unchanged"
    elif mode == "none":
        return exc
    else:
        kept = f"{final_path} is unchanged"
    if interrupted:
        what = getattr(exc, "message", "") or "interrupted"
        return RunInterrupted(f"{what}: {kept}", getattr(exc, "exit_code", 130))
    if isinstance(exc, Exception):
        return RunFailed(f"{safeio.describe_error(exc)} ({kept})")
    return exc


def _batch(task_id: int, update: int, first: int, policies: np.ndarray, result: RolloutResult):
    return rec.RolloutBatch(
        task_id=task_id,
        update=update,
        first_rollout=first,
        thetas=policies,
        returns=result.returns,
        hits=result.hits,
        distances=result.distances,
        surfaces=result.surfaces,
        release_steps=result.release_steps,
        release_times=result.release_times,
        release_pos=result.release_pos,
        release_vel=result.release_vel,
        traj_dt=result.traj_dt,
        joint_traj=result.joint_traj
        if result.joint_traj is not None
        else [np.zeros((0, 3))] * policies.shape[0],
    )
