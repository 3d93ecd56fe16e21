"""Reading a reproduction back: evaluation.json, the chart structure of its recordings and
metrics.json computed from them."""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from repro.core.commands import program
from repro.core.config import RunConfig, config_from_toml
from repro.skill.charts import DEFAULT_N_NEIGHBORS
from repro.skill.dataset import training_set
from repro.skill.fitting import chart_report, fit_dataset, recording_config
from repro.skill.metrics import GROUPS, R2_GROUPS, relative_error
from repro.study.censored import censored_tasks
from repro.study.claims import claims_table
from repro.study.comparisons import comparison_metrics, comparison_tests
from repro.study.files import EVALUATION_FILE, file_sha256, scratch_name, test_name, train_name
from repro.study.inference import OTHER_CAPS, km_entry, paired_tests, speed_up, updates_km
from repro.study.jobs import (
    EVALUATION_FORMAT,
    EVALUATION_VERSION,
    VARIANTS,
    ReproduceError,
    calibration_entry,
    read_cached,
    theta_star_entry,
)
from repro.study.measures import (
    curve,
    field_mean,
    group_part_mean,
    json_number,
    r2_of_row,
    updates_to_threshold,
)
from repro.study.statistics import INTERVAL_METHOD, bootstrap_mean

__all__ = [
    "chart_structure",
    "compute_metrics",
    "curve_recordings",
    "learning_curve",
    "load_evaluation",
    "predicted_recordings",
]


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
            if file_sha256(p) != digest:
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


# ----------------------------------------------------------------------------------------------
# metrics.json, one metric family at a time

#: metrics.json's per-held-out-task curves -> the evaluation row field each averages.
PER_TASK_CURVES = {
    "param_error": "param_error",
    "distance_before_learning_m": "distance_m",
    "updates_to_threshold": "updates",
    "param_error_abs": "param_error_abs",
    "param_error_vs_first_rollout": "param_error_rollout",
    "motion_error": "motion_error",
}


@dataclass(frozen=True)
class _Rows:
    """The evaluation file's rows (one per seed, variant and training-set size n) with the
    sizes and variants they cover: what every curve of metrics.json is computed from."""

    rows: list[dict]
    sizes: list[int]
    variants: list[str]

    @classmethod
    def of(cls, evaluation: dict) -> _Rows:
        rows = evaluation["results"]
        variants = [v for v in VARIANTS if v in evaluation.get("variants", VARIANTS)]
        return cls(rows, sorted({r["n"] for r in rows}), variants)

    def of_variant(self, variant: str, n: int) -> list[dict]:
        """The rows of one variant and size (one per seed)."""
        return [r for r in self.rows if r["variant"] == variant and r["n"] == n]

    def curves(self, value: Callable[[dict], float]) -> tuple[dict, dict]:
        """Per variant, the curve over n of `value` (one number per row, i.e. per seed) and the
        per-seed values behind it (``{variant: {n: [value per seed]}}``)."""
        out, raw = {}, {}
        for variant in self.variants:
            by_n: dict[int, list[float]] = {n: [] for n in self.sizes}
            for r in self.rows:
                if r["variant"] == variant:
                    by_n[r["n"]].append(value(r))
            out[variant] = curve(by_n)
            raw[variant] = by_n
        return out, raw


def _policy_curves(table: _Rows) -> tuple[dict, dict]:
    """Figures 5-7 and the measures beside them: the `PER_TASK_CURVES`, the release state, the
    per-group error and R^2, the median updates. Returns the metrics and, per curve of
    `PER_TASK_CURVES`, its per-seed values (for the report's figures)."""
    metrics: dict[str, Any] = {}
    per_seed_values: dict[str, dict[str, dict[int, list[float]]]] = {}
    curves = dict(PER_TASK_CURVES)
    if table.rows and all("motion_error_clipped" in r for r in table.rows):
        curves["motion_error_clipped"] = "motion_error_clipped"
    for key, row_field in curves.items():
        metrics[key], per_seed_values[key] = table.curves(partial(field_mean, row_field))
    metrics["release_state"] = {
        "position_m": table.curves(partial(field_mean, "release_pos_error_m"))[0],
        "velocity_rel": table.curves(partial(field_mean, "release_vel_error"))[0],
    }
    metrics["param_error_by_group"] = {
        g: table.curves(partial(group_part_mean, g))[0] for g in GROUPS
    }
    metrics["updates_to_threshold_median"] = _median_updates(table)
    metrics["param_r2_by_group"] = {g: table.curves(partial(r2_of_row, g))[0] for g in R2_GROUPS}
    return metrics, per_seed_values


def _median_updates(table: _Rows) -> dict[str, list[dict]]:
    """Per variant, ``{n, median}`` of the updates over all held-out tasks of all seeds."""
    return {
        v: [
            {
                "n": n,
                "median": json_number(
                    np.median(
                        [u for r in table.of_variant(v, n) for u in r["updates"] if u is not None]
                        or [np.nan]
                    )
                ),
            }
            for n in table.sizes
        ]
        for v in table.variants
    }


def _scratch_updates(recording, threshold: float, cap: int) -> list[tuple[int, bool]]:
    """Figure 7's from-scratch count of every task of a recording, from its rollouts."""
    table = recording.rollouts
    out = []
    for t in recording.tasks:
        rows = slice(t.first_rollout, t.last_rollout + 1)
        out.append(updates_to_threshold(table.update[rows], table.distances[rows], threshold, cap))
    return out


def _updates_from_scratch(
    config: RunConfig, seeds: Sequence[int], rec_dir: Path
) -> tuple[dict, list[int], list[tuple[list[int], list[bool]]]]:
    """Figure 7's dashed line from the ``test-scratch`` recordings: metrics.json's
    ``updates_from_scratch``, every task's count and every seed's (counts, censored).

    A run that reached the cap unsolved is censored there. The entry holds the plain mean with
    censored runs counted as the cap (``mean``, with its bootstrap interval over seeds: a lower
    bound of the mean count), the median over all tasks counting them the same way
    (``median``), the Kaplan-Meier median and the restricted mean up to the cap (``km_median``,
    ``rmst``: `repro.study.inference.km_entry`), the same re-censored at each smaller cap of
    `repro.study.inference.OTHER_CAPS` (``recensored``), how many were censored and the cap."""
    cap = config.reproduce.improve_max_updates
    seed_means: list[float] = []
    counts_all: list[int] = []
    per_seed: list[tuple[list[int], list[bool]]] = []
    censored = 0
    for s in seeds:
        counts = _scratch_updates(
            read_cached(rec_dir / scratch_name(s)), config.experiment.threshold, cap
        )
        counts_all.extend(c for c, _ in counts)
        censored += sum(1 for _, ok in counts if not ok)
        seed_means.append(float(np.mean([c for c, _ in counts])))
        per_seed.append(([c for c, _ in counts], [not ok for _, ok in counts]))
    m, lo, hi = bootstrap_mean(seed_means)
    km = km_entry(per_seed, cap)
    summary = {
        "mean": json_number(m),
        "ci_low": json_number(lo),
        "ci_high": json_number(hi),
        "mean_is": "lower bound (censored runs counted as the cap)",
        "median": json_number(np.median(counts_all)) if counts_all else None,
        "km_median": km["km_median"],
        "rmst": km["rmst"],
        "censored": int(censored),
        "n": len(counts_all),
        "cap": int(cap),
        "recensored": {str(c): km_entry(per_seed, c) for c in OTHER_CAPS if c < cap},
    }
    return summary, counts_all, per_seed


def learning_curve(
    recordings: Sequence, threshold: float, *, mean_in_batch: bool = True
) -> list[dict]:
    """The distance of the mean policy after each PoWER update, over every task of
    `recordings` (one recording per seed): ``[{update, mean, ci_low, ci_high, still_learning}]``.

    A task's distance after k updates is that of batch k's mean policy theta_k: its own throw,
    row 0 of the batch when ``power.include_mean`` is on (`mean_in_batch`), else the batch's
    median rollout distance. Learning stops at the first batch holding a rollout within
    `threshold` (the figure 7 count) or at the cap; the curves are right-censored there. A
    solved task's distance from that update on is its solution's (the rollout that reached the
    threshold), carried forward: it stays solved. A task stopped at the cap unsolved keeps its
    last distance. ``still_learning`` is the share of all tasks not solved after k updates
    (the runs stopped at the cap stay in it to the end). ``mean`` is the mean over seeds of the
    mean over each seed's tasks, with its bootstrap interval over seeds
    (`repro.study.statistics.bootstrap_mean`). The curve runs to the last update any task
    reached."""
    per_seed: list[list[np.ndarray]] = []
    solved_at: list[float] = []
    for rec in recordings:
        table, runs = rec.rollouts, []
        for t in rec.tasks:
            rows = slice(t.first_rollout, t.last_rollout + 1)
            upd, dist = np.asarray(table.update[rows]), np.asarray(table.distances[rows], float)
            first = np.asarray(table.index[rows]) == 0
            k_max = int(upd.max()) if upd.size else -1
            d = np.array(
                [_batch_distance(dist, upd == k, first, mean_in_batch) for k in range(k_max + 1)]
            )
            hit = np.flatnonzero(dist <= threshold)
            if hit.size:
                k = int(upd[hit[0]])
                d = np.append(d[:k], np.min(dist[upd == k]))
                solved_at.append(k)
            else:
                solved_at.append(np.inf)
            runs.append(d)
        per_seed.append(runs)
    lengths = [len(d) for runs in per_seed for d in runs]
    if not lengths:
        return []
    horizon = max(lengths)
    solved = np.array(solved_at)
    out = []
    for k in range(horizon):
        seed_means = [
            float(np.mean([d[min(k, len(d) - 1)] for d in runs])) for runs in per_seed if runs
        ]
        m, lo, hi = bootstrap_mean(seed_means)
        out.append(
            {
                "update": k,
                "mean": json_number(m),
                "ci_low": json_number(lo),
                "ci_high": json_number(hi),
                "still_learning": float(np.mean(solved > k)),
            }
        )
    return out


def _batch_distance(dist: np.ndarray, batch: np.ndarray, first: np.ndarray, mean: bool) -> float:
    """One batch's distance for `learning_curve`: its mean policy's throw (its row 0) when the
    batch holds one, else the median over the batch."""
    own = dist[batch & first]
    return float(own[0]) if mean and own.size else float(np.median(dist[batch]))


_PREDICTED = re.compile(r"predicted-s(\d+)-n(\d+)\.mcap")


def _learning_curves(evaluation: dict, config: RunConfig, rec_dir: Path) -> dict[str, list]:
    """metrics.json's ``learning_curves``: `learning_curve` from scratch (every seed's
    ``test-scratch`` recording) and from the skill's prediction at each n whose improvement
    runs were recorded (``prediction n=K``: the ``predicted-*`` recordings, of the seeds that
    have one)."""
    threshold, mean_in_batch = config.experiment.threshold, config.power.include_mean
    read = partial(learning_curve, threshold=threshold, mean_in_batch=mean_in_batch)
    out = {"scratch": read([read_cached(rec_dir / scratch_name(s)) for s in evaluation["seeds"]])}
    for n, names in curve_recordings(evaluation).items():
        out[f"prediction n={n}"] = read([read_cached(rec_dir / name) for name, _ in names])
    return out


def curve_recordings(evaluation: dict) -> dict[int, list[tuple[str, int]]]:
    """The `predicted_recordings` the learning curves are read from: the sizes recorded for
    every seed (``reproduce.learning_curve_sizes``) when there are any, else all of them (a
    study whose only recorded run is figure 4's)."""
    found = predicted_recordings(evaluation)
    complete = {n: v for n, v in found.items() if len(v) == len(evaluation["seeds"])}
    return complete or found


def predicted_recordings(evaluation: dict) -> dict[int, list[tuple[str, int]]]:
    """The recorded improvement runs from the skill's prediction: per training-set size n (in
    order), the ``(recording name, seed)`` of every seed that has one."""
    found: dict[int, list[tuple[str, int]]] = {}
    for name in sorted(evaluation["recordings"]):
        match = _PREDICTED.fullmatch(name)
        if match:
            found.setdefault(int(match[2]), []).append((name, int(match[1])))
    return dict(sorted(found.items()))


def _chart_structures(evaluation: dict, rec_dir: Path) -> dict[str, list[dict]]:
    """Per initialisation rule (the protocol's first), `chart_structure` of every seed's
    training recording under that rule."""
    init_rule = evaluation["init_rule"]
    structure: dict[str, list[dict]] = {}
    for rule in [init_rule, *evaluation["other_rules"]]:
        structure[rule] = []
        for s in evaluation["seeds"]:
            name = train_name(s, None if rule == init_rule else rule)
            tasks_only = read_cached(rec_dir / name, rollouts=False)
            structure[rule].append({"seed": s, **chart_structure(tasks_only)})
    return structure


def _chart_metrics(structure: dict[str, list[dict]], init_rule: str) -> dict[str, Any]:
    """metrics.json's ``n_charts`` and ``intrinsic_dimension`` (the protocol's rule) and
    ``chart_structure`` (every rule)."""
    main = structure[init_rule]
    n_charts = [c["n_charts"] for c in main]
    dims = [[ch["intrinsic_dimension"] for ch in c["charts"]] for c in main]
    flat_dims = [d for ds in dims for d in ds if d is not None]
    return {
        "n_charts": {"per_seed": n_charts, "most_common": _mode(n_charts), "init_rule": init_rule},
        "intrinsic_dimension": {"per_seed": dims, "most_common": _mode(flat_dims)},
        "chart_structure": {
            rule: {"n_charts_per_seed": [c["n_charts"] for c in entries], "per_seed": entries}
            for rule, entries in structure.items()
        },
    }


@dataclass
class _HeldOut:
    """What the held-out recordings say about the known solutions theta*: how many tasks have
    one per seed, how far each moved from its initial policy (and in how many updates, and its
    norm), and how far it is from the same task's from-scratch solution."""

    solved_per_seed: list[int] = field(default_factory=list)
    solution_gap: list[dict] = field(default_factory=list)
    moved: list[float] = field(default_factory=list)
    moved_updates: list[int] = field(default_factory=list)
    moved_norm: list[float] = field(default_factory=list)


def _held_out(seeds: Sequence[int], rec_dir: Path) -> _HeldOut:
    """Reads every seed's ``test`` and ``test-scratch`` recordings into a `_HeldOut`."""
    out = _HeldOut()
    for s in seeds:
        test = read_cached(rec_dir / test_name(s))
        scratch = read_cached(rec_dir / scratch_name(s))
        out.solved_per_seed.append(sum(t.solved for t in test.tasks))
        for t in test.tasks:
            if t.solved:
                out.moved.append(float(relative_error(t.initial_policy, t.final_policy)[0]))
                out.moved_updates.append(int(test.rollouts.update[t.last_rollout]))
                out.moved_norm.append(float(np.linalg.norm(t.final_policy)))
        for a, b in zip(test.tasks, scratch.tasks, strict=True):
            if a.solved and b.solved:
                out.solution_gap.append(
                    {
                        "rel": float(relative_error(b.final_policy, a.final_policy)[0]),
                        "same_family": bool(
                            np.sign(a.final_policy[1]) == np.sign(b.final_policy[1])
                        ),
                    }
                )
    return out


def _counts(
    table: _Rows, config: RunConfig, n_seeds: int, held: _HeldOut, scratch_censored: int
) -> dict:
    """metrics.json's ``counts``: the counts behind the averages (what was left out or
    censored)."""
    rows, variants = table.rows, table.variants
    k_test = config.reproduce.n_test_tasks
    censored = {
        v: sum(1 for r in rows if r["variant"] == v for ok in r["improved"] if ok is False)
        for v in variants
    }
    return {
        "test_tasks_per_seed": k_test,
        "test_tasks_with_known_solution": int(sum(held.solved_per_seed)),
        "test_tasks_total": k_test * n_seeds,
        "improvements_censored_at_cap": censored,
        "improvements_total": {
            v: sum(len(r["updates"]) for r in rows if r["variant"] == v) for v in variants
        },
        "improve_cap": config.reproduce.improve_max_updates,
        "scratch_censored_at_cap": scratch_censored,
        "scratch_cap": config.reproduce.improve_max_updates,
        "skills_not_fitted": sum(1 for r in rows if r["n_charts"] is None),
    }


def _training_solutions(seeds: Sequence[int], rec_dir: Path) -> dict[str, Any]:
    """The report's extras from the training recordings: the elbow's range (from the first
    seed's MJCF) and the g parameter of every solved training task."""
    return {
        "elbow_range": _joint_range(read_cached(rec_dir / train_name(seeds[0])), "elbow"),
        "train_g": [
            float(t.final_policy[1])
            for s in seeds
            for t in read_cached(rec_dir / train_name(s)).tasks
            if t.solved
        ],
    }


def _row_summaries(table: _Rows) -> dict[str, Any]:
    """The report's extras from the evaluation rows: per variant and n, the mean training-set
    size (samples) over seeds and every seed's chart count."""
    return {
        "samples": {
            v: {
                n: float(np.mean([r["n_samples"] for r in table.of_variant(v, n)]))
                for n in table.sizes
            }
            for v in table.variants
        },
        "eval_n_charts": {
            v: {n: [r["n_charts"] for r in table.of_variant(v, n)] for n in table.sizes}
            for v in table.variants
        },
    }


def _censored_and_paired(table: _Rows, config: RunConfig, seeds, scratch_per_seed) -> dict:
    """metrics.json's ``interval_method``, ``updates_km``, ``speed_up`` and the plain-against-
    reuse ``tests`` (`repro.study.inference`)."""
    cap = config.reproduce.improve_max_updates
    rows, variants, sizes = table.rows, table.variants, table.sizes
    out: dict[str, Any] = {
        "interval_method": INTERVAL_METHOD,
        "updates_km": updates_km(rows, variants, sizes, seeds, cap),
        "speed_up": speed_up(scratch_per_seed, rows, variants, sizes, seeds, cap),
        "tests": [],
    }
    if "plain" in variants and "reuse" in variants:
        plain = [r for r in rows if r["variant"] == "plain"]
        reuse = [r for r in rows if r["variant"] == "reuse"]
        out["tests"] = paired_tests(plain, reuse, "plain", "reuse", seeds, sizes)
    return out


def compute_metrics(evaluation: dict, recording_dir: str | os.PathLike) -> tuple[dict, dict]:
    """metrics.json (first) and the extra material REPORT.md and the figures need (second).

    Reads only the evaluation file's values and the recordings it names. Each metric family
    has its own function: the policy curves (`_policy_curves`), the updates from scratch
    (`_updates_from_scratch`), the chart structure (`_chart_metrics`), the comparisons beyond
    the paper (`repro.study.comparisons.comparison_metrics`), the censored-count summaries and
    paired tests (`_censored_and_paired`), the counts (`_counts`) and, last, the claims table
    read from all of them (`repro.study.claims.claims_table`). Every interval is the one
    ``interval_method`` names (`repro.study.statistics`).
    """
    rec_dir = Path(recording_dir)
    config = config_from_toml(evaluation["config_toml"], f"in {rec_dir / EVALUATION_FILE}")
    seeds = evaluation["seeds"]
    table = _Rows.of(evaluation)
    metrics, per_seed_values = _policy_curves(table)
    scratch = _updates_from_scratch(config, seeds, rec_dir)
    metrics["updates_from_scratch"], scratch_all, scratch_per_seed = scratch
    metrics.update(_censored_and_paired(table, config, seeds, scratch_per_seed))
    metrics["learning_curves"] = _learning_curves(evaluation, config, rec_dir)
    structure = _chart_structures(evaluation, rec_dir)
    metrics.update(_chart_metrics(structure, evaluation["init_rule"]))
    metrics["seeds"] = list(seeds)
    metrics["theta_star"] = theta_star_entry(config)
    metrics["calibration"] = calibration_entry(config)
    metrics["elapsed_s"] = evaluation["elapsed_s"]
    metrics.update(comparison_metrics(evaluation))  # "methods", "selection" (beyond the paper)
    metrics["tests"] += comparison_tests(evaluation)
    held = _held_out(seeds, rec_dir)
    scratch_censored = metrics["updates_from_scratch"]["censored"]
    metrics["counts"] = _counts(table, config, len(seeds), held, scratch_censored)
    scratch_flags = {s: censored for s, (_, censored) in zip(seeds, scratch_per_seed, strict=True)}
    metrics["censored"] = censored_tasks(evaluation, config, rec_dir, scratch_flags)
    metrics["claims"] = claims_table(metrics, structure, evaluation["init_rule"])
    extra = {
        "config": config,
        "sizes": table.sizes,
        "per_seed": per_seed_values,
        "scratch_all": scratch_all,
        "structure": structure,
        "solution_gap": held.solution_gap,
        "theta_star_moved": held.moved,
        "theta_star_updates": held.moved_updates,
        "theta_star_norm": held.moved_norm,
        **_training_solutions(seeds, rec_dir),
        **_row_summaries(table),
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
