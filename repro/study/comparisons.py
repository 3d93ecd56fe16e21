"""`repro reproduce` beyond the paper: skill methods side by side, uniform vs active selection.

Both are additional evaluations on the same held-out tasks, seeds and training-set sizes as the
paper's study (`repro.study.reproduce`); the paper's own numbers are not touched.

``methods`` (``[reproduce] methods``)
    For every method other than ``paper`` / ``paper_reuse`` (which are the study's own "plain"
    and "reuse" rows), one job per (seed, method, n): `repro.study.method_eval.evaluate_job` on the
    first
    n tasks of ``train-s<seed>.mcap``.
``selection`` (``[reproduce] compare_selection``)
    Each seed's training tasks learned again with ``experiment.selection = "active"``
    (``train-active-s<seed>.mcap``, without joint trajectories), and the paper's skill fitted on
    the first n of them, measured like the uniform one ("uniform" is the study's "plain" rows).
    ``tasks_to_30cm``: per seed, the smallest n (among ``reproduce.train_sizes``) at which the
    seed's mean distance before learning over its held-out tasks is at most 30 cm (None if no
    size reaches it); the mean and 95% bootstrap interval over seeds when every seed reaches it;
    and ``n_for_mean_curve``, the smallest n at which the mean over seeds is at most 30 cm.
    ``selection_tasks_saved`` (top level): uniform minus active per seed, paired, with its 95%
    bootstrap interval over the seeds where both reached 30 cm.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from repro.core.config import config_from_toml
from repro.jobs.executors import FileRef
from repro.study.creps_eval import (
    creps_job,
    creps_name,
    creps_sizes,
    extra_curve,
    rollout_curves,
    train_rollouts,
)
from repro.study.files import test_name, train_name
from repro.study.inference import paired_tests
from repro.study.jobs import job_train, read_cached, with_experiment
from repro.study.measures import json_number
from repro.study.method_eval import (
    evaluate_job,
    method_curves,
    methods_best,
    methods_metrics,
    seed_mean,
)
from repro.study.options import VARIANT_METHODS
from repro.study.statistics import bootstrap_mean

__all__ = ["TASKS_TO_DISTANCE", "collect", "comparison_metrics", "comparison_tests", "study_jobs"]

#: The landing distance before learning that `tasks_to_30cm` asks for (m).
TASKS_TO_DISTANCE = 0.30


def _active_name(seed: int) -> str:

    return train_name(seed, "active")


def study_jobs(study, job: Callable[..., Any]) -> list:
    """The comparisons' jobs in the study's graph (`repro.study.reproduce.study_jobs` adds them):
    the actively selected training runs (stage ``train_active``), then every other method and
    the skill of the active runs evaluated on the same held-out tasks (``evaluate_beyond``).
    ``job(key, label, stage, fn, args, needs, inputs, outputs)`` makes a `repro.jobs.executors.Job`
    of the study (its key prefix, label and folder)."""

    config, p = study.config, study.prefix
    rp = config.reproduce
    extra_methods = [m for m in rp.methods if m not in ("paper", "paper_reuse", "creps")]
    out = []
    args: tuple
    if rp.compare_selection:
        cfg_a = dataclasses.replace(
            with_experiment(config, selection="active"),
            recording=dataclasses.replace(config.recording, trajectories=False),
        )
        for s in study.seeds:
            name = _active_name(s)
            args = (cfg_a, s, FileRef(name), study.command_line)
            out.append(
                job(
                    name[:-5],
                    f"seed {s}, train (active)",
                    "train_active",
                    job_train,
                    args,
                    (),
                    (),
                    (name,),
                )
            )
    for s in study.seeds:
        tr, te = train_name(s), test_name(s)
        if "creps" in rp.methods:
            cr = creps_name(s)
            args = (config, s, FileRef(tr), FileRef(te), FileRef(cr), study.command_line)
            out.append(
                job(
                    f"creps-s{s}",
                    f"seed {s}, C-REPS (n = {', '.join(map(str, creps_sizes(config)))})",
                    "evaluate_creps",
                    creps_job,
                    args,
                    (p + tr[:-5], p + te[:-5]),
                    (tr, te),
                    (cr,),
                )
            )
        for n in sorted(rp.train_sizes, reverse=True):
            for m in extra_methods:
                args = (config, s, m, n, FileRef(tr), FileRef(te))
                out.append(
                    job(
                        f"beyond-s{s}-{m}-n{n}",
                        f"seed {s}, evaluate ({m}, n = {n})",
                        "evaluate_beyond",
                        evaluate_job,
                        args,
                        (p + tr[:-5], p + te[:-5]),
                        (tr, te),
                    )
                )
            if rp.compare_selection:
                act = _active_name(s)
                args = (config, s, "paper", n, FileRef(act), FileRef(te), "active")
                out.append(
                    job(
                        f"beyond-s{s}-active-n{n}",
                        f"seed {s}, evaluate (active, n = {n})",
                        "evaluate_beyond",
                        evaluate_job,
                        args,
                        (p + act[:-5], p + te[:-5]),
                        (act, te),
                    )
                )
    return out


def collect(study, jobs: Sequence, results: Mapping[str, Any]) -> dict:
    """The evaluation file's extra keys from the comparisons' finished jobs."""
    rp = study.config.reproduce
    seeds = list(study.seeds)
    rows = [dict(results[j.key].value) for j in jobs if j.stage == "evaluate_beyond"]
    creps = {j.args[1]: results[j.key].value for j in jobs if j.stage == "evaluate_creps"}
    rows += [dict(r) for v in creps.values() for r in v["rows"]]
    clean = [{k: v for k, v in r.items() if k != "cpu_s"} for r in rows]
    clean.sort(key=lambda r: (seeds.index(r["seed"]), r["method"], r["n"]))
    train = {}
    for s in seeds:
        path = study.rec_dir / train_name(s)
        if path.exists():
            train[str(s)] = {
                str(n): v for n, v in train_rollouts(read_cached(path), rp.train_sizes).items()
            }
    return {
        "train_rollouts": train,
        "creps_cpu_s": {
            str(s): {
                "train": float(v["train_cpu_s"]),
                "record": float(v.get("record_cpu_s", 0.0)),
                "total": float(v["cpu_s"]),
            }
            for s, v in creps.items()
        },
        "creps_extra_results": [
            {k: v for k, v in r.items() if k != "cpu_s"}
            for s in seeds
            if s in creps
            for r in creps[s]["extra_rows"]
        ],
        "methods": list(rp.methods),
        "methods_results": [r for r in clean if r["method"] != "active"],
        "compare_selection": bool(rp.compare_selection),
        "selection_results": [r for r in clean if r["method"] == "active"],
    }


# ----------------------------------------------------------------------------------------------
# metrics.json


def _plain_rows_as_method(rows: Sequence[dict], variant: str) -> list[dict]:
    return [{**r, "method": variant} for r in rows if r["variant"] == variant]


def _tasks_to(rows: Sequence[dict], seeds: Sequence[int], sizes: Sequence[int]) -> dict:

    per_seed: list[int | None] = []
    mean_curve: dict[int, list[float]] = {int(n): [] for n in sizes}
    for s in seeds:
        by_n = {int(r["n"]): seed_mean(r, "distance_m") for r in rows if r["seed"] == s}
        reached = [n for n in sorted(by_n) if np.isfinite(by_n[n]) and by_n[n] <= TASKS_TO_DISTANCE]
        per_seed.append(reached[0] if reached else None)
        for n, v in by_n.items():
            mean_curve.setdefault(n, []).append(v)
    curve_n = [
        n
        for n in sorted(mean_curve)
        if mean_curve[n] and float(np.nanmean(mean_curve[n])) <= TASKS_TO_DISTANCE
    ]
    out: dict[str, Any] = {
        "distance_m": TASKS_TO_DISTANCE,
        "per_seed": per_seed,
        "reached": sum(v is not None for v in per_seed),
        "n_for_mean_curve": curve_n[0] if curve_n else None,
        "mean": None,
        "ci_low": None,
        "ci_high": None,
    }
    if per_seed and all(v is not None for v in per_seed):
        m, lo, hi = bootstrap_mean([float(v) for v in per_seed if v is not None])
        out.update(mean=json_number(m), ci_low=json_number(lo), ci_high=json_number(hi))
    return out


def comparison_metrics(evaluation: dict) -> dict:
    """metrics.json's ``methods`` and ``selection`` (empty dicts when not run)."""

    seeds = evaluation["seeds"]
    rows = evaluation["results"]
    sizes = sorted({int(r["n"]) for r in rows})
    if "methods" not in evaluation:
        return {"methods": {}, "methods_best": {}, "selection": {}, "selection_tasks_saved": {}}
    own = {
        v: method_curves(_plain_rows_as_method(rows, v), sizes, seeds)
        for v in ("plain", "reuse")
        if any(r["variant"] == v for r in rows)
    }
    methods = methods_metrics(evaluation, own, sizes)
    _add_rollouts(methods, evaluation, rows, sizes, seeds)
    out: dict[str, Any] = {
        "methods": methods,
        "methods_best": methods_best(methods),
        "selection": {},
        "selection_tasks_saved": {},
    }
    active = evaluation.get("selection_results") or []
    if evaluation.get("compare_selection") and active and "plain" in own:
        uniform_rows = _plain_rows_as_method(rows, "plain")
        sel = {}
        for name, rs in (("uniform", uniform_rows), ("active", active)):
            curves = method_curves(rs, sizes, seeds)
            sel[name] = {
                "distance_before_learning_m": curves["distance_before_learning_m"],
                "updates_to_threshold": curves["updates_to_threshold"],
                "tasks_to_30cm": _tasks_to(rs, seeds, sizes),
            }
        # paired over seeds (the same seed's uniform and active runs share held-out tasks)
        pu, pa = (
            sel["uniform"]["tasks_to_30cm"]["per_seed"],
            sel["active"]["tasks_to_30cm"]["per_seed"],
        )
        out["selection"] = sel
        out["selection_tasks_saved"] = _paired(pu, pa)
    return out


def comparison_tests(evaluation: dict) -> list[dict]:
    """The paired tests beyond the paper (`repro.study.inference.paired_tests`): the paper's
    skill ("paper", the study's plain rows) against every other method, and uniform against
    active selection; [] when neither ran."""
    seeds = evaluation["seeds"]
    rows = evaluation["results"]
    sizes = sorted({int(r["n"]) for r in rows})
    plain = _plain_rows_as_method(rows, "plain")
    out: list[dict] = []
    others = [m for m in evaluation.get("methods") or [] if m not in ("paper", "paper_reuse")]
    method_rows = evaluation.get("methods_results") or []
    for m in others:
        mine = [r for r in method_rows if r["method"] == m]
        if mine and plain:
            measured = sorted({int(r["n"]) for r in mine} & set(sizes))
            out += paired_tests(plain, mine, "paper", m, seeds, measured)
    hindsight = [r for r in method_rows if r["method"] == "paper_hindsight"]
    creps = [r for r in method_rows if r["method"] == "creps"]
    if hindsight and creps:  # the best way of solving then regressing, against C-REPS
        measured = sorted({int(r["n"]) for r in creps} & set(sizes))
        out += paired_tests(hindsight, creps, "paper_hindsight", "creps", seeds, measured)
    active = evaluation.get("selection_results") or []
    if evaluation.get("compare_selection") and active and plain:
        out += paired_tests(plain, active, "uniform", "active", seeds, sizes)
    return out


def _add_rollouts(
    methods: dict, evaluation: dict, rows: Sequence[dict], sizes: Sequence[int], seeds
) -> None:
    """Per method ``rollouts`` and ``total_rollouts`` (`repro.study.creps_eval.rollout_curves`),
    when the evaluation holds the training runs' rollout counts."""
    raw = evaluation.get("train_rollouts") or {}
    if not raw:
        return
    train = {int(s): {int(n): int(v) for n, v in by_n.items()} for s, by_n in raw.items()}
    rpu = int(
        config_from_toml(evaluation["config_toml"], "evaluation.json").power.rollouts_per_update
    )
    method_rows = evaluation.get("methods_results") or []
    variant_of = {m: v for v, m in VARIANT_METHODS.items()}
    for name, entry in methods.items():
        if name in variant_of:
            mine = _plain_rows_as_method(rows, variant_of[name])
        else:
            mine = [r for r in method_rows if r["method"] == name]
        entry.update(rollout_curves(mine, train, sizes, seeds, rpu))
    if "creps" in methods and evaluation.get("creps_extra_results"):
        methods["creps"]["beyond_budget"] = extra_curve(
            evaluation["creps_extra_results"], seeds, rpu
        )
    cpu = evaluation.get("creps_cpu_s") or {}
    if "creps" in methods and cpu:
        entry = {}
        for part in ("train", "total"):
            m, lo, hi = bootstrap_mean([float(v[part]) for v in cpu.values()])
            entry[part] = {
                "mean": json_number(m),
                "ci_low": json_number(lo),
                "ci_high": json_number(hi),
            }
        methods["creps"]["cpu_s_per_seed"] = entry


def _paired(uniform: Sequence[int | None], active: Sequence[int | None]) -> dict:
    """Training tasks saved by active selection, uniform minus active per seed, with a 95%
    percentile-bootstrap interval over the seeds where both reached 30 cm."""

    per_seed: list[int | None] = [
        u - a if u is not None and a is not None else None
        for u, a in zip(uniform, active, strict=True)
    ]
    diffs = [float(d) for d in per_seed if d is not None]
    m, lo, hi = bootstrap_mean(diffs) if diffs else (float("nan"),) * 3
    return {
        "per_seed": per_seed,
        "mean": json_number(m),
        "ci_low": json_number(lo),
        "ci_high": json_number(hi),
        "seeds": len(diffs),
    }
