"""`make reach`: the chart structure where reachability forces two families of throws, and the
intrinsic dimension on a 1-D and a 2-D task space (docs/REACH.md).

The paper's section 6 says the skill's policies lie on two charts split near the targets
straight above the arm, because the two sides need qualitatively different throws, and that
each chart is 2-D. In the default domain one swing reaches both walls and the targets lie on a
1-D surface, so neither claim can be tested there. This study:

1. measures reachability (`repro.learning.reach.reach_map`) for several release windows
   (`dmc_dart.variants`): which throw family (the sign of g) PoWER lands on which target;
2. runs, in the config's domain variant for every seed, the `PROTOCOLS`: the paper's protocol
   (60 tasks, warm starts from the nearest solved task; recorded) and the same with a failed
   warm start retried from the default policy, each on surface targets and on interior
   targets (`repro.learning.interior`), and reports per seed the charts, where the skill's
   classifier switches chart along the surface, the families (g > 0 and g < 0 solutions) left
   and right of the arm and each chart's ISOMAP intrinsic dimension, beside the measured
   reachability boundary, with 95% bootstrap intervals over the seeds;
3. writes metrics.json and, worded by the `summary` it is handed (the CLI hands
   `repro.present.reach_report.reach_markdown`), REPORT.md into its folder.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

import dmc_dart
from dmc_dart.variants import Variant, get_variant
from repro.core import safeio
from repro.core.config import RunConfig
from repro.learning.dmp import GOAL
from repro.learning.engine import Engine
from repro.learning.interior import REGION, InteriorEngine, learn_interior, learn_targets
from repro.learning.reach import FAMILIES, reach_map
from repro.learning.selection import task_targets
from repro.recording import read_recording
from repro.runs.run import run_experiment
from repro.skill.charts import DEFAULT_N_NEIGHBORS
from repro.skill.dataset import training_set
from repro.skill.fitting import make_skill, solution_charts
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


def family_split(tasks, policies) -> tuple[float | None, int]:
    """Where the throw families split along the surface, whatever the charts: the angle (rad)
    between two consecutive solutions (in angle order) that leaves the fewest g > 0 solutions
    before it and g < 0 solutions after it (g < 0 on the left, as reachability in the variant
    has it), and that count; (None, 0) unless both families are present."""
    angles = np.asarray(dmc_dart.target_angle(np.asarray(tasks, dtype=float)))
    g_pos = np.asarray(policies)[:, GOAL] > 0
    if g_pos.all() or not g_pos.any():
        return None, 0
    order = np.argsort(angles)
    a, pos = angles[order], g_pos[order]
    # a cut after the first k solutions: g > 0 among them plus g < 0 among the rest
    k = np.arange(1, len(a))
    misplaced = np.cumsum(pos)[:-1] + (np.sum(~pos) - np.cumsum(~pos)[:-1])
    best = int(np.argmin(misplaced))
    return float(0.5 * (a[k[best] - 1] + a[k[best]])), int(misplaced[best])


def structure(tasks, policies, config: RunConfig, *, surface: bool = True) -> dict:
    """Charts, classifier switches (along the surface; none for interior tasks), families and
    per-chart intrinsic dimensions of one run's solutions (tasks (n, 2), policies (n, 37))."""
    tasks, policies = np.asarray(tasks, dtype=float), np.asarray(policies, dtype=float)
    if len(policies) == 0:
        raise ValueError(
            "no task was solved, so there are no solutions to find charts in: allow PoWER more "
            "updates (experiment.max_updates) or learn more tasks (experiment.n_tasks)"
        )
    analysis = solution_charts(policies, DEFAULT_N_NEIGHBORS, config)
    switches: list[float] = []
    if surface and analysis.n_charts > 1:
        skill = make_skill(analysis.n_neighbors, config)
        switches = classifier_switches(skill.fit(tasks, policies, charts=analysis.labels))
    charts = []
    for geo in analysis.charts:
        members = tasks[geo.members]
        angles = dmc_dart.target_angle(members)
        g_pos = policies[geo.members, GOAL] > 0
        charts.append(
            {
                "size": int(len(geo.members)),
                "angle_range_rad": [float(np.min(angles)), float(np.max(angles))],
                "left": int(np.sum(members[:, 0] < 0)),
                "right": int(np.sum(members[:, 0] >= 0)),
                "g_pos": int(np.sum(g_pos)),
                "g_neg": int(np.sum(~g_pos)),
                "intrinsic_dim": geo.intrinsic_dim,
                "residual_variance": [
                    None if not np.isfinite(v) else float(v) for v in geo.residual_variance
                ],
            }
        )
    split, misplaced = family_split(tasks, policies)
    return {
        "solved": int(len(tasks)),
        "family_split_rad": split,
        "family_misplaced": misplaced,
        "n_charts": int(analysis.n_charts),
        "switches_rad": switches,
        "families": families(tasks, policies),
        "charts": charts,
    }


def seed_structure(path: str | os.PathLike, config: RunConfig) -> dict:
    """`structure` of one recorded training run's solved tasks."""
    dataset = training_set([read_recording(path)])
    finals = dataset.source == "final"
    out = structure(dataset.tasks[finals], dataset.policies[finals], config)
    out["tasks"] = int(config.experiment.n_tasks)
    return out


def _learned_structure(learned: dict, config: RunConfig, surface: bool) -> dict:
    ok = learned["solved"]
    out = structure(learned["targets"][ok], learned["policies"][ok], config, surface=surface)
    out["tasks"] = int(len(ok))
    out["retried"] = int(np.sum(learned["retried"]))
    return out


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


PROTOCOLS = {
    "surface": "targets on the walls and ceiling, the paper's protocol (recorded runs)",
    "surface_retry": "targets on the walls and ceiling, a failed warm start retried from the "
    "other family's default policy",
    "interior": "targets in the room's interior, the paper's protocol",
    "interior_retry": "targets in the room's interior, a failed warm start retried from the other "
    "family's default policy",
}
"""The runs of every seed: the task space and the protocol."""


def run_reach_study(
    config: RunConfig,
    seeds: list[int],
    out: str | os.PathLike,
    recordings: str | os.PathLike,
    *,
    n_grid: int = 16,
    map_updates: int = 40,
    summary: Callable[[dict], str] | None = None,
    log=print,
) -> dict:
    """The study of the module docstring; returns the metrics it writes to ``out`` (and REPORT.md,
    ``summary(metrics)``, when a summary is given)."""
    out, recordings = Path(out), Path(recordings)
    out.mkdir(parents=True, exist_ok=True)
    recordings.mkdir(parents=True, exist_ok=True)
    map_config = dataclasses.replace(config, experiment=_with_cap(config, map_updates))
    maps = {}
    for w in WINDOWS:
        variant = Variant("window", w) if w != get_variant("reach").release_by else "reach"
        m = reach_map(variant, map_config, n_targets=n_grid)
        maps["none" if w is None else f"{w:g}"] = m
        log(f"reach map, release window {w}: g>0 {m.extent(1)}, g<0 {m.extent(-1)}")
    window = get_variant(config.domain.variant).release_by
    key = "none" if window is None else f"{window:g}"
    boundary = maps[key].boundary() if key in maps else None
    runs: dict[str, dict[int, dict]] = {name: {} for name in PROTOCOLS}
    variant = config.domain.variant
    with (
        Engine(nthread=0, variant=variant) as engine,
        InteriorEngine(nthread=0, variant=variant) as interior,
    ):
        for seed in seeds:
            path = recordings / f"train-s{seed}.mcap"
            run_experiment(
                config, seed, path, force=True, quiet=True, command_line="repro reach",
                engine=engine,
            )  # fmt: skip
            runs["surface"][seed] = seed_structure(path, config)
            exp = config.experiment
            targets, task_seeds = task_targets(seed, exp.n_tasks, exp.split)
            learned = learn_targets(engine, config, targets, task_seeds, retry_scratch=True)
            runs["surface_retry"][seed] = _learned_structure(learned, config, True)
            for name, retry in (("interior", False), ("interior_retry", True)):
                learned = learn_interior(interior, config, seed, retry_scratch=retry)
                runs[name][seed] = _learned_structure(learned, config, False)
            log(
                f"seed {seed}: charts "
                + ", ".join(f"{n} {runs[n][seed]['n_charts']}" for n in PROTOCOLS)
            )
    metrics = _metrics(maps, boundary, runs, config)
    safeio.write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    if summary is not None:
        safeio.write_text(out / "REPORT.md", summary(metrics))
    return metrics


def _with_cap(config: RunConfig, cap: int):
    return dataclasses.replace(config.experiment, max_updates=cap)


def _protocol_metrics(per_seed: dict[int, dict], boundary: float | None) -> dict:
    """One protocol's measures over the seeds, with 95% bootstrap intervals of the means."""
    splits = {s: _split(r["switches_rad"], boundary) for s, r in per_seed.items()}
    off = {s: (None if v is None or boundary is None else v - boundary) for s, v in splits.items()}
    fam = {s: r["family_split_rad"] for s, r in per_seed.items()}
    fam_off = {s: (None if v is None or boundary is None else v - boundary) for s, v in fam.items()}
    dims = {s: [c["intrinsic_dim"] for c in r["charts"]] for s, r in per_seed.items()}
    seed_dims = [np.mean([d for d in v if d is not None]) for v in dims.values() if any(
        d is not None for d in v)]  # fmt: skip
    every = [d for v in dims.values() for d in v if d is not None]
    return {
        "n_charts": {
            "per_seed": {str(s): r["n_charts"] for s, r in per_seed.items()},
            "seeds_with_2": sum(r["n_charts"] == 2 for r in per_seed.values()),
            "interval": _interval(r["n_charts"] for r in per_seed.values()),
        },
        "solved": {str(s): r["solved"] for s, r in per_seed.items()},
        "solved_interval": _interval(r["solved"] for r in per_seed.values()),
        "chart_split_rad": {str(s): v for s, v in splits.items()},
        "chart_split_interval": _interval(splits.values()),
        "split_minus_boundary_rad": {str(s): v for s, v in off.items()},
        "seeds_split_within_0.2_rad": sum(v is not None and abs(v) <= 0.2 for v in off.values()),
        "families": {str(s): r["families"] for s, r in per_seed.items()},
        "family_split_rad": {str(s): v for s, v in fam.items()},
        "family_split_interval": _interval(fam.values()),
        "family_split_minus_boundary_rad": {str(s): v for s, v in fam_off.items()},
        "seeds_family_split_within_0.2_rad": sum(
            v is not None and abs(v) <= 0.2 for v in fam_off.values()
        ),
        "intrinsic_dim": {str(s): v for s, v in dims.items()},
        "intrinsic_dim_interval": _interval(seed_dims),
        "intrinsic_dim_counts": {str(d): every.count(d) for d in sorted(set(every))},
        "per_seed": {str(s): r for s, r in per_seed.items()},
    }


def _metrics(maps, boundary, runs: dict[str, dict[int, dict]], config: RunConfig) -> dict:
    protocols = {name: _protocol_metrics(runs[name], boundary) for name in PROTOCOLS}
    paper = protocols["surface"]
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
        # the paper's protocol on the surface task, at the top level
        "n_charts": paper["n_charts"],
        "chart_split_rad": paper["chart_split_rad"],
        "families": paper["families"],
        "intrinsic_dim": paper["intrinsic_dim"],
        "protocols": {name: {"description": PROTOCOLS[name], **v} for name, v in protocols.items()},
        "interior_region": REGION,
        "n_tasks": config.experiment.n_tasks,
        "seeds": sorted(int(s) for s in runs["surface"]),
        "families_signs": list(FAMILIES),
    }
