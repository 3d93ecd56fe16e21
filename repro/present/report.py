"""The report of a reproduction: figures 2-7 and REPORT.md, from evaluation.json, metrics.json
and the recordings."""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from dmc_dart import geometry
from repro.core import safeio
from repro.core.commands import command
from repro.core.config import RunConfig
from repro.present import comparison_report, figures
from repro.present.figures import ArmThrow
from repro.skill.dataset import training_set
from repro.skill.fitting import fit_dataset, recording_config
from repro.skill.metrics import GROUPS, R2_GROUPS
from repro.study.jobs import VARIANTS, _log_default, _read, train_name
from repro.study.measures import _point
from repro.study.paper import PAPER
from repro.study.results import compute_metrics, load_evaluation

__all__ = ["FIGURES", "arm_points", "report"]

FIGURES = {
    "fig2": "fig2_policy_vs_angle.png",
    "fig3": "fig3_isomap.png",
    "fig4": "fig4_arm_motion.png",
    "fig5": "fig5_param_error.png",
    "fig5b": "fig5b_motion_error.png",
    "fig6": "fig6_distance_before_learning.png",
    "fig7": "fig7_updates_to_threshold.png",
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
    variants = [v for v in VARIANTS if v in evaluation.get("variants", VARIANTS)]
    figures.curve_figure(
        out / FIGURES["fig5"],
        {labels[v]: metrics["param_error"][v] for v in variants},
        ylabel="relative policy error (%)",
        title="Figure 5: predicted policy parameter error on held-out tasks",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["param_error"]],
        paper_unit="%",
    )
    figures.curve_figure(
        out / FIGURES["fig5b"],
        {labels[v]: metrics["motion_error"][v] for v in variants},
        ylabel="relative error of the desired joint trajectory (%)",
        title="Figure 5b: the predicted motion's error (scale-free; not in the paper)",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["param_error"]],
        paper_label=figures.paper_label(
            [(n, 100 * v) for n, v in PAPER["param_error"]], "% (figure 5's parameter error)"
        ),
    )
    figures.curve_figure(
        out / FIGURES["fig6"],
        {labels[v]: metrics["distance_before_learning_m"][v] for v in variants},
        ylabel="distance to target before learning (cm)",
        title="Figure 6: where the predicted policy's dart lands",
        scale=100.0,
        paper=[(n, 100 * v) for n, v in PAPER["distance_before_learning_m"]],
        paper_unit=" cm",
    )
    figures.curve_figure(
        out / FIGURES["fig7"],
        {labels[v]: metrics["updates_to_threshold"][v] for v in variants},
        ylabel="PoWER updates to reach 5 cm",
        title="Figure 7: updates needed from the predicted policy",
        paper=list(PAPER["updates_to_threshold"]),
        paper_unit=" updates",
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
        skill, analysis = fit_dataset(dataset, config=recording_config([rec]))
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
            figures.isomap_figure(
                out / FIGURES["fig3"],
                embedding=geom.embedding,
                arc_length=dmc_dart.surface_coordinate(dataset.tasks[geom.members]),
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

    comparison_report.draw(metrics, out)  # beyond the paper: one line per method, uniform vs active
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
    beyond = comparison_report.markdown(metrics, extra["sizes"], len(evaluation["seeds"]))
    safeio.write_text(out / "REPORT.md", text + ("\n" + beyond if beyond else ""))
    log(f"report written to {out}")
    return metrics


# ----------------------------------------------------------------------------------------------
# REPORT.md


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
        f"Recordings: `{rec_dir}`. Redraw this report without learning (from the folder it "
        "was made in): "
        f"`{command('repro', 'report', rec_dir, '--out', out, '--force')}`."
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
    add(
        f"| updates to threshold from scratch (mean; calibrated) | 22 | {_fmt(sc)} (median "
        f"{_fmt_num(sc.get('median'))}, {sc.get('censored')} of {sc.get('n')} censored at "
        f"{sc.get('cap')}) | (same) |"
    )
    speed = _speedups(metrics)
    if speed:
        add(
            f"| speed-up over scratch at n = {speed['n']} (mean / mean) | 11 | "
            f"{_fmt_num(speed['plain_mean'])} (median / median "
            f"{_fmt_num(speed['plain_median'])}) | {_fmt_num(speed['reuse_mean'])} |"
        )
    nc = metrics["n_charts"]
    add(
        f"| number of charts (all {config.experiment.n_tasks} training tasks, `{ev['init_rule']}`) "
        f"| 2 | {nc['per_seed']} (per seed) | - |"
    )
    idim = metrics["intrinsic_dimension"]
    add(f"| intrinsic dimension of a chart | 2 | {idim['per_seed']} (per seed, per chart) | - |")
    add("")
    add(
        "Beside figure 5's relative parameter error, measures that do not depend on how theta "
        "is scaled (repro.skill.metrics; the paper reports none of them, so its 6% and 3% are "
        "shown only for orientation):"
    )
    add("")
    add("| measure | n | paper | ours, plain | ours, with trajectory reuse |")
    add("|---|---|---|---|---|")
    for key, label, scale, digits, unit, paper in (
        (
            "motion_error",
            "motion error: desired joint trajectory to release",
            100,
            1,
            "%",
            "6% / 3%",
        ),
        ("param_error_abs", "absolute parameter error", 1, 1, "", "-"),
        (
            "param_error_vs_first_rollout",
            "relative error against the first hitting rollout",
            100,
            0,
            "%",
            "-",
        ),
    ):
        for n in (6, 15):
            cells = [_fmt(_point(metrics[key][v], n)[0], scale, digits, unit) for v in VARIANTS]
            add(f"| {label} | {n} | {paper} | {cells[0]} | {cells[1]} |")
    for key, label, scale, digits, unit in (
        ("position_m", "release position error", 100, 1, " cm"),
        ("velocity_rel", "release velocity, relative error", 100, 1, "%"),
    ):
        for n in (6, 15):
            cur = metrics["release_state"][key]
            add(
                f"| {label} | {n} | - | {_fmt(_point(cur['plain'], n)[0], scale, digits, unit)} "
                f"| {_fmt(_point(cur['reuse'], n)[0], scale, digits, unit)} |"
            )
    for g in R2_GROUPS:
        for n in (6, 15):
            cur = metrics["param_r2_by_group"][g]
            add(
                f"| R^2 of {g.replace('_', ' ')} (share of the solutions' variation predicted) "
                f"| {n} | - | {_fmt(_point(cur['plain'], n)[0], 1, 2)} "
                f"| {_fmt(_point(cur['reuse'], n)[0], 1, 2)} |"
            )
    for g in GROUPS:
        for n in (6, 15):
            cur = metrics["param_error_by_group"][g]
            add(
                f"| diagnostic: {g}'s part of the relative error | {n} | - | "
                f"{_fmt(_point(cur['plain'], n)[0], 100, 1, '%')} | "
                f"{_fmt(_point(cur['reuse'], n)[0], 100, 1, '%')} |"
            )
    add("")

    # --- figures
    add("## Figures")
    add("")
    add(
        "Figures 5-7: mean over seeds (line) and 95% t-interval (band), plain and with trajectory "
        "reuse, same tasks and seeds; black crosses are the values the paper reports in its "
        "text, drawn at their n (the legend gives them). Every figure is also in SVG beside the "
        "PNG (same name)."
    )
    add("")
    for key in ("fig5", "fig5b", "fig6", "fig7"):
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
        "Figure 3: ISOMAP embedding (2-D) of chart 0's policies, coloured by the target's arc "
        "length along the surface (0 at the foot of the left wall, 10 m at the foot of the "
        "right wall), and "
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
        f"a throw landing {100 * fig4['c_pred'].distance:.0f} cm away (orange: its arm motion "
        f"and dashed flight), and "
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
    criterion = (
        "PoWER's mean policy theta_k itself lands within the threshold (the updated policy, "
        "not one exploration draw)"
        if config.reproduce.theta_star == "policy"
        else "the first explored rollout lands within the threshold"
    )
    rel_first = _point(metrics["param_error_vs_first_rollout"]["plain"], 15)[0]
    rel_star = _point(metrics["param_error"]["plain"], 15)[0]
    add(
        f"- Held-out tasks: {config.reproduce.n_test_tasks} per seed, drawn uniformly along the "
        "10 m of walls and ceiling from the seed's test stream (never training tasks). Their known "
        "good solution theta* is learned with PoWER (20 rollouts per update) from the solution of "
        "the nearest solved training task, so that theta* lies in the training data's throw "
        f'family, until {criterion} (`reproduce.theta_star = "{config.reproduce.theta_star}"`).'
        f" {counts['test_tasks_with_known_solution']} of {counts['test_tasks_total']} held-out "
        "tasks got one within the cap; the others are left out of figure 5 only. The first "
        "rollout within the threshold is one draw of N(theta_k, Sigma) around the policy PoWER "
        "has learned, so it carries a full exploration step the task does not determine; "
        "figure 5 measured against it instead reads "
        f"{_fmt(rel_first, 100, 0, '%')} at n = 15 (against {_fmt(rel_star, 100, 0, '%')} with "
        "the figures' theta*)."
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
        "task (repro.skill.dataset). Mean training-set size at each n: "
        + ", ".join(
            f"n={n}: {extra['samples']['plain'][n]:.0f} plain / "
            f"{extra['samples']['reuse'][n]:.0f} reuse"
            for n in extra["sizes"]
        )
        + "."
    )
    add(
        "- Skill: charts from the kNN graph of the policies (k = 5; each parameter group scaled "
        "by the run's own exploration width), a logistic-regression chart classifier and one "
        "Gaussian SVR (gamma = 5) per policy parameter and chart (repro.skill.estimator), as in "
        "the paper."
    )
    add(
        f'- PoWER\'s update: `power.update = "{config.power.update}"` (repro.learning.power: the '
        "paper's W(s, t) summed over the steps before each rollout's release, diagonal, for "
        "the 35 weights; lambda and g weighted 1)."
    )
    add("")
    add("## Calibrations (settings the paper does not give)")
    add("")
    p = config.power
    add(
        f"- **Exploration widths** sigma_lambda = {p.sigma_lambda:g}, sigma_g = {p.sigma_g:g} "
        f"rad, sigma_w = {p.sigma_w:g}: sigma_g is calibrated so that learning a held-out task "
        "from scratch takes the paper's 22 updates on average over 5 seeds (`make calibrate` "
        "prints the from-scratch count for sigma_g = 0.25 ... 0.5); sigma_lambda and sigma_w "
        "are fixed beside it (sigma_w sets the scale of the weights, and with it the relative "
        "parameter error). `make ablation` (reports/ablation/"
        "ABLATION.md) shows how the headline numbers move with sigma_g and with sigma_w at "
        "three values."
    )
    add(
        f'- **Task inputs of the skill** (`skill.task_scaling = "{config.skill.task_scaling}"`):'
        ' the paper gives the SVR\'s gamma = 5 without units. "room" divides x and z by the '
        "room's width and height (4 m, 3 m), the same for every training set, so the kernel is "
        "about 1.3 m by 0.95 m wide; z-scoring each training subset instead made it about 0.5 m "
        "by 0.3 m, narrower than the 1 m between 10 training targets, and changed it with n."
    )
    add(
        "- **The ablation** runs the study once per choice (the previous design, each change "
        "added one at a time: room-scaled inputs, the feature-weighted update, theta* as the "
        "mean policy with one cap for both learning curves, the calibrated exploration; then "
        "sigma_w and sigma_g varied), with its numbers in "
        "[reports/ablation/ABLATION.md](../ablation/ABLATION.md). Nothing else was tuned to "
        "match the paper's numbers."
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


def _fmt_num(x: float | None, digits: int = 1) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _speedups(metrics: dict, n: int = 20) -> dict | None:
    """Figure 7's saving at n: from-scratch updates over updates from the prediction."""
    sc = metrics["updates_from_scratch"]
    out: dict[str, Any] = {}
    for v in metrics["updates_to_threshold"]:
        p, n_used = _point(metrics["updates_to_threshold"][v], n)
        if p is None or p["mean"] is None or sc["mean"] is None:
            return None
        out["n"] = n_used
        out[f"{v}_mean"] = sc["mean"] / max(p["mean"], 1e-9)
    med = metrics.get("updates_to_threshold_median", {}).get("plain")
    pm = next((p for p in med or [] if p["n"] == out["n"]), None)
    out["plain_median"] = (
        sc["median"] / max(pm["median"], 1e-9)
        if pm and pm["median"] is not None and sc.get("median") is not None
        else None
    )
    out.setdefault("reuse_mean", None)
    return out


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


def _paper_like_split(entry: dict, tolerance: float = 0.35) -> bool:
    """2 charts, each holding targets on one side of the arm, split within `tolerance` rad of
    straight above the arm (pi/2): the paper's structure."""
    if entry.get("n_charts") != 2:
        return False
    one_side = all(min(ch["left_of_arm"], ch["right_of_arm"]) == 0 for ch in entry["charts"])
    near_top = [b for b in entry["boundaries"] if abs(b["angle"] - math.pi / 2) <= tolerance]
    return one_side and len(entry["boundaries"]) == 1 and bool(near_top)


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
        differ.append(
            f"the relative parameter error stays near {100 * late:.0f}%, not 3% (a measure "
            "that depends on theta's scale, see below)"
        )
    for n, bound in ((6, 0.06), (15, 0.03)):
        p, _ = _point(metrics["motion_error"]["plain"], n)
        if p is not None and p["mean"] is not None:
            (agree if p["mean"] <= bound else differ).append(
                f"the predicted motion is within {100 * p['mean']:.1f}% of theta*'s at n = {n} "
                f"(paper's claim: {100 * bound:.0f}%)"
            )
    structure = extra["structure"]
    scratch = structure.get("scratch")
    if scratch and all(e["n_charts"] == 2 for e in scratch):
        agree.append("learned from scratch, the policies form 2 charts split near the top")
    main = structure.get(ev["init_rule"], [])
    paper_like = sum(1 for e in main if _paper_like_split(e))
    (agree if paper_like >= 4 else differ).append(
        f"under the protocol's `{ev['init_rule']}` rule, {paper_like} of {len(main)} seeds show "
        "the paper's 2 charts split near straight above the arm (charts per seed "
        f"{metrics['n_charts']['per_seed']})"
    )
    return (
        "**In short.** Agrees with the paper: "
        + ("; ".join(agree) if agree else "nothing measured here")
        + ". Differs: "
        + ("; ".join(differ) if differ else "nothing beyond the levels in the table")
        + ". Details and likely causes below."
    )


def _holds(value: float | None, bound: float) -> str:
    """ "meets" / "misses" a paper bound, from a measured value (None: not measured)."""
    if value is None:
        return "was not measured"
    return "meets" if value <= bound else "misses"


def _figure5_paragraph(metrics, extra, comparisons, config) -> str:
    """Which of the paper's figure 5 claims survive, and under which measure."""
    rel = {n: _point(metrics["param_error"]["plain"], n)[0] for n in (6, 15)}
    mot = {n: _point(metrics["motion_error"]["plain"], n)[0] for n in (6, 15)}
    ab = {n: _point(metrics["param_error_abs"]["plain"], n)[0] for n in (6, 15)}
    r2 = {g: _point(metrics["param_r2_by_group"][g]["plain"], 15)[0] for g in R2_GROUPS}
    parts = {g: _point(metrics["param_error_by_group"][g]["plain"], 15)[0] for g in GROUPS}

    def mean(p):
        return None if p is None else p["mean"]

    text = (
        "**Policy error (figure 5).** The paper's claim is that the predicted policy is within "
        "6% of a known good solution after 6 training tasks and about 3% after 15. In the "
        f"paper's own measure, the relative parameter error, ours is {_fmt(rel[6], 100, 1, '%')} "
        f"at n = 6 and {_fmt(rel[15], 100, 1, '%')} at n = 15: it {_holds(mean(rel[6]), 0.06)} "
        f"the 6% and {_holds(mean(rel[15]), 0.03)} the 3%. That measure depends on how theta is "
        "scaled and offset, which the paper does not give: the relative error divides by "
        "||theta*||, so larger weights (a larger exploration width sigma_w, `make ablation`) or "
        "a goal g further past the joint range lower it without any change in the throw, and "
        "the weights whose basis function is not active before the release enter the norm but "
        "not the motion. So the paper's 6% cannot be compared one to one. "
        "Measured where it is scale-free, on what the policy asks the arm to do (the desired "
        "joint trajectory up to theta*'s release), the error is "
        f"{_fmt(mot[6], 100, 1, '%')} at n = 6 and {_fmt(mot[15], 100, 1, '%')} at n = 15: it "
        f"{_holds(mean(mot[6]), 0.06)} the paper's 6% and {_holds(mean(mot[15]), 0.03)} its 3%. "
        f"The absolute parameter error is {_fmt(ab[6], 1, 1)} and {_fmt(ab[15], 1, 1)}. "
    )
    falls = _falls(metrics["motion_error"]["plain"])
    if falls is not None:
        text += (
            "The motion error falls with n, as the paper's curve does. "
            if falls
            else "The motion error does not fall steadily with n, unlike the paper's curve. "
        )
    r2_txt = ", ".join(
        f"{g.replace('_', ' ')} {_fmt(r2[g], 1, 2)}" for g in R2_GROUPS if r2[g] is not None
    )
    parts_txt = ", ".join(
        f"{g} {_fmt(parts[g], 100, 1, '%')}" for g in GROUPS if parts[g] is not None
    )
    text += (
        f"Share of the solutions' task-driven variation the skill predicts at n = 15 (R^2, "
        f"1 is perfect, 0 is no better than the training solutions' mean): {r2_txt}. "
        f"The relative error at n = 15 splits by group (each group's part, their squares add "
        f"up): {parts_txt}."
    )
    moved = extra["theta_star_moved"]
    if moved:
        text += (
            f" theta* ({config.reproduce.theta_star!s} criterion) moved a median "
            f"{100 * float(np.median(moved)):.0f}% of its norm from the training solution it "
            f"started from, in a median of {float(np.median(extra['theta_star_updates'])):.0f} "
            "update(s)."
        )
    return text


def _differences(metrics, extra, comparisons, ev, config) -> list[str]:
    """Plain statements, written from the measured numbers."""
    out = [_summary(metrics, extra, ev)]
    # Figure 5.
    out.append(_figure5_paragraph(metrics, extra, comparisons, config))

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
    sc_all = metrics["updates_from_scratch"]
    speed = _speedups(metrics)
    if speed is not None:
        text += (
            f"The exploration widths were calibrated so that learning from scratch takes the "
            f"paper's 22 updates on average (`make calibrate`: sigma_g = "
            f"{config.power.sigma_g:g}); the paper's skill then saves a factor 22 / 2 = 11, ours "
            f"a factor {_fmt_num(speed['plain_mean'])} at n = {speed['n']} (mean over mean"
            + (
                f"; {_fmt_num(speed['reuse_mean'])} with reuse"
                if speed.get("reuse_mean") is not None
                else ""
            )
            + "). "
        )
        if sc_all.get("censored"):
            text += (
                f"The from-scratch mean is censored: {sc_all['censored']} of {sc_all['n']} runs "
                f"hit the cap of {sc_all['cap']} updates without reaching the threshold (targets "
                "in the middle of the ceiling, where every throw of the default policy lands on "
                "the floor about 3 m away and the reward exp(-10 d) is nearly flat) and count as "
                f"{sc_all['cap']}; their true count is larger, so the mean "
                f"{_fmt_num(sc_all['mean'])} and the speed-up are lower bounds. The median, "
                f"which censoring does not move while fewer than half the runs are censored, is "
                f"{_fmt_num(sc_all['median'])}"
                + (
                    f" from scratch, a median-over-median speed-up of "
                    f"{_fmt_num(speed['plain_median'])}"
                    if speed.get("plain_median") is not None
                    else " from scratch (the prediction's median is 0 updates, so a "
                    "median-over-median speed-up is unbounded)"
                )
                + ". "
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
            "of arc length u) would suggest: the elbow rule (repro.skill.charts) counts the "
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
