"""How a study runs: its folders, seeds, executor, log and report, in one value.

`repro reproduce`, `repro sweep` and `repro ablation` build a `StudyOptions` once from their
command-line options and hand it down (`repro.study.reproduce.reproduce`,
`repro.study.sweep.run_sweep`, `repro.study.ablation.run_ablation`); what a layer changes for
the layer below (a sweep cell's folders, the ablation's plain-only studies) it changes with
`dataclasses.replace`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

__all__ = ["VARIANTS", "VARIANT_METHODS", "StudyOptions", "seed_list"]

VARIANTS = ("plain", "reuse")
"""Skill variants: "plain" (solved tasks' final policies) and "reuse" (plus PoWER's trajectory)."""

VARIANT_METHODS = {"plain": "paper", "reuse": "paper_reuse"}
"""Each variant's name among the skill methods (`repro.skill.methods`): the study's own rows
(evaluation.json ``results``) are those methods' rows."""


def seed_list(seeds: int | Sequence[int]) -> list[int]:
    """Root seeds from a count k (0..k-1) or a sequence."""
    return list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]


@dataclass(frozen=True)
class StudyOptions:
    """Where and how a study runs (everything but its config).

    Attributes
    ----------
    out_dir : path
        Report folder: figures, ``metrics.json``, ``REPORT.md`` (a sweep: sweep.json, SWEEP.md and
        one folder a cell; the ablation: ablation.json, ABLATION.md, one folder a step).
    recordings_dir : path, optional
        Where recordings and ``evaluation.json`` go; default
        `repro.study.files.default_recordings_dir` of `out_dir` (the ablation: one sub-folder a
        step; a sweep: each cell's own ``recordings``).
    seeds : int or sequence of int
        Root seeds (an int k: 0..k-1); a seed's numbers do not depend on the others.
    workers : int, optional
        Worker processes, or CPUs of a local Ray instance (1 with no `executor`: everything in
        this process). None (a sweep): all the cores.
    executor : str, optional
        "process", "inline" or "ray" (`repro.jobs.executors`); default for a study "ray" with an
        `address`, else "inline" for one worker, else "process"; for a sweep "ray".
    address : str, optional
        The Ray cluster to run on (``auto``, ``host:port``); default RAY_ADDRESS, else a local
        instance.
    force : bool
        Replace an earlier reproduction (sweep, ablation) in these folders.
    resume : bool
        A sweep: keep the finished cells and jobs, run the rest.
    quiet : bool
        No progress lines on stderr.
    command_line : str
        Recorded as provenance.
    log : callable, optional
        Receives the progress lines (default: stderr for a study, nowhere for a sweep).
    report : callable, optional
        ``report(recordings_dir, out_dir, log=...) -> metrics``: draws the figures and REPORT.md
        (`repro report`'s `repro.present.report.report`, which the CLI hands in: the study does
        not import the presentation); None: only ``metrics.json``.
    summary : callable, optional
        A sweep's or an ablation's markdown from its document (sweep.json, ablation.json):
        SWEEP.md or ABLATION.md (`repro.present.summaries`, which the CLI hands in); None: the
        JSON document only.
    progress_tty : bool, optional
        Live progress bars (True) or plain lines (False) on stderr for the train, test and
        evaluate stages; default: bars when stderr is a terminal. Nothing when `quiet`.
    variants : sequence of str
        Skill variants to evaluate (default both; the ablation uses "plain" only).
    other_rules : bool
        Also learn the training tasks under the other initialisation rules that
        ``reproduce.structure_rules`` names (for the chart structure each rule produces; the
        ablation leaves them out).
    comparisons : bool
        Also run `repro.study.comparisons` (other skill methods, active selection; config
        ``reproduce.methods`` and ``reproduce.compare_selection``); the ablation leaves them out.
    names : (path, path), optional
        How messages and REPORT.md name the recordings and report folders when the study writes
        elsewhere (`repro reproduce --force`: into staging folders, swapped in at the end).
    """

    out_dir: str | os.PathLike = "reports/paper"
    recordings_dir: str | os.PathLike | None = None
    seeds: int | Sequence[int] = 5
    workers: int | None = 2
    executor: str | None = None
    address: str | None = None
    force: bool = False
    resume: bool = False
    quiet: bool = False
    command_line: str = ""
    log: Callable[[str], None] | None = None
    report: Callable[..., dict] | None = None
    progress_tty: bool | None = None
    summary: Callable[[dict], str] | None = None
    variants: Sequence[str] = VARIANTS
    other_rules: bool = True
    comparisons: bool = True
    names: tuple[str | os.PathLike, str | os.PathLike] | None = None

    @property
    def seed_list(self) -> list[int]:
        """The root seeds as a list (`seeds` may be a count)."""
        return seed_list(self.seeds)
