"""`make reach`: the chart structure where reachability forces two families of throws.

The paper's section 6 says the skill's policies lie on two charts split near the targets
straight above the arm, because the two sides need qualitatively different throws. In the
default domain one swing reaches both walls, so the claim cannot be tested there. This study:

1. measures reachability (`repro.learning.reach.reach_map`) for several release windows
   (`dmc_dart.variants`): which throw family (the sign of g) PoWER lands on which target;
2. runs the paper's protocol (60 tasks, warm starts from the nearest solved task) in the
   "reach" variant for every seed and reports per seed the charts, where the skill's
   classifier switches chart along the surface, the families (g > 0 and g < 0 solutions) left
   and right of the arm and each chart's ISOMAP intrinsic dimension, beside the measured
   reachability boundary;
3. writes metrics.json and REPORT.md into its folder.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

import dmc_dart
from dmc_dart.variants import Variant, get_variant
from repro.core.config import RunConfig
from repro.learning.dmp import GOAL
from repro.learning.reach import FAMILIES, reach_map
from repro.recording import read_recording
from repro.runs.run import run_experiment
from repro.skill.dataset import training_set
from repro.skill.fitting import fit_dataset
from repro.study.reach_report import reach_report
from repro.study.statistics import bootstrap_mean

WINDOWS = (None, 0.23, 0.21, 0.19)
"""Release windows (s) the reachability map is measured for (None: none, the paper's domain)."""
_FINE = 400  # surface targets along which the classifier's switches are located


def classifier_switches(skill, n: int = _FINE) -> list[float]:
    """Angles (rad, around the arm) where the skill's chart classifier changes chart along the
    surface (the middle of the two fine-grid targets either side)."""
    u = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, n)
    targets = np.asarray(dmc_dart.surface_point(u))
    charts = np.asarray(skill.predict_chart(targets))
    angles = np.asarray(dmc_dart.target_angle(targets))
    change = np.flatnonzero(charts[1:] != charts[:-1])
    return [float(0.5 * (angles[i] + angles[i + 1])) for i in change]


def families(tasks: np.ndarray, policies: np.ndarray) -> dict[str, int]:
    """Counts of g > 0 and g < 0 solutions left (x < 0) and right (x > 0) of the arm."""
    left, g_pos = tasks[:, 0] < 0, policies[:, GOAL] > 0
    return {
        "left_g_pos": int(np.sum(left & g_pos)),
        "left_g_neg": int(np.sum(left & ~g_pos)),
        "right_g_pos": int(np.sum(~left & g_pos)),
        "right_g_neg": int(np.sum(~left & ~g_pos)),
    }


def seed_structure(path: str | os.PathLike, config: RunConfig) -> dict:
    """Charts, classifier switches, families and intrinsic dimensions of one training run."""
    rec = read_recording(path)
    dataset = training_set([rec])
    finals = dataset.source == "final"
    skill, analysis = fit_dataset(dataset, config=config)
    switches = classifier_switches(skill) if analysis.n_charts > 1 else []
    charts = []
    for geo in analysis.charts:
        angles = dmc_dart.target_angle(dataset.tasks[finals][geo.members])
        charts.append(
            {
                "size": int(len(geo.members)),
                "angle_range_rad": [float(np.min(angles)), float(np.max(angles))],
                "intrinsic_dim": geo.intrinsic_dim,
                "residual_variance": [float(v) for v in np.asarray(geo.residual_variance)],
            }
        )
    return {
        "solved": int(finals.sum()),
        "n_charts": int(analysis.n_charts),
        "switches_rad": switches,
        "families": families(dataset.tasks[finals], dataset.policies[finals]),
        "charts": charts,
    }


def _split(switches: list[float], boundary: float | None) -> float | None:
    """The switch nearest the reachability boundary (or the first one without a boundary)."""
    if not switches:
        return None
    if boundary is None:
        return switches[0]
    return min(switches, key=lambda a: abs(a - boundary))


def _interval(values) -> dict | None:
    v = [float(x) for x in values if x is not None]
    if not v:
        return None
    mean, lo, hi = bootstrap_mean(v)
    return {"mean": mean, "low": lo, "high": hi, "n": len(v)}


def run_reach_study(
    config: RunConfig,
    seeds: list[int],
    out: str | os.PathLike,
    recordings: str | os.PathLike,
    *,
    n_grid: int = 16,
    map_updates: int = 40,
    log=print,
) -> dict:
    """The study of the module docstring; returns the metrics it writes to ``out``."""
    out, recordings = Path(out), Path(recordings)
    out.mkdir(parents=True, exist_ok=True)
    recordings.mkdir(parents=True, exist_ok=True)
    map_config = config.__class__(
        **{**config.__dict__, "experiment": _with_cap(config, map_updates)}
    )
    maps = {}
    for w in WINDOWS:
        variant = Variant("window", w) if w != get_variant("reach").release_by else "reach"
        m = reach_map(variant, map_config, n_targets=n_grid)
        maps["none" if w is None else f"{w:g}"] = m
        log(f"reach map, release window {w}: g>0 {m.extent(1)}, g<0 {m.extent(-1)}")
    boundary = maps[f"{get_variant('reach').release_by:g}"].boundary()
    per_seed = {}
    for seed in seeds:
        path = recordings / f"train-s{seed}.mcap"
        run_experiment(config, seed, path, force=True, quiet=True, command_line="repro reach")
        per_seed[seed] = seed_structure(path, config)
        log(f"seed {seed}: {per_seed[seed]['n_charts']} charts, {per_seed[seed]['switches_rad']}")
    metrics = _metrics(maps, boundary, per_seed, config)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "REPORT.md").write_text(reach_report(metrics))
    return metrics


def _with_cap(config: RunConfig, cap: int):
    return dataclasses.replace(config.experiment, max_updates=cap)


def _metrics(maps, boundary, per_seed, config: RunConfig) -> dict:
    splits = {s: _split(r["switches_rad"], boundary) for s, r in per_seed.items()}
    return {
        "variant": config.domain.variant,
        "release_by_s": get_variant(config.domain.variant).release_by,
        "reach_boundary_rad": boundary,
        "reach_map": {
            name: {
                "extent_g_pos_rad": m.extent(1),
                "extent_g_neg_rad": m.extent(-1),
                "boundary_rad": m.boundary(),
                "targets": m.rows(),
            }
            for name, m in maps.items()
        },
        "n_charts": {
            "per_seed": {str(s): r["n_charts"] for s, r in per_seed.items()},
            "seeds_with_2": sum(r["n_charts"] == 2 for r in per_seed.values()),
        },
        "chart_split_rad": {str(s): v for s, v in splits.items()},
        "chart_split_interval": _interval(splits.values()),
        "split_minus_boundary_rad": {
            str(s): (None if v is None or boundary is None else v - boundary)
            for s, v in splits.items()
        },
        "families": {str(s): r["families"] for s, r in per_seed.items()},
        "intrinsic_dim": {
            str(s): [c["intrinsic_dim"] for c in r["charts"]] for s, r in per_seed.items()
        },
        "per_seed": {str(s): r for s, r in per_seed.items()},
        "families_signs": list(FAMILIES),
    }
