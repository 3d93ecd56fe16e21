"""`repro reproduce` and `repro report`: the paper's section 6 on the dart domain, with seeds.

`reproduce` reruns the experiments and leaves two things behind: the **recordings** it made (MCAP,
one file per learning run) plus an **evaluation file** (``evaluation.json``, the raw value of every
metric for every seed, training-set size, variant and held-out task), both in the recordings
folder; and a **report folder** (figures as PNG and SVG, ``metrics.json``, ``REPORT.md``).
`report` redraws the whole report folder from the recordings folder alone, without learning
anything again: `reproduce` itself ends by calling `report`, so the two can never disagree.

Stages (each timed, wall and CPU seconds; jobs run by an executor of `repro.executors`)
-------------------------------------------------------------------------------------
The study is a list of jobs with dependencies (`study_jobs`): a seed's held-out tasks start when
its training run has ended, its evaluations when both have, whatever the other seeds are doing,
so stages overlap and a stage's wall time spans its first job's start to its last job's end.
``startup``
    Start the workers (a process pool, start method "spawn": a fresh interpreter, no MuJoCo
    threads or open files inherited through ``fork``; or Ray's) and import everything once in
    each.
``train``
    For every seed, ``repro run`` on the training tasks (config ``experiment.n_tasks``, the
    paper's 60) with the config's initialisation rule (the paper's protocol, "nearest" by
    default): ``train-s<seed>.mcap``. Also with each other rule `repro run` offers
    (``train-<rule>-s<seed>.mcap``), only to report the chart structure each rule produces, since
    the paper's two charts may depend on how later tasks are initialised.
``test``
    The held-out tasks of each seed (``reproduce.n_test_tasks``, the paper's 15, drawn uniformly
    from the seed's "test" task stream, disjoint from the training stream), solved the way the
    training tasks were, so that each has a known good solution theta*: PoWER until the 5 cm
    threshold (``reproduce.theta_star``: "policy", the mean policy itself lands there; or
    "rollout", the first rollout does), each task initialised from the solution of the
    *nearest solved training task*
    (``test-s<seed>.mcap``). Initialising from training solutions, rather than from earlier test
    tasks, keeps theta* in the same throw family as the skill's training data: with warm starts the
    family a solution belongs to is inherited, and a theta* from another family would measure the
    family, not the skill. Separately, every held-out task is learned from the default policy
    (``test-scratch-s<seed>.mcap``, `repro run` with ``split="test"``, ``init="scratch"``): the
    figure 7 dashed line.
``evaluate``
    One job per (seed, variant, n), for n in ``reproduce.train_sizes``: fit the skill
    (`repro.fitting.fit_dataset`) on the first n training tasks, without ("plain") or with
    ("reuse") PoWER's trajectories reused (`repro.dataset.ReuseRules` from the config), predict a
    policy for every held-out task and measure: the relative error to theta* (figure 5); where the
    predicted policy's dart lands, before any learning (figure 6); the PoWER updates needed from
    the predicted policy to reach the threshold, capped at ``reproduce.improve_max_updates``
    (figure 7). Every learning on a held-out task, here and in ``test``, uses that task's own seed,
    so plain, reuse, warm-started and from-scratch learning meet identical random streams. The job
    (seed 0, plain, n = 5 or the nearest size) also records its learning,
    ``predicted-s0-n<n>.mcap``, for figure 4c.
``report``
    `report`: metrics, figures, REPORT.md, from the files above only.

Statistics: each curve point is the mean over seeds of the per-seed mean over held-out tasks, with
a 95 % t-interval over seeds (`t_interval`). Held-out tasks whose theta* was not found (PoWER did
not reach the threshold) are left out of the figure 5 average only; improvements that hit the
cap count as the cap (censored; the count is reported).

Files
-----
Recordings folder (``recordings/<name>/``, kept so that `report` can redraw everything):
``train-s<seed>.mcap``, ``train-<rule>-s<seed>.mcap``, ``test-s<seed>.mcap``,
``test-scratch-s<seed>.mcap``, ``predicted-s<seed>-n<n>.mcap`` (docs/RECORDING.md format) and
``evaluation.json``: the resolved config (TOML), seeds, rules, command line, worker count,
machine load, per-stage times, the SHA-256 of every recording (checked by `report`), and in
``results`` one row per (seed, variant, n) holding per held-out task: ``param_error`` (None when
the task has no theta*), ``distance_m``, ``hit`` (x, z), ``updates`` (capped), ``improved``
(reached the threshold within the cap), ``predicted_chart``; plus ``n_samples``, ``n_charts``.

Report folder: the figures (`FIGURES`), ``REPORT.md`` and ``metrics.json`` with

``param_error``, ``distance_before_learning_m``, ``updates_to_threshold``
    each ``{"plain": [...], "reuse": [...]}``, a list of ``{n, mean, ci_low, ci_high}``
    (relative error as a fraction, distance in metres, updates as a count; ``ci_*`` None with
    one seed);
``param_error_abs``, ``param_error_vs_first_rollout``, ``motion_error``
    the same curves for the measures beside figure 5 (repro.metrics): the absolute parameter
    error, the relative error against the first hitting rollout instead of theta*, and the
    relative error of the desired joint trajectory up to theta*'s release;
``release_state``
    ``{position_m, velocity_rel}``, each ``{"plain", "reuse"}`` curves: the dart's release
    position error (m) and relative release velocity error;
``param_error_by_group``, ``param_r2_by_group``
    per parameter group (lambda, g, weights; lambda, g, active and inactive weights), curves of
    each group's part of the relative error (a diagnostic) and of R^2, the share of the
    training solutions' variation around theta* that the skill predicts;
``updates_to_threshold_median``
    per variant, ``{n, median}`` over all held-out tasks of all seeds;
``updates_from_scratch``
    ``{mean, ci_low, ci_high, median, censored, n, cap}``, held-out tasks learned from the
    default policy (censored: runs that hit the cap, counted as the cap);
``n_charts``
    ``{per_seed, most_common, init_rule}``: charts of the skill fitted on each seed's whole
    training set (the protocol's rule);
``intrinsic_dimension``
    ``{per_seed (a list per chart), most_common}``;
``chart_structure``
    per rule, ``n_charts_per_seed`` and `chart_structure` of every seed;
``seeds``, ``elapsed_s``
    per stage ``{wall_s, cpu_s, cpu_per_wall}`` (CPU of all processes);
``counts``
    held-out tasks with a theta*, censored improvements, skills that could not be fitted.

Speed: one `repro.engine.Engine` per process with ``nthread=0`` (a batch of 20 rollouts run on two
threads inside one process was measured slower than on one), and processes over jobs, longest
jobs first.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from dmc_dart import geometry
from repro.commands import command, program
from repro.config import INIT_RULES, RunConfig, from_dict
from repro.metrics import GROUPS, R2_GROUPS, relative_error
from repro.paper import PAPER
from repro.progress import Bar

__all__ = [
    "EVALUATION_FILE",
    "PAPER",
    "VARIANTS",
    "METRICS",
    "ReproduceError",
    "reproduce",
    "report",
    "default_recordings_dir",
    "relative_error",
    "landing_distances",
    "updates_to_threshold",
    "t_interval",
    "curve",
    "compute_metrics",
    "chart_structure",
    "arm_points",
    "load_evaluation",
    "learn_and_record",
    "FIGURES",
    "train_name",
    "test_name",
    "scratch_name",
    "predicted_name",
]

EVALUATION_FILE = "evaluation.json"
EVALUATION_FORMAT = "repro-evaluation"
EVALUATION_VERSION = 2
VARIANTS = ("plain", "reuse")
"""Skill variants: "plain" (solved tasks' final policies) and "reuse" (plus PoWER's trajectory)."""
METRICS = ("param_error", "distance_before_learning_m", "updates_to_threshold")
"""metrics.json keys of the three curves (figures 5, 6 and 7)."""
FIGURE4_N = 5
"""Training-set size of figure 4c ("a total of five sample trajectories were presented")."""

FIGURES = {
    "fig2": "fig2_policy_vs_angle.png",
    "fig3": "fig3_isomap.png",
    "fig4": "fig4_arm_motion.png",
    "fig5": "fig5_param_error.png",
    "fig5b": "fig5b_motion_error.png",
    "fig6": "fig6_distance_before_learning.png",
    "fig7": "fig7_updates_to_threshold.png",
}
"""Figure files written by `report` (plus ``fig2_policy_vs_angle_<rule>.png`` per other rule)."""


class ReproduceError(ValueError):
    """A reproduction that cannot run or a recordings folder that cannot be reported (one line)."""


# ----------------------------------------------------------------------------------------------
# Metric functions (pure)


def landing_distances(hits, targets) -> np.ndarray:
    """Distance (m) between where each dart landed and its own target (figure 6).

    Parameters
    ----------
    hits, targets : array of shape (n, 2)
        Hit points and targets, (x, z) in metres, row by row.
    """
    h = np.atleast_2d(np.asarray(hits, dtype=float))
    t = np.atleast_2d(np.asarray(targets, dtype=float))
    if h.shape != t.shape or h.shape[1] != 2:
        raise ValueError(f"hits {h.shape} and targets {t.shape} must both be (n, 2)")
    return np.linalg.norm(h - t, axis=1)


def updates_to_threshold(updates, distances, threshold: float, cap: int) -> tuple[int, bool]:
    """PoWER updates performed before the first batch holding a rollout within `threshold`.

    This is the figure 7 count, as `repro.experiment.learn_task` counts it: batch ``k`` is
    executed after ``k`` policy updates, so a success in batch 0 (the starting policy's own batch)
    needs 0 updates.

    Parameters
    ----------
    updates : (R,) int array
        Batch (update) index of each rollout of one task.
    distances : (R,) float array
        Distance (m) of each rollout's hit to the target.
    threshold : float
        Success radius (m).
    cap : int
        Value returned when no rollout succeeded (learning stopped after `cap` updates).

    Returns
    -------
    (count, solved)
    """
    u = np.asarray(updates)
    d = np.asarray(distances, dtype=float)
    if u.shape != d.shape:
        raise ValueError("updates and distances must have the same length")
    ok = d <= threshold
    if not np.any(ok):
        return int(cap), False
    return int(u[ok].min()), True


def t_interval(values, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided Student-t confidence interval of the mean over `values` (seeds).

    NaN values are ignored. With fewer than two values the interval is undefined: (mean, nan,
    nan); with none, all three are nan.
    """
    from scipy import stats

    v = np.asarray(list(values), dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    m = float(v.mean())
    if v.size < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return m, m - half, m + half


def curve(per_seed: Mapping[int, Sequence[float]]) -> list[dict[str, float | None]]:
    """Curve points {n, mean, ci_low, ci_high} from per-seed values at each training-set size n."""
    out = []
    for n in sorted(per_seed):
        m, lo, hi = t_interval(per_seed[n])
        out.append({"n": int(n), "mean": _num(m), "ci_low": _num(lo), "ci_high": _num(hi)})
    return out


def _num(x) -> float | None:
    """A float for JSON, None for NaN/inf/None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _field_mean(field: str, row: dict) -> float:
    """Mean over the held-out tasks of one evaluation row's per-task `field` (None left out)."""
    return _nanmean(row[field])


def _group_part_mean(group: str, row: dict) -> float:
    """Mean over the held-out tasks of one group's part of the relative error."""
    return _nanmean([None if d is None else d[group] for d in row["param_error_by_group"]])


def _r2_of_row(group: str, row: dict) -> float:
    """R^2 of one parameter group over the held-out tasks of one evaluation row."""
    from repro.metrics import r_squared

    pairs = [d[group] for d in row["sq_error_by_group"] if d is not None]
    if not pairs:
        return math.nan
    return r_squared([a for a, _ in pairs], [b for _, b in pairs])


def _nanmean(values) -> float:
    v = np.asarray([np.nan if x is None else x for x in values], dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


# ----------------------------------------------------------------------------------------------
# File names


def default_recordings_dir(out_dir: str | os.PathLike) -> Path:
    """``recordings/<name of out_dir>``: where `reproduce` keeps its recordings by default."""
    return Path("recordings") / Path(out_dir).resolve().name


def train_name(seed: int, rule: str | None = None) -> str:
    """Training recording of one seed: the protocol's rule (None) or another rule's."""
    return f"train-s{seed}.mcap" if rule is None else f"train-{rule}-s{seed}.mcap"


def test_name(seed: int) -> str:
    return f"test-s{seed}.mcap"


def scratch_name(seed: int) -> str:
    return f"test-scratch-s{seed}.mcap"


def predicted_name(seed: int, n: int) -> str:
    return f"predicted-s{seed}-n{n}.mcap"


def _ours(name: str) -> bool:
    return name == EVALUATION_FILE or (
        name.endswith(".mcap") and name.startswith(("train-", "test-", "predicted-"))
    )


# ----------------------------------------------------------------------------------------------
# Per-process state of the workers


_ENGINE = None
_CACHE: dict[tuple, Any] = {}


def _engine():
    global _ENGINE
    if _ENGINE is None:
        from repro.engine import Engine

        _ENGINE = Engine(nthread=0)
    return _ENGINE


def _read(path: str | os.PathLike, trajectories: bool = False):
    """Reads a recording once per process (recordings are never modified after they are read)."""
    from repro.recording import read_recording

    st = os.stat(path)
    key = (str(Path(path).resolve()), st.st_mtime_ns, st.st_size, trajectories)
    if key not in _CACHE:
        if len(_CACHE) > 24:
            _CACHE.clear()
        _CACHE[key] = read_recording(path, load_trajectories=trajectories)
    return _CACHE[key]


def _with_experiment(config: RunConfig, **changes) -> RunConfig:
    return dataclasses.replace(
        config, experiment=dataclasses.replace(config.experiment, **changes)
    ).validate()


def _test_config(config: RunConfig, **changes) -> RunConfig:
    return _with_experiment(config, split="test", n_tasks=config.reproduce.n_test_tasks, **changes)


def _improve_config(config: RunConfig, **changes) -> RunConfig:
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
    targets: np.ndarray,
    seeds: Sequence[int],
    theta0s: np.ndarray,
    sources: Sequence[int],
    init_rule: str,
    path: str | os.PathLike | None,
    *,
    command_line: str = "",
    engine=None,
) -> list:
    """Learns each task from its own initial policy with PoWER and records it like `repro run`.

    `repro.experiment.run_experiment` chooses each initial policy among the run's own earlier
    tasks; here they are given (the nearest *training* solution, or a skill's prediction), which
    is the only difference. Each task learns with its own seed `seeds[i]`.

    Returns the `repro.experiment.TaskOutcome` of every task.
    """
    from repro.experiment import TaskRecorder, learn_task, open_writer

    engine = engine or _engine()
    writer = None
    if path is not None:
        writer = open_writer(
            path,
            config,
            root_seed,
            seeds,
            command_line=command_line,
            overwrite=True,
            provenance={"init": init_rule},
        )
    recorder = TaskRecorder(writer)
    outcomes = []
    try:
        for task_id, (target, seed, theta0, source) in enumerate(
            zip(targets, seeds, theta0s, sources, strict=True)
        ):
            outcome = learn_task(
                engine,
                target,
                np.asarray(theta0, dtype=float),
                config,
                np.random.default_rng(int(seed)),
                trajectories=writer is not None and config.recording.trajectories,
                on_batch=recorder.start(task_id, config.experiment.max_updates),
            )
            outcomes.append(outcome)
            recorder.finish(target, seed, init_rule, source, theta0, outcome)
        if writer is not None:
            writer.close()
            writer = None
    finally:
        if writer is not None:
            writer.abort()
    return outcomes


# ----------------------------------------------------------------------------------------------
# Jobs (module-level functions, so that "spawn" workers can run them)


def _job_warm() -> dict:
    t0 = time.process_time()
    import repro.dataset  # noqa: F401
    import repro.experiment  # noqa: F401
    import repro.fitting  # noqa: F401

    _engine()
    return {"cpu_s": time.process_time() - t0}


def _job_train(config: RunConfig, seed: int, path: str, command_line: str) -> dict:
    from repro.experiment import run_experiment

    t0 = time.process_time()
    summary = run_experiment(
        config, seed, path, force=True, quiet=True, command_line=command_line, engine=_engine()
    )
    return {"summary": summary, "cpu_s": time.process_time() - t0}


def _test_tasks(config: RunConfig, seed: int):
    from repro.experiment import task_targets

    return task_targets(seed, config.reproduce.n_test_tasks, "test")


def scratch_updates_job(config: RunConfig, seed: int) -> list[tuple[int, bool]]:
    """Figure 7's from-scratch count of every held-out task of one seed, without recording.

    The same learning as the ``test-scratch`` recordings of `reproduce` (same targets, seeds,
    default policy and cap): (updates to the threshold, solved) per task.
    """
    from repro.dmp import default_policy
    from repro.experiment import learn_task

    cfg = _improve_config(config, init="scratch")
    targets, seeds = _test_tasks(cfg, seed)
    theta0 = default_policy(cfg.policy.lambda0, cfg.policy.g0)
    out = []
    for target, s in zip(targets, seeds, strict=True):
        o = learn_task(_engine(), target, theta0, cfg, np.random.default_rng(s))
        out.append((int(o.updates_used), bool(o.solved)))
    return out


def _job_test(config: RunConfig, seed: int, train_path: str, path: str, command_line: str) -> dict:
    """Held-out tasks of one seed, each from the nearest solved training task's solution."""
    from repro.experiment import initial_policy

    t0 = time.process_time()
    train = _read(train_path)
    solved = [
        (t.task_id, np.array([t.target_x, t.target_z]), t.final_policy)
        for t in train.tasks
        if t.solved
    ]
    targets, seeds = _test_tasks(config, seed)
    theta0s, sources = [], []
    for x in targets:
        theta0, source = initial_policy("nearest", x, solved, config)
        theta0s.append(theta0)
        sources.append(source)
    outcomes = learn_and_record(
        _theta_star_config(config),
        seed,
        targets,
        seeds,
        np.array(theta0s),
        sources,
        "nearest-training-task",
        path,
        command_line=command_line,
    )
    return {
        "solved": int(sum(o.solved for o in outcomes)),
        "cpu_s": time.process_time() - t0,
    }


def _job_evaluate(
    config: RunConfig,
    seed: int,
    variant: str,
    n: int,
    train_path: str,
    test_path: str,
    record_path: str | None,
    command_line: str,
) -> dict:
    """Fits the skill on the first n training tasks and measures it on the held-out tasks."""
    from repro.dataset import ReuseRules, training_set
    from repro.experiment import learn_task
    from repro.fitting import fit_dataset

    t0 = time.process_time()
    train = _read(train_path)
    test = _read(test_path)
    targets = np.array([[t.target_x, t.target_z] for t in test.tasks])
    seeds = [int(t.seed) for t in test.tasks]
    rp = config.reproduce
    reuse = (
        None
        if variant == "plain"
        else ReuseRules(
            source=rp.reuse_source, solved_only=True, max_per_task=rp.reuse_max_per_task
        )
    )
    dataset = training_set([train], max_tasks=n, reuse=reuse)
    k = len(test.tasks)
    per_task = (
        "param_error",
        "param_error_rollout",
        "param_error_abs",
        "param_error_by_group",
        "sq_error_by_group",
        "motion_error",
        "release_pos_error_m",
        "release_vel_error",
        "distance_m",
        "hit",
        "updates",
        "improved",
        "predicted_chart",
    )
    row: dict[str, Any] = {
        "seed": seed,
        "variant": variant,
        "n": n,
        "n_solved_train": int(dataset.report["solved"]),
        "n_samples": len(dataset),
        "n_charts": None,
        **{key: [None] * k for key in per_task},
        "note": "",
    }
    n_final = int(np.sum(dataset.source == "final"))
    if n_final < 2:
        row["note"] = f"only {n_final} solved training tasks: no skill"
        row["cpu_s"] = time.process_time() - t0
        return row
    skill, analysis = fit_dataset(dataset, config=config)
    pred = skill.predict(targets)
    row["n_charts"] = int(analysis.n_charts)
    row["predicted_chart"] = [int(c) for c in skill.predict_chart(targets)]
    engine = _engine()
    _policy_measures(row, pred, test, dataset, engine, config.experiment.threshold)
    result = engine.simulate(pred, targets[0])  # hit points do not depend on the target
    row["distance_m"] = landing_distances(result.hits, targets).tolist()
    row["hit"] = result.hits.tolist()
    improve = _improve_config(config)
    if record_path is not None:
        outcomes = learn_and_record(
            improve,
            seed,
            targets,
            seeds,
            pred,
            [-1] * k,
            f"predicted-{variant}-n{n}",
            record_path,
            command_line=command_line,
            engine=engine,
        )
    else:
        outcomes = [
            learn_task(engine, targets[i], pred[i], improve, np.random.default_rng(seeds[i]))
            for i in range(k)
        ]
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


def _policy_measures(row: dict, pred, test, dataset, engine, threshold: float) -> None:
    """Figure 5's error and the measures beside it (`repro.metrics`), into `row` per task."""
    from repro import metrics as m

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
        row["release_pos_error_m"][i] = float(pos_err[j])
        row["release_vel_error"][i] = float(vel_err[j])
        first = _first_hit_policy(test, test.tasks[i], threshold)
        if first is not None:
            row["param_error_rollout"][i] = float(m.relative_error(p[j], first)[0])


# ----------------------------------------------------------------------------------------------
# The study as jobs (run by an executor of repro.executors)


def _stage_entry(wall: float, cpu: float) -> dict[str, float]:
    wall = max(wall, 1e-6)
    return {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "cpu_per_wall": round(cpu / wall, 2)}


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _log_default(quiet: bool) -> Callable[[str], None]:
    if quiet:
        return lambda _msg: None
    return lambda msg: print(msg, file=sys.stderr, flush=True)


def _figure4_n(sizes: Sequence[int]) -> int:
    return min(sizes, key=lambda n: (abs(n - FIGURE4_N), n))


@dataclasses.dataclass
class Study:
    """One section-6 study, ready to run: what `prepare_study` checked, `study_jobs` runs and
    `finish_study` writes up."""

    config: RunConfig
    seeds: list[int]
    out_dir: Path
    rec_dir: Path
    variants: tuple[str, ...]
    rules_other: list[str]
    command_line: str = ""
    write_report: bool = True
    log: Callable[[str], None] = print
    prefix: str = ""
    """Prefix of its job keys (unique among the studies run together: a sweep's cells)."""
    label: str = ""
    """Prefix of its job labels in messages (a sweep's cell)."""
    comparisons: bool = True
    """Also run `repro.comparisons` (other skill methods, active selection)."""


def prepare_study(
    config: RunConfig,
    seeds: int | Sequence[int],
    out_dir: str | os.PathLike,
    recordings_dir: str | os.PathLike | None = None,
    *,
    force: bool = False,
    command_line: str = "",
    log: Callable[[str], None] = print,
    variants: Sequence[str] = VARIANTS,
    other_rules: bool = True,
    write_report: bool = True,
    keep: Iterable[str] = (),
    comparisons: bool = True,
) -> Study:
    """Checks the arguments and clears the recordings folder (except the names in `keep`)."""
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list or any(s < 0 for s in seed_list) or len(set(seed_list)) != len(seed_list):
        raise ReproduceError(f"seeds must be a positive count or distinct seeds >= 0, got {seeds}")
    if not variants or any(v not in VARIANTS for v in variants):
        raise ReproduceError(f"variants must be among {', '.join(VARIANTS)}, got {variants}")
    config = config.validate()
    rec_dir = (
        Path(recordings_dir) if recordings_dir is not None else default_recordings_dir(out_dir)
    )
    rec_dir.mkdir(parents=True, exist_ok=True)
    kept = set(keep)
    existing = sorted(p.name for p in rec_dir.iterdir() if _ours(p.name) and p.name not in kept)
    if existing and not force:
        raise ReproduceError(
            f"{rec_dir} already holds a reproduction ({existing[0]}, ...); pass --force to "
            f"replace it, or `{command('repro', 'report', rec_dir, '--out', out_dir, '--force')}` "
            "to redraw its report"
        )
    for name in existing:
        (rec_dir / name).unlink()
    rule = config.experiment.init
    return Study(
        config=config,
        seeds=seed_list,
        out_dir=Path(out_dir),
        rec_dir=rec_dir,
        variants=tuple(variants),
        rules_other=[r for r in INIT_RULES if r != rule] if other_rules else [],
        command_line=command_line,
        write_report=write_report,
        log=log,
        comparisons=comparisons,
    )


def study_jobs(study: Study) -> list:
    """The study's jobs (`repro.executors.Job`), in an order that runs the longest first:
    per seed, the training runs; the held-out tasks (which read the training run); the
    evaluation of every (variant, n) (which reads both)."""
    from repro.executors import FileRef, Job

    config, cl, folder, p = study.config, study.command_line, str(study.rec_dir), study.prefix
    rule = config.experiment.init
    sizes = list(config.reproduce.train_sizes)
    n_fig4 = _figure4_n(sizes)

    def job(key, what, stage, fn, args, needs=(), inputs=(), outputs=()):
        return Job(p + key, study.label + what, stage, fn, args, folder, needs, inputs, outputs)

    jobs = []
    args: tuple
    for r in study.rules_other:  # the slower rules first
        # Only their tasks are read (chart structure, figure 2): no joint trajectories.
        cfg_r = dataclasses.replace(
            _with_experiment(config, init=r),
            recording=dataclasses.replace(config.recording, trajectories=False),
        )
        for s in study.seeds:
            name = train_name(s, r)
            args = (cfg_r, s, FileRef(name), cl)
            jobs.append(
                job(name[:-5], f"seed {s}, train ({r})", "train", _job_train, args, (), (), (name,))
            )
    for s in study.seeds:
        name = train_name(s)
        args = (config, s, FileRef(name), cl)
        jobs.append(
            job(name[:-5], f"seed {s}, train ({rule})", "train", _job_train, args, (), (), (name,))
        )
    scratch_cfg = _improve_config(config, init="scratch")
    for s in study.seeds:
        name = scratch_name(s)
        args = (scratch_cfg, s, FileRef(name), cl)
        jobs.append(
            job(name[:-5], f"seed {s}, test (scratch)", "test", _job_train, args, (), (), (name,))
        )
        tr, te = train_name(s), test_name(s)
        args = (config, s, FileRef(tr), FileRef(te), cl)
        jobs.append(
            job(te[:-5], f"seed {s}, test", "test", _job_test, args, (p + tr[:-5],), (tr,), (te,))
        )
    for s in study.seeds:
        tr, te = train_name(s), test_name(s)
        for variant in study.variants:
            for n in sorted(sizes, reverse=True):
                rec = (
                    predicted_name(s, n)
                    if (s == study.seeds[0] and variant == "plain" and n == n_fig4)
                    else None
                )
                args = (
                    config,
                    s,
                    variant,
                    n,
                    FileRef(tr),
                    FileRef(te),
                    None if rec is None else FileRef(rec),
                    cl,
                )
                jobs.append(
                    job(
                        f"evaluate-s{s}-{variant}-n{n}",
                        f"seed {s}, evaluate ({variant}, n = {n})",
                        "evaluate",
                        _job_evaluate,
                        args,
                        (p + tr[:-5], p + te[:-5]),
                        (tr, te),
                        () if rec is None else (rec,),
                    )
                )
    if study.comparisons:  # beyond the paper: extra evaluations on the same tasks
        from repro import comparisons

        jobs.extend(comparisons.study_jobs(study, job))
    return jobs


def stage_times(jobs: Sequence, results: Mapping[str, Any]) -> dict[str, dict[str, float]]:
    """Per stage: wall s from its first job's start to its last job's end (stages overlap when
    an executor starts a seed's evaluation before other seeds' training ends), CPU s of its jobs."""
    out = {}
    for stage in ("train", "test", "evaluate", "train_active", "evaluate_beyond"):
        rs = [results[j.key] for j in jobs if j.stage == stage]
        if rs:
            wall = max(r.end for r in rs) - min(r.start for r in rs)
            out[stage] = _stage_entry(wall, sum(float(r.value.get("cpu_s", 0.0)) for r in rs))
    return out


_STAGE_UNITS = {
    "train": "runs",
    "test": "runs",
    "evaluate": "fitted skills",
    "train_active": "runs",
    "evaluate_beyond": "fitted skills",
}


@contextlib.contextmanager
def _stage_bars(jobs: Sequence, *, quiet: bool, tty: bool | None):
    """A progress bar per stage (`repro.progress.Bar`: tqdm on a terminal, plain lines
    otherwise, nothing when quiet), advanced as each job ends in whichever worker ran it;
    yields the callback ``advance(job)``."""
    totals = Counter(j.stage for j in jobs)
    with contextlib.ExitStack() as stack:
        bars = {
            stage: stack.enter_context(
                Bar(stage, n, unit=_STAGE_UNITS.get(stage, "jobs"), quiet=quiet, tty=tty)
            )
            for stage, n in totals.items()
            if stage in _STAGE_UNITS
        }

        def advance(job) -> None:
            if job.stage in bars:
                bars[job.stage].update(1)

        yield advance


def _stage_logger(jobs: Sequence, results: dict, log: Callable[[str], None]) -> Callable:
    """An `Executor.run` callback that keeps each result and logs a line when a stage ends."""
    left = Counter(j.stage for j in jobs)

    def on_done(job, result) -> None:
        results[job.key] = result
        left[job.stage] -= 1
        if left[job.stage]:
            return
        mine = [j for j in jobs if j.stage == job.stage]
        t = stage_times(mine, results)[job.stage]
        if job.stage == "train":
            bad = sum(
                results[j.key].value["summary"]["tasks"] - results[j.key].value["summary"]["solved"]
                for j in mine
            )
            n_tasks = mine[0].args[0].experiment.n_tasks
            what = f"{len(mine)} runs of {n_tasks} tasks, {bad} unsolved"
        elif job.stage == "test":
            what = "held-out tasks, warm and scratch"
        elif job.stage == "train_active":
            what = f"{len(mine)} actively chosen runs"
        else:
            what = f"{len(mine)} fitted skills"
        log(f"  {job.stage:<9} {t['wall_s']:6.1f} s wall, {t['cpu_s']:6.1f} s CPU: {what}")

    return on_done


def finish_study(
    study: Study,
    jobs: Sequence,
    results: Mapping[str, Any],
    *,
    startup: dict[str, float],
    total_wall: float,
    executor: str,
    workers: int,
    load_at_start: float | None = None,
) -> dict:
    """Writes evaluation.json and the report of a study whose jobs have all run."""
    from repro.safeio import write_text

    config, seed_list, rec_dir, log = study.config, study.seeds, study.rec_dir, study.log
    stages: dict[str, dict[str, float]] = {"startup": startup, **stage_times(jobs, results)}
    rows = [dict(results[j.key].value) for j in jobs if j.stage == "evaluate"]
    stages["total"] = _stage_entry(total_wall, sum(v["cpu_s"] for v in stages.values()))
    sizes = list(config.reproduce.train_sizes)
    n_fig4 = _figure4_n(sizes)
    rows.sort(key=lambda r: (seed_list.index(r["seed"]), VARIANTS.index(r["variant"]), r["n"]))
    files = sorted(p.name for p in rec_dir.iterdir() if p.suffix == ".mcap" and _ours(p.name))
    evaluation = {
        "format": EVALUATION_FORMAT,
        "format_version": EVALUATION_VERSION,
        "config_toml": config.to_toml(),
        "seeds": seed_list,
        "init_rule": config.experiment.init,
        "other_rules": study.rules_other,
        "variants": list(study.variants),
        "workers": workers,
        "executor": executor,
        "machine": {"cpus": os.cpu_count(), "load_average_1min_at_start": load_at_start},
        "command_line": study.command_line,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "figure4": {
            "seed": seed_list[0],
            "n": n_fig4,
            "recording": predicted_name(seed_list[0], n_fig4),
        },
        "recordings": {name: _sha256(rec_dir / name) for name in files},
        "elapsed_s": stages,
        "results": [{k: v for k, v in r.items() if k != "cpu_s"} for r in rows],
    }
    if study.comparisons:
        from repro import comparisons

        evaluation.update(comparisons.collect(study, jobs, results))
    write_text(rec_dir / EVALUATION_FILE, json.dumps(evaluation, indent=1, allow_nan=False))
    t0 = time.perf_counter()
    out_dir = study.out_dir
    if study.write_report:
        metrics = report(rec_dir, out_dir, log=lambda _m: None)
    else:
        metrics, _ = compute_metrics(load_evaluation(rec_dir), rec_dir)
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        write_text(
            Path(out_dir) / "metrics.json", json.dumps(metrics, indent=1, allow_nan=False) + "\n"
        )
    log(f"  report    {time.perf_counter() - t0:6.1f} s wall (figures, metrics.json, REPORT.md)")
    log(f"  total     {total_wall + time.perf_counter() - t0:6.1f} s wall; report in {out_dir}")
    return metrics


def reproduce(
    config: RunConfig,
    seeds: int | Sequence[int] = 5,
    out_dir: str | os.PathLike = "reports/paper",
    recordings_dir: str | os.PathLike | None = None,
    *,
    workers: int = 2,
    executor: str | None = None,
    address: str | None = None,
    force: bool = False,
    quiet: bool = False,
    command_line: str = "",
    log: Callable[[str], None] | None = None,
    variants: Sequence[str] = VARIANTS,
    other_rules: bool = True,
    write_report: bool = True,
    progress_tty: bool | None = None,
    comparisons: bool = True,
) -> dict:
    """Reruns the paper's experiments and writes the report (see the module docstring).

    Parameters
    ----------
    config : RunConfig
        E.g. ``load_config("paper")``.
    seeds : int or sequence of int
        Root seeds; an int k means seeds 0..k-1.
    out_dir : path
        Report folder: figures, ``metrics.json``, ``REPORT.md`` (created if missing).
    recordings_dir : path, optional
        Where recordings and ``evaluation.json`` go; default `default_recordings_dir(out_dir)`.
    workers : int
        Worker processes, or CPUs of a local Ray instance (1 with no `executor`: everything in
        this process).
    executor : str, optional
        "process", "inline" or "ray" (`repro.executors`); default "ray" with an `address`,
        else "inline" for one worker, else "process".
    address : str, optional
        The Ray cluster to run on (``auto``, ``host:port``); default RAY_ADDRESS, else a local
        instance.
    force : bool
        Replace the recordings of an earlier reproduction in `recordings_dir`.
    quiet : bool
        No progress lines on stderr.
    command_line : str
        Recorded as provenance.
    log : callable, optional
        Receives the progress lines instead of stderr.
    variants : sequence of str
        Skill variants to evaluate (default both; the ablation uses "plain" only).
    other_rules : bool
        Also learn the training tasks under the other initialisation rules (for the chart
        structure each rule produces; the ablation leaves them out).
    write_report : bool
        Write figures and REPORT.md (False: only ``metrics.json``, for the ablation).
    progress_tty : bool, optional
        Live progress bars (True) or plain lines (False) on stderr for the train, test and
        evaluate stages; default: bars when stderr is a terminal. Nothing when `quiet`.
    comparisons : bool
        Also run `repro.comparisons` (other skill methods, active selection; config
        ``reproduce.methods`` and ``reproduce.compare_selection``); the ablation leaves them out.

    Returns
    -------
    dict
        The metrics (the content of ``metrics.json``).

    Raises
    ------
    ReproduceError
        Bad seeds or workers, or an earlier reproduction in the way without `force`.
    repro.executors.JobFailed
        A job raised or its worker died (the message names the seed and the stage).
    """
    from repro.executors import make_executor

    if workers < 1:
        raise ReproduceError(f"workers must be >= 1, got {workers}")
    log = log or _log_default(quiet)
    default = "ray" if address else "inline" if workers == 1 else "process"
    ex = make_executor(executor or default, workers, address)
    study = prepare_study(
        config,
        seeds,
        out_dir,
        recordings_dir,
        force=force,
        command_line=command_line,
        log=log,
        variants=variants,
        other_rules=other_rules,
        write_report=write_report,
        comparisons=comparisons,
    )
    config = study.config
    log(
        f"reproduce: {len(study.seeds)} seed(s), {config.experiment.n_tasks} training tasks "
        f"({config.experiment.init}), {config.reproduce.n_test_tasks} held-out tasks, sizes "
        f"{list(config.reproduce.train_sizes)}, executor {ex.name}; recordings in {study.rec_dir}"
    )
    load_at_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    jobs = study_jobs(study)
    results: dict[str, Any] = {}
    t_start = time.perf_counter()
    with ex:
        c0 = time.process_time()
        cpu = ex.start() + time.process_time() - c0
        wall = time.perf_counter() - t_start
        startup = _stage_entry(wall, cpu)
        log(f"  startup   {wall:6.1f} s wall, {cpu:6.1f} s CPU ({ex.workers} worker(s))")
        with _stage_bars(jobs, quiet=quiet, tty=progress_tty) as advance:
            logged = _stage_logger(jobs, results, log)

            def on_done(job, result) -> None:
                advance(job)
                logged(job, result)

            ex.run(jobs, on_done)
    return finish_study(
        study,
        jobs,
        results,
        startup=startup,
        total_wall=time.perf_counter() - t_start,
        executor=ex.name,
        workers=ex.workers,
        load_at_start=load_at_start,
    )


# ----------------------------------------------------------------------------------------------
# Reading a reproduction back


def load_evaluation(recording_dir: str | os.PathLike, *, check_hashes: bool = True) -> dict:
    """The evaluation file of a recordings folder, checked against the recordings it names."""
    rec_dir = Path(recording_dir)
    path = rec_dir / EVALUATION_FILE
    if not path.is_file():
        raise ReproduceError(
            f"{rec_dir} holds no {EVALUATION_FILE}: run `{program()} reproduce` first"
        )
    try:
        ev = json.loads(path.read_text())
    except ValueError as exc:
        raise ReproduceError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(ev, dict) or ev.get("format") != EVALUATION_FORMAT:
        raise ReproduceError(f"{path} is not a {EVALUATION_FORMAT} file")
    if ev.get("format_version") != EVALUATION_VERSION:
        raise ReproduceError(
            f"{path} has format version {ev.get('format_version')!r}, expected {EVALUATION_VERSION}"
        )
    if check_hashes:
        for name, digest in ev["recordings"].items():
            p = rec_dir / name
            if not p.is_file():
                raise ReproduceError(f"{p} is missing (named by {EVALUATION_FILE})")
            if _sha256(p) != digest:
                raise ReproduceError(f"{p} changed since {EVALUATION_FILE} was written")
    return ev


def chart_structure(recording, n_neighbors: int | None = None, n_grid: int = 2001) -> dict:
    """Charts of the skill fitted on all solved tasks of one training recording.

    Returns a JSON-able dict: number of charts, per chart its size, intrinsic dimension, target
    angle and x ranges, throw family (sign of g), and where along the target surface the skill's
    classifier switches chart (``boundaries``: arc length u, point (x, z) and angle).
    """
    from repro.charts import DEFAULT_N_NEIGHBORS
    from repro.dataset import training_set
    from repro.fitting import chart_report, fit_dataset, recording_config

    dataset = training_set([recording])
    out: dict[str, Any] = {
        "tasks": int(dataset.report["tasks"]),
        "solved": int(dataset.report["solved"]),
    }
    if len(dataset) < 2:
        out.update(n_charts=None, charts=[], boundaries=[], note="fewer than 2 solved tasks")
        return out
    skill, analysis = fit_dataset(
        dataset, n_neighbors or DEFAULT_N_NEIGHBORS, recording_config([recording])
    )
    charts = chart_report(analysis, dataset)
    for c, entry in zip(range(analysis.n_charts), charts, strict=True):
        m = analysis.labels == c
        entry["left_of_arm"] = int(np.sum(dataset.tasks[m, 0] < dmc_dart.BASE_POSITION[0]))
        entry["right_of_arm"] = int(np.sum(dataset.tasks[m, 0] >= dmc_dart.BASE_POSITION[0]))
    u = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, n_grid)
    pts = dmc_dart.surface_point(u)
    lab = skill.predict_chart(pts)
    boundaries = []
    for i in np.flatnonzero(lab[1:] != lab[:-1]):
        um = 0.5 * (u[i] + u[i + 1])
        p = dmc_dart.surface_point(um)
        boundaries.append(
            {
                "u": float(um),
                "x": float(p[0]),
                "z": float(p[1]),
                "angle": float(dmc_dart.target_angle(p)),
                "from_chart": int(lab[i]),
                "to_chart": int(lab[i + 1]),
            }
        )
    out.update(
        n_charts=int(analysis.n_charts),
        n_neighbors=int(analysis.n_neighbors),
        sizes=[int(s) for s in analysis.sizes],
        charts=charts,
        boundaries=boundaries,
    )
    return out


def _scratch_updates(recording, threshold: float, cap: int) -> list[tuple[int, bool]]:
    """Figure 7's from-scratch count of every task of a recording, from its rollouts."""
    table = recording.rollouts
    out = []
    for t in recording.tasks:
        rows = slice(t.first_rollout, t.last_rollout + 1)
        out.append(updates_to_threshold(table.update[rows], table.distances[rows], threshold, cap))
    return out


def compute_metrics(evaluation: dict, recording_dir: str | os.PathLike) -> tuple[dict, dict]:
    """metrics.json (first) and the extra material REPORT.md and the figures need (second).

    Reads only the evaluation file's values and the recordings it names.
    """
    rec_dir = Path(recording_dir)
    config = from_dict(tomllib.loads(evaluation["config_toml"]))
    seeds = evaluation["seeds"]
    rows = evaluation["results"]
    sizes = sorted({r["n"] for r in rows})
    variants = [v for v in VARIANTS if v in evaluation.get("variants", VARIANTS)]
    per_task_key = {
        "param_error": "param_error",
        "distance_before_learning_m": "distance_m",
        "updates_to_threshold": "updates",
        "param_error_abs": "param_error_abs",
        "param_error_vs_first_rollout": "param_error_rollout",
        "motion_error": "motion_error",
    }
    metrics: dict[str, Any] = {}
    per_seed_values: dict[str, dict[str, dict[int, list[float]]]] = {}

    def curves(value: Callable[[dict], float]) -> tuple[dict, dict]:
        out, raw = {}, {}
        for variant in variants:
            by_n: dict[int, list[float]] = {n: [] for n in sizes}
            for r in rows:
                if r["variant"] == variant:
                    by_n[r["n"]].append(value(r))
            out[variant] = curve(by_n)
            raw[variant] = by_n
        return out, raw

    for key, field in per_task_key.items():
        metrics[key], per_seed_values[key] = curves(partial(_field_mean, field))
    metrics["release_state"] = {
        "position_m": curves(partial(_field_mean, "release_pos_error_m"))[0],
        "velocity_rel": curves(partial(_field_mean, "release_vel_error"))[0],
    }
    metrics["param_error_by_group"] = {g: curves(partial(_group_part_mean, g))[0] for g in GROUPS}
    metrics["updates_to_threshold_median"] = {
        v: [
            {
                "n": n,
                "median": _num(
                    np.median(
                        [
                            u
                            for r in rows
                            if r["variant"] == v and r["n"] == n
                            for u in r["updates"]
                            if u is not None
                        ]
                        or [np.nan]
                    )
                ),
            }
            for n in sizes
        ]
        for v in variants
    }
    metrics["param_r2_by_group"] = {g: curves(partial(_r2_of_row, g))[0] for g in R2_GROUPS}

    threshold = config.experiment.threshold
    scratch_seed_means: list[float] = []
    scratch_all: list[int] = []
    scratch_censored = 0
    for s in seeds:
        counts = _scratch_updates(
            _read(rec_dir / scratch_name(s)), threshold, config.reproduce.improve_max_updates
        )
        scratch_all.extend(c for c, _ in counts)
        scratch_censored += sum(1 for _, ok in counts if not ok)
        scratch_seed_means.append(float(np.mean([c for c, _ in counts])))
    m, lo, hi = t_interval(scratch_seed_means)
    metrics["updates_from_scratch"] = {
        "mean": _num(m),
        "ci_low": _num(lo),
        "ci_high": _num(hi),
        "median": _num(np.median(scratch_all)) if scratch_all else None,
        "censored": int(scratch_censored),
        "n": len(scratch_all),
        "cap": int(config.reproduce.improve_max_updates),
    }

    structure: dict[str, list[dict]] = {}
    rules = [evaluation["init_rule"], *evaluation["other_rules"]]
    for rule in rules:
        structure[rule] = []
        for s in seeds:
            name = train_name(s, None if rule == evaluation["init_rule"] else rule)
            structure[rule].append({"seed": s, **chart_structure(_read(rec_dir / name))})
    main = structure[evaluation["init_rule"]]
    n_charts = [c["n_charts"] for c in main]
    dims = [[ch["intrinsic_dimension"] for ch in c["charts"]] for c in main]
    flat_dims = [d for ds in dims for d in ds if d is not None]
    metrics["n_charts"] = {
        "per_seed": n_charts,
        "most_common": _mode(n_charts),
        "init_rule": evaluation["init_rule"],
    }
    metrics["intrinsic_dimension"] = {"per_seed": dims, "most_common": _mode(flat_dims)}
    metrics["chart_structure"] = {
        rule: {
            "n_charts_per_seed": [c["n_charts"] for c in structure[rule]],
            "per_seed": structure[rule],
        }
        for rule in rules
    }
    metrics["seeds"] = list(seeds)
    metrics["elapsed_s"] = evaluation["elapsed_s"]
    from repro.comparisons import comparison_metrics

    metrics.update(comparison_metrics(evaluation))  # "methods", "selection" (beyond the paper)

    # Counts behind the averages (what was left out or censored).
    k_test = config.reproduce.n_test_tasks
    test_solved = []
    solution_gap = []
    moved, moved_updates, moved_norm = [], [], []
    for s in seeds:
        test = _read(rec_dir / test_name(s))
        scratch = _read(rec_dir / scratch_name(s))
        test_solved.append(sum(t.solved for t in test.tasks))
        for t in test.tasks:
            if t.solved:
                moved.append(float(relative_error(t.initial_policy, t.final_policy)[0]))
                moved_updates.append(int(test.rollouts.update[t.last_rollout]))
                moved_norm.append(float(np.linalg.norm(t.final_policy)))
        for a, b in zip(test.tasks, scratch.tasks, strict=True):
            if a.solved and b.solved:
                solution_gap.append(
                    {
                        "rel": float(relative_error(b.final_policy, a.final_policy)[0]),
                        "same_family": bool(
                            np.sign(a.final_policy[1]) == np.sign(b.final_policy[1])
                        ),
                    }
                )
    censored = {
        v: sum(1 for r in rows if r["variant"] == v for ok in r["improved"] if ok is False)
        for v in variants
    }
    metrics["counts"] = {
        "test_tasks_per_seed": k_test,
        "test_tasks_with_known_solution": int(sum(test_solved)),
        "test_tasks_total": k_test * len(seeds),
        "improvements_censored_at_cap": censored,
        "improvements_total": {
            v: sum(len(r["updates"]) for r in rows if r["variant"] == v) for v in variants
        },
        "improve_cap": config.reproduce.improve_max_updates,
        "scratch_censored_at_cap": scratch_censored,
        "scratch_cap": config.reproduce.improve_max_updates,
        "skills_not_fitted": sum(1 for r in rows if r["n_charts"] is None),
    }
    samples = {
        v: {
            n: float(np.mean([r["n_samples"] for r in rows if r["variant"] == v and r["n"] == n]))
            for n in sizes
        }
        for v in variants
    }
    extra = {
        "config": config,
        "sizes": sizes,
        "per_seed": per_seed_values,
        "scratch_all": scratch_all,
        "structure": structure,
        "solution_gap": solution_gap,
        "theta_star_moved": moved,
        "theta_star_updates": moved_updates,
        "theta_star_norm": moved_norm,
        "elbow_range": _joint_range(_read(rec_dir / train_name(seeds[0])), "elbow"),
        "train_g": [
            float(t.final_policy[1])
            for s in seeds
            for t in _read(rec_dir / train_name(s)).tasks
            if t.solved
        ],
        "samples": samples,
        "eval_n_charts": {
            v: {
                n: [r["n_charts"] for r in rows if r["variant"] == v and r["n"] == n] for n in sizes
            }
            for v in variants
        },
    }
    return metrics, extra


def _joint_range(recording, joint: str) -> tuple[float, float]:
    """A joint's range (rad) in the MJCF the recording carries."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(recording.attachments["dart.xml"].decode())
    lo, hi = model.jnt_range[model.joint(joint).id]
    return float(lo), float(hi)


def _mode(values):
    vals = [v for v in values if v is not None]
    if not vals:
        return None
    counts = Counter(vals)
    best = max(counts.values())
    return min(v for v, c in counts.items() if c == best)


# ----------------------------------------------------------------------------------------------
# Geometry for figure 4


def arm_points(mjcf_xml: str, joint_traj) -> np.ndarray:
    """Positions (T, 4, 2) of the shoulder, elbow, wrist and hand, (x, z), for joint angles (T, 3).

    `dmc_dart.geometry.forward_kinematics` on the arm of the MJCF the recording carries (its
    ``dart.xml`` attachment), so the drawing uses the recorded arm, whatever its link lengths.
    """
    q = np.atleast_2d(np.asarray(joint_traj, dtype=float))
    if q.ndim != 2 or q.shape[1] != len(dmc_dart.JOINTS):
        raise ValueError(f"joint trajectory must be (T, {len(dmc_dart.JOINTS)}), got {q.shape}")
    return geometry.forward_kinematics(q, geometry.arm_geometry(mjcf_xml))


def _throw(recording, task, row: int | None = None):
    """The arm motion and flight of one rollout (default: the task's final policy's rollout)."""
    from repro.figures import ArmThrow

    table = recording.rollouts
    rows = np.arange(task.first_rollout, task.last_rollout + 1)
    if row is None:
        same = np.flatnonzero(np.all(table.thetas[rows] == task.final_policy, axis=1))
        row = int(rows[same[0]]) if same.size else int(rows[np.argmin(table.distances[rows])])
    xml = recording.attachments["dart.xml"].decode()
    gravity = geometry.gravity_of(xml)
    pos, vel = table.release_pos[row][None], table.release_vel[row][None]
    _, _, flight_time = geometry.ballistic_hit(pos, vel, gravity)
    return ArmThrow(
        arm=arm_points(xml, table.joint_traj(row)),
        flight=geometry.flight_path(pos, vel, flight_time, n_points=60, gravity=gravity)[0],
        target=np.array([task.target_x, task.target_z]),
        hit=table.hits[row].copy(),
        distance=float(table.distances[row]),
        update=int(table.update[row]),
    )


def _nearest_task(tasks, point):
    d = [math.hypot(t.target_x - point[0], t.target_z - point[1]) for t in tasks]
    return tasks[int(np.argmin(d))]


# ----------------------------------------------------------------------------------------------
# The report


def report(
    recording_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Redraws every figure, ``metrics.json`` and ``REPORT.md`` from a reproduction's files.

    Reads only ``evaluation.json`` and the recordings of `recording_dir` (checked against the
    SHA-256 digests the evaluation file holds); learns nothing.

    Returns
    -------
    dict
        The metrics written to ``metrics.json``.
    """
    from repro import figures, safeio
    from repro.dataset import training_set
    from repro.fitting import fit_dataset, recording_config

    log = log or _log_default(False)
    rec_dir = Path(recording_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    evaluation = load_evaluation(rec_dir)
    metrics, extra = compute_metrics(evaluation, rec_dir)
    seed0 = evaluation["seeds"][0]
    config: RunConfig = extra["config"]

    # Figures 5-7.
    labels = {"plain": "skill (final policies only)", "reuse": "skill + trajectory reuse"}
    variants = [v for v in VARIANTS if v in evaluation.get("variants", VARIANTS)]
    figures.curve_figure(
        out / FIGURES["fig5"],
        {labels[v]: metrics["param_error"][v] for v in variants},
        ylabel="relative policy error (%)",
        title="Figure 5: predicted policy parameter error on held-out tasks",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["param_error"]],
        paper_unit="%",
    )
    figures.curve_figure(
        out / FIGURES["fig5b"],
        {labels[v]: metrics["motion_error"][v] for v in variants},
        ylabel="relative error of the desired joint trajectory (%)",
        title="Figure 5b: the predicted motion's error (scale-free; not in the paper)",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["param_error"]],
        paper_label=figures.paper_label(
            [(n, 100 * v) for n, v in PAPER["param_error"]], "% (figure 5's parameter error)"
        ),
    )
    figures.curve_figure(
        out / FIGURES["fig6"],
        {labels[v]: metrics["distance_before_learning_m"][v] for v in variants},
        ylabel="distance to target before learning (cm)",
        title="Figure 6: where the predicted policy's dart lands",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["distance_before_learning_m"]],
        paper_unit=" cm",
    )
    figures.curve_figure(
        out / FIGURES["fig7"],
        {labels[v]: metrics["updates_to_threshold"][v] for v in variants},
        ylabel="PoWER updates to reach 5 cm",
        title="Figure 7: updates needed from the predicted policy",
        paper=list(PAPER["updates_to_threshold"]),
        paper_unit=" updates",
        baseline=metrics["updates_from_scratch"],
        baseline_label="from scratch (ours)",
        paper_baseline=PAPER["updates_from_scratch"],
    )

    # Figures 2 and 3: seed 0's full training set, every rule.
    rules = [evaluation["init_rule"], *evaluation["other_rules"]]
    fig2_files = {}
    fig3_info = {}
    for rule in rules:
        name = train_name(seed0, None if rule == evaluation["init_rule"] else rule)
        rec = _read(rec_dir / name)
        dataset = training_set([rec])
        if len(dataset) < 2:
            continue
        skill, analysis = fit_dataset(dataset, config=recording_config([rec]))
        u = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, 801)
        pts = dmc_dart.surface_point(u)
        file = (
            FIGURES["fig2"]
            if rule == evaluation["init_rule"]
            else f"fig2_policy_vs_angle_{rule}.png"
        )
        bounds = [b["angle"] for b in extra["structure"][rule][0]["boundaries"]]
        figures.policy_vs_angle_figure(
            out / file,
            angles=dmc_dart.target_angle(dataset.tasks),
            policies=dataset.policies,
            labels=analysis.labels,
            curve_angles=dmc_dart.target_angle(pts),
            curve_policies=skill.predict(pts),
            curve_labels=skill.predict_chart(pts),
            boundaries=bounds,
            title=(
                f"Figure 2 ({rule} initialisation, seed {seed0}): {analysis.n_charts} chart(s), "
                f"{len(dataset)} solved training tasks"
            ),
        )
        fig2_files[rule] = file
        if rule == evaluation["init_rule"]:
            geom = analysis.charts[0]
            figures.isomap_figure(
                out / FIGURES["fig3"],
                embedding=geom.embedding,
                arc_length=dmc_dart.surface_coordinate(dataset.tasks[geom.members]),
                residual_variance=geom.residual_variance,
                intrinsic_dim=geom.intrinsic_dim,
                title=f"Figure 3: ISOMAP of chart 0 ({len(geom.members)} policies, seed {seed0})",
                note=geom.note,
            )
            fig3_info = {"size": len(geom.members), "dim": geom.intrinsic_dim, "note": geom.note}

    # Figure 4: two training throws and one predicted throw, from recorded joint trajectories.
    train0 = _read(rec_dir / train_name(seed0), trajectories=True)
    fig4 = evaluation["figure4"]
    pred_rec = _read(rec_dir / fig4["recording"], trajectories=True)
    solved_train = [t for t in train0.tasks if t.solved] or train0.tasks
    a = _nearest_task(solved_train, (0.0, dmc_dart.ROOM_HEIGHT))
    b = _nearest_task(solved_train, (dmc_dart.ROOM_HALF_WIDTH, 0.0))
    c = _nearest_task(pred_rec.tasks, (dmc_dart.ROOM_HALF_WIDTH, dmc_dart.ROOM_HEIGHT / 2))
    c_pred = _throw(pred_rec, c, row=c.first_rollout)  # rollout 0 of batch 0: the prediction
    c_final = _throw(pred_rec, c)
    panels = [
        ("(a) training: high target", _throw(train0, a), None),
        ("(b) training: low target", _throw(train0, b), None),
        (
            f"(c) predicted (n = {fig4['n']}), then {c_final.update} update(s)",
            c_final,
            c_pred,
        ),
    ]
    figures.arm_motion_figure(out / FIGURES["fig4"], panels)

    from repro import comparisons

    comparisons.draw(metrics, out)  # beyond the paper: one line per method, uniform vs active
    metrics_text = json.dumps(metrics, indent=1, allow_nan=False, sort_keys=False)
    safeio.write_text(out / "metrics.json", metrics_text + "\n")
    text = _report_markdown(
        evaluation,
        metrics,
        extra,
        fig2_files,
        fig3_info,
        {"a": a, "b": b, "c": c, "c_pred": c_pred, "c_final": c_final},
        config,
        rec_dir,
        out,
    )
    beyond = comparisons.markdown(metrics, extra["sizes"], len(evaluation["seeds"]))
    safeio.write_text(out / "REPORT.md", text + ("\n" + beyond if beyond else ""))
    log(f"report written to {out}")
    return metrics


# ----------------------------------------------------------------------------------------------
# REPORT.md


def _point(curve_points: list[dict], n: int) -> tuple[dict | None, int | None]:
    """The curve point at n, or the nearest measured size (and which)."""
    if not curve_points:
        return None, None
    best = min(curve_points, key=lambda p: (abs(p["n"] - n), p["n"]))
    return best, best["n"]


def _fmt(p: dict | None, scale: float = 1.0, digits: int = 1, unit: str = "") -> str:
    if p is None or p["mean"] is None:
        return "n/a"
    s = f"{p['mean'] * scale:.{digits}f}{unit}"
    if p["ci_low"] is not None:
        s += f" [{p['ci_low'] * scale:.{digits}f}, {p['ci_high'] * scale:.{digits}f}]"
    return s


def _versus(ours: float | None, paper: float) -> str:
    """A phrase comparing our value with the paper's, for prose ("1.9 times the paper's")."""
    if ours is None or not math.isfinite(ours):
        return "not measured"
    if paper == 0:
        return f"{ours:.3g} against the paper's 0"
    r = ours / paper
    if 0.8 <= r <= 1.25:
        return f"close to the paper's ({r:.2f} times)"
    return f"{r:.2g} times the paper's"


def _report_markdown(ev, metrics, extra, fig2_files, fig3_info, fig4, config, rec_dir, out) -> str:
    seeds = metrics["seeds"]
    counts = metrics["counts"]
    S = len(seeds)
    lines: list[str] = []
    add = lines.append
    add("# Reproduction of da Silva, Konidaris & Barto (2012), section 6, on the dart domain")
    add("")
    add(
        f"Config: {config.experiment.n_tasks} training tasks (init rule "
        f"`{ev['init_rule']}`), {config.reproduce.n_test_tasks} held-out tasks per seed, "
        f"training-set sizes {extra['sizes']}, seeds {seeds} ({S}). Every number is the mean "
        f"over seeds of the per-seed mean over held-out tasks, with a 95% t-interval over seeds "
        f"in brackets."
    )
    if S < 5:
        add("")
        add(
            f"**Only {S} seed(s)**: the intervals are wide (or undefined with one seed); the "
            "issue asks for at least 5."
        )
    add("")
    add(
        f"Recordings: `{rec_dir}`. Redraw this report without learning (from the folder it "
        "was made in): "
        f"`{command('repro', 'report', rec_dir, '--out', out, '--force')}`."
    )
    add("")

    # --- table
    add("## The paper's numbers next to ours")
    add("")
    add("| quantity | paper | ours, plain | ours, with trajectory reuse |")
    add("|---|---|---|---|")
    rows_spec = [
        ("param_error", 100.0, 1, "%", "relative policy error at n = {n}", "{v:.0f}%"),
        (
            "distance_before_learning_m",
            100.0,
            0,
            " cm",
            "distance before learning at n = {n}",
            "{v:.0f} cm",
        ),
        ("updates_to_threshold", 1.0, 1, "", "updates to threshold at n = {n}", "{v:.0f}"),
    ]
    comparisons = {}
    for key, scale, digits, unit, label, paper_fmt in rows_spec:
        for n, v in PAPER[key]:
            p_plain, n_used = _point(metrics[key]["plain"], n)
            p_reuse, _ = _point(metrics[key]["reuse"], n)
            note = "" if n_used == n else f" (paper n = {n}; nearest size we ran: {n_used})"
            add(
                f"| {label.format(n=n_used)}{note} | {paper_fmt.format(v=v * scale)} | "
                f"{_fmt(p_plain, scale, digits, unit)} | {_fmt(p_reuse, scale, digits, unit)} |"
            )
            comparisons[(key, n)] = (p_plain, p_reuse, n_used, v)
    sc = metrics["updates_from_scratch"]
    add(
        f"| updates to threshold from scratch (mean; calibrated) | 22 | {_fmt(sc)} (median "
        f"{_fmt_num(sc.get('median'))}, {sc.get('censored')} of {sc.get('n')} censored at "
        f"{sc.get('cap')}) | (same) |"
    )
    speed = _speedups(metrics)
    if speed:
        add(
            f"| speed-up over scratch at n = {speed['n']} (mean / mean) | 11 | "
            f"{_fmt_num(speed['plain_mean'])} (median / median "
            f"{_fmt_num(speed['plain_median'])}) | {_fmt_num(speed['reuse_mean'])} |"
        )
    nc = metrics["n_charts"]
    add(
        f"| number of charts (all {config.experiment.n_tasks} training tasks, `{ev['init_rule']}`) "
        f"| 2 | {nc['per_seed']} (per seed) | - |"
    )
    idim = metrics["intrinsic_dimension"]
    add(f"| intrinsic dimension of a chart | 2 | {idim['per_seed']} (per seed, per chart) | - |")
    add("")
    add(
        "Beside figure 5's relative parameter error, measures that do not depend on how theta "
        "is scaled (repro.metrics; the paper reports none of them, so its 6% and 3% are shown "
        "only for orientation):"
    )
    add("")
    add("| measure | n | paper | ours, plain | ours, with trajectory reuse |")
    add("|---|---|---|---|---|")
    for key, label, scale, digits, unit, paper in (
        (
            "motion_error",
            "motion error: desired joint trajectory to release",
            100,
            1,
            "%",
            "6% / 3%",
        ),
        ("param_error_abs", "absolute parameter error", 1, 1, "", "-"),
        (
            "param_error_vs_first_rollout",
            "relative error against the first hitting rollout",
            100,
            0,
            "%",
            "-",
        ),
    ):
        for n in (6, 15):
            cells = [_fmt(_point(metrics[key][v], n)[0], scale, digits, unit) for v in VARIANTS]
            add(f"| {label} | {n} | {paper} | {cells[0]} | {cells[1]} |")
    for key, label, scale, digits, unit in (
        ("position_m", "release position error", 100, 1, " cm"),
        ("velocity_rel", "release velocity, relative error", 100, 1, "%"),
    ):
        for n in (6, 15):
            cur = metrics["release_state"][key]
            add(
                f"| {label} | {n} | - | {_fmt(_point(cur['plain'], n)[0], scale, digits, unit)} "
                f"| {_fmt(_point(cur['reuse'], n)[0], scale, digits, unit)} |"
            )
    for g in R2_GROUPS:
        for n in (6, 15):
            cur = metrics["param_r2_by_group"][g]
            add(
                f"| R^2 of {g.replace('_', ' ')} (share of the solutions' variation predicted) "
                f"| {n} | - | {_fmt(_point(cur['plain'], n)[0], 1, 2)} "
                f"| {_fmt(_point(cur['reuse'], n)[0], 1, 2)} |"
            )
    for g in GROUPS:
        for n in (6, 15):
            cur = metrics["param_error_by_group"][g]
            add(
                f"| diagnostic: {g}'s part of the relative error | {n} | - | "
                f"{_fmt(_point(cur['plain'], n)[0], 100, 1, '%')} | "
                f"{_fmt(_point(cur['reuse'], n)[0], 100, 1, '%')} |"
            )
    add("")

    # --- figures
    add("## Figures")
    add("")
    add(
        "Figures 5-7: mean over seeds (line) and 95% t-interval (band), plain and with trajectory "
        "reuse, same tasks and seeds; black crosses are the values the paper reports in its "
        "text, drawn at their n (the legend gives them). Every figure is also in SVG beside the "
        "PNG (same name)."
    )
    add("")
    for key in ("fig5", "fig5b", "fig6", "fig7"):
        add(f"![{key}]({FIGURES[key]})")
        add("")
    add(
        f"Figure 2: selected policy parameters of the solved training tasks of seed {seeds[0]} "
        "against the target's angle around the arm (pi/2 straight above, increasing towards the "
        "right wall), coloured by chart; the lines are the fitted skill's prediction along the "
        "whole target surface (the paper's red curves), coloured by the chart its classifier "
        "picks; dashed verticals mark where the classifier switches chart."
    )
    add("")
    for rule, file in fig2_files.items():
        add(f"![fig2 {rule}]({file})")
        add("")
    add(
        "Figure 3: ISOMAP embedding (2-D) of chart 0's policies, coloured by the target's arc "
        "length along the surface (0 at the foot of the left wall, 10 m at the foot of the "
        "right wall), and "
        "the chart's residual variance against embedding dimension"
        + (f" ({fig3_info['note']})" if fig3_info.get("note") else "")
        + "."
    )
    add("")
    add(f"![fig3]({FIGURES['fig3']})")
    add("")
    a, b, c = fig4["a"], fig4["b"], fig4["c"]
    add(
        f"Figure 4: the arm's recorded motion up to release (drawn by MuJoCo forward kinematics of "
        f"the recorded joint angles on the recorded MJCF) and the dart's flight: (a) training "
        f"target ({a.target_x:+.2f}, {a.target_z:.2f}) m, (b) training target "
        f"({b.target_x:+.2f}, {b.target_z:.2f}) m, (c) held-out target ({c.target_x:+.2f}, "
        f"{c.target_z:.2f}) m: the skill fitted on {ev['figure4']['n']} training tasks predicted "
        f"a throw landing {100 * fig4['c_pred'].distance:.0f} cm away (orange: its arm motion "
        f"and dashed flight), and "
        f"PoWER needed {fig4['c_final'].update} update(s) to bring it within "
        f"{100 * config.experiment.threshold:.0f} cm "
        f"(paper: 5 samples, then 2 updates)."
    )
    add("")
    add(f"![fig4]({FIGURES['fig4']})")
    add("")

    # --- chart structure
    add("## Chart structure for each initialisation rule")
    add("")
    add(
        "Skill fitted on all solved training tasks of each seed. Family = sign of the DMP goal g "
        "of the chart's policies (the default policy has g = +1)."
    )
    add("")
    add(
        "| rule | seed | solved | charts | chart sizes | per chart: targets left (L) / right "
        "(R) of the arm, g-family, intrinsic dimension | split at (angle, point) |"
    )
    add("|---|---|---|---|---|---|---|")
    for rule, entries in extra["structure"].items():
        for e in entries:
            charts_txt = "; ".join(
                f"{ch['left_of_arm']}L/{ch['right_of_arm']}R, {ch['family']}, "
                f"d={ch['intrinsic_dimension']}"
                for ch in e["charts"]
            )
            split = (
                "; ".join(
                    f"{b_['angle']:.2f} rad ({b_['x']:+.2f}, {b_['z']:.2f})"
                    for b_ in e["boundaries"]
                )
                or "none"
            )
            add(
                f"| {rule} | {e['seed']} | {e['solved']}/{e['tasks']} | {e['n_charts']} | "
                f"{e.get('sizes', [])} | {charts_txt} | {split} |"
            )
    add("")

    # --- differences
    add("## Where we agree and where we do not")
    add("")
    for para in _differences(metrics, extra, comparisons, ev, config):
        add(f"- {para}")
        add("")

    # --- protocol
    add("## Protocol choices (where the paper is silent)")
    add("")
    criterion = (
        "PoWER's mean policy theta_k itself lands within the threshold (the updated policy, "
        "not one exploration draw)"
        if config.reproduce.theta_star == "policy"
        else "the first explored rollout lands within the threshold"
    )
    rel_first = _point(metrics["param_error_vs_first_rollout"]["plain"], 15)[0]
    rel_star = _point(metrics["param_error"]["plain"], 15)[0]
    add(
        f"- Held-out tasks: {config.reproduce.n_test_tasks} per seed, drawn uniformly along the "
        "10 m of walls and ceiling from the seed's test stream (never training tasks). Their known "
        "good solution theta* is learned with PoWER (20 rollouts per update) from the solution of "
        "the nearest solved training task, so that theta* lies in the training data's throw "
        f'family, until {criterion} (`reproduce.theta_star = "{config.reproduce.theta_star}"`).'
        f" {counts['test_tasks_with_known_solution']} of {counts['test_tasks_total']} held-out "
        "tasks got one within the cap; the others are left out of figure 5 only. The first "
        "rollout within the threshold is one draw of N(theta_k, Sigma) around the policy PoWER "
        "has learned, so it carries a full exploration step the task does not determine; "
        "figure 5 measured against it instead reads "
        f"{_fmt(rel_first, 100, 0, '%')} at n = 15 (against {_fmt(rel_star, 100, 0, '%')} with "
        "the figures' theta*)."
    )
    add(
        "- Every learning on a held-out task (its theta*, from scratch, from each prediction) uses "
        "that task's own seed, so plain and reuse are compared on identical random streams."
    )
    add(
        f"- Figure 7 counts the policy updates performed before the first batch of 20 rollouts "
        f"holding a throw within the threshold (0 when the starting policy's own batch does). "
        f"Improvement from a prediction is capped at {counts['improve_cap']} updates "
        f"(censored improvements count as the cap: plain "
        f"{counts['improvements_censored_at_cap']['plain']} of "
        f"{counts['improvements_total']['plain']}, reuse "
        f"{counts['improvements_censored_at_cap']['reuse']} of "
        f"{counts['improvements_total']['reuse']}); from scratch at {counts['scratch_cap']} "
        f"({counts['scratch_censored_at_cap']} of {counts['test_tasks_total']} censored)."
    )
    add(
        f"- Trajectory reuse (the paper's future work): source `{config.reproduce.reuse_source}`, "
        f"at most {config.reproduce.reuse_max_per_task} relabelled samples per solved training "
        "task (repro.dataset). Mean training-set size at each n: "
        + ", ".join(
            f"n={n}: {extra['samples']['plain'][n]:.0f} plain / "
            f"{extra['samples']['reuse'][n]:.0f} reuse"
            for n in extra["sizes"]
        )
        + "."
    )
    add(
        "- Skill: charts from the kNN graph of the policies (k = 5; each parameter group scaled "
        "by the run's own exploration width), a logistic-regression chart classifier and one "
        "Gaussian SVR (gamma = 5) per policy parameter and chart (repro.skill), as in the paper."
    )
    add(
        f'- PoWER\'s update: `power.update = "{config.power.update}"` (repro.power: the '
        "paper's W(s, t) summed over the steps before each rollout's release, diagonal, for "
        "the 35 weights; lambda and g weighted 1)."
    )
    add("")
    add("## Calibrations (settings the paper does not give)")
    add("")
    p = config.power
    add(
        f"- **Exploration widths** sigma_lambda = {p.sigma_lambda:g}, sigma_g = {p.sigma_g:g} "
        f"rad, sigma_w = {p.sigma_w:g}: sigma_g is calibrated so that learning a held-out task "
        "from scratch takes the paper's 22 updates on average over 5 seeds (`make calibrate` "
        "prints the from-scratch count for sigma_g = 0.25 ... 0.5); sigma_lambda and sigma_w "
        "are fixed beside it (sigma_w sets the scale of the weights, and with it the relative "
        "parameter error). `make ablation` (reports/ablation/"
        "ABLATION.md) shows how the headline numbers move with sigma_g and with sigma_w at "
        "three values."
    )
    add(
        f'- **Task inputs of the skill** (`skill.task_scaling = "{config.skill.task_scaling}"`):'
        ' the paper gives the SVR\'s gamma = 5 without units. "room" divides x and z by the '
        "room's width and height (4 m, 3 m), the same for every training set, so the kernel is "
        "about 1.3 m by 0.95 m wide; z-scoring each training subset instead made it about 0.5 m "
        "by 0.3 m, narrower than the 1 m between 10 training targets, and changed it with n."
    )
    add(
        "- **The ablation** runs the study once per choice (the previous design, each change "
        "added one at a time: room-scaled inputs, the feature-weighted update, theta* as the "
        "mean policy with one cap for both learning curves, the calibrated exploration; then "
        "sigma_w and sigma_g varied), with its numbers in "
        "[reports/ablation/ABLATION.md](../ablation/ABLATION.md). Nothing else was tuned to "
        "match the paper's numbers."
    )
    add("")

    # --- timing
    add("## Time per stage")
    add("")
    machine = ev.get("machine", {})
    load = machine.get("load_average_1min_at_start")
    add(
        f"{ev['workers']} worker process(es) on {machine.get('cpus', '?')} CPU(s); 1-minute load "
        f"average when the run started: {'?' if load is None else f'{load:.1f}'}. CPU / wall is "
        "the jobs' CPU seconds (all processes) over wall seconds: 2 means both cores busy all "
        "stage long, below 1 that the jobs waited for a core (other load on the machine)."
    )
    add("")
    add("| stage | wall (s) | CPU (s) | CPU / wall |")
    add("|---|---|---|---|")
    for stage, t in ev["elapsed_s"].items():
        name = "total (without the report)" if stage == "total" else stage
        add(f"| {name} | {t['wall_s']:.1f} | {t['cpu_s']:.1f} | {t['cpu_per_wall']:.2f} |")
    add("")
    return "\n".join(lines)


def _fmt_num(x: float | None, digits: int = 1) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _speedups(metrics: dict, n: int = 20) -> dict | None:
    """Figure 7's saving at n: from-scratch updates over updates from the prediction."""
    sc = metrics["updates_from_scratch"]
    out: dict[str, Any] = {}
    for v in metrics["updates_to_threshold"]:
        p, n_used = _point(metrics["updates_to_threshold"][v], n)
        if p is None or p["mean"] is None or sc["mean"] is None:
            return None
        out["n"] = n_used
        out[f"{v}_mean"] = sc["mean"] / max(p["mean"], 1e-9)
    med = metrics.get("updates_to_threshold_median", {}).get("plain")
    pm = next((p for p in med or [] if p["n"] == out["n"]), None)
    out["plain_median"] = (
        sc["median"] / max(pm["median"], 1e-9)
        if pm and pm["median"] is not None and sc.get("median") is not None
        else None
    )
    out.setdefault("reuse_mean", None)
    return out


def _mean_over(points: list[dict], n_min: int) -> float | None:
    vals = [p["mean"] for p in points if p["n"] >= n_min and p["mean"] is not None]
    return float(np.mean(vals)) if vals else None


def _trend(points: list[dict], scale: float, unit: str, digits: int = 0) -> str:
    pts = [p for p in points if p["mean"] is not None]
    if len(pts) < 2:
        return "n/a"
    a, b = pts[0], pts[-1]
    return (
        f"from {a['mean'] * scale:.{digits}f}{unit} at n = {a['n']} to "
        f"{b['mean'] * scale:.{digits}f}{unit} at n = {b['n']}"
    )


def _rule_summary(rule: str, entries: list[dict]) -> str:
    """One sentence on the charts one initialisation rule produced over the seeds."""
    two = [e for e in entries if e["n_charts"] == 2]
    one_sided = [
        e for e in two if all(min(ch["left_of_arm"], ch["right_of_arm"]) == 0 for ch in e["charts"])
    ]
    text = f"`{rule}`: charts per seed {[e['n_charts'] for e in entries]}"
    if two:
        splits = [b["angle"] for e in two for b in e["boundaries"]]
        text += (
            f"; 2 charts in {len(two)} of {len(entries)} seeds, each holding targets on one "
            f"side of the arm only in {len(one_sided)} of those"
        )
        if splits:
            text += f", split at {min(splits):.2f}-{max(splits):.2f} rad"
    fams = Counter(ch["family"] for e in entries for ch in e["charts"])
    text += "; families of all charts: " + ", ".join(f"{c} x {f}" for f, c in sorted(fams.items()))
    return text


def _falls(points: list[dict]) -> bool | None:
    pts = [p["mean"] for p in points if p["mean"] is not None]
    return None if len(pts) < 2 else pts[-1] < pts[0]


def _paper_like_split(entry: dict, tolerance: float = 0.35) -> bool:
    """2 charts, each holding targets on one side of the arm, split within `tolerance` rad of
    straight above the arm (pi/2): the paper's structure."""
    if entry.get("n_charts") != 2:
        return False
    one_side = all(min(ch["left_of_arm"], ch["right_of_arm"]) == 0 for ch in entry["charts"])
    near_top = [b for b in entry["boundaries"] if abs(b["angle"] - math.pi / 2) <= tolerance]
    return one_side and len(entry["boundaries"]) == 1 and bool(near_top)


def _summary(metrics, extra, ev) -> str:
    """One paragraph: what agrees with the paper and what does not (from the numbers)."""
    agree, differ = [], []
    for key, name in (
        ("param_error", "the policy error (figure 5)"),
        ("distance_before_learning_m", "the distance before learning (figure 6)"),
    ):
        f = _falls(metrics[key]["plain"])
        if f is True:
            agree.append(f"{name} falls as n grows")
        elif f is False:
            differ.append(f"{name} does not fall as n grows")
    sc = metrics["updates_from_scratch"]["mean"]
    late_u = _mean_over(metrics["updates_to_threshold"]["plain"], 20)
    if sc is not None and late_u is not None:
        (agree if late_u < sc else differ).append(
            "starting from the prediction needs fewer updates than from scratch"
            if late_u < sc
            else "starting from the prediction does not save updates over learning from scratch"
        )
    if sc is not None and late_u is not None and late_u > 0 and sc / late_u < 11 / 1.5:
        differ.append(f"the prediction saves a factor {sc / late_u:.1f} of updates, not 11")
    p24, _ = _point(metrics["distance_before_learning_m"]["plain"], 24)
    if p24 is not None and p24["mean"] is not None and not 0.8 <= p24["mean"] / 0.30 <= 1.25:
        differ.append(
            f"the landing distance at n = {p24['n']} is {100 * p24['mean']:.0f} cm, not 30 cm"
        )
    late = _mean_over(metrics["param_error"]["plain"], 15)
    if late is not None and late > 2 * 0.03:
        differ.append(
            f"the relative parameter error stays near {100 * late:.0f}%, not 3% (a measure "
            "that depends on theta's scale, see below)"
        )
    for n, bound in ((6, 0.06), (15, 0.03)):
        p, _ = _point(metrics["motion_error"]["plain"], n)
        if p is not None and p["mean"] is not None:
            (agree if p["mean"] <= bound else differ).append(
                f"the predicted motion is within {100 * p['mean']:.1f}% of theta*'s at n = {n} "
                f"(paper's claim: {100 * bound:.0f}%)"
            )
    structure = extra["structure"]
    scratch = structure.get("scratch")
    if scratch and all(e["n_charts"] == 2 for e in scratch):
        agree.append("learned from scratch, the policies form 2 charts split near the top")
    main = structure.get(ev["init_rule"], [])
    paper_like = sum(1 for e in main if _paper_like_split(e))
    (agree if paper_like >= 4 else differ).append(
        f"under the protocol's `{ev['init_rule']}` rule, {paper_like} of {len(main)} seeds show "
        "the paper's 2 charts split near straight above the arm (charts per seed "
        f"{metrics['n_charts']['per_seed']})"
    )
    return (
        "**In short.** Agrees with the paper: "
        + ("; ".join(agree) if agree else "nothing measured here")
        + ". Differs: "
        + ("; ".join(differ) if differ else "nothing beyond the levels in the table")
        + ". Details and likely causes below."
    )


def _holds(value: float | None, bound: float) -> str:
    """ "meets" / "misses" a paper bound, from a measured value (None: not measured)."""
    if value is None:
        return "was not measured"
    return "meets" if value <= bound else "misses"


def _figure5_paragraph(metrics, extra, comparisons, config) -> str:
    """Which of the paper's figure 5 claims survive, and under which measure."""
    rel = {n: _point(metrics["param_error"]["plain"], n)[0] for n in (6, 15)}
    mot = {n: _point(metrics["motion_error"]["plain"], n)[0] for n in (6, 15)}
    ab = {n: _point(metrics["param_error_abs"]["plain"], n)[0] for n in (6, 15)}
    r2 = {g: _point(metrics["param_r2_by_group"][g]["plain"], 15)[0] for g in R2_GROUPS}
    parts = {g: _point(metrics["param_error_by_group"][g]["plain"], 15)[0] for g in GROUPS}

    def mean(p):
        return None if p is None else p["mean"]

    text = (
        "**Policy error (figure 5).** The paper's claim is that the predicted policy is within "
        "6% of a known good solution after 6 training tasks and about 3% after 15. In the "
        f"paper's own measure, the relative parameter error, ours is {_fmt(rel[6], 100, 1, '%')} "
        f"at n = 6 and {_fmt(rel[15], 100, 1, '%')} at n = 15: it {_holds(mean(rel[6]), 0.06)} "
        f"the 6% and {_holds(mean(rel[15]), 0.03)} the 3%. That measure depends on how theta is "
        "scaled and offset, which the paper does not give: the relative error divides by "
        "||theta*||, so larger weights (a larger exploration width sigma_w, `make ablation`) or "
        "a goal g further past the joint range lower it without any change in the throw, and "
        "the weights whose basis function is not active before the release enter the norm but "
        "not the motion. So the paper's 6% cannot be compared one to one. "
        "Measured where it is scale-free, on what the policy asks the arm to do (the desired "
        "joint trajectory up to theta*'s release), the error is "
        f"{_fmt(mot[6], 100, 1, '%')} at n = 6 and {_fmt(mot[15], 100, 1, '%')} at n = 15: it "
        f"{_holds(mean(mot[6]), 0.06)} the paper's 6% and {_holds(mean(mot[15]), 0.03)} its 3%. "
        f"The absolute parameter error is {_fmt(ab[6], 1, 1)} and {_fmt(ab[15], 1, 1)}. "
    )
    falls = _falls(metrics["motion_error"]["plain"])
    if falls is not None:
        text += (
            "The motion error falls with n, as the paper's curve does. "
            if falls
            else "The motion error does not fall steadily with n, unlike the paper's curve. "
        )
    r2_txt = ", ".join(
        f"{g.replace('_', ' ')} {_fmt(r2[g], 1, 2)}" for g in R2_GROUPS if r2[g] is not None
    )
    parts_txt = ", ".join(
        f"{g} {_fmt(parts[g], 100, 1, '%')}" for g in GROUPS if parts[g] is not None
    )
    text += (
        f"Share of the solutions' task-driven variation the skill predicts at n = 15 (R^2, "
        f"1 is perfect, 0 is no better than the training solutions' mean): {r2_txt}. "
        f"The relative error at n = 15 splits by group (each group's part, their squares add "
        f"up): {parts_txt}."
    )
    moved = extra["theta_star_moved"]
    if moved:
        text += (
            f" theta* ({config.reproduce.theta_star!s} criterion) moved a median "
            f"{100 * float(np.median(moved)):.0f}% of its norm from the training solution it "
            f"started from, in a median of {float(np.median(extra['theta_star_updates'])):.0f} "
            "update(s)."
        )
    return text


def _differences(metrics, extra, comparisons, ev, config) -> list[str]:
    """Plain statements, written from the measured numbers."""
    out = [_summary(metrics, extra, ev)]
    # Figure 5.
    out.append(_figure5_paragraph(metrics, extra, comparisons, config))

    # Figure 6.
    parts = []
    for n in (10, 24):
        p, r, n_used, v = comparisons[("distance_before_learning_m", n)]
        ours = p["mean"] if p else None
        parts.append(
            f"at n = {n_used} it is {_fmt(p, 100, 0, ' cm')} against the paper's {100 * v:.0f} cm "
            f"at n = {n} ({_versus(ours, v)}), {_fmt(r, 100, 0, ' cm')} with reuse"
        )
    out.append(
        "**Distance before learning (figure 6).** Ours falls "
        f"{_trend(metrics['distance_before_learning_m']['plain'], 100, ' cm')} (plain); "
        + "; ".join(parts)
        + ". It shrinks with n while the parameter error of figure 5 stays large: landing "
        "near the target does not require being near theta* in parameter space."
    )

    # Figure 7.
    sc = metrics["updates_from_scratch"]["mean"]
    parts = []
    for n in (9, 20):
        p, r, n_used, v = comparisons[("updates_to_threshold", n)]
        parts.append(f"n = {n_used}: {_fmt(p)} (paper {v:.0f} at n = {n})")
    late_u = _mean_over(metrics["updates_to_threshold"]["plain"], 20)
    text = (
        f"**Updates to threshold (figure 7).** From scratch our PoWER needs "
        f"{_fmt(metrics['updates_from_scratch'])} updates, {_versus(sc, 22.0)} (22). "
        "From the prediction: "
        + "; ".join(parts)
        + (f"; mean over n >= 20: {late_u:.1f} (paper: 2)" if late_u is not None else "")
        + ". "
    )
    sc_all = metrics["updates_from_scratch"]
    speed = _speedups(metrics)
    if speed is not None:
        text += (
            f"The exploration widths were calibrated so that learning from scratch takes the "
            f"paper's 22 updates on average (`make calibrate`: sigma_g = "
            f"{config.power.sigma_g:g}); the paper's skill then saves a factor 22 / 2 = 11, ours "
            f"a factor {_fmt_num(speed['plain_mean'])} at n = {speed['n']} (mean over mean"
            + (
                f"; {_fmt_num(speed['reuse_mean'])} with reuse"
                if speed.get("reuse_mean") is not None
                else ""
            )
            + "). "
        )
        if sc_all.get("censored"):
            text += (
                f"The from-scratch mean is censored: {sc_all['censored']} of {sc_all['n']} runs "
                f"hit the cap of {sc_all['cap']} updates without reaching the threshold (targets "
                "in the middle of the ceiling, where every throw of the default policy lands on "
                "the floor about 3 m away and the reward exp(-10 d) is nearly flat) and count as "
                f"{sc_all['cap']}; their true count is larger, so the mean "
                f"{_fmt_num(sc_all['mean'])} and the speed-up are lower bounds. The median, "
                f"which censoring does not move while fewer than half the runs are censored, is "
                f"{_fmt_num(sc_all['median'])}"
                + (
                    f" from scratch, a median-over-median speed-up of "
                    f"{_fmt_num(speed['plain_median'])}"
                    if speed.get("plain_median") is not None
                    else " from scratch (the prediction's median is 0 updates, so a "
                    "median-over-median speed-up is unbounded)"
                )
                + ". "
            )
    out.append(text)

    # Reuse.
    effects = []
    for key, name in (
        ("param_error", "policy error"),
        ("distance_before_learning_m", "distance before learning"),
        ("updates_to_threshold", "updates"),
    ):
        plain = [p["mean"] for p in metrics[key]["plain"]]
        reuse = [p["mean"] for p in metrics[key]["reuse"]]
        pairs = [(a, b) for a, b in zip(plain, reuse, strict=True) if None not in (a, b)]
        if pairs:
            better = sum(1 for a, b in pairs if b < a)
            effects.append(f"{name} lower with reuse at {better} of {len(pairs)} sizes")
    out.append(
        "**Trajectory reuse** (not in the paper's experiments; its section 8 proposes it): "
        + "; ".join(effects)
        + ". Compare the bands in the figures to see whether a difference exceeds the "
        "seed-to-seed spread."
    )

    # Charts.
    nc = metrics["n_charts"]
    summaries = [_rule_summary(rule, entries) for rule, entries in extra["structure"].items()]
    text = (
        "**Charts.** The paper finds 2 charts split at targets straight above the arm "
        "(pi/2 = 1.57 rad), left targets on one, right targets on the other. With the "
        f"protocol's rule (`{ev['init_rule']}`, used by every figure) we find "
        f"{nc['per_seed']} chart(s) per seed. By rule: " + ". ".join(summaries) + ". "
    )
    scratch = extra["structure"].get("scratch")
    if scratch and all(e["n_charts"] == 2 for e in scratch):
        text += (
            "So the paper's two-chart structure appears when every task is learned from the "
            "default policy; "
        )
    text += (
        "with warm starts a new task inherits the throw family of the task it starts from, so "
        "one family can spread over targets on both sides of the arm (see the L/R counts in "
        "the table above). "
    )
    main = extra["structure"][ev["init_rule"]]
    multi = [e for e in main if (e["n_charts"] or 0) > 1]
    if multi:
        n_same = sum(1 for e in multi if len({ch["family"] for ch in e["charts"]}) == 1)
        text += (
            f"Under `{ev['init_rule']}`, {n_same} of the {len(multi)} seeds with several charts "
            "have all their charts in the same g-family: there the splits of the kNN graph are "
            "not a change of throw family. "
        )
    text += (
        "Which rule the paper's 'initialize policies for subsequent targets with ones computed "
        "for previously sampled tasks' means is not said; our figures follow the config."
    )
    out.append(text)

    idim = metrics["intrinsic_dimension"]
    most = idim["most_common"]
    if most == 1:
        reading = (
            "consistent with our task set: the targets lie on the walls and ceiling, a 1-D curve "
            "(arc length u) in the 2-D task space, so one chart of solutions is a curve. The "
            "paper's targets are also placed on walls and ceiling; it reports 2, which its text "
            "explains by the 2-D task space T, not by the surface the targets are drawn from"
        )
    elif most is None:
        reading = "not measurable: ISOMAP could not run on the charts (too few policies)"
    else:
        reading = (
            "more than the 1-D target surface (the targets lie on walls and ceiling, a curve "
            "of arc length u) would suggest: the elbow rule (repro.charts) counts the "
            "dimensions that carry distance variance, and the non-unique weights and g "
            "described above add variance that is not explained by the task"
        )
    flat = [d for ds in idim["per_seed"] for d in ds if d is not None]
    spread = f", ranging {min(flat)} to {max(flat)}" if flat else ""
    out.append(
        f"**Intrinsic dimension.** We read {idim['per_seed']} (per seed, per chart; most common "
        f"{most}{spread}); the paper reads 2. This is {reading}."
    )
    return out
