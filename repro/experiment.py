"""The experiment behind `repro run`: draw tasks, learn each with PoWER, record everything.

Protocol (paper, section 6): N targets are drawn uniformly along the 10 m of walls and ceiling;
each is learned with PoWER (a policy update every 20 rollouts) until the first rollout lands
within the threshold (5 cm) of its target, or until `max_updates`; each later task starts from a
policy computed for an earlier one (config ``experiment.init``).

Seeds (one door for randomness): the root seed makes a `numpy.random.SeedSequence`; its child
``(split,)`` draws the targets (split 0 = "train", 1 = "test", so held-out tasks differ from
training tasks under the same root seed), and each task's PoWER gets its own child seed
(``task_seeds``, recorded). A task's learning depends only on its seed, its target and its
initial policy, so a resumed run continues exactly where the interrupted one stopped.

The learner never writes files: `learn_task` reports every batch to a callback, and
`run_experiment` turns those into recording records.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import dmc_dart
from repro import safeio
from repro.config import SPLITS, RunConfig
from repro.dmp import N_PARAMS, default_policy
from repro.engine import Engine, RolloutResult
from repro.power import Power, PowerSettings


@dataclass
class TaskOutcome:
    """What learning one task produced."""

    solved: bool
    updates_used: int
    """Policy updates performed before the batch holding the first success (or all of them)."""
    rollouts_used: int
    final_policy: np.ndarray
    """The first policy that reached the threshold, or the best one found."""
    best_distance: float
    thetas: list[np.ndarray] = field(default_factory=list)
    """The mean policy theta_k of every batch: the trajectory through policy space."""


BatchCallback = Callable[[int, np.ndarray, np.ndarray, RolloutResult, float], None]
"""on_batch(update, theta_k, policies, result, best_distance_so_far)"""


def sigma_vector(config: RunConfig) -> np.ndarray:
    """PoWER's per-parameter exploration standard deviations (lambda, g, w_1..w_35)."""
    p = config.power
    return np.concatenate([[p.sigma_lambda, p.sigma_g], np.full(N_PARAMS - 2, p.sigma_w)])


def power_settings(config: RunConfig) -> PowerSettings:
    p = config.power
    return PowerSettings(
        rollouts_per_update=p.rollouts_per_update, n_best=p.n_best, include_mean=p.include_mean
    )


def learn_task(
    engine: Engine,
    target,
    theta0: np.ndarray,
    config: RunConfig,
    rng: np.random.Generator,
    *,
    trajectories: bool = False,
    on_batch: BatchCallback | None = None,
) -> TaskOutcome:
    """Learns one target with PoWER from `theta0` until the threshold or `max_updates`.

    Solved (``experiment.solved_by``): "rollout", by the batch's first rollout within the
    threshold (the paper's criterion); "policy", by the batch's unperturbed mean policy (row 0).
    PoWER's update is the config's ``power.update`` ("feature": `DMP.power_weighting`).
    """
    exp = config.experiment
    weighting = {
        "identity": None,
        "feature": engine.dmp.power_weighting,
        "feature_full": lambda thetas: engine.dmp.power_weighting(thetas, full=True),
    }[config.power.update]
    learner = Power(
        theta0, sigma_vector(config), power_settings(config), rng=rng, weighting=weighting
    )
    by_policy = exp.solved_by == "policy"  # row 0 of every batch is then theta_k itself
    best_d, best_theta = np.inf, np.array(theta0, dtype=float)
    thetas: list[np.ndarray] = []
    rollouts = 0
    stride = config.recording.traj_stride
    for update in range(exp.max_updates + 1):
        theta_k = learner.theta
        thetas.append(theta_k)
        policies = learner.ask()
        result = engine.simulate(policies, target, trajectories=trajectories, traj_stride=stride)
        rollouts += policies.shape[0]
        j = int(np.argmin(result.distances))
        if result.distances[j] < best_d:
            best_d, best_theta = float(result.distances[j]), policies[j].copy()
        if on_batch is not None:
            on_batch(update, theta_k, policies, result, best_d)
        hits = np.flatnonzero(result.distances <= exp.threshold)
        if by_policy:
            hits = hits[:1] if hits.size and hits[0] == 0 else hits[:0]
        if hits.size:
            first = int(hits[0])
            return TaskOutcome(True, update, rollouts, policies[first].copy(), best_d, thetas)
        if update == exp.max_updates:
            break
        learner.tell(policies, result.returns)
    return TaskOutcome(False, exp.max_updates, rollouts, best_theta, best_d, thetas)


def task_targets(root_seed: int, n_tasks: int, split: str = "train"):
    """Targets (n, 2) drawn uniformly along the surface, and each task's PoWER seed."""
    ss = np.random.SeedSequence(root_seed, spawn_key=(SPLITS.index(split),))
    target_ss, learner_ss = ss.spawn(2)
    u = np.random.default_rng(target_ss).uniform(0.0, dmc_dart.SURFACE_LENGTH, n_tasks)
    seeds = [int(c.generate_state(1, np.uint64)[0]) for c in learner_ss.spawn(n_tasks)]
    return dmc_dart.surface_point(u), seeds


def initial_policy(rule: str, target, solved: list[tuple[int, np.ndarray, np.ndarray]], config):
    """Initial policy and its source task id (-1: the default policy) for a new task.

    `solved` lists (task_id, target, final_policy) of the tasks solved so far, in order.
    """
    default = default_policy(config.policy.lambda0, config.policy.g0)
    if rule == "scratch" or not solved:
        return default, -1
    if rule == "previous":
        task_id, _, policy = solved[-1]
        return policy.copy(), task_id
    d = [float(np.linalg.norm(np.asarray(t) - np.asarray(target))) for _, t, _ in solved]
    task_id, _, policy = solved[int(np.argmin(d))]
    return policy.copy(), task_id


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
    from repro import recording as rec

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


class TaskRecorder:
    """Turns `learn_task`'s batches and outcome into recording records (see docs/RECORDING.md).

    Keeps the run's global rollout counter. Without a writer it only counts, so the same loop
    serves recorded and unrecorded runs.

    A task's batches are queued as they come and written together by `finish`, just before
    the task's message and the flush that makes the task crash-safe. Until that flush a task
    is not on disk either way; writing its batches in one go keeps the encoder and the MCAP
    writer warm in the CPU caches instead of running them cold between two simulations (it
    measured about 2x faster per batch). The messages and their order are exactly those of
    writing each batch at once (the digest and resume tests check the content).
    """

    def __init__(self, writer=None, next_rollout: int = 0, progress: Progress | None = None):
        self.writer = writer
        self.next_rollout = next_rollout
        self.progress = progress
        self._task_id = -1
        self._first = next_rollout
        self._max_updates = 0
        self._pending: list[tuple] = []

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

    def _write_pending(self) -> None:
        """Writes the queued batches' /rollout and /update messages, in order."""
        from repro import recording as rec

        for update, theta_k, first, policies, result, best in self._pending:
            self.writer.write_rollouts(_batch(self._task_id, update, first, policies, result))
            self.writer.write_update(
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
        self._pending = []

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
        """Writes the task's /task message (and flushes: the task is now safe on disk)."""
        from repro import recording as rec

        if self.writer is None:
            return
        self._write_pending()
        self.writer.write_task(
            rec.TaskRecord(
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
        )


class Progress:
    """Live progress of a run over its tasks on stderr (`repro.progress.Bar`).

    On a terminal: a tqdm bar over tasks (count, elapsed, ETA) whose postfix shows the task being
    learned, its update and the best distance so far, with one line per finished task printed
    above it. Not on a terminal (CI logs, pipes): one plain line per finished task with the
    counts, elapsed time and ETA. With ``quiet``: nothing.
    """

    def __init__(self, n_tasks: int, quiet: bool = False, stream=None, tty: bool | None = None):
        from repro.progress import Bar

        self.n, self.quiet = n_tasks, quiet
        self.stream = stream or sys.stderr
        self.solved = 0
        self._bar: Bar | None = None
        self._tty = tty
        self.done = 0

    def _open(self):
        from repro.progress import Bar

        if self._bar is None:
            self._bar = Bar(
                "run",
                self.n,
                "tasks",
                quiet=self.quiet,
                stream=self.stream,
                tty=self._tty,
                every=0.0,  # line mode: a line per task
                initial=self.done,
            )
        return self._bar

    def _postfix(self, extra: str = "") -> str:
        return ", ".join(p for p in (extra, f"{self.solved} solved") if p)

    def batch(self, task_id: int, update: int, max_updates: int, best: float) -> None:
        """After each batch of rollouts: `best` is the task's best distance so far (m)."""
        bar = self._open()
        if bar.tty and not self.quiet:
            bar.set_postfix(
                self._postfix(
                    f"task {task_id} update {update}/{max_updates}, best so far {best * 100:.1f} cm"
                )
            )

    def task_done(self, task_id: int, target, outcome: TaskOutcome) -> None:
        self.done += 1
        self.solved += int(outcome.solved)
        bar = self._open()
        status = "solved" if outcome.solved else "NOT solved"
        text = (
            f"task {task_id} ({target[0]:+.2f}, {target[1]:.2f}) m {status} after "
            f"{outcome.updates_used} updates, best {outcome.best_distance * 100:.1f} cm"
        )
        if bar.tty:
            bar.write(text)
            bar.update(1, postfix=self._postfix())
        else:
            bar.update(1, postfix=self._postfix(text))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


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
) -> dict:
    """Runs the experiment and records it to `out` (None: no recording, for benchmarks).

    Returns a summary dict: tasks, solved, updates per task, rollouts, elapsed seconds, path.
    """
    from repro import recording as rec
    from repro.selection import TaskOrder, before_distance

    exp = config.experiment
    order = TaskOrder(config, root_seed)  # uniform: the drawn targets in order; or active
    seeds = order.seeds
    record = out is not None and config.recording.trajectories
    solved: list[tuple[int, np.ndarray, np.ndarray]] = []
    outcomes: list[TaskOutcome] = []
    start_task, next_rollout = 0, 0
    replay: list[tuple[np.ndarray, np.ndarray]] = []  # resumed tasks, for active selection
    writer = None
    final_path = Path(out) if out is not None else None
    write_path = final_path
    mode = "none"  # "new": writes final_path itself; "force" / "resume": a temporary file
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if final_path is not None:
            if final_path.exists() or final_path.is_symlink():
                safeio.check_output(final_path, force=True)
                stack.enter_context(safeio.exclusive_lock(final_path))  # for the whole run
                if not resume and not force:
                    raise FileExistsError(
                        f"{final_path} exists; pass --force to overwrite it or --resume to "
                        "continue it"
                    )
                safeio.remove_stale_temporaries(final_path)
                prefix = rec.completed_prefix(final_path) if resume else None
                if prefix is not None:
                    if prefix.run_info.config_toml != config.to_toml():
                        raise ValueError(
                            f"cannot resume {final_path}: it was recorded with a different config"
                        )
                    if prefix.run_info.root_seed != root_seed:
                        raise ValueError(
                            f"cannot resume {final_path}: it was recorded with seed "
                            f"{prefix.run_info.root_seed}, not {root_seed}"
                        )
                write_path = stack.enter_context(safeio.temporary_beside(final_path))
                if prefix is not None:
                    mode = "resume"
                    writer = open_writer(
                        write_path,
                        config,
                        root_seed,
                        seeds,
                        command_line=prefix.provenance.get("command_line", ""),
                        overwrite=True,
                        provenance={**prefix.provenance, "resumed_by": command_line},
                    )
                    try:
                        writer.copy_from(prefix)
                    except BaseException:
                        with contextlib.suppress(OSError):
                            writer.abort()
                        raise
                    for t in prefix.tasks:
                        replay.append((np.array([t.target_x, t.target_z]), t.initial_policy))
                        if t.solved:
                            solved.append(
                                (t.task_id, np.array([t.target_x, t.target_z]), t.final_policy)
                            )
                        next_rollout = max(next_rollout, t.last_rollout + 1)
                    start_task = len(prefix.tasks)
                else:
                    mode = "force"
                    writer = open_writer(
                        write_path,
                        config,
                        root_seed,
                        seeds,
                        command_line=command_line,
                        overwrite=True,
                    )
            else:
                # A new recording is its own crash-safe journal: written in place, flushed at
                # every task, so a kill leaves every completed task for --resume.
                safeio.check_output(final_path)
                final_path.parent.mkdir(parents=True, exist_ok=True)
                stack.enter_context(safeio.create_locked(final_path))
                mode = "new"
                try:
                    writer = open_writer(
                        final_path,
                        config,
                        root_seed,
                        seeds,
                        command_line=command_line,
                        overwrite=True,
                    )
                except BaseException:
                    final_path.unlink(missing_ok=True)
                    raise
        progress = Progress(exp.n_tasks, quiet=quiet)
        progress.done = start_task
        recorder = TaskRecorder(writer, next_rollout, progress)
        written = 0  # tasks learned and recorded by this process
        try:
            engine = engine or Engine()
            if order.active:
                for target_t, theta_t in replay:
                    order.learned(target_t, before_distance(engine, theta_t, target_t))
            for task_id in range(start_task, exp.n_tasks):
                target, chosen_by, acquisition = order.next(task_id)
                theta0, source = initial_policy(exp.init, target, solved, config)
                outcome = learn_task(
                    engine,
                    target,
                    theta0,
                    config,
                    np.random.default_rng(seeds[task_id]),
                    trajectories=record,
                    on_batch=recorder.start(task_id, exp.max_updates),
                )
                outcomes.append(outcome)
                if order.active:
                    order.learned(target, before_distance(engine, theta0, target))
                if outcome.solved:
                    solved.append((task_id, target, outcome.final_policy))
                rule = exp.init if source >= 0 else "scratch"
                recorder.finish(
                    target,
                    seeds[task_id],
                    rule,
                    source,
                    theta0,
                    outcome,
                    selection=(chosen_by, acquisition),
                )
                written += writer is not None
                progress.task_done(task_id, target, outcome)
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
            raise _stopped(
                exc, mode, final_path, write_path, start_task + written, written, exp.n_tasks
            ) from exc
    elapsed = time.perf_counter() - t0
    updates = [o.updates_used for o in outcomes]
    return {
        "path": None if final_path is None else str(final_path),
        "tasks": exp.n_tasks,
        "learned_now": len(outcomes),
        "resumed_from_task": start_task,
        "solved": len(solved),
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
    from repro.recording import RolloutBatch

    return RolloutBatch(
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
