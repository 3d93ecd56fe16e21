"""The options several `repro` commands share, defined once, and the CLI's own validators.

Each decorator fixes an option's name, the Python parameter it fills, its type, range and
default, so ``--seeds`` or ``--workers`` mean and accept the same everywhere. Where the same flag
does a command-specific thing (what ``--force`` replaces, what ``--json`` prints) the command
passes its own help text; the definition stays here. Options only one command has stay with
that command.

    @click.command()
    @config_options
    @seeds_option("Root seeds of every cell.")
    @first_seed_option()
    @quiet_option()
    def sweep(config_source, overrides, seeds, first_seed, quiet): ...

Imports only click (`repro --help` stays instant).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import click

__all__ = [
    "EXECUTORS",
    "config_option",
    "config_options",
    "executor_options",
    "first_seed_option",
    "force_option",
    "json_option",
    "out_file_option",
    "out_folder_option",
    "positive_seconds",
    "quiet_option",
    "recording_argument",
    "recordings_folder_option",
    "seed_list",
    "seeds_option",
    "set_option",
    "workers_option",
]

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]

MAX_SEED = 2**63 - 1
"""The largest root seed: `repro.core.config.MAX_SEED`, repeated here (that module is not
imported by ``--help``), the upper bound of ``repro run --seed``."""

EXECUTORS = ("ray", "process", "inline")
"""Where a study's jobs can run: `repro.jobs.executors.EXECUTORS`, repeated here because that
module takes seconds to import (tests/test_cli.py checks that the two agree)."""


def _together(*decorators: Decorator) -> Decorator:
    """One decorator applying several, listed in the order their options appear in --help."""

    def apply(f: Callable[..., Any]) -> Callable[..., Any]:
        for decorator in reversed(decorators):
            f = decorator(f)
        return f

    return apply


# -- the config every learning command starts from ---------------------------------------------

config_option = click.option(
    "--config",
    "config_source",
    default=None,
    metavar="PATH|NAME",
    help="TOML config file or built-in name (paper, quick, smoke, reach). Default: paper.",
)
set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override one config value, e.g. --set experiment.n_tasks=10 (repeatable).",
)
config_options = _together(config_option, set_option)
"""``--config`` and ``--set`` (parameters ``config_source``, ``overrides``)."""


# -- the study: seeds and where its jobs run ---------------------------------------------------


def seeds_option(help: str) -> Decorator:
    """``--seeds N`` (1..100, default 5): the number of root seeds of a study (from
    ``--first-seed``, default 0)."""
    return click.option(
        "--seeds", type=click.IntRange(1, 100), default=5, show_default=True, help=help
    )


def first_seed_option() -> Decorator:
    """``--first-seed S`` (0..`MAX_SEED`, default 0): a study's root seeds are S .. S+N-1 (N the
    ``--seeds``), so studies on disjoint seeds (a calibration's, another report's) can be run
    and reported side by side; `seed_list` checks S+N-1."""
    return click.option(
        "--first-seed",
        "first_seed",
        type=click.IntRange(0, MAX_SEED),
        default=0,
        show_default=True,
        help="The first root seed: the study runs seeds S .. S+N-1 (N: --seeds).",
    )


def seed_list(first_seed: int, seeds: int) -> list[int]:
    """The root seeds ``first_seed .. first_seed + seeds - 1`` of ``--first-seed`` and
    ``--seeds``; a last seed past `MAX_SEED` is a usage error (one line, exit code 2)."""
    last = first_seed + seeds - 1
    if last > MAX_SEED:
        raise click.BadParameter(
            f"--first-seed {first_seed} with --seeds {seeds} ends at seed {last}, past the "
            f"largest seed {MAX_SEED}",
            param_hint="'--first-seed'",
        )
    return list(range(first_seed, first_seed + seeds))


def workers_option() -> Decorator:
    """``--workers N`` (1..64, default 2): processes of a local pool, 1 meaning this process.
    (`repro sweep` has its own --workers: the CPUs of a Ray instance.)"""
    return click.option(
        "--workers",
        type=click.IntRange(1, 64),
        default=2,
        show_default=True,
        help="Processes (1: in-process).",
    )


def executor_options(*, default: str | None, executor_help: str, address_help: str) -> Decorator:
    """``--executor`` (one of `EXECUTORS`) and ``--address ADDR`` (a Ray cluster)."""
    return _together(
        click.option(
            "--executor",
            type=click.Choice(EXECUTORS),
            default=default,
            show_default=default is not None,
            help=executor_help,
        ),
        click.option("--address", default=None, metavar="ADDR", help=address_help),
    )


# -- inputs and outputs -----------------------------------------------------------------------

recording_argument = click.argument("recording", type=click.Path(dir_okay=False))
"""RECORDING: one MCAP file (checked to exist by the command, so the error names it)."""


def out_file_option(help: str, default: str) -> Decorator:
    """``--out FILE`` with a default shown in --help."""
    return click.option(
        "--out", type=click.Path(dir_okay=False), default=default, show_default=True, help=help
    )


def out_folder_option(help: str, default: str | None = None) -> Decorator:
    """``--out FOLDER``; required when there is no default."""
    if default is None:  # no default at all: click >= 8.3 takes default=None for a value
        return click.option("--out", type=click.Path(file_okay=False), required=True, help=help)
    return click.option(
        "--out", type=click.Path(file_okay=False), default=default, show_default=True, help=help
    )


def recordings_folder_option(help: str, default: str | None) -> Decorator:
    """``--recordings FOLDER`` (parameter ``recordings_dir``): where a study keeps its MCAP
    files."""
    return click.option(
        "--recordings",
        "recordings_dir",
        type=click.Path(file_okay=False),
        default=default,
        show_default=default is not None,
        help=help,
    )


def force_option(help: str) -> Decorator:
    """``--force``: replace what the command would otherwise refuse to overwrite (`help` says
    what that is)."""
    return click.option("--force", is_flag=True, help=help)


def quiet_option(help: str = "No progress output.") -> Decorator:
    """``--quiet``: no progress output."""
    return click.option("--quiet", is_flag=True, help=help)


def json_option(help: str) -> Decorator:
    """``--json`` (parameter ``as_json``): machine-readable output instead of the text."""
    return click.option("--json", "as_json", is_flag=True, help=help)


# -- validators -------------------------------------------------------------------------------


def positive_seconds(ctx: click.Context, param: click.Parameter, value: float) -> float:
    """Callback of a duration option: a finite number of seconds in (0, 600]."""
    if not (math.isfinite(value) and 0 < value <= 600):
        raise click.BadParameter(f"must be a number of seconds in (0, 600], got {value}")
    return value
