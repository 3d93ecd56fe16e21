"""The commands that make and check recordings: `run`, `inspect`, `verify`, and `bench` (the
speed of the engine and the cost of recording).

Each is a thin shell over `repro.recording` (and `repro.bench.speed`), imported inside the
command so that ``repro --help`` stays instant.
"""

from __future__ import annotations

import json
import os
import shlex
import sys

import click

from repro.cli.group import command_line
from repro.cli.options import (
    config_options,
    force_option,
    json_option,
    out_file_option,
    positive_seconds,
    quiet_option,
    recording_argument,
)

__all__ = ["bench", "inspect", "run", "verify"]


@click.command()
@config_options
@click.option(
    "--seed",
    type=click.IntRange(0, 2**63 - 1),
    default=0,
    show_default=True,
    help="Root seed of the run.",
)
@out_file_option("MCAP file to write.", default="recordings/run.mcap")
@click.option("--resume", is_flag=True, help="Continue an interrupted run of the same file.")
@force_option("Overwrite an existing output file.")
@quiet_option()
@click.option(
    "--spawn",
    is_flag=True,
    help="Also stream the run, as it learns, to a new native Rerun viewer (needs a display).",
)
@click.option(
    "--connect",
    "connect_url",
    metavar="URL",
    default=None,
    help="Also stream the run, as it learns, to the Rerun viewer or gRPC server at URL "
    "(rerun+http://HOST:PORT/proxy; `rerun` listens at rerun+http://127.0.0.1:9876/proxy).",
)
def run(config_source, overrides, seed, out, resume, force, quiet, spawn, connect_url):
    """Learn N sampled targets with PoWER and record every rollout to MCAP.

    Writes OUT (one MCAP file: run metadata, every rollout, every policy update, every task's
    result); `repro bench` measures its speed. See docs/RECORDING.md for what the file holds.
    With --spawn or --connect, each task is also drawn in Rerun once it is recorded (the
    layout of `repro view`); the MCAP file is the same either way (and its recorded command
    line leaves these two options out).
    """
    from repro.core import safeio
    from repro.core.config import load_config
    from repro.runs.run import run_experiment

    if seed < 0:
        raise ValueError("--seed must be >= 0")
    if config_source is not None and safeio.same_file(out, config_source):
        raise ValueError(f"{out} is also an input of this command (its config); write elsewhere")
    config = load_config(config_source, overrides)
    if resume and force:
        raise ValueError("--resume and --force exclude each other")
    live = _live_view(spawn, connect_url)  # before the run: a failure records nothing
    try:
        summary = run_experiment(
            config,
            seed,
            out,
            resume=resume,
            force=force,
            quiet=quiet,
            command_line=_without_live_options(command_line()),
            on_task=None if live is None else live.task,
        )
    finally:
        if live is not None:
            live.close()
    if not quiet:
        click.echo(
            f"{summary['solved']}/{summary['tasks']} tasks solved, {summary['rollouts']} rollouts, "
            f"updates per task mean {summary['updates_mean']:.1f} median "
            f"{summary['updates_median']:.1f} max {summary['updates_max']}, "
            f"{summary['elapsed_s']:.1f} s -> {summary['path']}"
        )


def _live_view(spawn: bool, connect_url: str | None):
    """The `repro.present.view.live.LiveView` that --spawn or --connect asks for (None: neither);
    one line (exit 2) when Rerun is missing, there is no display or no viewer at the URL."""
    if not spawn and connect_url is None:
        return None
    if spawn and connect_url is not None:
        raise ValueError("--spawn and --connect exclude each other")
    import importlib.util

    if importlib.util.find_spec("rerun") is None:
        raise ValueError(
            "the live view needs the Rerun SDK, which the runtime install (make demo) leaves "
            "out: pip install 'repro[view]', or make view / make setup in a clone"
        )
    from repro.cli.viewer import import_rerun_quietly
    from repro.present.view import display_available
    from repro.present.view.live import LiveView, check_grpc_url
    from repro.present.view.viewer import ViewerError

    if spawn and not display_available():
        raise ValueError(
            "--spawn: no display for the native viewer (DISPLAY and WAYLAND_DISPLAY are not "
            "set); stream to a viewer elsewhere with --connect URL, or `repro view` the "
            "recording after the run"
        )
    import_rerun_quietly()
    try:
        if spawn:
            return LiveView.spawn()
        assert connect_url is not None
        return LiveView.connect(check_grpc_url(connect_url))
    except ViewerError as exc:
        raise ValueError(str(exc)) from None


def _without_live_options(line: str) -> str:
    """``line`` (a `repro run` command line) without --spawn and --connect URL: they change
    nothing in the recording, so the command it records is the same with or without them."""
    words, out, skip = shlex.split(line), [], False
    for word in words:
        if skip:
            skip = False
        elif word == "--connect":
            skip = True
        elif word != "--spawn" and not word.startswith("--connect="):
            out.append(word)
    return shlex.join(out)


@click.command()
@recording_argument
@click.option(
    "--recover",
    "recover_to",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write every readable complete task to this new file.",
)
@json_option("Print the summary as JSON.")
@click.option(
    "--config",
    "as_config",
    is_flag=True,
    help="Print only the recording's resolved config as TOML (ready for `repro run --config`).",
)
@force_option("With --recover: overwrite an existing file.")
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


@click.command()
@recording_argument
@click.option(
    "--keep",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also keep the re-run's recording in this file (refused if it exists, unless --force).",
)
@force_option("With --keep: overwrite an existing file.")
@json_option("Print the result as one JSON object.")
@quiet_option("No progress output of the re-run.")
def verify(recording, keep, force, as_json, quiet):
    """Re-run a recording's own config and seed and check that the messages are the same.

    Compares the re-run with RECORDING message by message (the same message digest means the
    same content, byte for byte); if they differ, names the first differing message (task,
    update, rollout, fields). Also says which package versions differ from the recorded ones.
    Exit code 0 when equal, 1 when they differ, 2 on bad input. Costs as much as the run.
    """
    from repro.runs.verify import verify_recording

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


@click.command()
@json_option("Print the figures as one JSON object.")
@click.option(
    "--seconds",
    type=float,
    default=3.0,
    show_default=True,
    callback=positive_seconds,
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
    from repro.bench.speed import run_benchmarks

    result = run_benchmarks(
        seconds=seconds, with_recording=with_recording, echo=not as_json, pairs=pairs
    )
    if as_json:
        click.echo(json.dumps(result))
