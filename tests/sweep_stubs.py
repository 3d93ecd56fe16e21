"""Stub studies for the sweep driver's contracts (tests/test_sweep.py): `repro sweep` with every
cell's study replaced by jobs that write a few bytes, so that the executor and the journal are
tested in a second, not in a whole study.

Per seed a cell has three jobs, named and labelled as a real study's: ``train-s<seed>``
(stage train), ``test-s<seed>`` (stage test, reads the training file) and ``evaluate-s<seed>``
(stage evaluate, reads both); once all have finished, the cell's report job reads
evaluation.json and returns metrics.json and REPORT.md; a worker's warm-up does nothing (the
study's builds an engine, and a fresh Ray worker imports the study's code for it). Every job
appends its key to the file named by ``REPRO_STUB_LOG`` (when set: which jobs ran, across
processes) and first sleeps ``REPRO_STUB_PAUSE`` seconds (default 0: a killed driver has jobs
running).

`install(setattr)` swaps the stubs into `repro.study.sweep` (pass `monkeypatch.setattr`, or
plain `setattr` in a driver subprocess: see `main`). The jobs' functions live in this module,
which the process pool's forked workers hold already.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from repro.jobs.executors import FileRef, Job

EVALUATION = "evaluation.json"

#: metrics.json of a stub cell: the keys sweep.json's headline numbers read, none measured
METRICS: dict = {
    "param_error": {"plain": []},
    "motion_error": {"plain": []},
    "distance_before_learning_m": {"plain": []},
    "updates_to_threshold": {"plain": []},
    "updates_from_scratch": {"mean": None, "ci_low": None, "ci_high": None},
    "n_charts": {"per_seed": []},
}


def _started(key: str) -> None:
    pause = float(os.environ.get("REPRO_STUB_PAUSE", "0"))
    if pause:
        time.sleep(pause)
    log = os.environ.get("REPRO_STUB_LOG")
    if log:
        with open(log, "a") as f:
            f.write(key + "\n")


def warm_up() -> float:
    """A stub study's warm-up: nothing (0 CPU seconds)."""
    return 0.0


def stub_write(key: str, path: str, *inputs: str) -> str:
    """Writes `key` and the contents of `inputs` into `path`; returns what it wrote."""
    _started(key)
    text = "+".join([key, *(Path(p).read_text() for p in inputs)])
    Path(path).write_text(text)
    return text


def stub_report(evaluation: str) -> dict:
    """The cell's report: metrics.json (`METRICS` and the values of evaluation.json) and a
    REPORT.md naming every job, as bytes."""
    ev = json.loads(Path(evaluation).read_text())
    _started(ev["prefix"] + "report")
    metrics = {**METRICS, "values": ev["values"]}
    text = "".join(f"- {k}\n" for k in sorted(ev["values"]))
    return {
        "files": {"metrics.json": json.dumps(metrics).encode(), "REPORT.md": text.encode()},
        "metrics": metrics,
    }


def study_jobs(study) -> list[Job]:
    """The stub jobs of a study (see the module docstring)."""
    p, folder = study.prefix, str(study.rec_dir)
    jobs = []
    for s in study.seeds:
        tr, te, ev = f"train-s{s}.txt", f"test-s{s}.txt", f"evaluate-s{s}.txt"

        def job(name, what, stage, inputs=(), needs=()):
            key = p + name[:-4]
            args = (key, FileRef(name), *(FileRef(n) for n in inputs))
            return Job(
                key, study.label + what, stage, stub_write, args, folder, needs, inputs, (name,)
            )

        jobs.append(job(tr, f"seed {s}, train", "train"))
        jobs.append(job(te, f"seed {s}, test", "test", (tr,), (p + tr[:-4],)))
        jobs.append(
            job(ev, f"seed {s}, evaluate", "evaluate", (tr, te), (p + tr[:-4], p + te[:-4]))
        )
    return jobs


def write_evaluation(study, jobs, results, **_kwargs) -> Path:
    """evaluation.json of a stub cell: what `repro.study.sweep` reads back (the config and
    seeds), the recordings and every job's value."""
    doc = {
        "config_toml": study.config.to_toml(),
        "seeds": study.seeds,
        "prefix": study.prefix,
        "recordings": sorted(n for j in jobs for n in j.outputs),
        "values": {j.key: results[j.key].value for j in jobs},
    }
    path = study.rec_dir / EVALUATION
    path.write_text(json.dumps(doc))
    return path


def report_job(study) -> Job:
    names = tuple(json.loads((study.rec_dir / EVALUATION).read_text())["recordings"])
    args = (FileRef(EVALUATION),)
    return Job(
        study.prefix + "report",
        study.label + "report",
        "report",
        stub_report,
        args,
        str(study.rec_dir),
        (),
        (*names, EVALUATION),
        (),
    )


#: REPRO_FAULT modes and the reason a failure names for each
FAULTS = [("raise", "RuntimeError: fault injected"), ("exit", "worker process died")]


def echo_jobs(folder: Path) -> list[Job]:
    """Four jobs j0..j3 of an executor, each writing a few bytes into ``<folder>/<key>.txt``."""
    return [
        Job(
            f"j{i}",
            f"job j{i}",
            "test",
            os.system,
            (f"echo j{i} > {folder / f'j{i}.txt'}",),
            str(folder),
        )
        for i in range(4)
    ]


def write_text(path: str, text: str) -> str:
    """A job: writes `text` into `path` and returns it."""
    Path(path).write_text(text)
    return text


def join_files(*paths: str) -> str:
    """A job: the contents of `paths`, joined by "+"."""
    return "+".join(Path(p).read_text() for p in paths)


def a_failing_job_is_named(ex, folder: Path, reason: str) -> None:
    """Runs `echo_jobs` on the started executor `ex` with REPRO_FAULT set on j2 (by the
    caller): the run stops with one line naming j2 and `reason`, and j2 neither ran nor was
    reported done."""
    import pytest

    from repro.jobs.executors import JobFailed

    done: list[str] = []
    with pytest.raises(JobFailed, match="job j2 failed") as info:
        ex.run(echo_jobs(folder), lambda job, result: done.append(job.key))
    assert reason in str(info.value) and "\n" not in str(info.value)
    assert "j2" not in done and not (folder / "j2.txt").exists()


def install(set_attr) -> None:
    """Swaps the stubs into `repro.study.sweep` (``set_attr(module, name, value)``)."""
    import repro.study.sweep as sweep

    set_attr(sweep, "study_jobs", study_jobs)
    set_attr(sweep, "write_evaluation", write_evaluation)
    set_attr(sweep, "report_job", report_job)
    set_attr(sweep, "sweep_figures", lambda doc, out: [])
    set_attr(sweep, "warm_up", warm_up)


def main(argv: list[str]) -> None:
    """`repro` with the stubs installed (a driver subprocess: ``python sweep_stubs.py ...``)."""
    install(setattr)
    from repro.cli import main as cli

    cli(argv, prog_name="repro")


if __name__ == "__main__":
    main(sys.argv[1:])
