"""How big a Rerun view is and how long `write_view` takes, for recordings of three sizes.

``python -m repro.bench.view`` runs seed 0 of the smoke config, the paper config and the
paper config with ``experiment.init = "scratch"`` (recorded into a temporary folder), then writes
the views docs/RECORDING.md's "Size and speed" describes: the default film, every rollout
animated, no film, and (paper) with a fitted skill and a 40-throw sweep. It prints the table's
rows. ``write`` is `ViewSummary.seconds`: `write_view` on a recording already in memory (the
analysis handed to it, computed before, is not included), the best of ``--repeat`` runs.

This module sits in repro.present beside the view package, not in it: it runs experiments and
fits skills, which the view must not do (tests/test_architecture.py).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from repro.core.config import load_config
from repro.present.view import write_view
from repro.recording import read_recording
from repro.runs.run import run_experiment
from repro.skill.analysis import analyze_run
from repro.skill.dataset import training_set
from repro.skill.fitting import fit_dataset, recording_config

CASES = (
    ("smoke (4 tasks)", "smoke", (), (("default", None), ("all", None))),
    (
        "paper (60 tasks, init nearest)",
        "paper",
        (),
        (("default", None), ("default", 40), ("none", None), ("all", None)),
    ),
    (
        "paper, `experiment.init=scratch`",
        "paper",
        ('experiment.init="scratch"',),
        (("default", None), ("all", None)),
    ),
)


def _options(animate: str, sweep: int | None) -> str:
    if sweep:
        return f"skill, sweep {sweep}"
    return "default" if animate == "default" else f'`animate="{animate}"`'


def bench(repeat: int = 3, cases=CASES) -> list[str]:
    """The table's rows (markdown), one per (recording, options); see the module docstring."""
    if repeat < 1:
        raise ValueError(f"repeat must be >= 1, got {repeat}")
    rows: list[str] = []
    with tempfile.TemporaryDirectory(prefix="repro-bench-view-") as tmp:
        for name, config_name, sets, views in cases:
            path = Path(tmp, f"{config_name}-{len(rows)}.mcap")
            run_experiment(load_config(config_name, sets), 0, path)
            rec = read_recording(path, load_trajectories=True)
            skill = None
            if any(sweep for _, sweep in views):
                dataset = training_set([rec])
                skill, _ = fit_dataset(dataset, config=recording_config([rec]))
            analyses = {  # per sweep size (0: no skill); the views of one size share it
                n: analyze_run(rec, skill if n else None, sweep=n)
                for n in {sweep or 0 for _, sweep in views}
            }
            for animate, sweep in views:
                _, charts, swept = analyses[sweep or 0]
                best = min(
                    (
                        write_view(
                            rec,
                            Path(tmp, "view.rrd"),
                            charts=charts,
                            skill_sweep=swept,
                            animate=animate,
                        )
                        for _ in range(repeat)
                    ),
                    key=lambda summary: summary.seconds,
                )
                film = f"{best.animated:,}" + (f" + {best.sweep}" if best.sweep else "")
                film += f" ({best.frames:,})" if best.frames else ""
                rows.append(
                    f"| {name} | {best.rollouts:,} | {_options(animate, sweep)} | {film} "
                    f"| {best.bytes / 1e6:.1f} MB | {best.seconds:.1f} s |"
                )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each view (best kept)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {args.repeat}")
    print("| recording | rollouts | options | animated (frames) | `.rrd` | write |")
    print("|---|---|---|---|---|---|")
    for row in bench(args.repeat):
        print(row, flush=True)


if __name__ == "__main__":
    main()
