"""The study's jobs: per-process state, and one job per (seed, stage) (the file names are in
`repro.study.files`).

Learning given tasks from given initial policies (recorded like `repro run`), the held-out
tasks, the evaluation of one fitted skill. Module-level functions, so that "spawn" workers and
Ray tasks can run them (`repro.jobs.executors`).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
import repro.learning.experiment  # noqa: F401
import repro.skill.dataset  # noqa: F401
import repro.skill.fitting  # noqa: F401
from repro.core.config import RunConfig
from repro.learning.dmp import default_policy
from repro.learning.engine import Engine
from repro.learning.experiment import GivenPlan, initial_policy, learn_task, learn_tasks
from repro.learning.selection import task_targets
from repro.recording import read_recording
from repro.runs.run import TaskRecorder, open_writer, run_experiment
from repro.skill import metrics as m
from repro.skill.dataset import ReuseRules, training_set
from repro.skill.fitting import fit_dataset
from repro.study.measures import landing_distances
from repro.study.options import VARIANTS

__all__ = [
    "METRICS",
    "ReproduceError",
    "VARIANTS",
    "calibration_entry",
    "learn_and_record",
    "theta_star_entry",
    "theta_star_pool",
    "warm_up",
]

EVALUATION_FORMAT = "repro-evaluation"
EVALUATION_VERSION = 3
"""3: ``motion_error`` is the unclipped trajectory's (``motion_error_clipped`` beside it) and
theta* comes from ``reproduce.theta_star_pool``; an older file's numbers mean other things."""
METRICS = ("param_error", "distance_before_learning_m", "updates_to_threshold")
"""metrics.json keys of the three curves (figures 5, 6 and 7)."""
FIGURE4_N = 5
"""Training-set size of figure 4c ("a total of five sample trajectories were presented")."""


class ReproduceError(ValueError):
    """A reproduction that cannot run or a recordings folder that cannot be reported (one line)."""


# ----------------------------------------------------------------------------------------------
# Per-process state of the workers


_ENGINES: dict[str, Engine] = {}
_CACHE: dict[tuple, Any] = {}


def shared_engine(variant: str = "default") -> Engine:
    """This process's engine of the domain variant `variant` (one per variant, kept)."""
    if variant not in _ENGINES:
        _ENGINES[variant] = Engine(nthread=0, variant=variant)
    return _ENGINES[variant]


def read_cached(path: str | os.PathLike, trajectories: bool = False, rollouts: bool = True):
    """Reads a recording once per process (recordings are never modified after they are read).
    ``rollouts=False``: its run, updates and tasks only (`read_recording`'s ``load_rollouts``),
    for what reads the solved tasks alone (chart structure, figure 2)."""

    st = os.stat(path)
    key = (str(Path(path).resolve()), st.st_mtime_ns, st.st_size, trajectories, rollouts)
    if key not in _CACHE:
        if len(_CACHE) > 24:
            _CACHE.clear()
        _CACHE[key] = read_recording(path, load_trajectories=trajectories, load_rollouts=rollouts)
    return _CACHE[key]


def with_experiment(config: RunConfig, **changes) -> RunConfig:
    return dataclasses.replace(
        config, experiment=dataclasses.replace(config.experiment, **changes)
    ).validate()


def _test_config(config: RunConfig, **changes) -> RunConfig:
    return with_experiment(config, split="test", n_tasks=config.reproduce.n_test_tasks, **changes)


def improve_config(config: RunConfig, **changes) -> RunConfig:
    """Figure 7's learning of a held-out task (from a prediction or from scratch): the same cap
    for both, solved by the paper's criterion (the first rollout within the threshold)."""
    return _test_config(
        config, max_updates=config.reproduce.improve_max_updates, solved_by="rollout", **changes
    )


def _theta_star_config(config: RunConfig) -> RunConfig:
    """The held-out tasks' known good solutions: solved by ``reproduce.theta_star``."""
    return _test_config(config, solved_by=config.reproduce.theta_star)


# ----------------------------------------------------------------------------------------------
# Learning a given list of tasks from given initial policies, recorded


def learn_and_record(
    config: RunConfig,
    root_seed: int,
    plan: GivenPlan,
    path: str | os.PathLike | None,
    *,
    command_line: str = "",
    engine=None,
    provenance: dict | None = None,
) -> list:
    """Learns each task from its own initial policy with PoWER and records it like `repro run`.

    The loop of `repro run` (`repro.learning.experiment.learn_tasks`), whose
    `repro.runs.run.run_experiment`
    chooses each initial policy among the run's own earlier tasks; here they are given (the
    nearest *training* solution, or a skill's prediction: `plan`), which is the only
    difference. Each task learns with its own seed. The recording's provenance holds ``init``
    (the plan's rule, ``plan.init_rule``) and `provenance`.

    Returns the `repro.learning.experiment.TaskOutcome` of every task.
    """
    engine = engine or shared_engine(config.domain.variant)
    writer = None
    if path is not None:
        writer = open_writer(
            path,
            config,
            root_seed,
            [seed for _, seed, _, _ in plan.tasks],
            command_line=command_line,
            overwrite=True,
            provenance={"init": plan.init_rule, **(provenance or {})},
        )
    try:
        outcomes = learn_tasks(
            engine,
            config,
            plan,
            range(len(plan.tasks)),
            TaskRecorder(writer),
            trajectories=writer is not None and config.recording.trajectories,
        )
        if writer is not None:
            writer.close()
            writer = None
    finally:
        if writer is not None:
            writer.abort()
    return outcomes


# ----------------------------------------------------------------------------------------------
# Jobs (module-level functions, so that "spawn" workers can run them)


def warm_up() -> float:
    """A worker's start-up, before its first job (the executor's ``warm_up``: `repro reproduce`
    and `repro sweep` hand it in): the process's engine, built once; returns the CPU s spent."""
    t0 = time.process_time()
    shared_engine()
    return time.process_time() - t0


def job_train(config: RunConfig, seed: int, path: str, command_line: str) -> dict:

    t0 = time.process_time()
    summary = run_experiment(
        config,
        seed,
        path,
        force=True,
        quiet=True,
        command_line=command_line,
        engine=shared_engine(config.domain.variant),
    )
    return {"summary": summary, "cpu_s": time.process_time() - t0}


def _test_tasks(config: RunConfig, seed: int):

    return task_targets(seed, config.reproduce.n_test_tasks, "test")


def scratch_updates_job(config: RunConfig, seed: int) -> list[tuple[int, bool]]:
    """Figure 7's from-scratch count of every held-out task of one seed, without recording.

    The same learning as the ``test-scratch`` recordings of `reproduce` (same targets, seeds,
    default policy and cap): (updates to the threshold, solved) per task.
    """

    cfg = improve_config(config, init="scratch")
    targets, seeds = _test_tasks(cfg, seed)
    theta0 = default_policy(cfg.policy.lambda0, cfg.policy.g0)
    out = []
    for target, s in zip(targets, seeds, strict=True):
        o = learn_task(
            shared_engine(cfg.domain.variant), target, theta0, cfg, np.random.default_rng(s)
        )
        out.append((int(o.updates_used), bool(o.solved)))
    return out


THETA_STAR_RULES = {
    "unused": "nearest-unused-training-task",
    "all": "nearest-training-task",
}
"""The init rule the held-out recording names, per ``reproduce.theta_star_pool``."""


def theta_star_pool(config: RunConfig) -> range:
    """Positions (in learning order) of the training tasks theta* may be warm-started from:
    with ``reproduce.theta_star_pool = "unused"`` those at or past max(train_sizes), which no
    evaluated skill is fitted on (skills take the first n tasks); with "all" every one."""
    n_tasks = config.experiment.n_tasks
    if config.reproduce.theta_star_pool == "all":
        return range(n_tasks)
    return range(min(max(config.reproduce.train_sizes), n_tasks), n_tasks)


def theta_star_entry(config: RunConfig) -> dict[str, Any]:
    """metrics.json ``theta_star``: how each held-out task's known solution was found.

    ``rule`` the init rule of the held-out recordings (`THETA_STAR_RULES`), ``pool`` which
    training tasks it chose from (``reproduce.theta_star_pool``), ``pool_tasks`` their first and
    last position, ``solved_by`` ``reproduce.theta_star``.
    """
    pool = theta_star_pool(config)
    which = config.reproduce.theta_star_pool
    size = max(config.reproduce.train_sizes)
    tasks = (
        f"training task {pool.start}"
        if len(pool) == 1
        else f"training tasks {pool.start}-{pool.stop - 1}"
    )
    described = (
        f"{tasks}: never in a training set (n <= {size})"
        if which == "unused"
        else f"all training tasks 0-{pool.stop - 1}, the first n of which each skill is fitted on"
    )
    return {
        "rule": THETA_STAR_RULES[which],
        "pool": which,
        "pool_description": described,
        "pool_tasks": [pool.start, pool.stop - 1],
        "solved_by": config.reproduce.theta_star,
    }


def calibration_entry(config: RunConfig) -> dict[str, Any]:
    """metrics.json ``calibration``: the calibrated setting (``calibration.param``), its value
    in this config, the seeds and the target it was calibrated on, and whether a study's seeds
    must avoid them."""
    cal = config.calibration
    section, key = cal.param.split(".", 1)
    value = getattr(getattr(config, section, None), key, None)
    return {
        "param": cal.param,
        "value": value,
        "seeds": cal.seeds,
        "target": cal.target,
        "disjoint": cal.disjoint,
    }


def job_test(config: RunConfig, seed: int, train_path: str, path: str, command_line: str) -> dict:
    """Held-out tasks of one seed, each from the nearest solved solution of the training tasks
    in theta*'s pool (`theta_star_pool`)."""

    t0 = time.process_time()
    train = read_cached(train_path)
    pool = theta_star_pool(config)
    solved = [
        (t.task_id, np.array([t.target_x, t.target_z]), t.final_policy)
        for i, t in enumerate(train.tasks)
        if t.solved and i in pool
    ]
    targets, seeds = _test_tasks(config, seed)
    theta0s, sources = [], []
    for x in targets:
        theta0, source = initial_policy("nearest", x, solved, config)
        theta0s.append(theta0)
        sources.append(source)
    plan = GivenPlan(
        targets,
        seeds,
        np.array(theta0s),
        sources,
        THETA_STAR_RULES[config.reproduce.theta_star_pool],
    )
    outcomes = learn_and_record(
        _theta_star_config(config),
        seed,
        plan,
        path,
        command_line=command_line,
        provenance={"theta_star_pool": theta_star_entry(config)["pool_description"]},
    )
    return {
        "solved": int(sum(o.solved for o in outcomes)),
        "cpu_s": time.process_time() - t0,
    }


PER_TASK_FIELDS = (
    "param_error",
    "param_error_rollout",
    "param_error_abs",
    "param_error_by_group",
    "sq_error_by_group",
    "motion_error",
    "motion_error_clipped",
    "release_pos_error_m",
    "release_vel_error",
    "distance_m",
    "hit",
    "updates",
    "improved",
    "predicted_chart",
)
"""The per-held-out-task lists of an evaluation row (of the paper's skill or another method).
``motion_error`` is `repro.skill.metrics.motion_error` of the unclipped desired trajectory,
``motion_error_clipped`` the same of the trajectory clipped to the joint range (usually lower:
see there)."""


def reuse_rules(config: RunConfig, reused: bool) -> ReuseRules | None:
    """The training set's trajectory reuse (``[reproduce]``), or None without reuse."""
    if not reused:
        return None
    rp = config.reproduce
    return ReuseRules(source=rp.reuse_source, solved_only=True, max_per_task=rp.reuse_max_per_task)


def _empty_row(seed: int, variant: str, n: int, dataset, k: int) -> dict[str, Any]:
    """An evaluation row before any measure: the training set's sizes, and every per-task field
    of `PER_TASK_FIELDS` None for each of the `k` held-out tasks (what stays None is what
    could not be measured)."""
    return {
        "seed": seed,
        "variant": variant,
        "n": n,
        "n_solved_train": int(dataset.report["solved"]),
        "n_samples": len(dataset),
        "n_charts": None,
        **{key: [None] * k for key in PER_TASK_FIELDS},
        "note": "",
    }


def _improve_predictions(
    config: RunConfig,
    seed: int,
    plan: GivenPlan,
    record_path: str | None,
    command_line: str,
    engine,
) -> list:
    """Figure 7: PoWER from each held-out task's predicted policy (`plan`: the task, its own seed
    and the prediction) until the threshold or the cap; recorded to `record_path` (its rule
    ``plan.init_rule`` the recording's label) when given. Returns the
    `repro.learning.experiment.TaskOutcome` of every task."""
    improve = improve_config(config)
    if record_path is not None:
        return learn_and_record(
            improve, seed, plan, record_path, command_line=command_line, engine=engine
        )
    return [
        learn_task(engine, target, theta0, improve, np.random.default_rng(task_seed))
        for target, task_seed, theta0, _ in plan.tasks
    ]


def job_evaluate(
    config: RunConfig,
    seed: int,
    variant: str,
    n: int,
    train_path: str,
    test_path: str,
    record_path: str | None,
    command_line: str,
) -> dict:
    """Fits the skill on the first n training tasks and measures it on the held-out tasks:
    the policy error and the measures beside it (`policy_measures`), where each predicted
    throw lands, and the updates from the prediction to the threshold
    (`_improve_predictions`)."""

    t0 = time.process_time()
    train = read_cached(train_path)
    test = read_cached(test_path)
    targets = np.array([[t.target_x, t.target_z] for t in test.tasks])
    seeds = [int(t.seed) for t in test.tasks]
    dataset = training_set([train], max_tasks=n, reuse=reuse_rules(config, variant != "plain"))
    row = _empty_row(seed, variant, n, dataset, len(test.tasks))
    n_final = int(np.sum(dataset.source == "final"))
    if n_final < 2:
        row["note"] = f"only {n_final} solved training tasks: no skill"
        row["cpu_s"] = time.process_time() - t0
        return row
    skill, analysis = fit_dataset(dataset, config=config)
    pred = skill.predict(targets)
    row["n_charts"] = int(analysis.n_charts)
    row["predicted_chart"] = [int(c) for c in skill.predict_chart(targets)]
    engine = shared_engine(config.domain.variant)
    policy_measures(row, pred, test, dataset, engine, config.experiment.threshold)
    result = engine.simulate(pred, targets[0])  # hit points do not depend on the target
    row["distance_m"] = landing_distances(result.hits, targets).tolist()
    row["hit"] = result.hits.tolist()
    label = f"predicted-{variant}-n{n}"
    plan = GivenPlan(targets, seeds, pred, [-1] * len(targets), label)
    outcomes = _improve_predictions(config, seed, plan, record_path, command_line, engine)
    row["updates"] = [int(o.updates_used) for o in outcomes]
    row["improved"] = [bool(o.solved) for o in outcomes]
    row["cpu_s"] = time.process_time() - t0
    return row


def _first_hit_policy(recording, task, threshold: float) -> np.ndarray | None:
    """The first recorded rollout of `task` landing within `threshold` (its parameters)."""
    table = recording.rollouts
    rows = np.arange(task.first_rollout, task.last_rollout + 1)
    ok = rows[table.distances[rows] <= threshold]
    return table.thetas[ok[0]].copy() if ok.size else None


def policy_measures(row: dict, pred, test, dataset, engine, threshold: float) -> None:
    """Figure 5's error and the measures beside it (`repro.skill.metrics`), into `row` per task."""

    known = [i for i, t in enumerate(test.tasks) if t.solved]
    if not known:
        return
    truth = np.array([test.tasks[i].final_policy for i in known])
    p = pred[known]
    mean = dataset.policies[dataset.source == "final"].mean(axis=0)
    rel = m.relative_error(p, truth)
    absolute = m.absolute_error(p, truth)
    parts = m.error_by_group(p, truth)
    sq = m.squared_errors(p, truth, mean, engine.dmp)
    motion = m.motion_error(p, truth, engine.dmp)
    motion_clipped = m.motion_error(p, truth, engine.dmp, clipped=True)
    sim_p = engine.simulate(p, (0.0, dmc_dart.ROOM_HEIGHT))
    sim_t = engine.simulate(truth, (0.0, dmc_dart.ROOM_HEIGHT))
    pos_err, vel_err = m.release_errors(
        sim_p.release_pos, sim_p.release_vel, sim_t.release_pos, sim_t.release_vel
    )
    for j, i in enumerate(known):
        row["param_error"][i] = float(rel[j])
        row["param_error_abs"][i] = float(absolute[j])
        row["param_error_by_group"][i] = {g: float(parts[g][j]) for g in m.GROUPS}
        row["sq_error_by_group"][i] = {
            g: [float(sq[g]["pred"][j]), float(sq[g]["mean"][j])] for g in m.R2_GROUPS
        }
        row["motion_error"][i] = float(motion[j])
        row["motion_error_clipped"][i] = float(motion_clipped[j])
        row["release_pos_error_m"][i] = float(pos_err[j])
        row["release_vel_error"][i] = float(vel_err[j])
        first = _first_hit_policy(test, test.tasks[i], threshold)
        if first is not None:
            row["param_error_rollout"][i] = float(m.relative_error(p[j], first)[0])


def default_log(quiet: bool) -> Callable[[str], None]:
    if quiet:
        return lambda _msg: None
    return lambda msg: print(msg, file=sys.stderr, flush=True)


def figure4_n(sizes: Sequence[int]) -> int:
    return min(sizes, key=lambda n: (abs(n - FIGURE4_N), n))
