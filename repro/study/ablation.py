"""`repro ablation` and `repro calibrate`: what each design choice does to the paper's numbers.

The ablation
------------
`run_ablation` runs the section-6 study (`repro.study.reproduce.reproduce`, plain skill only, the
protocol's initialisation rule only, training-set sizes 6, 9, 10, 15, 20, 24: the ones the
paper's text reads) once per named configuration of `STEPS`: the previous design, then each
change of the fidelity work added one at a time, then today's paper config, then the
exploration width of the weights at three values and of the goal at two more (how the paper's
relative error and the updates follow them). Each step is a list of ``--set`` overrides of the
base config (``paper``). It writes

``OUT/ablation.json``
    a list of ``{"name", "overrides", "headline": {...}}`` (`HEADLINE_KEYS`, each
    ``{mean, ci_low, ci_high}`` over seeds with a 95 % percentile-bootstrap interval,
    ``n_charts_per_seed`` a list), plus the paper's row;
``OUT/ABLATION.md``
    one table, the paper's row on top;
``OUT/<step>/metrics.json``
    each step's full metrics, and its recordings under ``recordings/ablation/<step>/``.

The calibration
---------------
The paper gives no exploration widths. `calibrate` learns every held-out task of every seed
from the default policy (figure 7's dashed line) for each of several values of one setting and
reports the mean, median and censored count of the updates needed: the paper's 22 is the target
of ``power.sigma_g`` (``make calibrate``). It runs on seeds no study reports (the config's
``[calibration]`` seeds, 100-119, which `repro reproduce`, `sweep` and `ablation` refuse), so
the reported updates from scratch are measured out of sample.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from repro.core import safeio
from repro.core.config import RunConfig, load_config
from repro.jobs.executors import worker_pool
from repro.study.files import default_recordings_dir
from repro.study.jobs import scratch_updates_job
from repro.study.measures import t_interval
from repro.study.options import StudyOptions
from repro.study.options import seed_list as options_seed_list
from repro.study.paper import paper_headline
from repro.study.reproduce import reproduce

__all__ = [
    "STEPS",
    "ABLATION_SIZES",
    "HEADLINE_KEYS",
    "headline",
    "run_ablation",
    "COLUMNS",
    "calibrate",
]

ABLATION_SIZES = (6, 9, 10, 15, 20, 24)
"""Training-set sizes of the ablation: those at which the paper's text reads its figures."""

_PREVIOUS = (
    "power.update=identity",
    "skill.task_scaling=standardize",
    "reproduce.theta_star=rollout",
    "reproduce.improve_max_updates=50",
    "power.sigma_lambda=0.05",
    "power.sigma_g=1.0",
    "power.sigma_w=20.0",
)
"""The design before the fidelity work, as overrides of today's paper config."""


def _without(overrides: Sequence[str], *keys: str) -> tuple[str, ...]:
    return tuple(o for o in overrides if o.split("=", 1)[0] not in keys)


STEPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("previous design", _PREVIOUS),
    ("+ room-scaled task inputs", _without(_PREVIOUS, "skill.task_scaling")),
    (
        "+ feature-weighted PoWER",
        _without(_PREVIOUS, "skill.task_scaling", "power.update"),
    ),
    (
        "+ theta* = PoWER's mean policy, one cap",
        _without(
            _PREVIOUS,
            "skill.task_scaling",
            "power.update",
            "reproduce.theta_star",
            "reproduce.improve_max_updates",
        ),
    ),
    ("+ calibrated exploration (paper config)", ()),
    ("theta* from all training tasks (leaky)", ("reproduce.theta_star_pool=all",)),
    ("sigma_w = 1", ("power.sigma_w=1.0",)),
    ("sigma_w = 20", ("power.sigma_w=20.0",)),
    ("sigma_w = 50", ("power.sigma_w=50.0",)),
    ("sigma_g x 0.7", ("power.sigma_g=SCALE:0.7",)),
    ("sigma_g x 1.4", ("power.sigma_g=SCALE:1.4",)),
)
"""Named configurations of the ablation: ``--set`` overrides of the paper config. A value
``SCALE:f`` multiplies the paper config's own value by f. The "leaky" row warm-starts each
held-out task's theta* from the nearest of all training solutions (the old rule), among them
the first n the skill is fitted on: its difference from the paper config's row is the size of
that leak."""

HEADLINE_KEYS = (
    "param_error_6",
    "param_error_15",
    "motion_error_6",
    "motion_error_15",
    "motion_error_clipped_6",
    "motion_error_clipped_15",
    "distance_10_m",
    "distance_24_m",
    "updates_9",
    "updates_20",
    "updates_from_scratch_mean",
    "updates_from_scratch_median",
    "n_charts_per_seed",
)

PAPER_HEADLINE: dict[str, Any] = paper_headline()
"""The paper's values of the headline (`repro.study.paper`)."""


def _at(curve_points: list[dict], n: int) -> dict | None:
    for p in curve_points:
        if p["n"] == n:
            return {k: p[k] for k in ("mean", "ci_low", "ci_high")}
    return None


def headline(metrics: dict) -> dict[str, Any]:
    """The ablation's headline numbers from one metrics.json (plain skill)."""
    plain = {k: v["plain"] for k, v in metrics.items() if isinstance(v, dict) and "plain" in v}
    scratch = metrics["updates_from_scratch"]
    return {
        "param_error_6": _at(plain["param_error"], 6),
        "param_error_15": _at(plain["param_error"], 15),
        "motion_error_6": _at(plain["motion_error"], 6),
        "motion_error_15": _at(plain["motion_error"], 15),
        "motion_error_clipped_6": _at(plain.get("motion_error_clipped", []), 6),
        "motion_error_clipped_15": _at(plain.get("motion_error_clipped", []), 15),
        "distance_10_m": _at(plain["distance_before_learning_m"], 10),
        "distance_24_m": _at(plain["distance_before_learning_m"], 24),
        "updates_9": _at(plain["updates_to_threshold"], 9),
        "updates_20": _at(plain["updates_to_threshold"], 20),
        "updates_from_scratch_mean": {k: scratch[k] for k in ("mean", "ci_low", "ci_high")},
        "updates_from_scratch_median": scratch["median"],
        "n_charts_per_seed": list(metrics["n_charts"]["per_seed"]),
    }


def _resolve(base: RunConfig, overrides: Sequence[str]) -> tuple[str, ...]:
    """Overrides with ``SCALE:f`` values turned into numbers (f times the base config's value)."""
    out = []
    for item in overrides:
        key, value = item.split("=", 1)
        if value.startswith("SCALE:"):
            section, name = key.split(".", 1)
            old = getattr(getattr(base, section), name)
            value = repr(round(float(old) * float(value[len("SCALE:") :]), 6))
        out.append(f"{key}={value}")
    return tuple(out)


def _slug(name: str) -> str:
    keep = "".join(c if c.isalnum() else "-" for c in name.lower())
    return "-".join(p for p in keep.split("-") if p)


def run_ablation(
    options: StudyOptions,
    *,
    base: str = "paper",
    steps: Sequence[tuple[str, Sequence[str]]] = STEPS,
    sizes: Sequence[int] = ABLATION_SIZES,
    extra_overrides: Sequence[str] = (),
) -> list[dict]:
    """Runs every step of the ablation and writes ablation.json and ABLATION.md (see above).

    `options` (`repro.study.options.StudyOptions`): ``out_dir`` and ``recordings_dir``
    (default `repro.study.files.default_recordings_dir` of ``out_dir``) get one sub-folder a
    step; ``seeds``: root seeds, or a count k for seeds 0..k-1; ``workers``, ``command_line``,
    ``log`` (default nowhere). Every step's config is checked for the study
    (`RunConfig.check_study`: theta*'s pool, calibration seeds) before the first runs.
    """

    out = Path(options.out_dir)
    recordings_dir = options.recordings_dir or default_recordings_dir(out)
    log = options.log or (lambda _m: None)
    seed_list = options.seed_list
    base_config = load_config(base, tuple(extra_overrides))
    size_override = "reproduce.train_sizes=[" + ", ".join(str(n) for n in sizes) + "]"
    planned = []
    for name, overrides in steps:
        resolved = _resolve(base_config, overrides)
        config = load_config(base, (*extra_overrides, *resolved, size_override))
        planned.append((name, resolved, config.check_study(seed_list)))
    out.mkdir(parents=True, exist_ok=True)
    entries: list[dict] = []
    for name, resolved, config in planned:
        slug = _slug(name)
        log(f"ablation: {name} ({', '.join(resolved) or 'no overrides'})")
        step = dataclasses.replace(
            options,
            seeds=seed_list,
            out_dir=out / slug,
            recordings_dir=Path(recordings_dir) / slug,
            force=True,
            quiet=True,
            log=None,
            report=None,
            variants=("plain",),
            other_rules=False,
            comparisons=False,
        )
        metrics = reproduce(config, step)
        entries.append(
            {
                "name": name,
                "overrides": list(resolved),
                "dir": slug,
                "headline": headline(metrics),
                "elapsed_s": metrics["elapsed_s"]["total"]["wall_s"],
            }
        )
        _write(out, base, seed_list, entries, options.summary)
    return entries


def _write(
    out: Path,
    base: str,
    seeds: list[int],
    entries: list[dict],
    summary: Callable[[dict], str] | None,
) -> None:
    """ablation.json, and ABLATION.md when a `summary` writes it."""
    doc = {
        "base_config": base,
        "seeds": seeds,
        "paper": {"name": "paper (reported in its text)", "headline": PAPER_HEADLINE},
        "steps": entries,
    }
    safeio.write_text(out / "ablation.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    if summary is not None:
        safeio.write_text(out / "ABLATION.md", summary(doc))


COLUMNS = (
    ("param_error_6", "policy error n=6 (%)", 100.0, 0),
    ("param_error_15", "policy error n=15 (%)", 100.0, 0),
    ("motion_error_6", "motion error n=6 (%)", 100.0, 1),
    ("motion_error_15", "motion error n=15 (%)", 100.0, 1),
    ("motion_error_clipped_6", "motion error clipped n=6 (%)", 100.0, 1),
    ("motion_error_clipped_15", "motion error clipped n=15 (%)", 100.0, 1),
    ("distance_10_m", "distance n=10 (cm)", 100.0, 0),
    ("distance_24_m", "distance n=24 (cm)", 100.0, 0),
    ("updates_9", "updates n=9", 1.0, 1),
    ("updates_20", "updates n=20", 1.0, 1),
    ("updates_from_scratch_mean", "from scratch, mean", 1.0, 1),
    ("updates_from_scratch_median", "from scratch, median", 1.0, 1),
    ("n_charts_per_seed", "charts per seed", 1.0, 0),
)


def calibrate(
    key: str,
    values: Sequence[float],
    *,
    base: str = "paper",
    seeds: int | Sequence[int] = 5,
    extra_overrides: Sequence[str] = (),
    workers: int = 2,
) -> list[dict]:
    """Figure 7's from-scratch learning of the held-out tasks for each value of `key`, over the
    root seeds `seeds` (a count k: 0..k-1).

    Returns one row a value: ``{value, mean, ci_low, ci_high, median, censored, n, cap}``
    (updates to the threshold; the mean is over seeds of the per-seed means, censored runs
    counted at the cap).
    """
    configs = [load_config(base, (*extra_overrides, f"{key}={v!r}")) for v in values]
    seed_list = options_seed_list(seeds)
    jobs = [(c, s) for c in configs for s in seed_list]
    if workers > 1:
        with worker_pool(workers) as pool:
            results = list(pool.map(scratch_updates_job, *zip(*jobs, strict=True)))
    else:
        results = [scratch_updates_job(c, s) for c, s in jobs]
    rows = []
    for i, (value, config) in enumerate(zip(values, configs, strict=True)):
        k = len(seed_list)
        per_seed = results[i * k : (i + 1) * k]
        counts = [c for r in per_seed for c, _ in r]
        m, lo, hi = t_interval([np.mean([c for c, _ in r]) for r in per_seed])
        rows.append(
            {
                "value": float(value),
                "mean": m,
                "ci_low": lo,
                "ci_high": hi,
                "median": float(np.median(counts)),
                "censored": int(sum(1 for r in per_seed for _, ok in r if not ok)),
                "n": len(counts),
                "cap": int(config.reproduce.improve_max_updates),
            }
        )
    return rows
