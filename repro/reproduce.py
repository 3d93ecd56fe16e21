"""`repro reproduce` and `repro report`: the paper's section 6 on the dart domain, with seeds.

`reproduce` reruns the experiments and leaves two things behind: the **recordings** it made (MCAP,
one file per learning run) plus an **evaluation file** (``evaluation.json``, the raw value of every
metric for every seed, training-set size, variant and held-out task), both in the recordings
folder; and a **report folder** (figures as PNG, ``metrics.json``, ``REPORT.md``). `report` redraws
the whole report folder from the recordings folder alone, without learning anything again:
`reproduce` itself ends by calling `report`, so the two can never disagree.

Stages (each timed, wall and CPU seconds; jobs run on a pool of worker processes)
---------------------------------------------------------------------------------
``startup``
    Start the worker processes (start method "spawn": a fresh interpreter, no MuJoCo threads or
    open files inherited through ``fork``) and import everything once in each.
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
    threshold, each task initialised from the solution of the *nearest solved training task*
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
``updates_from_scratch``
    ``{mean, ci_low, ci_high}``, held-out tasks learned from the default policy;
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

import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import sys
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from repro.config import INIT_RULES, RunConfig, from_dict
from repro.dmp import N_PARAMS as N_POLICY
from repro.fitting import relative_error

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
EVALUATION_VERSION = 1
VARIANTS = ("plain", "reuse")
"""Skill variants: "plain" (solved tasks' final policies) and "reuse" (plus PoWER's trajectory)."""
METRICS = ("param_error", "distance_before_learning_m", "updates_to_threshold")
"""metrics.json keys of the three curves (figures 5, 6 and 7)."""
FIGURE4_N = 5
"""Training-set size of figure 4c ("a total of five sample trajectories were presented")."""

PAPER: dict[str, Any] = {
    "param_error": [(6, 0.06), (15, 0.03)],
    "distance_before_learning_m": [(10, 0.70), (24, 0.30)],
    "updates_to_threshold": [(9, 4.0), (20, 2.0)],
    "updates_from_scratch": 22.0,
    "n_charts": 2,
    "intrinsic_dimension": 2,
}
"""The paper's reported values (section 6): (n, value) points of figures 5-7, and the rest."""

FIGURES = {
    "fig2": "fig2_policy_vs_angle.png",
    "fig3": "fig3_isomap.png",
    "fig4": "fig4_arm_motion.png",
    "fig5": "fig5_param_error.png",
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


def _improve_config(config: RunConfig) -> RunConfig:
    return _test_config(config, max_updates=config.reproduce.improve_max_updates)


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
        _test_config(config),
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
    row: dict[str, Any] = {
        "seed": seed,
        "variant": variant,
        "n": n,
        "n_solved_train": int(dataset.report["solved"]),
        "n_samples": len(dataset),
        "n_charts": None,
        "param_error": [None] * k,
        "distance_m": [None] * k,
        "hit": [None] * k,
        "updates": [None] * k,
        "improved": [None] * k,
        "predicted_chart": [None] * k,
        "note": "",
    }
    n_final = int(np.sum(dataset.source == "final"))
    if n_final < 2:
        row["note"] = f"only {n_final} solved training tasks: no skill"
        row["cpu_s"] = time.process_time() - t0
        return row
    skill, analysis = fit_dataset(dataset)
    pred = skill.predict(targets)
    row["n_charts"] = int(analysis.n_charts)
    row["predicted_chart"] = [int(c) for c in skill.predict_chart(targets)]
    for i, t in enumerate(test.tasks):
        if t.solved:
            row["param_error"][i] = float(relative_error(pred[i], t.final_policy)[0])
    engine = _engine()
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


# ----------------------------------------------------------------------------------------------
# The pool


class _InProcess(Executor):
    """Runs jobs at submit time in this process (workers=1: no process start-up)."""

    def submit(self, fn, /, *args, **kwargs):
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # handed to the caller by f.result()
            f.set_exception(exc)
        return f


def _run_stage(pool: Executor, jobs: Iterable[tuple[Callable, tuple]]) -> tuple[list, float, float]:
    """Runs jobs (function, args) on the pool: (results in order, wall s, CPU s of the jobs)."""
    t0 = time.perf_counter()
    c0 = time.process_time()
    futures = [pool.submit(fn, *args) for fn, args in jobs]
    results = [f.result() for f in futures]
    wall = time.perf_counter() - t0
    parent = time.process_time() - c0
    if isinstance(pool, _InProcess):
        cpu = parent  # the jobs' CPU time is the parent's
    else:
        cpu = parent + sum(float(r.get("cpu_s", 0.0)) for r in results)
    return results, wall, cpu


def _stage_entry(wall: float, cpu: float) -> dict[str, float]:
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


def reproduce(
    config: RunConfig,
    seeds: int | Sequence[int] = 5,
    out_dir: str | os.PathLike = "reports/paper",
    recordings_dir: str | os.PathLike | None = None,
    *,
    workers: int = 2,
    force: bool = False,
    quiet: bool = False,
    command_line: str = "",
    log: Callable[[str], None] | None = None,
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
        Worker processes (1: everything in this process).
    force : bool
        Replace the recordings of an earlier reproduction in `recordings_dir`.
    quiet : bool
        No progress lines on stderr.
    command_line : str
        Recorded as provenance.
    log : callable, optional
        Receives the progress lines instead of stderr.

    Returns
    -------
    dict
        The metrics (the content of ``metrics.json``).

    Raises
    ------
    ReproduceError
        Bad seeds or workers, or an earlier reproduction in the way without `force`.
    """
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list or any(s < 0 for s in seed_list) or len(set(seed_list)) != len(seed_list):
        raise ReproduceError(f"seeds must be a positive count or distinct seeds >= 0, got {seeds}")
    if workers < 1:
        raise ReproduceError(f"workers must be >= 1, got {workers}")
    config = config.validate()
    log = log or _log_default(quiet)
    rec_dir = (
        Path(recordings_dir) if recordings_dir is not None else default_recordings_dir(out_dir)
    )
    rec_dir.mkdir(parents=True, exist_ok=True)
    existing = sorted(p.name for p in rec_dir.iterdir() if _ours(p.name))
    if existing and not force:
        raise ReproduceError(
            f"{rec_dir} already holds a reproduction ({existing[0]}, ...); pass --force to "
            "replace it, or `repro report` to redraw its report"
        )
    for name in existing:
        (rec_dir / name).unlink()

    rule = config.experiment.init
    other_rules = [r for r in INIT_RULES if r != rule]
    sizes = list(config.reproduce.train_sizes)
    n_fig4 = _figure4_n(sizes)
    stages: dict[str, dict[str, float]] = {}
    log(
        f"reproduce: {len(seed_list)} seed(s), {config.experiment.n_tasks} training tasks "
        f"({rule}), {config.reproduce.n_test_tasks} held-out tasks, sizes {sizes}, "
        f"{workers} worker(s); recordings in {rec_dir}"
    )
    load_at_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    t_start = time.perf_counter()
    if workers == 1:
        pool: Executor = _InProcess()
    else:
        from repro.safeio import ignore_sigint, stop_workers

        pool = ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("spawn"), initializer=ignore_sigint
        )
    try:
        _, wall, cpu = _run_stage(pool, [(_job_warm, ())] * workers)
        stages["startup"] = _stage_entry(wall, cpu)
        log(f"  startup   {wall:6.1f} s wall, {cpu:6.1f} s CPU")

        jobs: list[tuple[Callable, tuple]] = []
        for r in other_rules:  # the slower rules first
            cfg_r = _with_experiment(config, init=r)
            for s in seed_list:
                jobs.append((_job_train, (cfg_r, s, str(rec_dir / train_name(s, r)), command_line)))
        for s in seed_list:
            jobs.append((_job_train, (config, s, str(rec_dir / train_name(s)), command_line)))
        res, wall, cpu = _run_stage(pool, jobs)
        stages["train"] = _stage_entry(wall, cpu)
        n_unsolved = sum(r["summary"]["tasks"] - r["summary"]["solved"] for r in res)
        log(
            f"  train     {wall:6.1f} s wall, {cpu:6.1f} s CPU: {len(jobs)} runs of "
            f"{config.experiment.n_tasks} tasks ({len(INIT_RULES)} rules), {n_unsolved} unsolved"
        )

        scratch_cfg = _test_config(config, init="scratch")
        jobs = []
        for s in seed_list:
            jobs.append(
                (_job_train, (scratch_cfg, s, str(rec_dir / scratch_name(s)), command_line))
            )
            jobs.append(
                (
                    _job_test,
                    (
                        config,
                        s,
                        str(rec_dir / train_name(s)),
                        str(rec_dir / test_name(s)),
                        command_line,
                    ),
                )
            )
        res, wall, cpu = _run_stage(pool, jobs)
        stages["test"] = _stage_entry(wall, cpu)
        log(f"  test      {wall:6.1f} s wall, {cpu:6.1f} s CPU: held-out tasks, warm and scratch")

        jobs = []
        for s in seed_list:
            for variant in VARIANTS:
                for n in sorted(sizes, reverse=True):
                    record = (
                        str(rec_dir / predicted_name(s, n))
                        if (s == seed_list[0] and variant == "plain" and n == n_fig4)
                        else None
                    )
                    args = (
                        config,
                        s,
                        variant,
                        n,
                        str(rec_dir / train_name(s)),
                        str(rec_dir / test_name(s)),
                        record,
                        command_line,
                    )
                    jobs.append((_job_evaluate, args))
        rows, wall, cpu = _run_stage(pool, jobs)
        stages["evaluate"] = _stage_entry(wall, cpu)
        log(f"  evaluate  {wall:6.1f} s wall, {cpu:6.1f} s CPU: {len(jobs)} fitted skills")
    except KeyboardInterrupt:
        if not isinstance(pool, _InProcess):
            stop_workers(pool)  # Ctrl-C: the workers ignore it, the parent stops them
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    total = time.perf_counter() - t_start
    stages["total"] = _stage_entry(total, sum(v["cpu_s"] for v in stages.values()))

    rows.sort(key=lambda r: (seed_list.index(r["seed"]), VARIANTS.index(r["variant"]), r["n"]))
    files = sorted(p.name for p in rec_dir.iterdir() if p.suffix == ".mcap" and _ours(p.name))
    evaluation = {
        "format": EVALUATION_FORMAT,
        "format_version": EVALUATION_VERSION,
        "config_toml": config.to_toml(),
        "seeds": seed_list,
        "init_rule": rule,
        "other_rules": other_rules,
        "workers": workers,
        "machine": {"cpus": os.cpu_count(), "load_average_1min_at_start": load_at_start},
        "command_line": command_line,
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
    from repro.safeio import write_text

    write_text(rec_dir / EVALUATION_FILE, json.dumps(evaluation, indent=1, allow_nan=False))
    t0 = time.perf_counter()
    metrics = report(rec_dir, out_dir, log=lambda _m: None)
    log(f"  report    {time.perf_counter() - t0:6.1f} s wall (figures, metrics.json, REPORT.md)")
    log(f"  total     {total + time.perf_counter() - t0:6.1f} s wall; report in {out_dir}")
    return metrics


# ----------------------------------------------------------------------------------------------
# Reading a reproduction back


def load_evaluation(recording_dir: str | os.PathLike, *, check_hashes: bool = True) -> dict:
    """The evaluation file of a recordings folder, checked against the recordings it names."""
    rec_dir = Path(recording_dir)
    path = rec_dir / EVALUATION_FILE
    if not path.is_file():
        raise ReproduceError(f"{rec_dir} holds no {EVALUATION_FILE}: run `repro reproduce` first")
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
    from repro.fitting import chart_report, fit_dataset

    dataset = training_set([recording])
    out: dict[str, Any] = {
        "tasks": int(dataset.report["tasks"]),
        "solved": int(dataset.report["solved"]),
    }
    if len(dataset) < 2:
        out.update(n_charts=None, charts=[], boundaries=[], note="fewer than 2 solved tasks")
        return out
    skill, analysis = fit_dataset(dataset, n_neighbors or DEFAULT_N_NEIGHBORS)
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
    per_task_key = {
        "param_error": "param_error",
        "distance_before_learning_m": "distance_m",
        "updates_to_threshold": "updates",
    }
    metrics: dict[str, Any] = {}
    per_seed_values: dict[str, dict[str, dict[int, list[float]]]] = {}
    for key, field in per_task_key.items():
        metrics[key] = {}
        per_seed_values[key] = {}
        for variant in VARIANTS:
            by_n: dict[int, list[float]] = {n: [] for n in sizes}
            for r in rows:
                if r["variant"] == variant:
                    by_n[r["n"]].append(_nanmean(r[field]))
            metrics[key][variant] = curve(by_n)
            per_seed_values[key][variant] = by_n

    threshold = config.experiment.threshold
    scratch_seed_means: list[float] = []
    scratch_all: list[int] = []
    scratch_censored = 0
    for s in seeds:
        counts = _scratch_updates(
            _read(rec_dir / scratch_name(s)), threshold, config.experiment.max_updates
        )
        scratch_all.extend(c for c, _ in counts)
        scratch_censored += sum(1 for _, ok in counts if not ok)
        scratch_seed_means.append(float(np.mean([c for c, _ in counts])))
    m, lo, hi = t_interval(scratch_seed_means)
    metrics["updates_from_scratch"] = {"mean": _num(m), "ci_low": _num(lo), "ci_high": _num(hi)}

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
        for v in VARIANTS
    }
    metrics["counts"] = {
        "test_tasks_per_seed": k_test,
        "test_tasks_with_known_solution": int(sum(test_solved)),
        "test_tasks_total": k_test * len(seeds),
        "improvements_censored_at_cap": censored,
        "improvements_total": {
            v: sum(len(r["updates"]) for r in rows if r["variant"] == v) for v in VARIANTS
        },
        "improve_cap": config.reproduce.improve_max_updates,
        "scratch_censored_at_cap": scratch_censored,
        "scratch_cap": config.experiment.max_updates,
        "skills_not_fitted": sum(1 for r in rows if r["n_charts"] is None),
    }
    samples = {
        v: {
            n: float(np.mean([r["n_samples"] for r in rows if r["variant"] == v and r["n"] == n]))
            for n in sizes
        }
        for v in VARIANTS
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
            for v in VARIANTS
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

    Forward kinematics by MuJoCo on the MJCF the recording carries (its ``dart.xml`` attachment),
    so the drawing uses the recorded arm, whatever its link lengths.
    """
    import mujoco

    from dmc_dart.dart import JOINTS

    model = mujoco.MjModel.from_xml_string(mjcf_xml)
    data = mujoco.MjData(model)
    q = np.atleast_2d(np.asarray(joint_traj, dtype=float))
    if q.ndim != 2 or q.shape[1] != len(JOINTS):
        raise ValueError(f"joint trajectory must be (T, {len(JOINTS)}), got {q.shape}")
    qadr = [model.jnt_qposadr[model.joint(j).id] for j in JOINTS]
    bodies = [model.body(b).id for b in ("link1", "link2", "link3")]
    site = model.site("hand").id
    out = np.empty((q.shape[0], 4, 2))
    for i, row in enumerate(q):
        data.qpos[:] = model.qpos0
        data.qpos[qadr] = row
        mujoco.mj_kinematics(model, data)
        for j, b in enumerate(bodies):
            out[i, j] = data.xpos[b][[0, 2]]
        out[i, 3] = data.site_xpos[site][[0, 2]]
    return out


def _flight(pos, vel, hit, gravity: float, n: int = 60) -> np.ndarray:
    """Points (n, 2) of the drag-free flight from release to the hit."""
    pos, vel, hit = (np.asarray(a, dtype=float) for a in (pos, vel, hit))
    if abs(vel[0]) > 1e-9:
        t_end = (hit[0] - pos[0]) / vel[0]
    else:  # straight up and down: the later root of z(t) = hit_z
        a, b, c = -0.5 * gravity, vel[1], pos[1] - hit[1]
        t_end = (-b - math.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a)
    t = np.linspace(0.0, max(t_end, 0.0), n)
    return np.stack([pos[0] + vel[0] * t, pos[1] + vel[1] * t - 0.5 * gravity * t * t], axis=1)


def _throw(recording, task, row: int | None = None):
    """The arm motion and flight of one rollout (default: the task's final policy's rollout)."""
    from repro.figures import ArmThrow

    table = recording.rollouts
    rows = np.arange(task.first_rollout, task.last_rollout + 1)
    if row is None:
        same = np.flatnonzero(np.all(table.thetas[rows] == task.final_policy, axis=1))
        row = int(rows[same[0]]) if same.size else int(rows[np.argmin(table.distances[rows])])
    xml = recording.attachments["dart.xml"].decode()
    import mujoco

    gravity = float(-mujoco.MjModel.from_xml_string(xml).opt.gravity[2])
    return ArmThrow(
        arm=arm_points(xml, table.joint_traj(row)),
        flight=_flight(table.release_pos[row], table.release_vel[row], table.hits[row], gravity),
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
    from repro.fitting import fit_dataset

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
    figures.curve_figure(
        out / FIGURES["fig5"],
        {labels[v]: metrics["param_error"][v] for v in VARIANTS},
        ylabel="relative policy error (%)",
        title="Figure 5: predicted policy parameter error on held-out tasks",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["param_error"]],
    )
    figures.curve_figure(
        out / FIGURES["fig6"],
        {labels[v]: metrics["distance_before_learning_m"][v] for v in VARIANTS},
        ylabel="distance to target before learning (cm)",
        title="Figure 6: where the predicted policy's dart lands",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["distance_before_learning_m"]],
    )
    figures.curve_figure(
        out / FIGURES["fig7"],
        {labels[v]: metrics["updates_to_threshold"][v] for v in VARIANTS},
        ylabel="PoWER updates to reach 5 cm",
        title="Figure 7: updates needed from the predicted policy",
        paper=list(PAPER["updates_to_threshold"]),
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
        skill, analysis = fit_dataset(dataset)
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
            heights = dataset.tasks[geom.members, 1]
            figures.isomap_figure(
                out / FIGURES["fig3"],
                embedding=geom.embedding,
                heights=heights,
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
    safeio.write_text(out / "REPORT.md", text)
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
        f"Recordings: `{rec_dir}`. Redraw this report without learning: "
        f"`repro report {rec_dir} --out {out}`."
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
    add(f"| updates to threshold from scratch | 22 | {_fmt(sc)} | (same) |")
    nc = metrics["n_charts"]
    add(
        f"| number of charts (all {config.experiment.n_tasks} training tasks, `{ev['init_rule']}`) "
        f"| 2 | {nc['per_seed']} (per seed) | - |"
    )
    idim = metrics["intrinsic_dimension"]
    add(f"| intrinsic dimension of a chart | 2 | {idim['per_seed']} (per seed, per chart) | - |")
    add("")

    # --- figures
    add("## Figures")
    add("")
    add(
        "Figures 5-7: mean over seeds (line) and 95% t-interval (band), plain and with trajectory "
        "reuse, same tasks and seeds; black crosses are the values the paper reports in its "
        "text, drawn at their n."
    )
    add("")
    for key in ("fig5", "fig6", "fig7"):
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
        "Figure 3: ISOMAP embedding (2-D) of chart 0's policies, coloured by target height, and "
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
        f"a throw landing {100 * fig4['c_pred'].distance:.0f} cm away (dashed flight), and "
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
    add(
        f"- Held-out tasks: {config.reproduce.n_test_tasks} per seed, drawn uniformly along the "
        "10 m of walls and ceiling from the seed's test stream (never training tasks). Their known "
        "good solution theta* is learned like the training tasks (PoWER, 20 rollouts per update, "
        f"until a throw lands within {100 * config.experiment.threshold:.0f} cm), starting from "
        "the solution of the nearest solved training task, so that theta* lies in the training "
        f"data's throw family. {counts['test_tasks_with_known_solution']} of "
        f"{counts['test_tasks_total']} held-out tasks got one; the others are left out of "
        "figure 5 only."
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
        "- Skill: charts from the kNN graph of the policies (k = 5), a logistic-regression chart "
        "classifier and one Gaussian SVR (gamma = 5) per policy parameter and chart "
        "(repro.skill), as in the paper; nothing was tuned to match the paper's numbers."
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
        differ.append(f"the policy error stays near {100 * late:.0f}%, not 3%")
    scratch = extra["structure"].get("scratch")
    if scratch and all(e["n_charts"] == 2 for e in scratch):
        agree.append("learned from scratch, the policies form 2 charts split near the top")
    main = metrics["n_charts"]["per_seed"]
    if any(k != 2 for k in main):
        differ.append(f"under the figures' `{ev['init_rule']}` rule the chart count is {main}")
    return (
        "**In short.** Agrees with the paper: "
        + ("; ".join(agree) if agree else "nothing measured here")
        + ". Differs: "
        + ("; ".join(differ) if differ else "nothing beyond the levels in the table")
        + ". Details and likely causes below."
    )


def _differences(metrics, extra, comparisons, ev, config) -> list[str]:
    """Plain statements, written from the measured numbers."""
    out = [_summary(metrics, extra, ev)]
    # Figure 5.
    p6, r6, n6, v6 = comparisons[("param_error", 6)]
    late = _mean_over(metrics["param_error"]["plain"], 15)
    late_r = _mean_over(metrics["param_error"]["reuse"], 15)
    text = (
        f"**Policy error (figure 5).** Ours falls "
        f"{_trend(metrics['param_error']['plain'], 100, '%')} (plain), as the paper's falls, "
        f"but stays far above it: at n = {n6} {_fmt(p6, 100, 1, '%')} (paper: {100 * v6:.0f}%), "
        "averaged over n >= 15 "
        + (f"{100 * late:.1f}%" if late is not None else "n/a")
        + (f" ({100 * late_r:.1f}% with reuse)" if late_r is not None else "")
        + " (paper: about 3%). Likely cause: in our domain a good solution is far from unique. "
    )
    moved = extra["theta_star_moved"]
    if moved:
        p = config.power
        sig = math.sqrt(p.sigma_lambda**2 + p.sigma_g**2 + (N_POLICY - 2) * p.sigma_w**2)
        text += (
            f"Each held-out task's theta* was learned from the nearest training solution; it "
            f"differs from that starting policy by a median {100 * float(np.median(moved)):.0f}% "
            f"of its norm after a median of "
            f"{float(np.median(extra['theta_star_updates'])):.0f} update(s) (0 means one of the "
            "first batch's perturbed rollouts already landed within 5 cm, and that perturbed "
            "policy became theta*, as the protocol prescribes). One exploration step alone has "
            f"an expected norm of about {sig:.0f} (sigma_w = {p.sigma_w:g} on each of "
            f"{N_POLICY - 2} weights) against a median |theta*| of "
            f"{float(np.median(extra['theta_star_norm'])):.0f}. So relative errors of this size "
            "separate policies that are equally good by the paper's own 5 cm criterion. "
        )
    gap = extra["solution_gap"]
    if gap:
        same = [g["rel"] for g in gap if g["same_family"]]
        text += (
            f"Two good solutions of the same held-out task (warm-started and from scratch) "
            f"differ by a median {100 * float(np.median([g['rel'] for g in gap])):.0f}%"
            + (
                f" ({100 * float(np.median(same)):.0f}% for the {len(same)} of {len(gap)} "
                "pairs in the same g-family)"
                if same
                else ""
            )
            + ". "
        )
    g = np.abs(np.asarray(extra["train_g"]))
    lo, hi = extra["elbow_range"]
    if g.size:
        text += (
            f"The DMP goal g of the training solutions has a median |g| of {np.median(g):.1f} "
            f"rad, beyond the elbow's range [{lo:.1f}, {hi:.1f}] rad where the desired "
            "trajectory is clipped, so g (and with it the weights it multiplies) is only weakly "
            "determined by the throw. The paper gives neither its exploration nor its weight "
            "scale, so how unique its solutions were cannot be checked."
        )
    out.append(text)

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
    if sc is not None and late_u is not None:
        text += (
            f"The paper's skill saves a factor 22 / 2 = 11 over learning from scratch; ours "
            f"saves a factor {sc / max(late_u, 1e-9):.1f}"
            + (
                " (the predicted policy needs at least as many updates as the default one)"
                if late_u >= sc
                else ""
            )
            + ". Likely cause: our from-scratch learning is already fast, because PoWER's "
            f"exploration (sigma_g = {config.power.sigma_g:g}, sigma_w = {config.power.sigma_w:g})"
            " and its importance sampler over the 10 best rollouts were chosen so that every "
            "target is reachable from the default policy (NOTES.md); the paper gives neither, so "
            "absolute counts are not comparable."
        )
        if extra["theta_star_updates"]:
            text += (
                " For scale: a warm start from the nearest of all training solutions (how theta* "
                f"was learned) needed a mean of {np.mean(extra['theta_star_updates']):.1f} "
                "update(s)."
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
