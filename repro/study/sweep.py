"""`repro sweep`: the section-6 study over a grid of settings and many seeds, on Ray.

Every combination of the ``--grid key=v1,v2,...`` values is a **cell**: the study of `repro
reproduce` (`repro.study.reproduce.study_jobs`, the same code) with the base config, the ``--set``
overrides and the cell's values. The jobs of all cells (per seed: training runs, held-out
tasks, one evaluation per variant and training-set size) go to one executor at once
(`repro.study.executors`: Ray by default), so a cluster works on every cell at the same time. The
driver writes every file: each finished job's recordings as it finishes, a cell's
evaluation.json and report when its last job has finished.

Files (``OUT/``)
----------------
``<cell>/``
    ``metrics.json``, ``REPORT.md``, the figures: what ``repro reproduce --out OUT/<cell>
    --recordings OUT/<cell>/recordings`` writes; ``<cell>/recordings/`` its recordings and
    ``evaluation.json``. While a cell is unfinished, ``<cell>/.jobs.jsonl`` lists its finished
    jobs (what ``--resume`` keeps).
``sweep.json``
    ``{"grid", "seeds", "cells": [{"overrides", "dir", "metrics", "headline"}], ...}``
    (rewritten as each cell finishes);
``SWEEP.md``
    the headline metrics of every cell (95 % t-intervals over seeds), the paper's values, the
    best cell per metric, and which swept settings move which metric beyond the seed-to-seed
    spread;
``sweep_<key>.png``
    each headline metric against each swept key's values, one line per combination of the
    other keys, with its 95 % band.

``--resume`` keeps every cell whose metrics.json was written for the same resolved config and
seeds, and every finished job of the other cells (a job is finished once its files and its line
in ``.jobs.jsonl`` are written): an interrupted sweep loses at most the jobs that were running.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from repro.core import safeio
from repro.core.config import ConfigError, RunConfig, load_config
from repro.study.executors import Job, JobFailed, JobResult, make_executor
from repro.study.measures import _point, t_interval
from repro.study.reproduce import _stage_entry, finish_study, prepare_study, study_jobs

__all__ = [
    "SWEEP_FILE",
    "SWEEP_MD",
    "HEADLINE",
    "SweepError",
    "Cell",
    "parse_grid",
    "plan_cells",
    "sweep_headline",
    "run_sweep",
    "sweep_markdown",
    "sensitivity",
]

SWEEP_FILE = "sweep.json"
SWEEP_MD = "SWEEP.md"
JOURNAL = ".jobs.jsonl"
MAX_CELLS = 10_000


class SweepError(ValueError):
    """A sweep that cannot start or that failed (one line)."""


@dataclass(frozen=True)
class Metric:
    key: str
    label: str
    scale: float
    digits: int
    paper: float | None
    goal: str
    """"low" (lower is better), "high", or "paper" (closest to the paper's value is best)."""


HEADLINE: tuple[Metric, ...] = (
    Metric("param_error_6", "policy error, n = 6 (%)", 100, 1, 0.06, "low"),
    Metric("param_error_15", "policy error, n = 15 (%)", 100, 1, 0.03, "low"),
    Metric("motion_error_15", "motion error, n = 15 (%)", 100, 1, 0.03, "low"),
    Metric("distance_10_m", "distance before learning, n = 10 (cm)", 100, 0, 0.70, "low"),
    Metric("distance_24_m", "distance before learning, n = 24 (cm)", 100, 0, 0.30, "low"),
    Metric("updates_9", "updates, n = 9", 1, 1, 4.0, "low"),
    Metric("updates_20", "updates, n = 20", 1, 1, 2.0, "low"),
    Metric("updates_from_scratch", "updates from scratch", 1, 1, 22.0, "paper"),
    Metric("speedup_20", "speed-up over scratch, n = 20", 1, 1, 11.0, "high"),
    Metric("n_charts", "charts per seed", 1, 1, 2.0, "paper"),
)
"""The sweep's headline metrics (plain skill). Each curve metric is read at the paper's n or the
nearest measured training-set size (``n`` in its entry says which)."""

_CURVES = {
    "param_error_6": ("param_error", 6),
    "param_error_15": ("param_error", 15),
    "motion_error_15": ("motion_error", 15),
    "distance_10_m": ("distance_before_learning_m", 10),
    "distance_24_m": ("distance_before_learning_m", 24),
    "updates_9": ("updates_to_threshold", 9),
    "updates_20": ("updates_to_threshold", 20),
}


def _entry(mean, lo=None, hi=None, n=None) -> dict[str, Any]:
    def num(x):
        return None if x is None or not math.isfinite(float(x)) else float(x)

    out: dict[str, Any] = {"mean": num(mean), "ci_low": num(lo), "ci_high": num(hi)}
    if n is not None:
        out["n"] = int(n)
    return out


def sweep_headline(metrics: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The `HEADLINE` numbers of one metrics.json: each ``{mean, ci_low, ci_high}`` (None where
    not measured), curve points with the ``n`` they were read at.

    The speed-up is the mean updates from scratch over the mean updates from the prediction at
    n = 20 (nearest size); its band is the range of that ratio over the two intervals. Charts
    per seed: mean and t-interval over seeds of the protocol rule's chart count.
    """

    out: dict[str, dict[str, Any]] = {}
    for key, (curve, n) in _CURVES.items():
        p, n_used = _point(metrics[curve]["plain"], n)
        out[key] = (
            _entry(None) if p is None else _entry(p["mean"], p["ci_low"], p["ci_high"], n_used)
        )
    sc = metrics["updates_from_scratch"]
    out["updates_from_scratch"] = _entry(sc["mean"], sc["ci_low"], sc["ci_high"])
    p, n_used = _point(metrics["updates_to_threshold"]["plain"], 20)
    if p is None or p["mean"] is None or sc["mean"] is None:
        out["speedup_20"] = _entry(None)
    else:
        mean = sc["mean"] / max(p["mean"], 1e-9)
        lo = hi = None
        if None not in (sc["ci_low"], sc["ci_high"], p["ci_low"], p["ci_high"]):
            lo = max(sc["ci_low"], 0.0) / max(p["ci_high"], 1e-9)
            hi = sc["ci_high"] / max(p["ci_low"], 1e-9) if p["ci_low"] > 0 else None
        out["speedup_20"] = _entry(mean, lo, hi, n_used)
    per_seed = [c for c in metrics["n_charts"]["per_seed"] if c is not None]
    m, lo, hi = t_interval(per_seed)
    out["n_charts"] = _entry(m, lo, hi)
    return out


# ----------------------------------------------------------------------------------------------
# The grid


def _split_values(text: str) -> list[str]:
    """Comma-separated values; commas inside [...] or quotes do not split."""
    out, depth, quote, cur = [], 0, "", ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
            continue
        cur += ch
    out.append(cur.strip())
    return out


def parse_grid(items: Sequence[str]) -> dict[str, list[str]]:
    """``["power.sigma_w=5,10,20", ...]`` -> ``{"power.sigma_w": ["5", "10", "20"]}``."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or "." not in key:
            raise ConfigError(f"--grid takes section.key=v1,v2,..., got {item!r}")
        if key in grid:
            raise ConfigError(f"--grid {key} is given twice")
        vals = _split_values(values)
        if any(v == "" for v in vals):
            raise ConfigError(f"--grid {key} has an empty value in {values!r}")
        if len(set(vals)) != len(vals):
            raise ConfigError(f"--grid {key} repeats a value in {values!r}")
        grid[key] = vals
    return grid


@dataclass
class Cell:
    """One combination of grid values."""

    index: int
    values: dict[str, str]
    """Grid key -> value as given."""
    config: RunConfig
    dir: str
    overrides: dict[str, Any] = field(default_factory=dict)
    """Grid key -> the value the resolved config holds."""

    @property
    def label(self) -> str:
        inner = ", ".join(f"{k}={v}" for k, v in self.values.items())
        return f"cell {self.dir}" if not inner else f"cell {self.index:03d} ({inner})"


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "._-=+" else "_" for c in text)


def plan_cells(base: str | None, grid: Mapping[str, Sequence[str]], sets: Sequence[str]) -> list:
    """Every cell's config, checked (a bad key or value raises `ConfigError`, one line)."""
    n = math.prod(len(v) for v in grid.values()) if grid else 1
    if n > MAX_CELLS:
        raise ConfigError(f"the grid has {n} cells, more than {MAX_CELLS}")
    cells = []
    keys = list(grid)
    for i, combo in enumerate(itertools.product(*(grid[k] for k in keys))):
        values = dict(zip(keys, combo, strict=True))
        config = load_config(base, (*sets, *(f"{k}={v}" for k, v in values.items())))
        resolved = {}
        for k in keys:
            section, name = k.split(".", 1)
            resolved[k] = getattr(getattr(config, section), name)
        name = f"{i:03d}"
        if values:
            name += "-" + ",".join(f"{k.split('.', 1)[1]}={v}" for k, v in values.items())
        cells.append(Cell(i, values, config, _safe(name)[:120], resolved))
    return cells


# ----------------------------------------------------------------------------------------------
# Running


def _cell_done(out: Path, cell: Cell, seeds: list[int]) -> dict | None:
    """The metrics of a cell finished earlier with the same resolved config and seeds."""
    metrics_path = out / cell.dir / "metrics.json"
    ev_path = out / cell.dir / "recordings" / "evaluation.json"
    try:
        ev = json.loads(ev_path.read_text())
        metrics = json.loads(metrics_path.read_text())
    except (OSError, ValueError):
        return None
    if ev.get("config_toml") != cell.config.to_toml() or ev.get("seeds") != seeds:
        return None
    return metrics


def _journal_header(cell: Cell, seeds: list[int]) -> dict:
    return {"config_toml": cell.config.to_toml(), "seeds": seeds}


def _read_journal(path: Path, header: dict) -> dict[str, dict]:
    """Finished jobs of an unfinished cell (empty if the journal is for another config)."""
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return {}
    out: dict[str, dict] = {}
    for i, line in enumerate(lines):
        try:
            entry = json.loads(line)
        except ValueError:
            continue  # a line cut short by a kill
        if i == 0:
            if entry != header:
                return {}
        elif isinstance(entry, dict) and "key" in entry:
            out[entry["key"]] = entry
    return out


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def _distinct(values) -> list:
    return [json.loads(v) for v in dict.fromkeys(json.dumps(x) for x in values)]


def _ours_in_out(out: Path) -> list[Path]:
    """What an earlier sweep left in OUT: its files and the cell folders it named."""
    found = [out / n for n in (SWEEP_FILE, SWEEP_MD) if (out / n).exists()]
    found += sorted(out.glob("sweep_*.png"))
    try:
        doc = json.loads((out / SWEEP_FILE).read_text())
        found += [out / c["dir"] for c in doc.get("cells", []) if (out / c["dir"]).is_dir()]
    except (OSError, ValueError, TypeError, KeyError):
        pass
    return found


def run_sweep(  # noqa: C901 - still to split (tests/test_architecture.py KNOWN_LARGE)
    out_dir: str | os.PathLike,
    *,
    base: str | None = None,
    grid: Mapping[str, Sequence[str]] | None = None,
    sets: Sequence[str] = (),
    seeds: int = 5,
    executor: str = "ray",
    address: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    command_line: str = "",
    log: Callable[[str], None] = lambda _m: None,
    report: Callable[..., dict] | None = None,
) -> dict:
    """Runs the sweep (see the module docstring) and returns the content of sweep.json.

    ``report`` draws each cell's figures and REPORT.md (`repro.present.report.report`, which the CLI
    hands in, as `repro.study.reproduce.reproduce` takes it); None: each cell's metrics.json only.

    Raises `SweepError` (one line) for a sweep that cannot start, or for a failed job (naming
    its cell and seed), after every finished cell has been written.
    """

    grid = dict(grid or {})
    if seeds < 1:
        raise SweepError(f"--seeds must be >= 1, got {seeds}")
    if resume and force:
        raise SweepError("--resume and --force contradict each other: pass one")
    seed_list = list(range(seeds))
    cells = plan_cells(base, grid, sets)  # every config is checked before anything starts
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out} exists and is not a folder")
    planned = [out / c.dir for c in cells if (out / c.dir).exists()]
    earlier = _ours_in_out(out) + planned if out.is_dir() else []
    if earlier and not (resume or force):
        raise SweepError(
            f"{out} already holds a sweep ({earlier[0].name}, ...); pass --resume to finish it "
            "or --force to replace it"
        )
    safeio.check_folder_writable(out)
    ex = make_executor(executor, workers, address)  # Ray missing: one line, before any work
    if force:
        for p in dict.fromkeys(earlier):
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()

    doc: dict[str, Any] = {
        "format": "repro-sweep",
        "base_config": base or "paper",
        "sets": list(sets),
        "grid": {k: _distinct(c.overrides[k] for c in cells) for k in grid},
        "seeds": seed_list,
        "executor": ex.name,
        "command_line": command_line,
        "paper": {m.key: m.paper for m in HEADLINE},
        "cells": [],
    }
    entries: dict[int, dict] = {}

    def write_doc() -> None:
        doc["cells"] = [entries[i] for i in sorted(entries)]
        safeio.write_text(out / SWEEP_FILE, json.dumps(doc, indent=1, allow_nan=False) + "\n")
        safeio.write_text(out / SWEEP_MD, sweep_markdown(doc))

    def entry(cell: Cell, metrics: dict) -> dict:
        return {
            "index": cell.index,
            "overrides": cell.overrides,
            "dir": cell.dir,
            "headline": sweep_headline(metrics),
            "metrics": metrics,
        }

    # What runs: the jobs of every cell not finished earlier, minus their finished jobs.
    todo: list[tuple[Cell, Any, list, dict[str, JobResult]]] = []
    for cell in cells:
        if resume:
            metrics = _cell_done(out, cell, seed_list)
            if metrics is not None:
                entries[cell.index] = entry(cell, metrics)
                log(f"sweep: {cell.label} finished earlier, kept")
                continue
        folder = out / cell.dir
        header = _journal_header(cell, seed_list)
        journal = _read_journal(folder / JOURNAL, header) if resume else {}
        rec = folder / "recordings"
        study = prepare_study(  # clears nothing yet: the journal decides what is kept
            cell.config,
            seed_list,
            folder,
            rec,
            force=True,
            command_line=command_line,
            log=lambda _m: None,
            keep=[p.name for p in rec.iterdir()] if rec.is_dir() else (),
            report=report,
        )
        study.prefix = f"{cell.dir}/"
        study.label = f"{cell.label}, "
        jobs = study_jobs(study)
        done: dict[str, JobResult] = {}
        for job in jobs:
            e = journal.get(job.key)
            if e is not None and all((study.rec_dir / n).is_file() for n in job.outputs):
                done[job.key] = JobResult(e["value"], e["start"], e["end"], e.get("host", ""))
        keep = {n for j in jobs if j.key in done for n in j.outputs}
        # clear what the kept jobs did not write (a job cut short, another config's files)
        prepare_study(cell.config, seed_list, folder, rec, force=True, keep=keep)
        for p in (folder / "metrics.json", folder / "REPORT.md"):
            p.unlink(missing_ok=True)
        lines = [json.dumps(header)] + [json.dumps(journal[k], default=_json_default) for k in done]
        safeio.write_text(folder / JOURNAL, "\n".join(lines) + "\n")
        todo.append((cell, study, jobs, done))
        if done:
            log(f"sweep: {cell.label}: {len(done)} of {len(jobs)} jobs finished earlier, kept")

    n_jobs = sum(len(j) - len(d) for _, _, j, d in todo)
    log(
        f"sweep: {len(cells)} cell(s) x {seeds} seed(s), {len(todo)} to run ({n_jobs} jobs), "
        f"executor {ex.name}; into {out}"
    )
    if entries:
        write_doc()
    if not todo:
        write_doc()
        _figures(doc, out)
        return doc

    by_key: dict[str, tuple[Cell, Any, list, dict[str, JobResult]]] = {}
    remaining: dict[int, int] = {}
    for item in todo:
        cell, _, jobs, done = item
        remaining[cell.index] = len(jobs) - len(done)
        for job in jobs:
            by_key[job.key] = item
    # Priority: every cell's training runs, then the held-out tasks, then the evaluations.
    rank = {"train": 0, "train_active": 0, "test": 1, "evaluate": 2, "evaluate_beyond": 2}
    run_list: list[Job] = sorted(
        (j for _, _, jobs, done in todo for j in jobs if j.key not in done),
        key=lambda j: rank[j.stage],
    )
    already: list[Job] = [j for _, _, jobs, done in todo for j in jobs if j.key in done]
    t_start = time.perf_counter()
    load_at_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    counter = {"n": 0}
    startup: dict[str, float] = {}

    def finish(cell: Cell, study, jobs: list, done: dict[str, JobResult]) -> None:
        metrics = finish_study(
            study,
            jobs,
            done,
            startup=startup,
            total_wall=time.perf_counter() - t_start,
            executor=ex.name,
            workers=ex.workers,
            load_at_start=load_at_start,
        )
        (study.out_dir / JOURNAL).unlink(missing_ok=True)
        entries[cell.index] = entry(cell, metrics)
        write_doc()
        log(f"sweep: {cell.label} finished ({len(entries)} of {len(cells)} cells)")

    def on_done(job: Job, result: JobResult) -> None:
        cell, study, jobs, done = by_key[job.key]
        done[job.key] = result
        line = {
            "key": job.key,
            "value": result.value,
            "start": result.start,
            "end": result.end,
            "host": result.host,
        }
        with open(study.out_dir / JOURNAL, "a") as f:
            f.write(json.dumps(line, default=_json_default) + "\n")
        counter["n"] += 1
        log(
            f"  [{counter['n']}/{n_jobs}] {job.label} "
            f"({result.end - result.start:.1f} s on {result.host})"
        )
        remaining[cell.index] -= 1
        if remaining[cell.index] == 0:
            finish(cell, study, jobs, done)

    try:
        with ex:
            c0 = time.process_time()
            cpu = ex.start() + time.process_time() - c0
            wall = time.perf_counter() - t_start
            startup.update(_stage_entry(wall, cpu))
            log(f"sweep: {ex.name} started in {wall:.1f} s, {ex.workers} CPU(s)")
            for cell, study, jobs, done in todo:  # cells all of whose jobs were kept
                if remaining[cell.index] == 0:
                    finish(cell, study, jobs, done)
            ex.run(run_list, on_done, done=already)
    except JobFailed as exc:
        raise SweepError(
            f"{exc}; {len(entries)} of {len(cells)} cells finished and written to {out}, "
            "--resume runs the rest"
        ) from None
    _figures(doc, out)
    log(f"sweep: done in {time.perf_counter() - t_start:.0f} s; summary in {out / SWEEP_MD}")
    return doc


# ----------------------------------------------------------------------------------------------
# SWEEP.md and the figures


def _fmt(e: Mapping[str, Any] | None, m: Metric) -> str:
    if e is None or e.get("mean") is None:
        return "n/a"
    s = f"{e['mean'] * m.scale:.{m.digits}f}"
    if e.get("ci_low") is not None and e.get("ci_high") is not None:
        s += f" [{e['ci_low'] * m.scale:.{m.digits}f}, {e['ci_high'] * m.scale:.{m.digits}f}]"
    elif e.get("ci_low") is not None:
        s += f" [{e['ci_low'] * m.scale:.{m.digits}f}, inf]"
    return s


def _score(e: Mapping[str, Any], m: Metric) -> float | None:
    v = e.get("mean")
    if v is None:
        return None
    if m.goal == "low":
        return v
    if m.goal == "high":
        return -v
    return abs(v - (m.paper or 0.0))


def _value_text(v: Any) -> str:
    return json.dumps(v) if not isinstance(v, str) else v


def sensitivity(doc: Mapping[str, Any]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per swept key and headline metric: how far the metric's mean moves across the key's
    values (the others held fixed, the largest move over their combinations), and whether two
    of those values give disjoint 95 % intervals (``sensitive``: True, False, or None when the
    intervals are unknown, e.g. with one seed)."""
    cells = doc["cells"]
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for key in doc["grid"]:
        others = [k for k in doc["grid"] if k != key]
        groups: dict[str, list[dict]] = {}
        for c in cells:
            g = json.dumps([c["overrides"][k] for k in others])
            groups.setdefault(g, []).append(c)
        out[key] = {}
        for m in HEADLINE:
            move, low_at, high_at, sensitive = 0.0, None, None, False
            unknown = False
            for members in groups.values():
                pts = [(c["overrides"][key], c["headline"][m.key]) for c in members]
                pts = [(v, e) for v, e in pts if e.get("mean") is not None]
                if len(pts) < 2:
                    continue
                lo_v, lo_e = min(pts, key=lambda p: p[1]["mean"])
                hi_v, hi_e = max(pts, key=lambda p: p[1]["mean"])
                if hi_e["mean"] - lo_e["mean"] >= move:
                    move = hi_e["mean"] - lo_e["mean"]
                    low_at, high_at = (lo_v, lo_e["mean"]), (hi_v, hi_e["mean"])
                for (_, a), (_, b) in itertools.combinations(pts, 2):
                    if None in (a["ci_low"], a["ci_high"], b["ci_low"], b["ci_high"]):
                        unknown = True
                    elif a["ci_low"] > b["ci_high"] or b["ci_low"] > a["ci_high"]:
                        sensitive = True
            out[key][m.key] = {
                "move": move if low_at else None,
                "lowest": low_at,
                "highest": high_at,
                "sensitive": True if sensitive else (None if unknown else False),
            }
    return out


def _md_intro(doc: Mapping[str, Any], keys: Sequence[str]) -> list[str]:
    """SWEEP.md's title and first paragraph: what was swept and how to read the numbers."""
    return [
        "# Sweep: the section-6 study over a grid of settings",
        "",
        f"Written by `repro sweep` (executor `{doc['executor']}`): the `{doc['base_config']}` "
        "config"
        + (f" with {', '.join(f'`{s}`' for s in doc['sets'])}" if doc["sets"] else "")
        + f", seeds {doc['seeds'][0]}-{doc['seeds'][-1]}, every combination of "
        + (", ".join(f"`{k}` in {doc['grid'][k]}" for k in keys) or "no grid (one cell)")
        + f". {len(doc['cells'])} cell(s) finished. Each number is the mean over seeds with a "
        "95 % t-interval (plain skill; curve metrics at the paper's n or the nearest measured "
        "size, noted when different). Policy error: the paper's relative error "
        "||theta_pred - theta*|| / ||theta*||; motion error: the relative error of the desired "
        "joint trajectory up to the release; updates: PoWER updates to 5 cm; speed-up: mean "
        "updates from scratch over mean updates from the prediction (band: the ratio's range "
        "over the two intervals). Each cell's REPORT.md has the whole account.",
        "",
    ]


def _md_value(e: Mapping[str, Any], m: Metric) -> str:
    """One headline number of the table, with the n it was read at when not the paper's."""
    text = _fmt(e, m)
    default_n = {"param_error_6": 6, "distance_10_m": 10, "updates_9": 9}.get(m.key)
    want = default_n or (15 if m.key.endswith("_15") else 24 if m.key.endswith("_24") else 20)
    if e.get("n") is not None and e["n"] != want:
        text += f" (n = {e['n']})"
    return text


def _md_table(cells: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> list[str]:
    """SWEEP.md's table: the swept values and headline numbers, the paper's row first, then
    one row a cell (linked to its REPORT.md)."""
    head = "| cell | " + " | ".join(f"`{k}`" for k in keys) + " | "
    head += " | ".join(m.label for m in HEADLINE) + " |"
    lines = [head, "|" + "---|" * (1 + len(keys) + len(HEADLINE))]
    paper = ["" if m.paper is None else f"{m.paper * m.scale:.{m.digits}f}" for m in HEADLINE]
    lines.append("| paper | " + " | ".join("" for _ in keys) + " | " + " | ".join(paper) + " |")
    for c in cells:
        vals = [_md_value(c["headline"][m.key], m) for m in HEADLINE]
        row = f"| [{c['dir']}]({c['dir']}/REPORT.md) | "
        row += " | ".join(_value_text(c["overrides"][k]) for k in keys)
        lines.append(row + (" | " if keys else "") + " | ".join(vals) + " |")
    lines.append("")
    return lines


def _md_best(cells: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> list[str]:
    """SWEEP.md's "Best cell per metric" (by each metric's `Metric.goal`)."""
    lines = ["## Best cell per metric", ""]
    for m in HEADLINE:
        scored = [(s, c) for c in cells if (s := _score(c["headline"][m.key], m)) is not None]
        if not scored:
            continue
        _, best = min(scored, key=lambda p: p[0])
        what = {"low": "lowest", "high": "highest", "paper": "closest to the paper's"}[m.goal]
        setting = ", ".join(f"{k}={_value_text(best['overrides'][k])}" for k in keys)
        lines.append(
            f"- {m.label}, {what}: `{best['dir']}` ({setting}): {_fmt(best['headline'][m.key], m)}"
        )
    lines.append("")
    return lines


def _md_key_sensitivity(key: str, sens: Mapping[str, dict[str, Any]]) -> str:
    """One swept key's line of "What the reproduction is sensitive to": the headline metrics it
    moves beyond the seed-to-seed spread, those it moves within it, those undecidable."""
    yes: list[str] = []
    maybe: list[str] = []
    no: list[str] = []
    for m in HEADLINE:
        st = sens[m.key]
        if st["move"] is None:
            continue
        (lv, lm), (hv, hm) = st["lowest"], st["highest"]
        if st["move"] == 0:
            no.append(f"{m.label} unchanged ({lm * m.scale:.{m.digits}f})")
            continue
        text = (
            f"{m.label} {lm * m.scale:.{m.digits}f} at {_value_text(lv)} to "
            f"{hm * m.scale:.{m.digits}f} at {_value_text(hv)}"
        )
        {True: yes, None: maybe, False: no}[st["sensitive"]].append(text)
    return (
        f"- **`{key}`** moves "
        + ("; ".join(yes) if yes else "no headline metric")
        + " beyond the seed-to-seed spread (disjoint 95 % intervals)"
        + (f". Within the spread: {'; '.join(no)}" if no else "")
        + (f". Not decidable (too few seeds): {'; '.join(maybe)}" if maybe else "")
        + "."
    )


def _md_sensitivity(doc: Mapping[str, Any], keys: Sequence[str]) -> list[str]:
    """SWEEP.md's "What the reproduction is sensitive to" (`sensitivity`), one line a swept
    key, and the figures' names."""
    sens = sensitivity(doc)
    lines = ["## What the reproduction is sensitive to", ""]
    lines += [_md_key_sensitivity(key, sens[key]) for key in keys]
    return lines + [
        "",
        "Figures: " + ", ".join(f"`sweep_{_safe(k)}.png`" for k in keys) + " (each "
        "headline metric against the key's values, one line per setting of the other keys, "
        "with 95 % bands; the paper's value dashed).",
        "",
    ]


def sweep_markdown(doc: Mapping[str, Any]) -> str:
    """SWEEP.md: one row a cell, the paper on top, best cells, sensitivity."""
    cells = doc["cells"]
    keys = list(doc["grid"])
    lines = _md_intro(doc, keys) + _md_table(cells, keys)
    if len(cells) > 1:
        lines += _md_best(cells, keys)
    if keys and len(cells) > 1:
        lines += _md_sensitivity(doc, keys)
    return "\n".join(lines)


def _figures(doc: Mapping[str, Any], out: Path) -> list[Path]:
    """``sweep_<key>.png`` per swept key: every headline metric against the key's values."""
    if not doc["grid"] or len(doc["cells"]) < 2:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for key, values in doc["grid"].items():
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        pos = {json.dumps(v): (float(v) if numeric else float(i)) for i, v in enumerate(values)}
        others = [k for k in doc["grid"] if k != key]
        ncols = 5
        nrows = math.ceil(len(HEADLINE) / ncols)
        fig, axes = plt.subplots(nrows, ncols, figsize=(4 * ncols, 3.2 * nrows), squeeze=False)
        for ax, m in zip(axes.flat, HEADLINE, strict=False):
            groups: dict[str, list[dict]] = {}
            for c in doc["cells"]:
                name = ", ".join(
                    f"{k.split('.', 1)[1]}={_value_text(c['overrides'][k])}" for k in others
                )
                groups.setdefault(name, []).append(c)
            for name, members in groups.items():
                pts = sorted(
                    (
                        (pos[json.dumps(c["overrides"][key])], c["headline"][m.key])
                        for c in members
                        if c["headline"][m.key].get("mean") is not None
                    ),
                    key=lambda p: p[0],
                )
                if not pts:
                    continue
                x = [p[0] for p in pts]
                y = [p[1]["mean"] * m.scale for p in pts]
                (line,) = ax.plot(x, y, "o-", label=name or None)
                band = [
                    (xi, p["ci_low"] * m.scale, p["ci_high"] * m.scale)
                    for xi, (_, p) in zip(x, pts, strict=True)
                    if p["ci_low"] is not None and p["ci_high"] is not None
                ]
                if band:
                    bx, lo, hi = zip(*band, strict=True)
                    ax.fill_between(bx, lo, hi, alpha=0.2, color=line.get_color())
            if m.paper is not None:
                ax.axhline(m.paper * m.scale, ls="--", color="0.4", lw=1, label="paper")
            ax.set_title(m.label, fontsize=9)
            ax.set_xlabel(key)
            if not numeric:
                ax.set_xticks(list(pos.values()), [_value_text(v) for v in values])
        for ax in list(axes.flat)[len(HEADLINE) :]:
            ax.axis("off")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=8)
        fig.suptitle(f"Headline metrics against {key} (mean over seeds, 95 % band)")
        fig.tight_layout(rect=(0, 0.06, 1, 0.96))
        path = out / f"sweep_{_safe(key)}.png"
        with safeio.atomic_output(path, force=True) as tmp:
            fig.savefig(tmp, format="png", dpi=90)
        plt.close(fig)
        written.append(path)
    return written
