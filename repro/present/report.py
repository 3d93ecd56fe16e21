"""The report of a reproduction: figures 2-7 and REPORT.md, from evaluation.json, metrics.json
and the recordings.

`report` computes the metrics (`repro.study.results.compute_metrics`), draws the figures
(`draw_figures`), then writes ``metrics.json`` and ``REPORT.md``. REPORT.md's text is not written
here: it lives in the templates of ``repro/present/templates/`` (``REPORT.md.j2`` and the files
it includes), filled by `repro.present.report_text` from the metrics, the evaluation and the
config. To change a sentence, edit the template; a sentence that states a conclusion says what
a function of `repro.present.conclusions` computed (change the rule there, with its test).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from dmc_dart import geometry
from repro.core import safeio
from repro.jobs.executors import worker_context, worker_pool
from repro.present import comparison_report, figures
from repro.present.figures import ArmThrow
from repro.present.report_text import report_markdown
from repro.skill.dataset import training_set
from repro.skill.fitting import fit_dataset, recording_config
from repro.study.files import train_name
from repro.study.jobs import VARIANTS, default_log, read_cached
from repro.study.paper import PAPER
from repro.study.results import compute_metrics, curve_recordings, load_evaluation

__all__ = ["FIGURES", "arm_points", "draw_figures", "report"]

FIGURES = {
    "fig2": "fig2_policy_vs_angle.png",
    "fig3": "fig3_isomap.png",
    "fig4": "fig4_arm_motion.png",
    "fig5": "fig5_param_error.png",
    "fig5b": "fig5b_motion_error.png",
    "fig6": "fig6_distance_before_learning.png",
    "fig7": "fig7_updates_to_threshold.png",
    "fig7b": "fig7b_learning_curves.png",
}
"""Figure files written by `report` (plus ``fig2_policy_vs_angle_<rule>.png`` per other rule)."""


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
# The report: figures, then files


def report(
    recording_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    log: Callable[[str], None] | None = None,
    names: tuple[str, str] | None = None,
    workers: int | None = None,
) -> dict:
    """Redraws every figure, ``metrics.json`` and ``REPORT.md`` from a reproduction's files.

    Reads only ``evaluation.json`` and the recordings of `recording_dir` (checked against the
    SHA-256 digests the evaluation file holds); learns nothing. `names`: how REPORT.md names
    the recordings folder and the report folder (default: `recording_dir` and `out_dir`; a
    sweep's report job draws into a temporary folder that the driver's folders replace).
    `workers`: processes drawing the figures (`draw_figures`); None: up to 2, as cores allow.

    Returns
    -------
    dict
        The metrics written to ``metrics.json``.
    """

    log = log or default_log(False)
    rec_dir = Path(recording_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    evaluation = load_evaluation(rec_dir)
    metrics, extra = compute_metrics(evaluation, rec_dir)
    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    drawn = draw_figures(evaluation, metrics, extra, rec_dir, out, workers=workers)
    metrics_text = json.dumps(metrics, indent=1, allow_nan=False, sort_keys=False)
    safeio.write_text(out / "metrics.json", metrics_text + "\n")
    shown_rec, shown_out = names or (rec_dir, out)
    text = report_markdown(evaluation, metrics, extra, drawn, extra["config"], shown_rec, shown_out)
    safeio.write_text(out / "REPORT.md", text)
    log(f"report written to {out}")
    return metrics


def draw_figures(
    evaluation: dict, metrics: dict, extra: dict, rec_dir: Path, out: Path, workers: int = 1
) -> dict:
    """Figures 2-7 and the comparisons' figures, into `out`; returns what REPORT.md's text
    names of them (`repro.present.report_text.FigureFacts`).

    The figures fall into independent groups (figure 2, and 3, of each initialisation rule;
    figures 5-7 with the comparisons' figures; figure 4). With ``workers > 1`` the groups are
    drawn by that many processes at once, forked from this one (so they start with matplotlib
    and the recordings already loaded), in the order above; where this process cannot fork
    (`repro.jobs.executors.worker_context`) or `workers` is 1 they are drawn here, one after
    the other. The files are the same either way.
    """
    rules = [evaluation["init_rule"], *evaluation["other_rules"]]
    groups: list[tuple[Callable[..., Any], tuple]] = [
        *[(_draw_charts, (evaluation, extra, rec_dir, out, rule)) for rule in rules],
        (_draw_curves, (evaluation, metrics, extra["config"], out)),
        (_draw_arm_motion, (evaluation, rec_dir, out)),
    ]
    if workers > 1 and worker_context().get_start_method() == "fork":
        with worker_pool(min(workers, len(groups))) as pool:
            done = [pool.submit(fn, *args) for fn, args in groups]
            results = [d.result() for d in done]
    else:
        results = [fn(*args) for fn, args in groups]
    fig2_files: dict[str, str] = {}
    fig3_info: dict = {}
    for rule, (file, info) in zip(rules, results[: len(rules)], strict=True):
        if file is not None:
            fig2_files[rule] = file
        fig3_info = info or fig3_info
    return {
        "files": FIGURES,
        "fig2_files": fig2_files,
        "fig3_info": fig3_info,
        "fig4": results[-1],
        "fig7b": results[len(rules)],
    }


def _draw_curves(evaluation: dict, metrics: dict, config, out: Path) -> dict:
    """Figures 5-7 (and 5b): the learning curves, plain and with trajectory reuse; and the
    comparisons' figures (beyond the paper: one line per method, uniform vs active); and figure
    7b, PoWER's learning curves from scratch and from the prediction."""
    labels = {"plain": "skill (final policies only)", "reuse": "skill + trajectory reuse"}
    variants = [v for v in VARIANTS if v in evaluation.get("variants", VARIANTS)]
    figures.curve_figure(
        out / FIGURES["fig5"],
        {labels[v]: metrics["param_error"][v] for v in variants},
        ylabel="relative policy error (%)",
        title="Figure 5: predicted policy parameter error on held-out tasks",
        scale=100.0,
        paper=figures.PaperMarks([(n, 100 * v) for n, v in PAPER["param_error"]], "%"),
    )
    figures.curve_figure(
        out / FIGURES["fig5b"],
        {labels[v]: metrics["motion_error"][v] for v in variants},
        ylabel="relative error of the desired joint trajectory (%)",
        title="Figure 5b: the predicted motion's error (scale-free; not in the paper)",
        scale=100.0,
        paper=figures.PaperMarks(
            [(n, 100 * v) for n, v in PAPER["param_error"]],
            label=figures.paper_label(
                [(n, 100 * v) for n, v in PAPER["param_error"]], "% (figure 5's parameter error)"
            ),
        ),
    )
    figures.curve_figure(
        out / FIGURES["fig6"],
        {labels[v]: metrics["distance_before_learning_m"][v] for v in variants},
        ylabel="distance to target before learning (cm)",
        title="Figure 6: where the predicted policy's dart lands",
        scale=100.0,
        paper=figures.PaperMarks(
            [(n, 100 * v) for n, v in PAPER["distance_before_learning_m"]], " cm"
        ),
    )
    figures.curve_figure(
        out / FIGURES["fig7"],
        {labels[v]: metrics["updates_to_threshold"][v] for v in variants},
        ylabel="PoWER updates to reach 5 cm",
        title="Figure 7: updates needed from the predicted policy",
        paper=figures.PaperMarks(
            list(PAPER["updates_to_threshold"]),
            " updates",
            baseline=PAPER["updates_from_scratch"],
        ),
        baseline=figures.Baseline(metrics["updates_from_scratch"], "from scratch (ours)"),
    )
    seeds = {
        f"prediction n={n}": [seed for _, seed in names]
        for n, names in curve_recordings(evaluation).items()
    }

    def seed_text(used: list[int]) -> str:
        return f"{len(used)} seeds" if len(used) > 1 else f"seed {used[0]}"

    named = {
        "from scratch"
        if source == "scratch"
        else f"from the skill's prediction, {source[len('prediction ') :]} "
        f"({seed_text(seeds[source])})": points
        for source, points in metrics["learning_curves"].items()
    }
    figures.learning_curves_figure(
        out / FIGURES["fig7b"],
        named,
        threshold=config.experiment.threshold,
        cap=config.reproduce.improve_max_updates,
        title="Figure 7b: PoWER learning a held-out task, from scratch and from the skill",
    )
    comparison_report.draw(metrics, out)
    return {
        "cap": config.reproduce.improve_max_updates,
        "sources": list(metrics["learning_curves"]),
        "prediction_seeds": {
            n: [seed for _, seed in names] for n, names in curve_recordings(evaluation).items()
        },
    }


def _draw_charts(
    evaluation: dict, extra: dict, rec_dir: Path, out: Path, rule: str
) -> tuple[str | None, dict | None]:
    """Figure 2 of one initialisation rule, from seed 0's full training set, and figure 3 for
    the protocol's rule; returns the figure 2 file (None: fewer than 2 solved tasks) and, for
    the protocol's rule, figure 3's chart (size, dimension, note)."""
    seed0 = evaluation["seeds"][0]
    ours = rule == evaluation["init_rule"]
    rec = read_cached(rec_dir / train_name(seed0, None if ours else rule), rollouts=False)
    dataset = training_set([rec])  # its solved tasks only
    if len(dataset) < 2:
        return None, None
    skill, analysis = fit_dataset(dataset, config=recording_config([rec]))
    u = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, 801)
    pts = dmc_dart.surface_point(u)
    file = FIGURES["fig2"] if ours else f"fig2_policy_vs_angle_{rule}.png"
    bounds = [b["angle"] for b in extra["structure"][rule][0]["boundaries"]]
    figures.policy_vs_angle_figure(
        out / file,
        solved=figures.PolicyPoints(
            dmc_dart.target_angle(dataset.tasks), dataset.policies, analysis.labels
        ),
        skill=figures.PolicyPoints(
            dmc_dart.target_angle(pts), skill.predict(pts), skill.predict_chart(pts)
        ),
        boundaries=bounds,
        title=(
            f"Figure 2 ({rule} initialisation, seed {seed0}): {analysis.n_charts} chart(s), "
            f"{len(dataset)} solved training tasks"
        ),
    )
    if not ours:
        return file, None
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
    return file, {"size": len(geom.members), "dim": geom.intrinsic_dim, "note": geom.note}


def _draw_arm_motion(evaluation: dict, rec_dir: Path, out: Path) -> dict:
    """Figure 4: two training throws and one predicted throw, from recorded joint trajectories;
    returns its tasks (``a``, ``b``, ``c``) and the predicted and final throws of ``c``."""
    train0 = read_cached(rec_dir / train_name(evaluation["seeds"][0]), trajectories=True)
    fig4 = evaluation["figure4"]
    pred_rec = read_cached(rec_dir / fig4["recording"], trajectories=True)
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
    return {"a": a, "b": b, "c": c, "c_pred": c_pred, "c_final": c_final}
