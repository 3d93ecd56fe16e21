"""The other skill methods evaluated like the paper's skill: one job per (seed, method, n), and
their curves over n with 95% bootstrap intervals over seeds (metrics.json ``methods``,
``methods_best``)."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from repro.core.config import RunConfig
from repro.learning.experiment import learn_task
from repro.skill.dataset import ReuseRules, training_set
from repro.skill.methods import MEASURES, fit_method
from repro.study.jobs import (
    PER_TASK_FIELDS,
    improve_config,
    policy_measures,
    read_cached,
    reuse_rules,
    shared_engine,
)
from repro.study.measures import curve, landing_distances
from repro.study.options import VARIANT_METHODS

__all__ = ["best_at_each_n", "evaluate_job", "method_reuse", "methods_metrics"]


def method_reuse(config: RunConfig, method: str) -> ReuseRules | None:
    """The reused samples a method's training set holds: ``paper_reuse`` the study's reuse
    (``reproduce.reuse_source``, PoWER's mean policies by default), ``paper_hindsight`` every
    executed rollout relabelled with where its dart landed (source "rollouts": only darts on a
    wall or the ceiling, of solved tasks, at most ``reproduce.hindsight_max_per_task`` a task);
    None for the others."""
    if method == "paper_reuse":
        return reuse_rules(config, True)
    if method == "paper_hindsight":
        cap = config.reproduce.hindsight_max_per_task
        return ReuseRules(source="rollouts", solved_only=True, max_per_task=cap)
    return None


# ----------------------------------------------------------------------------------------------
# `repro reproduce`: one evaluation job per (seed, method, n)


def evaluate_job(
    config: RunConfig,
    seed: int,
    method: str,
    n: int,
    train_path: str,
    test_path: str,
    label: str | None = None,
) -> dict:
    """Fits `method` on the first n tasks of `train_path` and measures it on the held-out tasks.

    The same measures, from the same held-out tasks, seeds and PoWER cap, as
    `repro.study.reproduce`'s evaluation of the paper's skill; the row has the same per-task fields.
    ``label`` names the row's group (default: the method).
    """

    t0 = time.process_time()
    train = read_cached(train_path)
    test = read_cached(test_path)
    targets = np.array([[t.target_x, t.target_z] for t in test.tasks])
    seeds = [int(t.seed) for t in test.tasks]
    dataset = training_set([train], max_tasks=n, reuse=method_reuse(config, method))
    k = len(test.tasks)
    row: dict[str, Any] = {
        "seed": seed,
        "method": label or method,
        "n": n,
        "n_samples": len(dataset),
        "n_charts": None,
        **{key: [None] * k for key in PER_TASK_FIELDS},
        "note": "",
    }
    n_final = int(np.sum(dataset.source == "final"))
    if n_final < 2:
        row["note"] = f"only {n_final} solved training tasks: no skill"
        row["cpu_s"] = time.process_time() - t0
        return row
    skill, _ = fit_method(method, dataset, config=config)
    pred = skill.predict(targets)
    row["n_charts"] = int(skill.n_charts_)
    row["predicted_chart"] = [int(c) for c in skill.predict_chart(targets)]
    engine = shared_engine(config.domain.variant)
    policy_measures(row, pred, test, dataset, engine, config.experiment.threshold)
    result = engine.simulate(pred, targets[0])
    row["distance_m"] = landing_distances(result.hits, targets).tolist()
    row["hit"] = result.hits.tolist()
    improve = improve_config(config)
    outcomes = [
        learn_task(engine, targets[i], pred[i], improve, np.random.default_rng(seeds[i]))
        for i in range(k)
    ]
    row["updates"] = [int(o.updates_used) for o in outcomes]
    row["improved"] = [bool(o.solved) for o in outcomes]
    row["cpu_s"] = time.process_time() - t0
    return row


# ----------------------------------------------------------------------------------------------
# Metrics and the report


def seed_mean(row: dict, field: str) -> float:
    vals = [v for v in row[field] if v is not None]
    return float(np.mean(vals)) if vals else float("nan")


def method_curves(rows: Sequence[dict], sizes: Sequence[int], seeds: Sequence[int]) -> dict:
    """``{measure: curve}`` of one method's rows (`repro.study.reproduce.curve`: mean over seeds of
    the per-seed mean over held-out tasks, 95% percentile-bootstrap interval over seeds)."""

    out: dict[str, Any] = {}
    for key, field in MEASURES.items():
        by_n: dict[int, list[float]] = {int(n): [] for n in sizes}
        for r in rows:
            if r["seed"] in seeds and int(r["n"]) in by_n:
                by_n[int(r["n"])].append(seed_mean(r, field))
        out[key] = curve(by_n)
    out["improvements_censored_at_cap"] = sum(
        1 for r in rows for ok in r["improved"] if ok is False
    )
    out["skills_not_fitted"] = sum(1 for r in rows if r["n_charts"] is None)
    return out


def best_at_each_n(methods: Mapping[str, dict], key: str) -> list[dict]:
    """Per n, the method with the lowest mean of ``key`` if its 95% interval lies entirely below
    every other method's interval ("separate"); otherwise ``best: "no difference"``."""
    names = list(methods)
    if not names:
        return []
    out = []
    for i, point in enumerate(methods[names[0]][key]):
        n = point["n"]
        pts = {m: methods[m][key][i] for m in names if methods[m][key][i]["mean"] is not None}
        if len(pts) < 2:
            out.append({"n": n, "best": "no difference", "mean": None})
            continue
        best = min(pts, key=lambda m: pts[m]["mean"])
        hi = pts[best]["ci_high"]
        separate = hi is not None and all(
            p["ci_low"] is not None and hi < p["ci_low"] for m, p in pts.items() if m != best
        )
        out.append(
            {
                "n": n,
                "best": best if separate else "no difference",
                "lowest_mean": best,
                "mean": pts[best]["mean"],
            }
        )
    return out


def methods_metrics(
    evaluation: dict, plain_reuse: Mapping[str, dict], sizes: Sequence[int]
) -> dict:
    """metrics.json ``methods``: per method the curves of `MEASURES` (`methods_best` names the
    best method at each n).

    `plain_reuse` maps "plain" / "reuse" to `method_curves` of the paper's own rows (the same
    numbers as the top-level curves): those are the ``paper`` and ``paper_reuse`` entries.
    """
    wanted = evaluation.get("methods") or []
    rows = evaluation.get("methods_results") or []
    seeds = evaluation["seeds"]
    variant_of = {m: v for v, m in VARIANT_METHODS.items()}
    out: dict[str, Any] = {}
    for name in wanted:
        variant = variant_of.get(name, "")
        if variant in plain_reuse:
            out[name] = plain_reuse[variant]
        else:
            mine = [r for r in rows if r["method"] == name]
            if mine:
                out[name] = method_curves(mine, sizes, seeds)
    return out


def point_at(points: list[dict], n: int) -> dict | None:
    for p in points:
        if p["n"] == n:
            return p
    return None


def headline_sizes(sizes: Sequence[int]) -> list[int]:
    """The sizes of the table: those of the paper's headline numbers that were run (6, 10, 20,
    24), else the smallest, middle and largest."""
    chosen = [n for n in (6, 10, 20, 24) if n in sizes]
    if len(chosen) >= 2:
        return chosen
    s = sorted(sizes)
    return sorted({s[0], s[len(s) // 2], s[-1]})


def methods_best(methods: Mapping[str, dict]) -> dict:
    """metrics.json ``methods_best``: `best_at_each_n` for every measure."""
    return {key: best_at_each_n(methods, key) for key in MEASURES} if methods else {}
