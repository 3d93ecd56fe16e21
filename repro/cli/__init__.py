"""The `repro` command line: a thin shell over the library (docs/CLI.md: every command).

`main` is the click group (the ``repro`` entry point of pyproject.toml; ``python -m repro.cli``
runs it too). Its commands live by family, each a few lines over the library:

* `repro.cli.recording`: run, inspect, verify, bench;
* `repro.cli.skill`: fit, predict;
* `repro.cli.study`: reproduce, report, sweep, ablation, calibrate, reach;
* `repro.cli.compare`: compare;
* `repro.cli.viewer`: view;

with what they share in `repro.cli.options` (the options several commands take, defined once)
and `repro.cli.group` (how failures and signals reach the user). `repro.cli.docs` (``python -m
repro.cli.docs --write`` / ``--check``) writes and checks the documentation generated from these
commands, the config and the committed results.

Heavy imports happen inside the commands so that ``repro --help`` is instant. Every expected
failure (bad config, bad target, unreadable recording or skill file, existing output, any
OSError: permission denied, disk full, a name too long...) reaches the user as one line on
stderr and exit code 2, never a traceback; Ctrl-C is one line and exit code 130 (SIGTERM 143).
Writing outputs safely (refusals, atomic replace, locks) lives in `repro.core.safeio`.

The CLI is the last stage: it may import every other one (`repro.core` ... `repro.present`),
at module level only click, `repro.core.safeio` and its own modules; nothing imports it.
"""

from __future__ import annotations

import os

import click

from repro.cli import compare, recording, skill, study, viewer
from repro.cli.group import ReproGroup

__all__ = ["main"]

os.environ.setdefault("MUJOCO_GL", "disable")


@click.group(cls=ReproGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="repro")
def main():
    """repro: reproduce "Learning Parameterized Skills" (da Silva et al., ICML 2012).

    Learn dart throws with PoWER (run), fit the parameterized skill (fit, predict), look at it
    all in Rerun (view), regenerate the paper's figures (reproduce, report).
    """


for _command in (
    recording.run,
    recording.inspect,
    recording.verify,
    recording.bench,
    skill.fit,
    skill.predict,
    study.reproduce,
    study.report,
    study.sweep,
    study.ablation,
    study.calibrate,
    study.reach,
    compare.compare,
    viewer.view,
):
    main.add_command(_command)
