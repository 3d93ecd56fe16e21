"""Reading a reproduction back: evaluation.json, the chart structure of its recordings and
metrics.json computed from them."""

from __future__ import annotations

import json
import os
import tomllib
from collections import Counter
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from repro.core.commands import program
from repro.core.config import from_dict
from repro.skill.charts import DEFAULT_N_NEIGHBORS
from repro.skill.dataset import training_set
from repro.skill.fitting import chart_report, fit_dataset, recording_config
from repro.skill.metrics import GROUPS, R2_GROUPS, relative_error
from repro.study.comparisons import comparison_metrics
from repro.study.jobs import (
    EVALUATION_FILE,
    EVALUATION_FORMAT,
    EVALUATION_VERSION,
    VARIANTS,
    ReproduceError,
    _read,
    _sha256,
    scratch_name,
    test_name,
    train_name,
)
from repro.study.measures import (
    _field_mean,
    _group_part_mean,
    _num,
    _r2_of_row,
    curve,
    t_interval,
    updates_to_threshold,
)

__all__ = ["chart_structure", "compute_metrics", "load_evaluation"]


# ----------------------------------------------------------------------------------------------
# Reading a reproduction back


def load_evaluation(recording_dir: str | os.PathLike, *, check_hashes: bool = True) -> dict:
    """The evaluation file of a recordings folder, checked against the recordings it names."""
    rec_dir = Path(recording_dir)
    path = rec_dir / EVALUATION_FILE
    if not path.is_file():
        raise ReproduceError(
            f"{rec_dir} holds no {EVALUATION_FILE}: run `{program()} reproduce` first"
        )
    try:
        ev = json.loads(path.read_text())
    except ValueError as exc:
        raise ReproduceError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(ev, dict) or ev.get("format") != EVALUATION_FORMAT:
        raise ReproduceError(f"{path} is not a {EVALUATION_FORMAT} file")
    if ev.get("format_version") != EVALUATION_VERSION:
        raise ReproduceError(
            f"{path} has format version {ev.get('format_version')!r}, expected {EVALUATION_VERSION}"
        )
    if check_hashes:
        for name, digest in ev["recordings"].items():
            p = rec_dir / name
            if not p.is_file():
                raise ReproduceError(f"{p} is missing (named by {EVALUATION_FILE})")
            if _sha256(p) != digest:
                raise ReproduceError(f"{p} changed since {EVALUATION_FILE} was written")
    return ev


def chart_structure(recording, n_neighbors: int | None = None, n_grid: int = 2001) -> dict:
    """Charts of the skill fitted on all solved tasks of one training recording.

    Returns a JSON-able dict: number of charts, per chart its size, intrinsic dimension, target
    angle and x ranges, throw family (sign of g), and where along the target surface the skill's
    classifier switches chart (``boundaries``: arc length u, point (x, z) and angle).
    """

    dataset = training_set([recording])
    out: dict[str, Any] = {
        "tasks": int(dataset.report["tasks"]),
        "solved": int(dataset.report["solved"]),
    }
    if len(dataset) < 2:
        out.update(n_charts=None, charts=[], boundaries=[], note="fewer than 2 solved tasks")
        return out
    skill, analysis = fit_dataset(
        dataset, n_neighbors or DEFAULT_N_NEIGHBORS, recording_config([recording])
    )
    charts = chart_report(analysis, dataset)
    for c, entry in zip(range(analysis.n_charts), charts, strict=True):
        m = analysis.labels == c
        entry["left_of_arm"] = int(np.sum(dataset.tasks[m, 0] < dmc_dart.BASE_POSITION[0]))
        entry["right_of_arm"] = int(np.sum(dataset.tasks[m, 0] >= dmc_dart.BASE_POSITION[0]))
    u = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, n_grid)
    pts = dmc_dart.surface_point(u)
    lab = skill.predict_chart(pts)
    boundaries = []
    for i in np.flatnonzero(lab[1:] != lab[:-1]):
        um = 0.5 * (u[i] + u[i + 1])
        p = dmc_dart.surface_point(um)
        boundaries.append(
            {
                "u": float(um),
                "x": float(p[0]),
                "z": float(p[1]),
                "angle": float(dmc_dart.target_angle(p)),
                "from_chart": int(lab[i]),
                "to_chart": int(lab[i + 1]),
            }
        )
    out.update(
        n_charts=int(analysis.n_charts),
        n_neighbors=int(analysis.n_neighbors),
        sizes=[int(s) for s in analysis.sizes],
        charts=charts,
        boundaries=boundaries,
    )
    return out


def _scratch_updates(recording, threshold: float, cap: int) -> list[tuple[int, bool]]:
    """Figure 7's from-scratch count of every task of a recording, from its rollouts."""
    table = recording.rollouts
    out = []
    for t in recording.tasks:
        rows = slice(t.first_rollout, t.last_rollout + 1)
        out.append(updates_to_threshold(table.update[rows], table.distances[rows], threshold, cap))
    return out


def compute_metrics(evaluation: dict, recording_dir: str | os.PathLike) -> tuple[dict, dict]:
    """metrics.json (first) and the extra material REPORT.md and the figures need (second).

    Reads only the evaluation file's values and the recordings it names.
    """
    rec_dir = Path(recording_dir)
    config = from_dict(tomllib.loads(evaluation["config_toml"]))
    seeds = evaluation["seeds"]
    rows = evaluation["results"]
    sizes = sorted({r["n"] for r in rows})
    variants = [v for v in VARIANTS if v in evaluation.get("variants", VARIANTS)]
    per_task_key = {
        "param_error": "param_error",
        "distance_before_learning_m": "distance_m",
        "updates_to_threshold": "updates",
        "param_error_abs": "param_error_abs",
        "param_error_vs_first_rollout": "param_error_rollout",
        "motion_error": "motion_error",
    }
    metrics: dict[str, Any] = {}
    per_seed_values: dict[str, dict[str, dict[int, list[float]]]] = {}

    def curves(value: Callable[[dict], float]) -> tuple[dict, dict]:
        out, raw = {}, {}
        for variant in variants:
            by_n: dict[int, list[float]] = {n: [] for n in sizes}
            for r in rows:
                if r["variant"] == variant:
                    by_n[r["n"]].append(value(r))
            out[variant] = curve(by_n)
            raw[variant] = by_n
        return out, raw

    for key, field in per_task_key.items():
        metrics[key], per_seed_values[key] = curves(partial(_field_mean, field))
    metrics["release_state"] = {
        "position_m": curves(partial(_field_mean, "release_pos_error_m"))[0],
        "velocity_rel": curves(partial(_field_mean, "release_vel_error"))[0],
    }
    metrics["param_error_by_group"] = {g: curves(partial(_group_part_mean, g))[0] for g in GROUPS}
    metrics["updates_to_threshold_median"] = {
        v: [
            {
                "n": n,
                "median": _num(
                    np.median(
                        [
                            u
                            for r in rows
                            if r["variant"] == v and r["n"] == n
                            for u in r["updates"]
                            if u is not None
                        ]
                        or [np.nan]
                    )
                ),
            }
            for n in sizes
        ]
        for v in variants
    }
    metrics["param_r2_by_group"] = {g: curves(partial(_r2_of_row, g))[0] for g in R2_GROUPS}

    threshold = config.experiment.threshold
    scratch_seed_means: list[float] = []
    scratch_all: list[int] = []
    scratch_censored = 0
    for s in seeds:
        counts = _scratch_updates(
            _read(rec_dir / scratch_name(s)), threshold, config.reproduce.improve_max_updates
        )
        scratch_all.extend(c for c, _ in counts)
        scratch_censored += sum(1 for _, ok in counts if not ok)
        scratch_seed_means.append(float(np.mean([c for c, _ in counts])))
    m, lo, hi = t_interval(scratch_seed_means)
    metrics["updates_from_scratch"] = {
        "mean": _num(m),
        "ci_low": _num(lo),
        "ci_high": _num(hi),
        "median": _num(np.median(scratch_all)) if scratch_all else None,
        "censored": int(scratch_censored),
        "n": len(scratch_all),
        "cap": int(config.reproduce.improve_max_updates),
    }

    structure: dict[str, list[dict]] = {}
    rules = [evaluation["init_rule"], *evaluation["other_rules"]]
    for rule in rules:
        structure[rule] = []
        for s in seeds:
            name = train_name(s, None if rule == evaluation["init_rule"] else rule)
            structure[rule].append({"seed": s, **chart_structure(_read(rec_dir / name))})
    main = structure[evaluation["init_rule"]]
    n_charts = [c["n_charts"] for c in main]
    dims = [[ch["intrinsic_dimension"] for ch in c["charts"]] for c in main]
    flat_dims = [d for ds in dims for d in ds if d is not None]
    metrics["n_charts"] = {
        "per_seed": n_charts,
        "most_common": _mode(n_charts),
        "init_rule": evaluation["init_rule"],
    }
    metrics["intrinsic_dimension"] = {"per_seed": dims, "most_common": _mode(flat_dims)}
    metrics["chart_structure"] = {
        rule: {
            "n_charts_per_seed": [c["n_charts"] for c in structure[rule]],
            "per_seed": structure[rule],
        }
        for rule in rules
    }
    metrics["seeds"] = list(seeds)
    metrics["elapsed_s"] = evaluation["elapsed_s"]

    metrics.update(comparison_metrics(evaluation))  # "methods", "selection" (beyond the paper)

    # Counts behind the averages (what was left out or censored).
    k_test = config.reproduce.n_test_tasks
    test_solved = []
    solution_gap = []
    moved, moved_updates, moved_norm = [], [], []
    for s in seeds:
        test = _read(rec_dir / test_name(s))
        scratch = _read(rec_dir / scratch_name(s))
        test_solved.append(sum(t.solved for t in test.tasks))
        for t in test.tasks:
            if t.solved:
                moved.append(float(relative_error(t.initial_policy, t.final_policy)[0]))
                moved_updates.append(int(test.rollouts.update[t.last_rollout]))
                moved_norm.append(float(np.linalg.norm(t.final_policy)))
        for a, b in zip(test.tasks, scratch.tasks, strict=True):
            if a.solved and b.solved:
                solution_gap.append(
                    {
                        "rel": float(relative_error(b.final_policy, a.final_policy)[0]),
                        "same_family": bool(
                            np.sign(a.final_policy[1]) == np.sign(b.final_policy[1])
                        ),
                    }
                )
    censored = {
        v: sum(1 for r in rows if r["variant"] == v for ok in r["improved"] if ok is False)
        for v in variants
    }
    metrics["counts"] = {
        "test_tasks_per_seed": k_test,
        "test_tasks_with_known_solution": int(sum(test_solved)),
        "test_tasks_total": k_test * len(seeds),
        "improvements_censored_at_cap": censored,
        "improvements_total": {
            v: sum(len(r["updates"]) for r in rows if r["variant"] == v) for v in variants
        },
        "improve_cap": config.reproduce.improve_max_updates,
        "scratch_censored_at_cap": scratch_censored,
        "scratch_cap": config.reproduce.improve_max_updates,
        "skills_not_fitted": sum(1 for r in rows if r["n_charts"] is None),
    }
    samples = {
        v: {
            n: float(np.mean([r["n_samples"] for r in rows if r["variant"] == v and r["n"] == n]))
            for n in sizes
        }
        for v in variants
    }
    extra = {
        "config": config,
        "sizes": sizes,
        "per_seed": per_seed_values,
        "scratch_all": scratch_all,
        "structure": structure,
        "solution_gap": solution_gap,
        "theta_star_moved": moved,
        "theta_star_updates": moved_updates,
        "theta_star_norm": moved_norm,
        "elbow_range": _joint_range(_read(rec_dir / train_name(seeds[0])), "elbow"),
        "train_g": [
            float(t.final_policy[1])
            for s in seeds
            for t in _read(rec_dir / train_name(s)).tasks
            if t.solved
        ],
        "samples": samples,
        "eval_n_charts": {
            v: {
                n: [r["n_charts"] for r in rows if r["variant"] == v and r["n"] == n] for n in sizes
            }
            for v in variants
        },
    }
    return metrics, extra


def _joint_range(recording, joint: str) -> tuple[float, float]:
    """A joint's range (rad) in the MJCF the recording carries."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(recording.attachments["dart.xml"].decode())
    lo, hi = model.jnt_range[model.joint(joint).id]
    return float(lo), float(hi)


def _mode(values):
    vals = [v for v in values if v is not None]
    if not vals:
        return None
    counts = Counter(vals)
    best = max(counts.values())
    return min(v for v, c in counts.items() if c == best)
