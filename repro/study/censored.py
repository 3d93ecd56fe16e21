"""The improvements that stop at the cap, one by one (metrics.json ``censored``).

Figure 7's mean updates count an improvement that never lands within the threshold at the cap
(``reproduce.improve_max_updates``): a restricted mean. A few such tasks can make most of a
mean, so the report says which they are: where their targets lie, where the skill's predicted
throw landed, and whether PoWER solves the same task from scratch within the same cap (figure
7's dashed line) and from the plain skill's prediction. These are facts about the
held-out tasks, not a second measure: the means stay as they are.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import dmc_dart
from repro.core.config import RunConfig
from repro.study.files import test_name
from repro.study.jobs import read_cached
from repro.study.options import VARIANT_METHODS

__all__ = ["censored_tasks"]


def _rows(evaluation: dict) -> list[tuple[str, dict]]:
    """(method, row) of every evaluation row: the study's variants and the other methods."""
    out = [(VARIANT_METHODS.get(r["variant"], r["variant"]), r) for r in evaluation["results"]]
    out += [(r["method"], r) for r in evaluation.get("methods_results", [])]
    return out


def censored_tasks(
    evaluation: dict, config: RunConfig, rec_dir: Path, scratch_censored: Mapping[int, list[bool]]
) -> dict[str, Any]:
    """metrics.json's ``censored``: ``{"cap", "tasks": [...]}``, one entry per improvement
    (method, seed, n, held-out task) that stopped at the cap: its ``target`` and ``angle`` (rad,
    around the arm's base, pi/2 straight above it), the predicted throw's ``hit`` and
    ``hit_surface``, ``scratch_solved`` (PoWER from the default policy reached the threshold
    within the same cap: not censored in `scratch_censored`, each seed's flags per held-out task
    as figure 7's dashed line counted them) and ``plain_censored`` (the plain skill's
    improvement of the same task at the same n also stopped at the cap; None for the plain
    skill itself)."""
    rows = _rows(evaluation)
    plain_stopped = {
        (r["seed"], r["n"], i)
        for m, r in rows
        if m == "paper"
        for i, ok in enumerate(r["improved"])
        if ok is False
    }
    tasks: list[dict[str, Any]] = []
    targets: dict[int, list] = {}
    for method, r in rows:
        for i, ok in enumerate(r["improved"]):
            if ok is not False:
                continue
            seed = int(r["seed"])
            if seed not in targets:
                test = read_cached(rec_dir / test_name(seed))
                targets[seed] = [[t.target_x, t.target_z] for t in test.tasks]
            hit = r["hit"][i]
            tasks.append(
                {
                    "method": method,
                    "seed": seed,
                    "n": int(r["n"]),
                    "task": i,
                    "updates": int(r["updates"][i]),
                    "target": [float(v) for v in targets[seed][i]],
                    "angle": float(dmc_dart.target_angle(targets[seed][i])),
                    "hit": None if hit is None else [float(v) for v in hit],
                    "hit_surface": None if hit is None else _surface(hit),
                    "scratch_solved": not scratch_censored[seed][i],
                    "plain_censored": None
                    if method == "paper"
                    else (seed, int(r["n"]), i) in plain_stopped,
                }
            )
    return {"cap": int(config.reproduce.improve_max_updates), "tasks": tasks}


def _surface(hit) -> str:
    """The surface name of a hit point (x, z): the floor at z = 0, the ceiling at the room's
    height, else the wall on the side of x (hit points lie on a surface to rounding)."""
    x, z = float(hit[0]), float(hit[1])
    if z <= _ON_SURFACE:
        return dmc_dart.SURFACE_NAMES[dmc_dart.FLOOR]
    if z >= dmc_dart.ROOM_HEIGHT - _ON_SURFACE:
        return dmc_dart.SURFACE_NAMES[dmc_dart.CEILING]
    side = dmc_dart.LEFT_WALL if x < 0 else dmc_dart.RIGHT_WALL
    return dmc_dart.SURFACE_NAMES[side]


_ON_SURFACE = 1e-6  # (m) how far from a surface a recorded hit point may lie
