"""`make bench-sweep`: the same sweep on Ray, on the process pool and inline, and what a large
sweep would cost.

``python -m repro.bench.sweep`` runs `repro sweep` of 4 cells (power.sigma_w = 2.5, 5 x
power.n_best = 5, 10) x 2 seeds of the quick config with each executor in turn (a fresh local
Ray instance, a fresh pool: start-up included), each into its own temporary folder, and prints
the wall time of each, Ray's overhead over the process pool and each one's speed-up over inline.
It then prints the measured cost of every kind of job (CPU s per job, from the cells'
evaluation.json) and, from those, the paper estimate of a 100-cell x 20-seed sweep on N cores.

``python -m repro.bench.sweep --estimate OUT`` prints only the estimate, from the jobs of a
sweep already in OUT (e.g. ``make sweep``'s, on the paper config).

One run each, on a machine that may be busy: differences of a few per cent are noise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

from repro.study.options import StudyOptions
from repro.study.sweep import run_sweep

GRID = {"power.sigma_w": ["2.5", "5.0"], "power.n_best": ["5", "10"]}
STAGES = ("train", "test", "evaluate")


def _sweep_evaluations(sweep_dir: str | Path) -> tuple[dict, list[dict]]:
    """A finished sweep's sweep.json and each cell's evaluation.json."""
    doc = json.loads(Path(sweep_dir, "sweep.json").read_text())
    evs = [
        json.loads(Path(sweep_dir, c["dir"], "recordings", "evaluation.json").read_text())
        for c in doc["cells"]
    ]
    return doc, evs


def job_costs(sweep_dir: str | Path) -> dict:
    """Per stage, CPU s per job (mean over the cells of a finished sweep) and jobs per seed."""
    doc, evs = _sweep_evaluations(sweep_dir)
    cpu = dict.fromkeys(STAGES, 0.0)
    n_jobs = dict.fromkeys(STAGES, 0)
    seed_cells = 0
    for ev in evs:
        seeds = len(ev["seeds"])
        seed_cells += seeds
        rules = 1 + len(ev["other_rules"])
        sizes = len({r["n"] for r in ev["results"]})
        per_seed = {"train": rules, "test": 2, "evaluate": len(ev["variants"]) * sizes}
        for stage in STAGES:
            cpu[stage] += ev["elapsed_s"][stage]["cpu_s"]
            n_jobs[stage] += per_seed[stage] * seeds
    return {
        "base_config": doc["base_config"],
        "cells": len(doc["cells"]),
        "seed_cells": seed_cells,
        "cpu_per_job_s": {s: cpu[s] / max(n_jobs[s], 1) for s in STAGES},
        "jobs_per_seed": {s: n_jobs[s] // max(seed_cells, 1) for s in STAGES},
    }


def jobs_cpu(sweep_dir: str | Path) -> float:
    """CPU s of every job of a finished sweep (each cell's evaluation.json, all stages but the
    start-up and the total): what the same work costs under this executor."""
    _, evs = _sweep_evaluations(sweep_dir)
    skip = ("startup", "total")
    return sum(v["cpu_s"] for ev in evs for k, v in ev["elapsed_s"].items() if k not in skip)


def estimate(costs: dict, cells: int = 100, seeds: int = 20, cores=(2, 16, 64, 256, 1024)):
    """Wall time of a cells x seeds sweep on N cores, from per-job costs: the larger of (all the
    CPU / N) and the longest chain of one seed (train, then test, then one evaluation)."""
    per_seed = sum(costs["cpu_per_job_s"][s] * costs["jobs_per_seed"][s] for s in STAGES)
    total = per_seed * cells * seeds
    chain = sum(costs["cpu_per_job_s"][s] for s in STAGES)  # job costs are means: a lower bound
    return {
        "cpu_s_per_seed_cell": per_seed,
        "jobs": cells * seeds * sum(costs["jobs_per_seed"].values()),
        "total_cpu_h": total / 3600,
        "wall_h": {n: max(total / n, chain) / 3600 for n in cores},
    }


def _print_estimate(costs: dict, cells: int = 100, seeds: int = 20) -> None:
    e = estimate(costs, cells, seeds)
    print(
        f"per-job CPU, {costs['base_config']} config ({costs['seed_cells']} seed-cells measured):"
    )
    for s in STAGES:
        print(
            f"  {s:<9} {costs['cpu_per_job_s'][s]:6.2f} s/job, "
            f"{costs['jobs_per_seed'][s]} jobs per seed and cell"
        )
    print(
        f"{cells} cells x {seeds} seeds: {e['jobs']} jobs, {e['cpu_s_per_seed_cell']:.0f} CPU s "
        f"per seed and cell, {e['total_cpu_h']:.1f} CPU hours in all"
    )
    for n, h in e["wall_h"].items():
        print(f"  on {n:>5} cores: {h * 60:8.1f} min wall (if every core stays busy)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m repro.bench.sweep")
    parser.add_argument("--estimate", metavar="OUT", help="only the estimate, from OUT's sweep")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--executors", default="ray,process,inline")
    args = parser.parse_args(argv)
    if args.estimate:
        _print_estimate(job_costs(args.estimate))
        return 0

    walls = {}
    cpus = {}
    costs = None
    with tempfile.TemporaryDirectory(prefix="repro-bench-sweep-") as tmp:
        for name in args.executors.split(","):
            out = Path(tmp, name)
            t0 = time.perf_counter()
            options = StudyOptions(
                out_dir=out,
                seeds=2,
                executor=name,
                workers=None if name == "inline" else args.workers,
            )
            run_sweep(options, base="quick", grid=GRID)
            walls[name] = time.perf_counter() - t0
            cpus[name] = jobs_cpu(out)
            print(f"{name:<8} {walls[name]:7.1f} s wall, jobs {cpus[name]:.1f} CPU s", flush=True)
            costs = costs or job_costs(out)
    print("sweep of 4 cells x 2 seeds, quick config:")
    for name, wall in walls.items():
        line = f"  {name:<8} {wall:7.1f} s"
        if "inline" in walls and name != "inline":
            line += f", {walls['inline'] / wall:.2f}x faster than inline"
        print(line)
    if "inline" in cpus:
        for name in (n for n in cpus if n != "inline"):
            slower = 100 * (cpus[name] / cpus["inline"] - 1)
            bound = args.workers * cpus["inline"] / cpus[name]
            print(
                f"  {name}: the jobs cost {cpus[name]:.1f} CPU s against {cpus['inline']:.1f} "
                f"inline ({slower:+.1f}%), so {bound:.2f}x is the most {args.workers} workers "
                "could gain before start-up and the last jobs' tail"
            )
    if "ray" in walls and "process" in walls:
        over = 100 * (walls["ray"] / walls["process"] - 1)
        print(f"  Ray's overhead over the process pool: {over:+.1f}%")
    if costs is not None:
        _print_estimate(costs)
    json.dump({"wall_s": walls, "jobs_cpu_s": cpus}, sys.stdout)
    print()
    return 0 if all(math.isfinite(w) for w in walls.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
