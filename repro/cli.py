"""The `repro` command line: a thin shell over the library (see README.md for every command).

Heavy imports happen inside the commands so that ``repro --help`` is instant. Every expected
failure (bad config, bad target, unreadable recording or skill file, existing output, any
OSError: permission denied, disk full, a name too long...) reaches the user as one line on
stderr and exit code 2, never a traceback; Ctrl-C is one line and exit code 130 (SIGTERM 143).
Writing outputs safely (refusals, atomic replace, locks) lives in `repro.core.safeio`.
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import json
import math
import os
import shlex
import signal
import sys
import threading

import click

from repro.core.safeio import describe_error

os.environ.setdefault("MUJOCO_GL", "disable")

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, MemoryError)
"""What becomes one ``error:`` line and exit code 2 (OSError covers permission denied, disk
full, a name too long, a path under a regular file, a directory where a file is expected)."""

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM, optionally with what was kept (the message of its one line)."""

    def __init__(self, message: str = "", exit_code: int = EXIT_INTERRUPTED) -> None:
        super().__init__(message)
        self.message = message
        self.exit_code = exit_code


def _on_sigterm(signum, frame):
    raise Interrupted("terminated", EXIT_TERMINATED)


class ReproGroup(click.Group):
    """Turns the library's user errors and click's usage errors into one line and exit code 2;
    Ctrl-C into one line and exit code 130 (SIGTERM: 143)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        previous = {}
        if threading.current_thread() is threading.main_thread():
            # `ulimit -f`: a write past the limit raises OSError(EFBIG) instead of killing us
            if hasattr(signal, "SIGXFSZ"):
                previous[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.ClickException as exc:
            click.echo(f"error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("error: aborted", err=True)
            sys.exit(1)
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        if not standalone_mode:
            return code
        sys.exit(code if isinstance(code, int) else 0)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            message = getattr(exc, "message", "") or "interrupted"
            click.echo(f"error: {message}", err=True)
            ctx.exit(getattr(exc, "exit_code", EXIT_INTERRUPTED))
        except USER_ERRORS as exc:
            click.echo(f"error: {describe_error(exc)}", err=True)
            ctx.exit(EXIT_USER_ERROR)


def _positive_seconds(value: float) -> float:
    if not (math.isfinite(value) and 0 < value <= 600):
        raise click.BadParameter(f"must be a number of seconds in (0, 600], got {value}")
    return value


REPORT_FILES = ("REPORT.md", "metrics.json", "fig*.png", "fig*.svg")
"""What `repro reproduce` and `repro report` write into their --out folder."""


def _report_file(name: str) -> bool:
    return any(fnmatch.fnmatch(name, pattern) for pattern in REPORT_FILES)


def _reproduction_file(name: str) -> bool:
    from repro.study.jobs import _ours

    return _ours(name)


def _check_report_folder(out: str, force: bool) -> None:
    """Refuses a report folder that holds a report (without --force) or cannot be written."""
    import glob

    from repro.core import safeio

    if os.path.exists(out) and not os.path.isdir(out):
        raise NotADirectoryError(errno.ENOTDIR, "exists and is not a folder", out)
    found = sorted(f for pattern in REPORT_FILES for f in glob.glob(os.path.join(out, pattern)))
    if found and not force:
        raise FileExistsError(
            f"{out} already holds a report ({os.path.basename(found[0])}, ...); pass --force to "
            "replace it"
        )
    safeio.check_folder_writable(out)


def command_line() -> str:
    return shlex.join(["repro", *sys.argv[1:]])


@click.group(cls=ReproGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="repro")
def main():
    """repro: reproduce "Learning Parameterized Skills" (da Silva et al., ICML 2012).

    Learn dart throws with PoWER (run), fit the parameterized skill (fit, predict), look at it
    all in Rerun (view), regenerate the paper's figures (reproduce, report).
    """


config_option = click.option(
    "--config",
    "config_source",
    default=None,
    metavar="PATH|NAME",
    help="TOML config file or built-in name (paper, quick, smoke). Default: paper.",
)
set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override one config value, e.g. --set experiment.n_tasks=10 (repeatable).",
)


@main.command()
@config_option
@set_option
@click.option(
    "--seed",
    type=click.IntRange(0, 2**63 - 1),
    default=0,
    show_default=True,
    help="Root seed of the run.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default="recordings/run.mcap",
    show_default=True,
    help="MCAP file to write.",
)
@click.option("--resume", is_flag=True, help="Continue an interrupted run of the same file.")
@click.option("--force", is_flag=True, help="Overwrite an existing output file.")
@click.option("--quiet", is_flag=True, help="No progress output.")
def run(config_source, overrides, seed, out, resume, force, quiet):
    """Learn N sampled targets with PoWER and record every rollout to MCAP.

    Writes OUT (one MCAP file: run metadata, every rollout, every policy update, every task's
    result). Costs about a second per 2000 rollouts; the paper-size run (60 tasks) takes
    seconds. See docs/RECORDING.md for what the file holds.
    """
    from repro.core import safeio
    from repro.core.config import load_config
    from repro.recording.run import run_experiment

    if seed < 0:
        raise ValueError("--seed must be >= 0")
    if config_source is not None and safeio.same_file(out, config_source):
        raise ValueError(f"{out} is also an input of this command (its config); write elsewhere")
    config = load_config(config_source, overrides)
    if resume and force:
        raise ValueError("--resume and --force exclude each other")
    summary = run_experiment(
        config,
        seed,
        out,
        resume=resume,
        force=force,
        quiet=quiet,
        command_line=command_line(),
    )
    if not quiet:
        click.echo(
            f"{summary['solved']}/{summary['tasks']} tasks solved, {summary['rollouts']} rollouts, "
            f"updates per task mean {summary['updates_mean']:.1f} median "
            f"{summary['updates_median']:.1f} max {summary['updates_max']}, "
            f"{summary['elapsed_s']:.1f} s -> {summary['path']}"
        )


@main.command()
@click.argument("recording", type=click.Path(dir_okay=False))
@click.option(
    "--recover",
    "recover_to",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write every readable complete task to this new file.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option(
    "--config",
    "as_config",
    is_flag=True,
    help="Print only the recording's resolved config as TOML (ready for `repro run --config`).",
)
@click.option("--force", is_flag=True, help="With --recover: overwrite an existing file.")
def inspect(recording, recover_to, as_json, as_config, force):
    """Summarise and validate (CRC-checked) a recording; optionally recover a damaged one.

    Prints the status, the counts, a per-task table (target, solved, updates, rollouts, best
    distance) and the resolved config; --config prints only the config as a TOML file.
    Exits with code 2 when the file is damaged or holds no readable run (also with --json).
    """
    from repro import recording as rec

    if not os.path.isfile(recording):
        raise FileNotFoundError(f"no such recording: {recording}")
    if sum([recover_to is not None, as_json, as_config]) > 1:
        raise ValueError("--recover, --json and --config exclude each other")
    if as_config:
        click.echo(rec.config_file_text(rec.summarize(recording)), nl=False)
        return
    if recover_to is not None:
        counts = rec.recover(recording, recover_to, overwrite=force)
        click.echo(f"recovered {counts} -> {recover_to}")
        return
    summary = rec.summarize(recording)
    if as_json:
        click.echo(json.dumps(summary, indent=2, default=str))
    else:
        click.echo(rec.format_summary(summary))
    if summary["status"] == "damaged" or summary["n_tasks"] is None:
        sys.exit(2)


@main.command()
@click.argument("recording", type=click.Path(dir_okay=False))
@click.option(
    "--keep",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also keep the re-run's recording in this file (refused if it exists, unless --force).",
)
@click.option("--force", is_flag=True, help="With --keep: overwrite an existing file.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")
@click.option("--quiet", is_flag=True, help="No progress output of the re-run.")
def verify(recording, keep, force, as_json, quiet):
    """Re-run a recording's own config and seed and check that the messages are the same.

    Compares the re-run with RECORDING message by message (the same message digest means the
    same content, byte for byte); if they differ, names the first differing message (task,
    update, rollout, fields). Also says which package versions differ from the recorded ones.
    Exit code 0 when equal, 1 when they differ, 2 on bad input. Costs as much as the run.
    """
    from repro.recording.verify import verify_recording

    if not os.path.isfile(recording):
        raise FileNotFoundError(f"no such recording: {recording}")
    result = verify_recording(recording, quiet=quiet or as_json, keep=keep, force=force)
    if as_json:
        click.echo(json.dumps(result.to_dict(), indent=1, default=str))
    else:
        click.echo(
            f"{recording}: re-ran {result.n_tasks} tasks with seed {result.root_seed} "
            f"in {result.elapsed_s:.1f} s"
        )
        for line in result.lines():
            click.echo(line)
    if not result.equal:
        sys.exit(1)


@main.command()
@click.option("--json", "as_json", is_flag=True, help="Print the figures as one JSON object.")
@click.option(
    "--seconds",
    type=float,
    default=3.0,
    show_default=True,
    callback=lambda ctx, param, value: _positive_seconds(value),
    help="Time per path (0 < S <= 600).",
)
@click.option(
    "--recording/--no-recording",
    "with_recording",
    default=True,
    show_default=True,
    help="Also time the paper-size run with and without recording.",
)
@click.option(
    "--pairs",
    type=click.IntRange(1, 100),
    default=15,
    show_default=True,
    help="Off/on pairs of the paper-size run (about 1.5 s each) for the recording overhead.",
)
def bench(as_json, seconds, with_recording, pairs):
    """Speed: fast engine vs dm_control step loop on the same policies; recording cost."""
    from repro.study.bench import run_benchmarks

    result = run_benchmarks(
        seconds=seconds, with_recording=with_recording, echo=not as_json, pairs=pairs
    )
    if as_json:
        click.echo(json.dumps(result))


@main.command()
@click.argument("recordings", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default="recordings/skill.skops",
    show_default=True,
    help="Skill file to write (a JSON summary is written next to it).",
)
@click.option(
    "--reuse-trajectories",
    "reuse",
    type=click.Choice(["updates", "rollouts"]),
    default=None,
    flag_value="updates",
    is_flag=False,
    help="Also train on PoWER's intermediate policies relabelled with where they landed: "
    "'updates' (each update's mean policy, the default when given without a value) or "
    "'rollouts' (every executed policy).",
)
@click.option(
    "--max-per-task",
    type=click.IntRange(1, 10_000),
    default=20,
    show_default=True,
    help="With --reuse-trajectories: at most this many reused samples per task.",
)
@click.option(
    "--n-neighbors",
    type=click.IntRange(1, 1000),
    default=5,
    show_default=True,
    help="kNN graph neighbours.",
)
@click.option(
    "--max-tasks",
    type=click.IntRange(2, 10_000),
    default=None,
    help="Use only each recording's first N tasks.",
)
@click.option(
    "--method",
    default="paper",
    show_default=True,
    help="Skill method (repro.skill.methods): paper, paper_reuse (= --reuse-trajectories updates), "
    "nearest_neighbour, one_chart, gp, linear.",
)
@click.option("--force", is_flag=True, help="Overwrite an existing skill file.")
def fit(recordings, out, reuse, max_per_task, n_neighbors, max_tasks, method, force):
    """Fit the parameterized skill (charts, classifier, per-chart SVRs) from recordings.

    Prints the charts found, their sizes and intrinsic dimensions, the chart count for other
    neighbour counts, and task-grouped cross-validated errors (classifier accuracy, policy
    error, where the predicted dart lands). Writes OUT (skops) and OUT.json (the summary).
    Costs a few seconds for 60 tasks; more with --reuse-trajectories rollouts.
    """
    from repro import recording as rec
    from repro.core import safeio
    from repro.learning.engine import Engine
    from repro.skill.dataset import ReuseRules
    from repro.skill.estimator import save_skill
    from repro.skill.methods import check_method
    from repro.skill.predictor import save_compiled
    from repro.skill.train import fit_skill, format_summary

    check_method(method)
    if method == "paper_reuse" and reuse is None:
        reuse = "updates"
    meta = out + ".json"
    for path in recordings:
        if not os.path.isfile(path):
            raise FileNotFoundError(f"no such recording: {path}")
    for i, a in enumerate(recordings):
        for b in recordings[:i]:
            if safeio.same_file(a, b):
                raise ValueError(f"{a} is given twice (as {b}); give each recording once")
    safeio.check_output(out, force=force, inputs=recordings)
    safeio.check_output(meta, force=force, inputs=recordings)
    loaded = [rec.read_recording(p, load_trajectories=False) for p in recordings]
    for i, r in enumerate(loaded):
        for j in range(i):
            if r.run_info == loaded[j].run_info:
                raise ValueError(
                    f"{recordings[i]} and {recordings[j]} hold the same run (same seed and "
                    "config); give each recording once"
                )
        if not r.complete or len(r.tasks) < r.run_info.n_tasks:
            click.echo(
                f"warning: {recordings[i]} is incomplete ({len(r.tasks)} of "
                f"{r.run_info.n_tasks} tasks, {'interrupted' if not r.complete else 'unfinished'}"
                " run): fitting on its completed tasks",
                err=True,
            )
    rules = None if reuse is None else ReuseRules(source=reuse, max_per_task=max_per_task)
    with Engine() as engine:
        skill, summary = fit_skill(
            loaded,
            reuse=rules,
            n_neighbors=n_neighbors,
            max_tasks=max_tasks,
            engine=engine,
            method=method,
        )
    summary["recordings"] = [os.path.abspath(p) for p in recordings]
    summary["command_line"] = command_line()
    with (
        safeio.atomic_output(out, force=force, inputs=recordings) as tmp_skill,
        safeio.atomic_output(meta, force=force, inputs=recordings) as tmp_meta,
    ):
        save_skill(skill, tmp_skill, metadata=summary)
        tmp_meta.write_text(json.dumps(summary, indent=2))
    save_compiled(skill, out)  # OUT.predict.npz (tied to the skill file by its sha256)
    click.echo(format_summary(summary, out))


@main.command()
@click.argument("skill_file", type=click.Path(dir_okay=False))
@click.option(
    "--target",
    "targets",
    nargs=2,
    type=float,
    multiple=True,
    metavar="X Z",
    help="Target (m); repeatable.",
)
@click.option(
    "--targets",
    "targets_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="A file of targets, one 'X Z' (or 'X,Z') a line; '#' starts a comment; '-' is stdin.",
)
@click.option(
    "--threshold",
    type=float,
    default=0.05,
    show_default=True,
    help="Distance (m) within which a throw counts as a hit (within_threshold).",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per target a line.")
def predict(skill_file, targets, targets_file, threshold, as_json):
    """Predict the policy for each target, throw it (simulated) and report where it lands.

    With --json, one JSON object per target and line (target, target_u, chart, policy keyed by
    parameter name, parameter_names, units, hit, surface, distance, threshold,
    within_threshold). Under a second for one target; many targets cost little more.
    """
    from repro.skill.predictor import predict_targets, read_targets

    all_targets = list(targets)
    if targets_file is not None:
        all_targets += read_targets(targets_file)
    if not all_targets:
        raise click.UsageError("give a target: --target X Z (repeatable) or --targets FILE")
    if not 0 < threshold < 10:
        raise ValueError("--threshold must be in (0, 10) metres")
    if not os.path.isfile(skill_file):
        raise FileNotFoundError(f"no such skill file: {skill_file}")
    rows, _ = predict_targets(skill_file, all_targets, threshold=threshold)
    if as_json:
        for row in rows:
            click.echo(json.dumps(row))
        return
    for row in rows:
        tgt, hit, pol = row["target"], row["hit"], list(row["policy"].values())
        click.echo(f"target ({tgt[0]:+.3f}, {tgt[1]:.3f}) m -> chart {row['chart']}")
        click.echo(
            f"policy: lambda {pol[0]:.4f}, g {pol[1]:+.4f}, weights "
            + " ".join(f"{w:+.1f}" for w in pol[2:])
        )
        verdict = "within" if row["within_threshold"] else "outside"
        click.echo(
            f"thrown: dart hits the {row['surface'].replace('_', ' ')} at ({hit[0]:+.3f}, "
            f"{hit[1]:.3f}) m, {100 * row['distance']:.1f} cm from the target ({verdict} "
            f"the {100 * threshold:g} cm threshold)"
        )


@main.command()
@config_option
@set_option
@click.option(
    "--seeds",
    type=click.IntRange(1, 100),
    default=5,
    show_default=True,
    help="Number of root seeds (0..N-1); every curve is averaged over them with a 95% band.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="reports/paper",
    show_default=True,
    help="Folder for the figures, metrics.json and REPORT.md.",
)
@click.option(
    "--recordings",
    "recordings_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Folder for the recordings it makes. Default: recordings/<name of OUT>.",
)
@click.option(
    "--workers",
    type=click.IntRange(1, 64),
    default=2,
    show_default=True,
    help="Processes (1: in-process).",
)
@click.option(
    "--executor",
    type=click.Choice(["process", "inline", "ray"]),
    default=None,
    help="Where the jobs run (default: process; inline with --workers 1; ray with --address).",
)
@click.option(
    "--address",
    default=None,
    metavar="ADDR",
    help="With --executor ray: the cluster (auto, host:port). Default: RAY_ADDRESS, else a "
    "local Ray instance with --workers CPUs.",
)
@click.option("--force", is_flag=True, help="Replace an earlier reproduction in these folders.")
@click.option("--quiet", is_flag=True, help="No progress output.")
def reproduce(
    config_source, overrides, seeds, out, recordings_dir, workers, executor, address, force, quiet
):
    """Rerun the paper's experiments (figures 2-7) over several seeds, with and without reuse.

    Per seed: 60 training tasks under each initialisation rule, 15 held-out tasks solved from
    the nearest training solution and from scratch; then, for every training-set size n, skills
    fitted on the first n tasks (plain and with trajectory reuse) are evaluated on the held-out
    tasks (policy error, landing distance before learning, PoWER updates to the threshold).
    Writes OUT/*.png, OUT/metrics.json, OUT/REPORT.md, and keeps the recordings (plus
    evaluation.json) so `repro report` can redraw everything. Paper config, 5 seeds: a few
    minutes on 2 cores.

    Beyond the paper (repro.study.comparisons), on the same held-out tasks: the other skill methods
    of `reproduce.methods` (nearest_neighbour, one_chart, gp, linear) and, with
    `reproduce.compare_selection`, the training tasks learned again in an actively chosen order
    (`experiment.selection = "active"`). Turn them off with --set reproduce.methods='["paper",
    "paper_reuse"]' --set reproduce.compare_selection=false.
    """
    from repro.core import safeio
    from repro.core.config import load_config
    from repro.present.report import report as write_report
    from repro.study.jobs import default_recordings_dir
    from repro.study.reproduce import reproduce as run_reproduction

    if seeds < 1:
        raise ValueError("--seeds must be >= 1")
    config = load_config(config_source, overrides)
    rec_dir = recordings_dir or default_recordings_dir(out)
    # both folders must be writable before minutes of learning start
    _check_report_folder(out, force)
    safeio.check_folder_writable(rec_dir)
    try:
        with contextlib.ExitStack() as stack:
            if force:  # the earlier reproduction comes back if this one fails
                stack.enter_context(safeio.replacing_files(rec_dir, _reproduction_file))
                stack.enter_context(safeio.replacing_files(out, _report_file))
            metrics = run_reproduction(
                config,
                seeds,
                out,
                rec_dir,
                workers=workers,
                executor=executor,
                address=address,
                force=force,
                quiet=quiet,
                command_line=command_line(),
                report=write_report,
            )
    except KeyboardInterrupt as exc:
        raise Interrupted(
            f"{getattr(exc, 'message', '') or 'interrupted'}: "
            + (
                f"{rec_dir} and {out} are as they were"
                if force
                else f"the recordings made so far are in {rec_dir} (an incomplete reproduction: "
                "run again with --force to start over)"
            ),
            getattr(exc, "exit_code", EXIT_INTERRUPTED),
        ) from None
    if not quiet:
        total = metrics.get("elapsed_s", {}).get("total", {}).get("wall_s", float("nan"))
        click.echo(
            f"report written to {os.path.join(out, 'REPORT.md')} "
            f"(learning and evaluation {total:.0f} s)"
        )


@main.command()
@config_option
@set_option
@click.option(
    "--grid",
    "grid",
    multiple=True,
    metavar="KEY=V1,V2,...",
    help="A swept setting and its values, e.g. --grid power.sigma_w=5,10,20 (repeatable: every "
    "combination is a cell).",
)
@click.option(
    "--seeds",
    type=click.IntRange(1, 100),
    default=5,
    show_default=True,
    help="Root seeds 0..N-1 of every cell.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder for sweep.json, SWEEP.md, the figures and one folder a cell.",
)
@click.option(
    "--executor",
    type=click.Choice(["ray", "process", "inline"]),
    default="ray",
    show_default=True,
    help="Where the jobs run: Ray tasks (a local instance or --address), a local process "
    "pool, or this process.",
)
@click.option(
    "--address",
    default=None,
    metavar="ADDR",
    help="The Ray cluster to run on (auto, host:port). Default: RAY_ADDRESS, else a local Ray "
    "instance, shut down afterwards.",
)
@click.option(
    "--workers",
    type=click.IntRange(1, 4096),
    default=None,
    help="CPUs of the local Ray instance, or processes of the pool. Default: all the cores.",
)
@click.option("--resume", is_flag=True, help="Keep the finished cells and jobs; run the rest.")
@click.option("--force", is_flag=True, help="Replace an earlier sweep in OUT.")
@click.option("--quiet", is_flag=True, help="No progress output.")
def sweep(
    config_source, overrides, grid, seeds, out, executor, address, workers, resume, force, quiet
):
    """Run the section-6 study for every combination of --grid values, over many seeds.

    Each cell is `repro reproduce` with the cell's values as --set overrides (--set applies to
    every cell) and writes OUT/<cell>/ exactly as `repro reproduce --out OUT/<cell>
    --recordings OUT/<cell>/recordings` would. The jobs of all cells run at once on Ray (or
    --executor process|inline); the driver writes every file. Then OUT/sweep.json, OUT/SWEEP.md
    (headline metrics per cell with 95% intervals, the paper's values, the best cell per
    metric, what the results are sensitive to) and OUT/sweep_<key>.png.
    """
    from repro.present.report import report as write_report
    from repro.study.sweep import parse_grid, run_sweep

    parsed = parse_grid(grid)
    log = (lambda _m: None) if quiet else (lambda m: click.echo(m, err=True))
    try:
        run_sweep(
            out,
            base=config_source,
            grid=parsed,
            sets=overrides,
            seeds=seeds,
            executor=executor,
            address=address,
            workers=workers,
            resume=resume,
            force=force,
            command_line=command_line(),
            log=log,
            report=write_report,
        )
    except KeyboardInterrupt as exc:
        raise Interrupted(
            f"{getattr(exc, 'message', '') or 'interrupted'}: the finished cells and jobs are "
            f"kept in {out}; --resume runs the rest",
            getattr(exc, "exit_code", EXIT_INTERRUPTED),
        ) from None
    click.echo(f"sweep written to {os.path.join(out, 'SWEEP.md')}")


@main.command()
@click.argument("recordings_dir", type=click.Path(file_okay=False))
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder for the redrawn figures, metrics.json and REPORT.md.",
)
@click.option("--force", is_flag=True, help="Replace an earlier report in OUT.")
def report(recordings_dir, out, force):
    """Redraw every figure, metrics.json and REPORT.md from a reproduction's saved recordings.

    Reads only RECORDINGS_DIR (the MCAP files and evaluation.json that `repro reproduce`
    kept); learns nothing. Seconds.
    """
    from repro.core import safeio
    from repro.present.report import report as redraw

    if not os.path.isdir(recordings_dir):
        raise FileNotFoundError(f"no such folder: {recordings_dir}")
    _check_report_folder(out, force)
    with safeio.replacing_files(out, _report_file) if force else contextlib.nullcontext():
        redraw(recordings_dir, out)
    click.echo(f"report written to {os.path.join(out, 'REPORT.md')}")


@main.command()
@config_option
@set_option
@click.option("--seeds", type=click.IntRange(1, 100), default=5, show_default=True)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="reports/ablation",
    show_default=True,
    help="Folder for ablation.json, ABLATION.md and each step's metrics.json.",
)
@click.option(
    "--recordings",
    "recordings_dir",
    type=click.Path(file_okay=False),
    default="recordings/ablation",
    show_default=True,
    help="Folder for each step's recordings (one sub-folder a step, replaced).",
)
@click.option("--workers", type=click.IntRange(1, 64), default=2, show_default=True)
@click.option("--force", is_flag=True, help="Replace an earlier ablation in these folders.")
@click.option("--quiet", is_flag=True, help="No progress output.")
def ablation(config_source, overrides, seeds, out, recordings_dir, workers, force, quiet):
    """Run the study once per design choice: the previous design, each change, exploration.

    Each step is the section-6 study (plain skill, sizes 6, 9, 10, 15, 20, 24) with the step's
    --set overrides of the base config (default paper; --set applies to every step). Writes
    OUT/ablation.json and OUT/ABLATION.md (one table, the paper's row on top) and each step's
    metrics.json. Paper config, 5 seeds: about 10 minutes on 2 cores.
    """
    from repro.core import safeio
    from repro.study.ablation import run_ablation

    _load_config(config_source, overrides)  # a bad --set fails here, before anything runs
    # both folders must be writable, and an earlier ablation is kept unless --force
    if os.path.exists(os.path.join(out, "ablation.json")) and not force:
        raise FileExistsError(
            f"{out} already holds an ablation (ablation.json); pass --force to replace it"
        )
    safeio.check_folder_writable(out)
    safeio.check_folder_writable(recordings_dir)
    log = (lambda _m: None) if quiet else (lambda m: click.echo(m, err=True))
    run_ablation(
        out,
        recordings_dir,
        base=config_source or "paper",
        seeds=seeds,
        workers=workers,
        extra_overrides=overrides,
        command_line=command_line(),
        log=log,
    )
    click.echo(f"ablation written to {os.path.join(out, 'ABLATION.md')}")


@main.command()
@config_option
@set_option
@click.option(
    "--param",
    default="power.sigma_g",
    show_default=True,
    help="The setting to calibrate (section.key).",
)
@click.option(
    "--values",
    default="0.25,0.3,0.35,0.4,0.5",
    show_default=True,
    help="Comma-separated values to try.",
)
@click.option("--seeds", type=click.IntRange(1, 100), default=5, show_default=True)
@click.option("--workers", type=click.IntRange(1, 64), default=2, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
def calibrate(config_source, overrides, param, values, seeds, workers, as_json):
    """Updates PoWER needs from scratch on the held-out tasks, for several values of a setting.

    The paper reports 22 updates from scratch but not its exploration widths; this prints, for
    each value of PARAM, the mean over seeds (95% interval), the median and the number of runs
    censored at the cap (reproduce.improve_max_updates). Writes nothing. Seconds per value.
    """
    from repro.study.ablation import calibrate as run_calibration

    try:
        numbers = [float(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--values takes comma-separated numbers, got {values!r}") from None
    if not numbers:
        raise ValueError("--values needs at least one number")
    for v in numbers:
        _load_config(config_source, (*overrides, f"{param}={v!r}"))
    rows = run_calibration(
        param,
        numbers,
        base=config_source or "paper",
        seeds=seeds,
        extra_overrides=overrides,
        workers=workers,
    )
    if as_json:
        click.echo(json.dumps(rows, indent=1))
        return
    click.echo(f"{param:>16}  mean updates [95% CI]   median  censored (cap)")
    for r in rows:
        ci = "" if r["ci_low"] != r["ci_low"] else f" [{r['ci_low']:.1f}, {r['ci_high']:.1f}]"
        click.echo(
            f"{r['value']:>16g}  {r['mean']:5.1f}{ci:<16}  {r['median']:6.1f}  "
            f"{r['censored']}/{r['n']} ({r['cap']})"
        )


def _load_config(config_source, overrides):
    from repro.core.config import load_config

    return load_config(config_source, overrides)


@main.command()
@click.argument("recording", type=click.Path(dir_okay=False))
@click.option(
    "--skill",
    "skill_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="A skill from `repro fit`: adds its charts, curves and a sweep of predicted throws.",
)
@click.option("--task", type=int, default=None, help="Animate every rollout of this task.")
@click.option(
    "--animate",
    type=click.Choice(["default", "final", "all", "none"]),
    default="default",
    show_default=True,
    help="Which rollouts are animated: default = each update's mean-policy throw and each "
    "task's final throw (plus every rollout of --task); all = every rollout.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default=None,
    help="The .rrd file to write. Default: RECORDING with .rrd instead of .mcap.",
)
@click.option("--spawn", is_flag=True, help="Open the native Rerun viewer on it.")
@click.option("--serve", is_flag=True, help="Serve the web viewer on 127.0.0.1 (Ctrl-C stops).")
@click.option(
    "--screenshot",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also save a headless screenshot of the default layout (needs a Vulkan driver).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing OUT or screenshot file.")
def view(recording, skill_file, task, animate, out, spawn, serve, screenshot, force):
    """Write a Rerun recording: replay the throws, PoWER's progress, the manifold, the skill.

    Writes OUT (.rrd) with a default layout (tabs Overview, PoWER, Policy, Manifold, Skill);
    docs/RECORDING.md lists every entity and timeline. Seconds for a paper-size run. Open it with
    `rerun OUT` or `rerun --serve-web OUT --bind 127.0.0.1` (printed as they run from here, e.g.
    `.venv/bin/rerun OUT` when the environment is not activated).
    """
    import warnings

    from repro.core import commands, safeio
    from repro.present import view as rview
    from repro.skill.analysis import analyze_run

    if not os.path.isfile(recording):
        raise FileNotFoundError(f"no such recording: {recording}")
    if skill_file is not None and not os.path.isfile(skill_file):
        raise FileNotFoundError(f"no such skill file: {skill_file}")
    if spawn and serve:
        raise ValueError("--spawn and --serve exclude each other")
    if task is not None and task < 0:
        raise ValueError(f"--task must be >= 0, got {task}")
    out = out or os.path.splitext(recording)[0] + ".rrd"
    inputs = [p for p in (recording, skill_file) if p is not None]
    safeio.check_output(out, force=force, inputs=inputs)
    if screenshot:
        if safeio.same_file(screenshot, out) or os.path.abspath(screenshot) == os.path.abspath(out):
            raise ValueError("--screenshot and --out name the same file")
        safeio.check_output(screenshot, force=force, inputs=[*inputs, out])
    if spawn and not rview.display_available():
        raise ValueError(rview.NO_DISPLAY)  # before anything is written
    with warnings.catch_warnings(record=True, action="always", category=rview.ViewWarning):
        rec, charts, sweep = analyze_run(recording, skill_file)  # what the view draws
        summary = rview.write_view(
            rec, out, charts=charts, skill_sweep=sweep, task=task, animate=animate, overwrite=force
        )
    for warning in summary.warnings:
        click.echo(f"warning: {warning}", err=True)
    click.echo(summary.line())
    click.echo(
        f"open it: {commands.command('rerun', out)}   "
        f"(web: {commands.command('rerun', '--serve-web', out, '--bind', '127.0.0.1')})"
    )
    try:
        if screenshot:
            rview.screenshot(out, screenshot)
            click.echo(f"screenshot -> {screenshot}")
        if spawn:
            proc = rview.spawn_viewer(out)
            click.echo(f"native viewer started (pid {proc.pid})")
        if serve:
            web = rview.serve_web(out, bind="127.0.0.1")
            click.echo(f"serving the web viewer at {web.url} (Ctrl-C stops)")
            try:
                web.process.wait()
            except KeyboardInterrupt:
                web.terminate()
                click.echo("stopped the web viewer", err=True)
                return
            raise rview.ViewerError(f"the web viewer exited with code {web.process.returncode}")
    except RuntimeError as exc:  # ViewerError, screenshot failures
        raise ValueError(str(exc)) from None


if __name__ == "__main__":
    main()
