"""`repro sweep` (repro.study.sweep, repro.jobs.executors).

One real sweep (the smoke config, power.sigma_w = 2 and 5, 1 seed, sizes 2 and 4, the paper's
skill only) runs once per session on the process pool of 2 workers (`process_sweep` of
tests/conftest.py); the tests check its files and that a cell equals `repro reproduce` of the
same config run inline (the same study, another executor). A real sweep on Ray, on a cluster
that loses a node, is tests/test_ray_cluster.py's: its cell equals this sweep's.

The driver's contracts (a failing job or report is named with its cell and seed, --resume runs
only what is missing, a killed driver loses at most the running jobs, a cell's report runs
before the jobs not started) are checked on stub studies (tests/sweep_stubs.py: jobs that
write a few bytes) on the inline and process executors, and the executors' failure contract on
stub jobs (Ray's in tests/test_ray.py).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import repro.present.report as rp_report
import repro.study.results as rp_results
from repro.cli import main
from repro.core.config import load_config
from repro.jobs.executors import (
    InlineExecutor,
    ProcessExecutor,
)
from repro.study import reproduce as rp
from tests import sweep_stubs

GRID = ["--grid", "power.sigma_w=2,5"]
CELLS = ("000-sigma_w=2", "001-sigma_w=5")


def _metrics_without_times(m: dict) -> dict:
    return {k: v for k, v in m.items() if k != "elapsed_s"}


@pytest.fixture
def swept(process_sweep):
    """The real sweep, on the process pool of 2 workers (tests/conftest.py's)."""
    assert ["--grid", process_sweep["grid"]] == GRID
    return process_sweep["out"]


@pytest.mark.integration
def test_sweep_writes_sweep_json_and_a_folder_per_cell(swept):
    doc = json.loads((swept / "sweep.json").read_text())
    assert doc["grid"] == {"power.sigma_w": [2.0, 5.0]}
    assert doc["seeds"] == [0]
    assert doc["executor"] == "process"
    assert [c["dir"] for c in doc["cells"]] == list(CELLS)
    assert [c["overrides"] for c in doc["cells"]] == [
        {"power.sigma_w": 2.0},
        {"power.sigma_w": 5.0},
    ]
    for cell in doc["cells"]:
        folder = swept / cell["dir"]
        metrics = json.loads((folder / "metrics.json").read_text())
        assert cell["metrics"] == metrics
        # drawn by a report job in a temporary folder, it names the driver's folders
        text = (folder / "REPORT.md").read_text()
        assert f"Recordings: `{folder / 'recordings'}`" in text and "repro-report-" not in text
        for name in rp_report.FIGURES.values():
            assert (folder / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        ev = rp_results.load_evaluation(folder / "recordings")  # every recording hash checks
        assert ev["executor"] == "process" and ev["seeds"] == [0]
        assert f"sigma_w = {cell['overrides']['power.sigma_w']!r}" in ev["config_toml"]
        assert not (folder / ".jobs.jsonl").exists()
        assert cell["headline"]["updates_from_scratch"]["mean"] is not None
    md = (swept / "SWEEP.md").read_text()
    assert "| paper |" in md and "## Best cell per metric" in md
    assert "## What the reproduction is sensitive to" in md and "**`power.sigma_w`**" in md
    assert (swept / "sweep_power.sigma_w.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.integration
def test_a_cell_equals_repro_reproduce_of_the_same_config(process_sweep, swept, tmp_path):
    config = load_config("smoke", (*process_sweep["sets"], "power.sigma_w=5"))
    options = rp.StudyOptions(
        out_dir=tmp_path / "out",
        recordings_dir=tmp_path / "rec",
        seeds=1,
        workers=1,
        executor="inline",
        quiet=True,
        report=None,  # metrics.json only: the same metrics as the cell's report job's
    )
    metrics = rp.reproduce(config, options)
    cell = json.loads((swept / CELLS[1] / "metrics.json").read_text())
    assert _metrics_without_times(cell) == _metrics_without_times(metrics)
    assert metrics["elapsed_s"].keys() == cell["elapsed_s"].keys()


# -- the driver's contracts, on stub studies ------------------------------------------------------

EXECUTORS = [["--executor", "inline"], ["--executor", "process", "--workers", "1"]]


@pytest.fixture
def stubs(monkeypatch, tmp_path):
    """Stub studies in `repro.study.sweep` (tests/sweep_stubs.py); returns the file that lists
    the jobs as they start."""
    sweep_stubs.install(monkeypatch.setattr)
    log = tmp_path / "started.txt"
    monkeypatch.setenv("REPRO_STUB_LOG", str(log))
    return log


def _stub_sweep(out, *extra, env=None):
    args = ["sweep", "--config", "smoke", *GRID, "--seeds", "2", "--out", str(out), *extra]
    return CliRunner().invoke(main, args, env=env)


def _started(log: Path) -> list[str]:
    return log.read_text().split() if log.exists() else []


@pytest.mark.parametrize("executor", EXECUTORS, ids=["inline", "process"])
def test_a_cells_report_runs_before_the_jobs_not_started(stubs, tmp_path, executor):
    """One worker: cell 000's report, a follow-up of its last job, runs before cell 001's
    evaluations, which were ready before it; sweep.json lists both cells."""
    result = _stub_sweep(tmp_path / "out", *executor)
    assert result.exit_code == 0, result.output
    started = _started(stubs)
    assert len(started) == len(set(started)) == 2 * (3 * 2 + 1)
    report0 = started.index(f"{CELLS[0]}/report")
    assert report0 < started.index(f"{CELLS[1]}/evaluate-s0")
    assert started.index(f"{CELLS[0]}/evaluate-s1") < report0
    doc = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert [c["dir"] for c in doc["cells"]] == list(CELLS)
    for d in CELLS:
        metrics = json.loads((tmp_path / "out" / d / "metrics.json").read_text())
        assert len(metrics["values"]) == 6 and not (tmp_path / "out" / d / ".jobs.jsonl").exists()


@pytest.mark.parametrize("executor", EXECUTORS, ids=["inline", "process"])
@pytest.mark.parametrize(
    ("fault", "reason"), [("raise", "fault injected"), ("exit", "worker process died")]
)
def test_a_failing_job_fails_the_sweep_with_one_line_naming_cell_and_seed(
    stubs, tmp_path, executor, fault, reason
):
    out = tmp_path / "out"
    result = _stub_sweep(out, *executor, env={"REPRO_FAULT": f"{CELLS[1]}/test-s1:{fault}"})
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1
    line = errors[0]
    assert "cell 001 (power.sigma_w=5), seed 1, test failed" in line and reason in line, line
    assert "--resume" in line
    # the cells that finished are written; the failed cell keeps its finished jobs for --resume
    doc = json.loads((out / "sweep.json").read_text()) if (out / "sweep.json").exists() else None
    finished = [] if doc is None else [c["dir"] for c in doc["cells"]]
    assert CELLS[1] not in finished
    for d in finished:
        assert (out / d / "metrics.json").is_file()
    assert not (out / CELLS[1] / "metrics.json").exists()
    journal = (out / CELLS[1] / ".jobs.jsonl").read_text().splitlines()
    assert f"{CELLS[1]}/train-s1" in {json.loads(x).get("key") for x in journal[1:]}


def test_an_existing_sweep_is_refused_without_resume_or_force(stubs, tmp_path):
    out = tmp_path / "out"
    assert _stub_sweep(out, "--executor", "inline").exit_code == 0
    before = (out / "sweep.json").read_bytes()
    result = _stub_sweep(out, "--executor", "inline")
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "already holds a sweep" in lines[0] and "--resume" in lines[0]
    assert (out / "sweep.json").read_bytes() == before


@pytest.mark.parametrize("executor", EXECUTORS, ids=["inline", "process"])
def test_resume_recomputes_only_the_removed_cell(stubs, tmp_path, executor):
    out = tmp_path / "out"
    assert _stub_sweep(out, *executor).exit_code == 0
    kept = out / CELLS[0] / "recordings" / "evaluation.json"
    kept_mtime = kept.stat().st_mtime_ns
    removed = json.loads((out / CELLS[1] / "metrics.json").read_text())
    import shutil

    shutil.rmtree(out / CELLS[1])
    stubs.unlink()
    result = _stub_sweep(out, *executor, "--resume")
    assert result.exit_code == 0, result.output
    assert "cell 000 (power.sigma_w=2) finished earlier, kept" in result.output
    ran = [line for line in result.output.splitlines() if line.startswith("  [")]
    assert len(ran) == 6 and all("cell 001" in line for line in ran)
    assert all(key.startswith(CELLS[1]) for key in _started(stubs))
    assert kept.stat().st_mtime_ns == kept_mtime
    assert json.loads((out / CELLS[1] / "metrics.json").read_text()) == removed
    doc = json.loads((out / "sweep.json").read_text())
    assert [c["dir"] for c in doc["cells"]] == list(CELLS)


@pytest.mark.parametrize("executor", EXECUTORS, ids=["inline", "process"])
def test_a_failed_report_job_is_named_and_resume_runs_only_the_report(stubs, tmp_path, executor):
    """A cell's report is a job of the executor: when it fails the sweep says so in one line,
    the cell's jobs stay finished, and --resume draws the report alone."""
    out = tmp_path / "out"
    base = ["--grid", "power.sigma_w=2", *executor]
    args = ["sweep", "--config", "smoke", "--seeds", "2", "--out", str(out), *base]
    failed = CliRunner().invoke(main, args, env={"REPRO_FAULT": "*/report"})
    assert failed.exit_code == 2
    lines = failed.output.strip().splitlines()
    assert "cell 000 (power.sigma_w=2), report failed" in lines[-1]
    assert "fault injected" in lines[-1] and "--resume" in lines[-1]
    assert not (out / CELLS[0] / "metrics.json").exists()
    stubs.unlink()
    done = CliRunner().invoke(main, [*args, "--resume"])
    assert done.exit_code == 0, done.output
    assert not [line for line in done.output.splitlines() if line.startswith("  [")]
    assert _started(stubs) == [f"{CELLS[0]}/report"]
    got = json.loads((out / CELLS[0] / "metrics.json").read_text())
    assert sorted(got["values"]) == sorted(
        f"{CELLS[0]}/{stage}-s{s}" for stage in ("train", "test", "evaluate") for s in (0, 1)
    )
    assert (out / CELLS[0] / "REPORT.md").is_file()


@pytest.mark.integration
def test_a_killed_driver_loses_at_most_the_running_jobs(tmp_path, monkeypatch):
    """SIGKILL of the driver (a subprocess, process pool of 2) mid-sweep, then --resume (in
    this process, as the next command): the finished jobs are not run again, at most the 2
    running ones are, and the result equals an uninterrupted sweep's."""
    stub = Path(sweep_stubs.__file__)
    log = tmp_path / "started.txt"
    env = {**os.environ, "MUJOCO_GL": "disable", "REPRO_STUB_LOG": str(log)}
    env["PYTHONPATH"] = os.pathsep.join([str(stub.parents[1]), env.get("PYTHONPATH", "")])

    def sweep(out: Path, *extra: str) -> list[str]:
        args = [sys.executable, str(stub), "sweep", "--config", "smoke", "--seeds", "3"]
        return [*args, "--grid", "power.sigma_w=2", "--out", str(out), *extra]

    out = tmp_path / "out"
    pool = ["--executor", "process", "--workers", "2"]
    slow = {**env, "REPRO_STUB_PAUSE": "0.5"}
    proc = subprocess.Popen(
        sweep(out, *pool), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=slow
    )
    journal = out / CELLS[0] / ".jobs.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if journal.is_file() and len(journal.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = set()
    for line in journal.read_text().splitlines()[1:]:
        try:
            kept.add(json.loads(line)["key"])
        except ValueError:
            pass  # a line cut short by the kill
    assert 3 <= len(kept) < 9
    before = _started(log)
    sweep_stubs.install(monkeypatch.setattr)
    monkeypatch.setenv("REPRO_STUB_LOG", str(log))
    done = CliRunner().invoke(main, sweep(out, *pool, "--resume")[2:])
    assert done.exit_code == 0, done.output
    assert "jobs finished earlier, kept" in done.stderr
    again = _started(log)[len(before) :]
    assert not kept & set(again)  # no finished job runs again
    assert len(set(before) & set(again)) <= 2  # the jobs running at the kill, at most
    assert len(again) == 9 - len(kept) + 1  # the others and the report
    got = json.loads((out / CELLS[0] / "metrics.json").read_text())
    whole = tmp_path / "whole"  # uninterrupted, in this process
    clean = CliRunner().invoke(main, [*sweep(whole, "--executor", "inline")[2:]])
    assert clean.exit_code == 0, clean.output
    assert got == json.loads((whole / CELLS[0] / "metrics.json").read_text())


# -- input checks ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--grid", "power.sigma_x=1,2"], "sigma_x"),
        (["--grid", "power.sigma_w=1,-3"], "power.sigma_w must be in [0, 1000]"),
        (["--grid", "power.sigma_w=1,,2"], "empty value"),
        (["--grid", "sigma_w=1,2"], "section.key"),
        (["--grid", "power.sigma_w=1,2", "--grid", "power.sigma_w=3"], "twice"),
        (["--grid", "power.n_best=5,5"], "repeats"),
        (["--grid", "power.n_best=5", "--set", "experiment.n_tasks=0"], "n_tasks"),
        (["--grid", "power.n_best=5", "--executor", "process", "--address", "auto"], "address"),
    ],
)
def test_bad_grid_input_exits_2_with_one_line_before_anything_starts(tmp_path, args, expected):
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main, ["sweep", "--config", "smoke", "--seeds", "1", "--out", str(out), *args]
    )
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and expected in lines[0], lines
    assert not out.exists()


def test_without_ray_the_ray_executor_is_one_line_saying_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    args = ["sweep", "--config", "smoke", *GRID, "--seeds", "1", "--out", str(tmp_path / "out")]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "pip install 'repro[ray]'" in lines[0], lines
    assert "--executor process" in lines[0]


# -- the executors' failure contract (Ray's: tests/test_ray.py) -------------------------------


@pytest.mark.parametrize(("fault", "reason"), sweep_stubs.FAULTS)
@pytest.mark.parametrize(
    "make", [InlineExecutor, lambda: ProcessExecutor(1)], ids=["inline", "process"]
)
def test_a_failing_job_is_named_on_every_executor(tmp_path, monkeypatch, make, fault, reason):
    """A job that raises, or whose worker dies, stops the run with `JobFailed` naming it, on
    every executor (the pool: one worker, since a dead worker breaks the whole pool and every
    job running in it fails with it; Ray: tests/test_ray.py)."""
    monkeypatch.setenv("REPRO_FAULT", f"j2:{fault}")
    with make() as ex:
        sweep_stubs.a_failing_job_is_named(ex, tmp_path, reason)
