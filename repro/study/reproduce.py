"""`repro reproduce` and `repro report`: the paper's section 6 on the dart domain, with seeds.

`reproduce` reruns the experiments and leaves two things behind: the **recordings** it made (MCAP,
one file per learning run) plus an **evaluation file** (``evaluation.json``, the raw value of every
metric for every seed, training-set size, variant and held-out task), both in the recordings
folder; and a **report folder** (figures as PNG and SVG, ``metrics.json``, ``REPORT.md``).
`report` redraws the whole report folder from the recordings folder alone, without learning
anything again: `reproduce` itself ends by calling `report`, so the two can never disagree.

Stages (each timed, wall and CPU seconds; jobs run by an executor of `repro.jobs.executors`)
-------------------------------------------------------------------------------------
The study is a list of jobs with dependencies (`study_jobs`): a seed's held-out tasks start when
its training run has ended, its evaluations when both have, whatever the other seeds are doing,
so stages overlap and a stage's wall time spans its first job's start to its last job's end.
``startup``
    Start the workers (a process pool, forked from the driver where that is safe, else
    spawned: `repro.jobs.executors.worker_context`; or Ray's) with everything imported once in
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
    *nearest solved training task of the pool* (``test-s<seed>.mcap``;
    ``reproduce.theta_star_pool``: "unused", the training tasks with index >= max(train_sizes),
    which no evaluated skill is fitted on; "all", every training task, the old rule, under which
    a theta* may start from one of the very solutions the skill was fitted on and its error is
    lower for it). Initialising from training solutions, rather than from earlier test
    tasks, keeps theta* in the same throw family as the skill's training data: with warm starts the
    family a solution belongs to is inherited, and a theta* from another family would measure the
    family, not the skill. Separately, every held-out task is learned from the default policy
    (``test-scratch-s<seed>.mcap``, `repro run` with ``split="test"``, ``init="scratch"``): the
    figure 7 dashed line.
``evaluate``
    One job per (seed, variant, n), for n in ``reproduce.train_sizes``: fit the skill
    (`repro.skill.fitting.fit_dataset`) on the first n training tasks, without ("plain") or with
    ("reuse") PoWER's trajectories reused (`repro.skill.dataset.ReuseRules` from the config),
    predict a
    policy for every held-out task and measure: the relative error to theta* (figure 5); where the
    predicted policy's dart lands, before any learning (figure 6); the PoWER updates needed from
    the predicted policy to reach the threshold, capped at ``reproduce.improve_max_updates``
    (figure 7). Every learning on a held-out task, here and in ``test``, uses that task's own seed,
    so plain, reuse, warm-started and from-scratch learning meet identical random streams. The job
    (the study's first seed S, plain, n = 5 or the nearest size) also records its learning,
    ``predicted-s<S>-n<n>.mcap``, for figure 4c; so do the plain jobs of every seed at the sizes
    of ``reproduce.learning_curve_sizes``, for figure 7b's learning curves.
``report``
    `report`: metrics, figures, REPORT.md, from the files above only.

Statistics: each curve point is the mean over seeds of the per-seed mean over held-out tasks, with
a 95 % percentile-bootstrap interval over seeds (`repro.study.statistics`). Held-out tasks whose
theta* was not found (PoWER did not reach the threshold) are left out of the figure 5 average
only; improvements that hit the cap are right-censored there (`repro.study.inference`
summarises them with Kaplan-Meier).

Files
-----
Recordings folder (``recordings/<name>/``, kept so that `report` can redraw everything):
``train-s<seed>.mcap``, ``train-<rule>-s<seed>.mcap``, ``test-s<seed>.mcap``,
``test-scratch-s<seed>.mcap``, ``predicted-s<seed>-n<n>.mcap`` (docs/RECORDING.md format), with
method "creps" ``creps-s<seed>.mcap`` (each seed's C-REPS run, `repro.recording.creps`) and
``evaluation.json``: the resolved config (TOML), seeds, rules, command line, worker count,
machine load, per-stage times, the SHA-256 of every recording (checked by `report`), and in
``results`` one row per (seed, variant, n) holding per held-out task: ``param_error`` (None when
the task has no theta*), ``motion_error``, ``motion_error_clipped``, ``distance_m``, ``hit``
(x, z), ``updates`` (capped), ``improved``
(reached the threshold within the cap), ``predicted_chart``; plus ``n_samples``, ``n_charts``.

Report folder: the figures (`FIGURES`), ``REPORT.md`` and ``metrics.json`` with

``param_error``, ``distance_before_learning_m``, ``updates_to_threshold``
    each ``{"plain": [...], "reuse": [...]}``, a list of ``{n, mean, ci_low, ci_high}``
    (relative error as a fraction, distance in metres, updates as a count; ``ci_*`` None with
    one seed);
``param_error_abs``, ``param_error_vs_first_rollout``, ``motion_error``
    the same curves for the measures beside figure 5 (repro.skill.metrics): the absolute parameter
    error, the relative error against the first hitting rollout instead of theta*, and the
    relative error of the desired joint trajectory up to theta*'s release, unclipped (the
    evaluation rows also hold ``motion_error_clipped``, of the trajectory clipped to the joint
    range: lower, since a clipped prediction scores no error where theta* sits at the clip);
``theta_star``, ``calibration``
    which training solutions theta* was warm-started from (`theta_star_entry`) and which
    setting was calibrated on which seeds to which target (`calibration_entry`);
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
    held-out tasks with a theta*, censored improvements, skills that could not be fitted;
``censored``
    ``{cap, tasks}``: every improvement (method, seed, n, held-out task) that stopped at the cap,
    with its target, the predicted throw's hit and surface, and whether PoWER solved the same
    task from scratch and from the plain skill's prediction (`repro.study.censored`).

Speed: one `repro.learning.engine.Engine` per process with ``nthread=0`` (a batch of 20 rollouts
run on two
threads inside one process was measured slower than on one), and processes over jobs, longest
jobs first.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from repro.core.commands import command
from repro.core.config import INIT_RULES, RunConfig
from repro.core.progress import Bar
from repro.core.safeio import write_text
from repro.jobs.executors import Executor, FileRef, Job, make_executor
from repro.study import comparisons
from repro.study.files import (
    EVALUATION_FILE,
    default_recordings_dir,
    file_sha256,
    is_study_output,
    predicted_name,
    scratch_name,
    test_name,
    train_name,
)
from repro.study.jobs import (
    EVALUATION_FORMAT,
    EVALUATION_VERSION,
    VARIANTS,
    ReproduceError,
    default_log,
    figure4_n,
    improve_config,
    job_evaluate,
    job_test,
    job_train,
    warm_up,
    with_experiment,
)
from repro.study.options import StudyOptions
from repro.study.results import compute_metrics, load_evaluation

__all__ = ["StudyOptions", "reproduce"]


# ----------------------------------------------------------------------------------------------
# The study as jobs (run by an executor of repro.jobs.executors)


def stage_entry(wall: float, cpu: float) -> dict[str, float]:
    wall = max(wall, 1e-6)
    return {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "cpu_per_wall": round(cpu / wall, 2)}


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
    report: Callable[..., dict] | None = None
    """Draws the figures and REPORT.md and returns the metrics (`repro.present.report.report`,
    handed in
    by the caller: the study does not import the presentation); None: only metrics.json."""
    log: Callable[[str], None] = print
    prefix: str = ""
    """Prefix of its job keys (unique among the studies run together: a sweep's cells)."""
    label: str = ""
    """Prefix of its job labels in messages (a sweep's cell)."""
    comparisons: bool = True
    """Also run `repro.study.comparisons` (other skill methods, active selection)."""
    names: tuple[Path, Path] | None = None
    """How messages and REPORT.md name the recordings and report folders, when the study
    writes elsewhere (`repro reproduce --force`: into staging folders, swapped in at the end)."""

    def shown(self) -> tuple[Path, Path]:
        """The recordings and report folders as messages name them."""
        return self.names or (self.rec_dir, self.out_dir)


def prepare_study(config: RunConfig, options: StudyOptions, keep: Iterable[str] = ()) -> Study:
    """Checks the config and `options` (`StudyOptions`: the seeds, folders, variants, ...) and
    clears the recordings folder, except the names in `keep` (a resumed sweep cell's finished
    jobs); an earlier reproduction there is replaced only with ``options.force``."""
    seeds, variants = options.seeds, options.variants
    seed_list = options.seed_list
    if not seed_list or any(s < 0 for s in seed_list) or len(set(seed_list)) != len(seed_list):
        raise ReproduceError(f"seeds must be a positive count or distinct seeds >= 0, got {seeds}")
    if not variants or any(v not in VARIANTS for v in variants):
        raise ReproduceError(f"variants must be among {', '.join(VARIANTS)}, got {variants}")
    config = config.validate().check_study(seed_list)
    out_dir, recordings_dir = options.out_dir, options.recordings_dir
    rec_dir = (
        Path(recordings_dir) if recordings_dir is not None else default_recordings_dir(out_dir)
    )
    rec_dir.mkdir(parents=True, exist_ok=True)
    kept = set(keep)
    existing = sorted(
        p.name for p in rec_dir.iterdir() if is_study_output(p.name) and p.name not in kept
    )
    if existing and not options.force:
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
        rules_other=(
            [r for r in INIT_RULES if r != rule and r in config.reproduce.structure_rules]
            if options.other_rules
            else []
        ),
        command_line=options.command_line,
        report=options.report,
        log=options.log or print,
        comparisons=options.comparisons,
    )


def study_jobs(study: Study) -> list:
    """The study's jobs (`repro.jobs.executors.Job`), in an order that runs the longest first:
    per seed, the training runs; the held-out tasks (which read the training run); the
    evaluation of every (variant, n) (which reads both)."""

    config, cl, folder, p = study.config, study.command_line, str(study.rec_dir), study.prefix
    rule = config.experiment.init
    sizes = list(config.reproduce.train_sizes)
    n_fig4 = figure4_n(sizes)
    # the improvement runs of figure 7b's learning curves: every seed, the plain skill
    curve_sizes = set(config.reproduce.learning_curve_sizes) & set(sizes)

    def job(key, what, stage, fn, args, needs=(), inputs=(), outputs=()):
        return Job(p + key, study.label + what, stage, fn, args, folder, needs, inputs, outputs)

    jobs = []
    args: tuple
    for r in study.rules_other:  # the slower rules first
        # Only their tasks are read (chart structure, figure 2): no joint trajectories.
        cfg_r = dataclasses.replace(
            with_experiment(config, init=r),
            recording=dataclasses.replace(config.recording, trajectories=False),
        )
        for s in study.seeds:
            name = train_name(s, r)
            args = (cfg_r, s, FileRef(name), cl)
            jobs.append(
                job(name[:-5], f"seed {s}, train ({r})", "train", job_train, args, (), (), (name,))
            )
    for s in study.seeds:
        name = train_name(s)
        args = (config, s, FileRef(name), cl)
        jobs.append(
            job(name[:-5], f"seed {s}, train ({rule})", "train", job_train, args, (), (), (name,))
        )
    scratch_cfg = improve_config(config, init="scratch")
    for s in study.seeds:
        name = scratch_name(s)
        args = (scratch_cfg, s, FileRef(name), cl)
        jobs.append(
            job(name[:-5], f"seed {s}, test (scratch)", "test", job_train, args, (), (), (name,))
        )
        tr, te = train_name(s), test_name(s)
        args = (config, s, FileRef(tr), FileRef(te), cl)
        jobs.append(
            job(te[:-5], f"seed {s}, test", "test", job_test, args, (p + tr[:-5],), (tr,), (te,))
        )
    for s in study.seeds:
        tr, te = train_name(s), test_name(s)
        for variant in study.variants:
            for n in sorted(sizes, reverse=True):
                recorded = (s == study.seeds[0] and n == n_fig4) or n in curve_sizes
                rec = predicted_name(s, n) if variant == "plain" and recorded else None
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
                        job_evaluate,
                        args,
                        (p + tr[:-5], p + te[:-5]),
                        (tr, te),
                        () if rec is None else (rec,),
                    )
                )
    if study.comparisons:  # beyond the paper: extra evaluations on the same tasks
        jobs.extend(comparisons.study_jobs(study, job))
    return jobs


def stage_times(jobs: Sequence, results: Mapping[str, Any]) -> dict[str, dict[str, float]]:
    """Per stage: wall s from its first job's start to its last job's end (stages overlap when
    an executor starts a seed's evaluation before other seeds' training ends), CPU s of its jobs."""
    out = {}
    for stage in ("train", "test", "evaluate", "train_active", "evaluate_beyond", "evaluate_creps"):
        rs = [results[j.key] for j in jobs if j.stage == stage]
        if rs:
            wall = max(r.end for r in rs) - min(r.start for r in rs)
            out[stage] = stage_entry(wall, sum(float(r.value.get("cpu_s", 0.0)) for r in rs))
    return out


_STAGE_UNITS = {
    "train": "runs",
    "test": "runs",
    "evaluate": "fitted skills",
    "train_active": "runs",
    "evaluate_beyond": "fitted skills",
    "evaluate_creps": "seeds of C-REPS",
}


@contextlib.contextmanager
def _stage_bars(jobs: Sequence, *, quiet: bool, tty: bool | None):
    """A progress bar per stage (`repro.core.progress.Bar`: tqdm on a terminal, plain lines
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
        elif job.stage == "evaluate_creps":
            what = f"{len(mine)} seeds of C-REPS, {t['cpu_s'] / len(mine):.1f} CPU-s a seed"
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

    write_evaluation(
        study,
        jobs,
        results,
        startup=startup,
        total_wall=total_wall,
        executor=executor,
        workers=workers,
        load_at_start=load_at_start,
    )
    t0 = time.perf_counter()
    log = study.log
    metrics = _write_report(study.report, study.rec_dir, study.out_dir, names=study.names)
    log(f"  report    {time.perf_counter() - t0:6.1f} s wall (figures, metrics.json, REPORT.md)")
    shown_out = study.shown()[1]
    log(f"  total     {total_wall + time.perf_counter() - t0:6.1f} s wall; report in {shown_out}")
    return metrics


def write_evaluation(
    study: Study,
    jobs: Sequence,
    results: Mapping[str, Any],
    *,
    startup: dict[str, float],
    total_wall: float,
    executor: str,
    workers: int,
    load_at_start: float | None = None,
) -> Path:
    """Writes evaluation.json of a study whose jobs have all run (from their results and
    timings); returns its path."""

    config, seed_list, rec_dir = study.config, study.seeds, study.rec_dir
    stages: dict[str, dict[str, float]] = {"startup": startup, **stage_times(jobs, results)}
    rows = [dict(results[j.key].value) for j in jobs if j.stage == "evaluate"]
    stages["total"] = stage_entry(total_wall, sum(v["cpu_s"] for v in stages.values()))
    sizes = list(config.reproduce.train_sizes)
    n_fig4 = figure4_n(sizes)
    rows.sort(key=lambda r: (seed_list.index(r["seed"]), VARIANTS.index(r["variant"]), r["n"]))
    files = sorted(
        p.name for p in rec_dir.iterdir() if p.suffix == ".mcap" and is_study_output(p.name)
    )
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
        "recordings": {name: file_sha256(rec_dir / name) for name in files},
        "elapsed_s": stages,
        "results": [{k: v for k, v in r.items() if k != "cpu_s"} for r in rows],
    }
    if study.comparisons:
        evaluation.update(comparisons.collect(study, jobs, results))
    write_text(rec_dir / EVALUATION_FILE, json.dumps(evaluation, indent=1, allow_nan=False))
    return rec_dir / EVALUATION_FILE


def _write_report(
    report: Callable[..., dict] | None,
    rec_dir: Path,
    out_dir: str | os.PathLike,
    names: tuple[str | os.PathLike, str | os.PathLike] | None = None,
    workers: int | None = None,
) -> dict:
    """A study's report into `out_dir` (`report`, the CLI's `repro.present.report.report`;
    None: metrics.json alone) from evaluation.json and the recordings of `rec_dir`; returns
    the metrics. `names`: how REPORT.md names the two folders, when not as given; `workers`:
    processes drawing the figures, when not the report's default."""
    if report is not None:
        return report(rec_dir, out_dir, log=lambda _m: None, names=names, workers=workers)
    metrics, _ = compute_metrics(load_evaluation(rec_dir), rec_dir)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    write_text(
        Path(out_dir) / "metrics.json", json.dumps(metrics, indent=1, allow_nan=False) + "\n"
    )
    return metrics


def report_job(study: Study) -> Job:
    """The study's report as a job of the executor (`repro sweep`: a cell's report runs on the
    workers, beside the other cells' jobs, not in the driver): it reads evaluation.json, which
    `write_evaluation` has written, and the recordings it names, and returns metrics.json,
    REPORT.md and the figures as bytes (`_job_report`), which the driver writes into the
    study's `out_dir`."""
    names = sorted(json.loads((study.rec_dir / EVALUATION_FILE).read_text())["recordings"])
    args = (study.report, FileRef(EVALUATION_FILE), str(study.rec_dir), str(study.out_dir))
    return Job(
        study.prefix + "report",
        study.label + "report",
        "report",
        _job_report,
        args,
        str(study.rec_dir),
        (),
        (*names, EVALUATION_FILE),
        (),
    )


def _job_report(
    report: Callable[..., dict] | None, evaluation_path: str, rec_name: str, out_name: str
) -> dict:
    """Draws a study's report into a temporary folder and returns ``{"metrics", "files",
    "cpu_s"}``: the metrics and every file written (path relative to the report folder: bytes).
    REPORT.md names the folders `rec_name` and `out_name`, the driver's, wherever this runs.
    `report` None: metrics.json alone."""
    import tempfile

    t0 = time.process_time()
    rec_dir = Path(evaluation_path).parent
    with tempfile.TemporaryDirectory(prefix="repro-report-") as tmp:
        # one process: the executor's other workers are busy with the other cells' jobs
        metrics = _write_report(report, rec_dir, tmp, names=(rec_name, out_name), workers=1)
        files = {
            p.relative_to(tmp).as_posix(): p.read_bytes()
            for p in sorted(Path(tmp).rglob("*"))
            if p.is_file()
        }
    return {"metrics": metrics, "files": files, "cpu_s": time.process_time() - t0}


def _executor_for(executor: str | None, workers: int, address: str | None) -> Executor:
    """The executor `reproduce` runs on (`repro.jobs.executors.make_executor`): `executor` if
    given, else "ray" with an `address`, "inline" for one worker, "process" otherwise."""
    if workers < 1:
        raise ReproduceError(f"workers must be >= 1, got {workers}")
    default = "ray" if address else "inline" if workers == 1 else "process"
    return make_executor(executor or default, workers, address, warm_up=warm_up)


def _run_study(study: Study, ex: Executor, *, quiet: bool, progress_tty: bool | None) -> dict:
    """Runs every job of `study` on the executor `ex` (started here, its startup timed), with a
    progress bar per stage and a line as each stage ends, then writes the study up
    (`finish_study`) and returns its metrics."""
    config, log = study.config, study.log
    log(
        f"reproduce: {len(study.seeds)} seed(s), {config.experiment.n_tasks} training tasks "
        f"({config.experiment.init}), {config.reproduce.n_test_tasks} held-out tasks, sizes "
        f"{list(config.reproduce.train_sizes)}, executor {ex.name}; "
        f"recordings in {study.shown()[0]}"
    )
    load_at_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    jobs = study_jobs(study)
    results: dict[str, Any] = {}
    t_start = time.perf_counter()
    c0 = time.process_time()
    with ex:  # starts the workers
        cpu = ex.startup_cpu + time.process_time() - c0
        wall = time.perf_counter() - t_start
        startup = stage_entry(wall, cpu)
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


def reproduce(config: RunConfig, options: StudyOptions | None = None) -> dict:
    """Reruns the paper's experiments and writes the report (see the module docstring).

    Parameters
    ----------
    config : RunConfig
        E.g. ``load_config("paper")``.
    options : StudyOptions, optional
        The seeds, folders, executor, log and report (`repro.study.options.StudyOptions`; the
        CLI builds it from its options); default: its defaults.

    Returns
    -------
    dict
        The metrics (the content of ``metrics.json``).

    Raises
    ------
    ReproduceError, repro.core.config.ConfigError
        Bad seeds, workers or config (`RunConfig.check_study`), or a reproduction in the way.
    repro.jobs.executors.JobFailed
        A job raised or its worker died (the message names the seed and the stage).
    """

    options = options or StudyOptions()
    options = dataclasses.replace(options, log=options.log or default_log(options.quiet))
    workers = 2 if options.workers is None else options.workers
    ex = _executor_for(options.executor, workers, options.address)
    study = prepare_study(config, options)
    if options.names is not None:
        study.names = (Path(options.names[0]), Path(options.names[1]))
    return _run_study(study, ex, quiet=options.quiet, progress_tty=options.progress_tty)
