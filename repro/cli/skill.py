"""The commands of the parameterized skill: `fit` (from recordings to a skill file) and
`predict` (a skill file's policy for given targets, thrown in simulation).

Each is a thin shell over `repro.skill`, imported inside the command so that ``repro --help``
stays instant.
"""

from __future__ import annotations

import json
import os

import click

from repro.cli.group import command_line
from repro.cli.options import force_option, json_option, out_file_option

__all__ = ["fit", "predict"]


@click.command()
@click.argument("recordings", nargs=-1, required=True, type=click.Path(dir_okay=False))
@out_file_option(
    "Skill file to write (a JSON summary is written next to it).", default="recordings/skill.skops"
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
    "paper_hindsight (= --reuse-trajectories rollouts), nearest_neighbour, one_chart, gp, linear.",
)
@force_option("Overwrite an existing skill file.")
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
    if method == "paper_hindsight" and reuse is None:
        reuse = "rollouts"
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


@click.command()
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
@json_option("Print one JSON object per target a line.")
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
