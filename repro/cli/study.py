"""The commands of the paper's study: `reproduce` (the study over several seeds), `report`
(redraw it from the recordings kept), `sweep` (the study for every cell of a grid of settings),
`ablation` (once per design choice) and `calibrate` (PoWER's updates from scratch for several
values of a setting).

Each is a thin shell over `repro.study` (and `repro.present.report` for the report), imported
inside the command so that ``repro --help`` stays instant. The folders a study writes are
checked before minutes of learning start. With --force the new reproduction or report is
written beside the earlier one and swapped in only when complete (`repro.core.replacing.
replacing_files`): a failure, Ctrl-C or a kill leaves the earlier one in place.
"""

from __future__ import annotations

import dataclasses
import errno
import fnmatch
import json
import os
from pathlib import Path

import click

from repro.cli.group import Interrupted, command_line
from repro.cli.options import (
    config_options,
    executor_options,
    first_seed_option,
    force_option,
    json_option,
    out_folder_option,
    quiet_option,
    recordings_folder_option,
    seed_list,
    seeds_option,
    workers_option,
)

__all__ = ["REPORT_FILES", "ablation", "calibrate", "reach", "report", "reproduce", "sweep"]

REPORT_FILES = (
    "REPORT.md",
    "metrics.json",
    "fig*.png",
    "fig*.svg",
    "methods_figure*.png",
    "methods_figure*.svg",
    "selection_figure*.png",
    "selection_figure*.svg",
)
"""What `repro reproduce` and `repro report` write into their --out folder."""


def _report_file(name: str) -> bool:
    return any(fnmatch.fnmatch(name, pattern) for pattern in REPORT_FILES)


def _reproduction_file(name: str) -> bool:
    from repro.study.files import is_study_output

    return is_study_output(name)


def _report_set(out):
    """The report in `out`, as `repro.core.replacing.replacing_files` replaces it."""
    from repro.core.replacing import FileSet

    return FileSet(out, _report_file, "report", ("metrics.json", "REPORT.md"))


def _reproduction_set(rec_dir):
    """A reproduction's recordings and evaluation.json in `rec_dir`."""
    from repro.core.replacing import FileSet
    from repro.study.files import EVALUATION_FILE

    return FileSet(rec_dir, _reproduction_file, "recordings", (EVALUATION_FILE,))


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


def _progress_log(quiet: bool):
    """Where a long command's progress lines go: stderr, or nowhere with --quiet."""
    return (lambda _m: None) if quiet else (lambda m: click.echo(m, err=True))


def _load_config(config_source, overrides):
    from repro.core.config import load_config

    return load_config(config_source, overrides)


@click.command()
@config_options
@seeds_option(
    "Number of root seeds (S..S+N-1, S the --first-seed); every curve is averaged over them "
    "with a 95% band."
)
@first_seed_option()
@out_folder_option("Folder for the figures, metrics.json and REPORT.md.", default="reports/paper")
@recordings_folder_option(
    "Folder for the recordings it makes. Default: recordings/<name of OUT>.", default=None
)
@workers_option()
@executor_options(
    default=None,
    executor_help="Where the jobs run (default: process; inline with --workers 1; ray with "
    "--address).",
    address_help="With --executor ray: the cluster (auto, host:port). Default: RAY_ADDRESS, else "
    "a local Ray instance with --workers CPUs.",
)
@force_option("Replace an earlier reproduction in these folders.")
@quiet_option()
def reproduce(
    config_source,
    overrides,
    seeds,
    first_seed,
    out,
    recordings_dir,
    workers,
    executor,
    address,
    force,
    quiet,
):
    """Rerun the paper's experiments (figures 2-7) over several seeds, with and without reuse.

    Per seed: 60 training tasks under each initialisation rule, 15 held-out tasks solved from
    the nearest training solution and from scratch; then, for every training-set size n, skills
    fitted on the first n tasks (plain and with trajectory reuse) are evaluated on the held-out
    tasks (policy error, landing distance before learning, PoWER updates to the threshold).
    Writes OUT/*.png, OUT/metrics.json, OUT/REPORT.md, and keeps the recordings (plus
    evaluation.json) so `repro report` can redraw everything.

    Beyond the paper (repro.study.comparisons), on the same held-out tasks: the other skill methods
    of `reproduce.methods` (paper_hindsight, nearest_neighbour, one_chart, gp, linear) and, with
    `reproduce.compare_selection`, the training tasks learned again in an actively chosen order
    (`experiment.selection = "active"`). Keep only the paper's skill with --set
    reproduce.methods='["paper", "paper_reuse", "paper_hindsight"]' --set
    reproduce.compare_selection=false.
    """
    from repro.core import replacing, safeio
    from repro.core.config import load_config
    from repro.present.report import report as write_report
    from repro.study.files import default_recordings_dir
    from repro.study.options import StudyOptions
    from repro.study.reproduce import reproduce as run_reproduction

    if seeds < 1:
        raise ValueError("--seeds must be >= 1")
    study_seeds = seed_list(first_seed, seeds)
    config = load_config(config_source, overrides).check_study(study_seeds)
    rec_dir = recordings_dir or default_recordings_dir(out)
    sets = (_reproduction_set(rec_dir), _report_set(out))
    replacing.recover_replacements(*sets)  # what a killed --force run left, first
    options = StudyOptions(
        out_dir=out,
        recordings_dir=rec_dir,
        seeds=study_seeds,
        workers=workers,
        executor=executor,
        address=address,
        force=force,
        quiet=quiet,
        command_line=command_line(),
        report=write_report,
    )
    # both folders must be writable before minutes of learning start
    _check_report_folder(out, force)
    safeio.check_folder_writable(rec_dir)
    try:
        # with --force the study writes beside the earlier one, swapped in when complete
        with replacing.replacing_files(*sets, stage=force) as (rec_to, out_to):
            staged = dataclasses.replace(
                options, out_dir=out_to, recordings_dir=rec_to, names=(rec_dir, out)
            )
            metrics = run_reproduction(config, staged)
    except KeyboardInterrupt as exc:
        raise Interrupted.after(
            exc,
            f"{rec_dir} and {out} are as they were"
            if force
            else f"the recordings made so far are in {rec_dir} (an incomplete reproduction: "
            "run again with --force to start over)",
        ) from None
    if not quiet:
        total = metrics.get("elapsed_s", {}).get("total", {}).get("wall_s", float("nan"))
        click.echo(
            f"report written to {os.path.join(out, 'REPORT.md')} "
            f"(learning and evaluation {total:.0f} s)"
        )


@click.command()
@config_options
@click.option(
    "--grid",
    "grid",
    multiple=True,
    metavar="KEY=V1,V2,...",
    help="A swept setting and its values, e.g. --grid power.sigma_w=5,10,20 (repeatable: every "
    "combination is a cell).",
)
@seeds_option("Number of root seeds (S..S+N-1) of every cell.")
@first_seed_option()
@out_folder_option("Folder for sweep.json, SWEEP.md, the figures and one folder a cell.")
@executor_options(
    default="ray",
    executor_help="Where the jobs run: Ray tasks (a local instance or --address), a local "
    "process pool, or this process.",
    address_help="The Ray cluster to run on (auto, host:port). Default: RAY_ADDRESS, else a "
    "local Ray instance, shut down afterwards.",
)
@click.option(
    "--workers",
    type=click.IntRange(1, 4096),
    default=None,
    help="CPUs of the local Ray instance, or processes of the pool. Default: all the cores.",
)
@click.option("--resume", is_flag=True, help="Keep the finished cells and jobs; run the rest.")
@force_option("Replace an earlier sweep in OUT.")
@quiet_option()
def sweep(
    config_source,
    overrides,
    grid,
    seeds,
    first_seed,
    out,
    executor,
    address,
    workers,
    resume,
    force,
    quiet,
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
    from repro.present.summaries import sweep_markdown
    from repro.study.options import StudyOptions
    from repro.study.sweep import parse_grid, run_sweep

    parsed = parse_grid(grid)
    options = StudyOptions(
        out_dir=out,
        seeds=seed_list(first_seed, seeds),
        workers=workers,
        executor=executor,
        address=address,
        force=force,
        resume=resume,
        quiet=quiet,
        command_line=command_line(),
        log=_progress_log(quiet),
        report=write_report,
        summary=sweep_markdown,
    )
    try:
        run_sweep(options, base=config_source, grid=parsed, sets=overrides)
    except KeyboardInterrupt as exc:
        raise Interrupted.after(
            exc, f"the finished cells and jobs are kept in {out}; --resume runs the rest"
        ) from None
    click.echo(f"sweep written to {os.path.join(out, 'SWEEP.md')}")


@click.command()
@click.argument("recordings_dir", type=click.Path(file_okay=False))
@out_folder_option("Folder for the redrawn figures, metrics.json and REPORT.md.")
@force_option("Replace an earlier report in OUT.")
def report(recordings_dir, out, force):
    """Redraw every figure, metrics.json and REPORT.md from a reproduction's saved recordings.

    Reads only RECORDINGS_DIR (the MCAP files and evaluation.json that `repro reproduce`
    kept); learns nothing. Seconds.
    """
    from repro.core import replacing
    from repro.present.report import report as redraw

    if not os.path.isdir(recordings_dir):
        raise FileNotFoundError(f"no such folder: {recordings_dir}")
    # what a killed --force run left, first: in OUT, and in the recordings it reads
    replacing.recover_replacements(_reproduction_set(recordings_dir), _report_set(out))
    _check_report_folder(out, force)
    # with --force the report is drawn beside the earlier one, swapped in when complete
    with replacing.replacing_files(_report_set(out), stage=force) as (out_to,):
        names = (Path(recordings_dir), Path(out))
        redraw(recordings_dir, out_to, log=lambda _m: None, names=names)  # one line, below
    click.echo(f"report written to {os.path.join(out, 'REPORT.md')}")


@click.command()
@config_options
@seeds_option("Number of root seeds (S..S+N-1) of every step.")
@first_seed_option()
@out_folder_option(
    "Folder for ablation.json, ABLATION.md and each step's metrics.json.",
    default="reports/ablation",
)
@recordings_folder_option(
    "Folder for each step's recordings (one sub-folder a step, replaced).",
    default="recordings/ablation",
)
@workers_option()
@force_option("Replace an earlier ablation in these folders.")
@quiet_option()
def ablation(
    config_source, overrides, seeds, first_seed, out, recordings_dir, workers, force, quiet
):
    """Run the study once per design choice: the previous design, each change, exploration.

    Each step is the section-6 study (plain skill, sizes 6, 9, 10, 15, 20, 24) with the step's
    --set overrides of the base config (default paper; --set applies to every step). Writes
    OUT/ablation.json and OUT/ABLATION.md (one table, the paper's row on top) and each step's
    metrics.json.
    """
    from repro.core import safeio
    from repro.present.summaries import ablation_markdown
    from repro.study.ablation import run_ablation
    from repro.study.options import StudyOptions

    study_seeds = seed_list(first_seed, seeds)
    _load_config(config_source, overrides)  # a bad --set fails here, before anything runs
    # both folders must be writable, and an earlier ablation is kept unless --force
    if os.path.exists(os.path.join(out, "ablation.json")) and not force:
        raise FileExistsError(
            f"{out} already holds an ablation (ablation.json); pass --force to replace it"
        )
    safeio.check_folder_writable(out)
    safeio.check_folder_writable(recordings_dir)
    options = StudyOptions(
        out_dir=out,
        recordings_dir=recordings_dir,
        seeds=study_seeds,
        workers=workers,
        quiet=quiet,
        command_line=command_line(),
        log=_progress_log(quiet),
        summary=ablation_markdown,
    )
    run_ablation(options, base=config_source or "paper", extra_overrides=overrides)
    click.echo(f"ablation written to {os.path.join(out, 'ABLATION.md')}")


@click.command()
@config_options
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
@seeds_option("Number of root seeds (S..S+N-1) of every value.")
@first_seed_option()
@workers_option()
@json_option("Print the rows as JSON.")
def calibrate(config_source, overrides, param, values, seeds, first_seed, workers, as_json):
    """Updates PoWER needs from scratch on the held-out tasks, for several values of a setting.

    The paper reports 22 updates from scratch but not its exploration widths; this prints, for
    each value of PARAM, the mean over seeds (95% interval), the median and the number of runs
    censored at the cap (reproduce.improve_max_updates). Writes nothing. Seconds per value.

    Calibrate on seeds no study reports (``make calibrate``: --first-seed 100 --seeds 20, the
    config's ``[calibration]`` seeds, which `repro reproduce`, `sweep` and `ablation` then
    refuse); the first line says whether the seeds are the config's calibration seeds.
    """
    from repro.study.ablation import calibrate as run_calibration

    try:
        numbers = [float(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--values takes comma-separated numbers, got {values!r}") from None
    if not numbers:
        raise ValueError("--values needs at least one number")
    study_seeds = seed_list(first_seed, seeds)
    for v in numbers:
        config = _load_config(config_source, (*overrides, f"{param}={v!r}"))
    rows = run_calibration(
        param,
        numbers,
        base=config_source or "paper",
        seeds=study_seeds,
        extra_overrides=overrides,
        workers=workers,
    )
    if as_json:
        click.echo(json.dumps(rows, indent=1))
        return
    cal = config.calibration
    which = (
        "the config's calibration seeds"
        if study_seeds == cal.seeds
        else f"not the config's calibration seeds {cal.first_seed}-{cal.seeds[-1]}"
    )
    click.echo(f"seeds {study_seeds[0]}-{study_seeds[-1]} ({which}); target {cal.target:g} updates")
    click.echo(f"{param:>16}  mean updates [95% CI]   median  censored (cap)")
    for r in rows:
        ci = "" if r["ci_low"] != r["ci_low"] else f" [{r['ci_low']:.1f}, {r['ci_high']:.1f}]"
        click.echo(
            f"{r['value']:>16g}  {r['mean']:5.1f}{ci:<16}  {r['median']:6.1f}  "
            f"{r['censored']}/{r['n']} ({r['cap']})"
        )


@click.command("reach")
@config_options
@seeds_option("Number of root seeds (S..S+N-1) of the variant's training runs.")
@first_seed_option()
@out_folder_option("Folder for REPORT.md and metrics.json.", default="reports/reach")
@recordings_folder_option("Folder for the training runs' MCAP files.", default="recordings/reach")
@click.option(
    "--grid",
    type=click.IntRange(4, 200),
    default=16,
    show_default=True,
    help="Targets of the reachability map along the surface.",
)
@click.option(
    "--map-updates",
    type=click.IntRange(1, 1000),
    default=40,
    show_default=True,
    help="PoWER updates per target and start in the reachability map.",
)
@force_option("Replace an earlier reach study in these folders.")
@quiet_option()
def reach(
    config_source,
    overrides,
    seeds,
    first_seed,
    out,
    recordings_dir,
    grid,
    map_updates,
    force,
    quiet,
):
    """Reachability of each throw family, and the chart structure where it forces two charts.

    Measures, for several release windows, which family (g > 0, g < 0 swings) PoWER lands on
    which target of a grid along the surface, then runs in the config's domain variant (default
    config: reach), for every seed, the paper's protocol (recorded into RECORDINGS) and the same
    with a failed warm start retried from scratch, each on surface targets and on targets in
    the room's interior (a 2-D task space). Writes, into OUT, REPORT.md and metrics.json: charts
    per seed, where the classifier switches chart against the reachability boundary, the
    families left and right of the arm and each chart's intrinsic dimension (docs/REACH.md).
    """
    from repro.core import safeio
    from repro.present.reach_report import reach_markdown
    from repro.study.reach import run_reach_study

    config = _load_config(config_source or "reach", overrides)
    study_seeds = seed_list(first_seed, seeds)
    config.check_study(study_seeds)
    _check_report_folder(out, force)
    runs = [os.path.join(recordings_dir, f"train-s{s}.mcap") for s in study_seeds]
    if not force and any(os.path.exists(p) for p in runs):
        raise FileExistsError(
            f"{recordings_dir} already holds this study's runs; pass --force to replace them"
        )
    safeio.check_folder_writable(recordings_dir)
    log = (lambda _msg: None) if quiet else (lambda msg: click.echo(msg, err=True))
    run_reach_study(
        config,
        study_seeds,
        out,
        recordings_dir,
        n_grid=grid,
        map_updates=map_updates,
        summary=reach_markdown,
        log=log,
    )
    click.echo(f"wrote {os.path.join(out, 'REPORT.md')} and metrics.json")
