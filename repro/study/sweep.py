"""`repro sweep`: the section-6 study over a grid of settings and many seeds, on Ray.

Every combination of the ``--grid key=v1,v2,...`` values is a **cell**: the study of `repro
reproduce` (`repro.study.reproduce.study_jobs`, the same code) with the base config, the ``--set``
overrides and the cell's values. The jobs of all cells (per seed: training runs, held-out
tasks, one evaluation per variant and training-set size) go to one executor at once
(`repro.jobs.executors`: Ray by default), so a cluster works on every cell at the same time. The
driver writes every file: each finished job's recordings as it finishes, a cell's
evaluation.json when its last job has finished. The cell's report (metrics.json, REPORT.md,
the figures) is then one more job on the executor, ahead of the jobs not started yet, so the
driver draws nothing and a cluster's cells are written up as fast as they finish; the driver
writes the files the report job returns.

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
    the headline metrics of every cell (95 % bootstrap intervals over seeds), the paper's values,
    the best cell per metric, and which swept settings move which metric beyond the seed-to-seed
    spread;
``sweep_<key>.png``
    each headline metric against each swept key's values, one line per combination of the
    other keys, with its 95 % band.

(sweep.json's headline numbers, SWEEP.md and the figures are made by
`repro.study.sweep_summary`.)

``--resume`` keeps every cell whose metrics.json was written for the same resolved config and
seeds, and every finished job of the other cells (a job is finished once its files and its line
in ``.jobs.jsonl`` are written): an interrupted sweep loses at most the jobs that were running.
"""

from __future__ import annotations

import dataclasses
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
from repro.jobs.executors import Executor, Job, JobFailed, JobResult, make_executor
from repro.study.jobs import warm_up
from repro.study.options import StudyOptions
from repro.study.reproduce import (
    Study,
    prepare_study,
    report_job,
    stage_entry,
    study_jobs,
    write_evaluation,
)
from repro.study.sweep_summary import (
    HEADLINE,
    safe_name,
    sensitivity,
    sweep_figures,
    sweep_headline,
)

# HEADLINE, sweep_headline and sensitivity live in repro.study.sweep_summary
# (what is written about the cells); this module, which runs them, still offers them.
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
    "sensitivity",
]

SWEEP_FILE = "sweep.json"
SWEEP_MD = "SWEEP.md"
JOURNAL = ".jobs.jsonl"
MAX_CELLS = 10_000


class SweepError(ValueError):
    """A sweep that cannot start or that failed (one line)."""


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
        cells.append(Cell(i, values, config, safe_name(name)[:120], resolved))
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


def _earlier_sweep(out: Path, cells: Sequence[Cell], *, resume: bool, force: bool) -> list[Path]:
    """What an earlier sweep left in OUT (its files, the folders of its cells and of the planned
    cells); raises `SweepError` when there is any and neither `resume` nor `force` is given."""
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out} exists and is not a folder")
    planned = [out / c.dir for c in cells if (out / c.dir).exists()]
    earlier = _ours_in_out(out) + planned if out.is_dir() else []
    if earlier and not (resume or force):
        raise SweepError(
            f"{out} already holds a sweep ({earlier[0].name}, ...); pass --resume to finish it "
            "or --force to replace it"
        )
    return earlier


def _remove(paths: Sequence[Path]) -> None:
    """Deletes each file or folder (once, however often it is named)."""
    for p in dict.fromkeys(paths):
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


def _sweep_doc(
    base: str | None,
    sets: Sequence[str],
    grid: Mapping[str, Sequence[str]],
    cells: Sequence[Cell],
    seeds: list[int],
    executor: str,
    command_line: str,
) -> dict[str, Any]:
    """sweep.json before any cell has finished: what was swept (each key's values as the
    resolved configs hold them), over which seeds, where, and the paper's headline values."""
    return {
        "format": "repro-sweep",
        "base_config": base or "paper",
        "sets": list(sets),
        "grid": {k: _distinct(c.overrides[k] for c in cells) for k in grid},
        "seeds": seeds,
        "executor": executor,
        "command_line": command_line,
        "paper": {m.key: m.paper for m in HEADLINE},
        "cells": [],
    }


class _Summary:
    """sweep.json and SWEEP.md while a sweep runs: the sweep's description (`doc`) and one entry
    per finished cell, both files rewritten whenever `write` is called."""

    def __init__(
        self, out: Path, doc: dict[str, Any], markdown: Callable[[dict], str] | None
    ) -> None:
        self.out = out
        self.doc = doc
        self.markdown = markdown
        self.entries: dict[int, dict] = {}

    def add(self, cell: Cell, metrics: dict) -> None:
        """Records a finished cell (its metrics.json content and its headline numbers)."""
        self.entries[cell.index] = {
            "index": cell.index,
            "overrides": cell.overrides,
            "dir": cell.dir,
            "headline": sweep_headline(metrics),
            "metrics": metrics,
        }

    def write(self) -> None:
        self.doc["cells"] = [self.entries[i] for i in sorted(self.entries)]
        text = json.dumps(self.doc, indent=1, allow_nan=False) + "\n"
        safeio.write_text(self.out / SWEEP_FILE, text)
        if self.markdown is not None:
            safeio.write_text(self.out / SWEEP_MD, self.markdown(self.doc))


@dataclass
class _CellRun:
    """A cell that has jobs to run: its study, all its jobs, the finished ones (kept from an
    earlier run, then each as it finishes) and how many are still to finish."""

    cell: Cell
    study: Study
    jobs: list[Job]
    done: dict[str, JobResult]
    remaining: int


def _plan_cell_run(
    cell: Cell,
    out: Path,
    seed_list: list[int],
    *,
    resume: bool,
    options: StudyOptions,
) -> _CellRun:
    """A cell's study and jobs. With `resume`, the jobs its journal lists whose files are all
    there are kept as finished; everything else in the cell's folder (a job cut short, another
    config's files, its metrics.json and REPORT.md) is cleared, and the journal is rewritten
    with the kept jobs only."""
    folder = out / cell.dir
    header = _journal_header(cell, seed_list)
    journal = _read_journal(folder / JOURNAL, header) if resume else {}
    rec = folder / "recordings"
    cell_options = dataclasses.replace(
        options, seeds=seed_list, out_dir=folder, recordings_dir=rec, force=True
    )
    study = prepare_study(  # clears nothing yet: the journal decides what is kept
        cell.config,
        dataclasses.replace(cell_options, log=lambda _m: None),
        keep=[p.name for p in rec.iterdir()] if rec.is_dir() else (),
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
    prepare_study(cell.config, cell_options, keep=keep)
    for p in (folder / "metrics.json", folder / "REPORT.md"):
        p.unlink(missing_ok=True)
    lines = [json.dumps(header)] + [json.dumps(journal[k], default=_json_default) for k in done]
    safeio.write_text(folder / JOURNAL, "\n".join(lines) + "\n")
    return _CellRun(cell, study, jobs, done, len(jobs) - len(done))


#: The order jobs are handed to the executor: every cell's training runs, then the held-out
#: tasks, then the evaluations.
_STAGE_RANK = {
    "train": 0,
    "train_active": 0,
    "test": 1,
    "evaluate": 2,
    "evaluate_beyond": 2,
    "report": 3,
}


class _SweepDriver:
    """Runs the jobs of every cell of `todo` on one executor, in `_STAGE_RANK` order. Each
    finished job gets its line in its cell's journal; once a cell's last job has finished, the
    driver writes its evaluation.json and hands the executor the cell's report job
    (`repro.study.reproduce.report_job`), which runs on a worker, ahead of the jobs not started
    yet; the files it returns are written into the cell's folder and the cell is added to the
    `_Summary`."""

    def __init__(
        self,
        todo: list[_CellRun],
        ex: Executor,
        summary: _Summary,
        n_cells: int,
        log: Callable[[str], None],
    ) -> None:
        self.todo, self.ex, self.summary, self.n_cells, self.log = todo, ex, summary, n_cells, log
        self.by_key = {job.key: run for run in todo for job in run.jobs}
        self.n_jobs = sum(run.remaining for run in todo)
        self.n_finished = 0
        self.startup: dict[str, float] = {}
        self.t_start = time.perf_counter()
        self.load_at_start: float | None = None

    def run(self) -> None:
        """Starts the executor and runs every job not finished earlier; raises `SweepError`
        (one line) for a failed job, after every cell finished so far has been written."""
        run_list: list[Job] = sorted(
            (j for run in self.todo for j in run.jobs if j.key not in run.done),
            key=lambda j: _STAGE_RANK[j.stage],
        )
        already: list[Job] = [j for run in self.todo for j in run.jobs if j.key in run.done]
        self.t_start = time.perf_counter()
        self.load_at_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        ex = self.ex
        try:
            c0 = time.process_time()
            with ex:  # starts the workers
                cpu = ex.startup_cpu + time.process_time() - c0
                wall = time.perf_counter() - self.t_start
                self.startup.update(stage_entry(wall, cpu))
                self.log(f"sweep: {ex.name} started in {wall:.1f} s, {ex.workers} CPU(s)")
                for run in self.todo:  # cells all of whose jobs were kept: their reports
                    if run.remaining == 0:
                        run_list.append(self._report_job(run))
                ex.run(run_list, self._on_done, done=already)
        except JobFailed as exc:
            raise SweepError(
                f"{exc}; {len(self.summary.entries)} of {self.n_cells} cells finished and "
                f"written to {self.summary.out}, --resume runs the rest"
            ) from None

    def _report_job(self, run: _CellRun) -> Job:
        """Writes the evaluation.json of a cell all of whose jobs have finished and returns its
        report job."""
        write_evaluation(
            run.study,
            run.jobs,
            run.done,
            startup=self.startup,
            total_wall=time.perf_counter() - self.t_start,
            executor=self.ex.name,
            workers=self.ex.workers,
            load_at_start=self.load_at_start,
        )
        job = report_job(run.study)
        self.by_key[job.key] = run
        return job

    def _finish(self, run: _CellRun, report: dict) -> None:
        """Writes what a cell's report job returned (metrics.json, REPORT.md, the figures) into
        its folder, removes its journal and rewrites sweep.json and SWEEP.md."""
        out = run.study.out_dir
        for name, data in report["files"].items():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            with safeio.atomic_output(out / name, force=True) as tmp:
                tmp.write_bytes(data)
        (out / JOURNAL).unlink(missing_ok=True)
        self.summary.add(run.cell, report["metrics"])
        self.summary.write()
        n_written = len(self.summary.entries)
        self.log(f"sweep: {run.cell.label} finished ({n_written} of {self.n_cells} cells)")

    def _on_done(self, job: Job, result: JobResult) -> list[Job] | None:
        """The executor's callback for each finished job: its line in the cell's journal (what
        ``--resume`` keeps) and a progress line; after a cell's last job, its report job (which
        this returns to the executor); after a report job, the cell written up."""
        run = self.by_key[job.key]
        if job.stage == "report":
            self._finish(run, result.value)
            return None
        run.done[job.key] = result
        line = {
            "key": job.key,
            "value": result.value,
            "start": result.start,
            "end": result.end,
            "host": result.host,
        }
        with open(run.study.out_dir / JOURNAL, "a") as f:
            f.write(json.dumps(line, default=_json_default) + "\n")
        self.n_finished += 1
        self.log(
            f"  [{self.n_finished}/{self.n_jobs}] {job.label} "
            f"({result.end - result.start:.1f} s on {result.host})"
        )
        run.remaining -= 1
        return [self._report_job(run)] if run.remaining == 0 else None


def run_sweep(
    options: StudyOptions,
    *,
    base: str | None = None,
    grid: Mapping[str, Sequence[str]] | None = None,
    sets: Sequence[str] = (),
) -> dict:
    """Runs the sweep (see the module docstring) into ``options.out_dir`` and returns the content
    of sweep.json: the cells of `base` with `sets`, one per combination of `grid` values.

    `options` (`repro.study.options.StudyOptions`): ``report`` draws each cell's figures and
    REPORT.md (`repro.present.report.report`, which the CLI hands in, as
    `repro.study.reproduce.reproduce` takes it); None: each cell's metrics.json only. ``seeds``:
    the root seeds of every cell, or a count k for seeds 0..k-1 (sweep.json and each cell's
    evaluation.json name them; ``resume`` keeps only cells of the same seeds). ``executor``:
    default "ray"; ``workers``: default all the cores; ``log``: default nowhere.

    Raises `SweepError` (one line) for a sweep that cannot start, or for a failed job (naming
    its cell and seed), after every finished cell has been written; `ConfigError` for a cell
    whose config cannot be studied on these seeds (`RunConfig.check_study`).
    """

    grid = dict(grid or {})
    seeds, resume, force, command_line = (
        options.seeds,
        options.resume,
        options.force,
        options.command_line,
    )
    log = options.log or (lambda _m: None)
    seed_list = options.seed_list
    if not seed_list or len(set(seed_list)) != len(seed_list) or min(seed_list) < 0:
        raise SweepError(f"--seeds must be >= 1 distinct seeds >= 0, got {seeds}")
    if resume and force:
        raise SweepError("--resume and --force contradict each other: pass one")
    cells = plan_cells(base, grid, sets)  # every config is checked before anything starts
    for cell in cells:
        cell.config.check_study(seed_list)
    out = Path(options.out_dir)
    earlier = _earlier_sweep(out, cells, resume=resume, force=force)
    safeio.check_folder_writable(out)
    # Ray missing: one line, before any work
    ex = make_executor(options.executor or "ray", options.workers, options.address, warm_up=warm_up)
    if force:
        _remove(earlier)
    doc = _sweep_doc(base, sets, grid, cells, seed_list, ex.name, command_line)
    summary = _Summary(out, doc, options.summary)
    # What runs: the jobs of every cell not finished earlier, minus their finished jobs.
    todo: list[_CellRun] = []
    for cell in cells:
        metrics = _cell_done(out, cell, seed_list) if resume else None
        if metrics is not None:
            summary.add(cell, metrics)
            log(f"sweep: {cell.label} finished earlier, kept")
            continue
        run = _plan_cell_run(cell, out, seed_list, resume=resume, options=options)
        todo.append(run)
        if run.done:
            kept = f"{len(run.done)} of {len(run.jobs)} jobs finished earlier, kept"
            log(f"sweep: {cell.label}: {kept}")
    driver = _SweepDriver(todo, ex, summary, len(cells), log)
    log(
        f"sweep: {len(cells)} cell(s) x {len(seed_list)} seed(s), {len(todo)} to run "
        f"({driver.n_jobs} jobs), executor {ex.name}; into {out}"
    )
    if summary.entries or not todo:  # the cells kept from an earlier run, before any job runs
        summary.write()
    if not todo:
        sweep_figures(doc, out)
        return doc
    driver.run()
    sweep_figures(doc, out)
    seconds = time.perf_counter() - driver.t_start
    log(f"sweep: done in {seconds:.0f} s; summary in {out / SWEEP_MD}")
    return doc
