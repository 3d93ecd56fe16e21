"""`repro sweep` (repro.study.sweep, repro.study.executors) on a local Ray instance limited to 2
CPUs.

One tiny sweep (the smoke config, power.sigma_w = 2 and 5, 2 seeds, sizes 2 and 4) runs once per
module on Ray; the tests check its files, that a cell equals `repro reproduce` of the same config
(run on the process pool: the same study, another executor), --resume, bad input, and that a job
that raises, or whose worker dies, fails the sweep with one line naming its cell and seed.
"""

from __future__ import annotations

import json
import operator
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
from repro.study import reproduce as rp
from repro.study.executors import Job, JobFailed, RayExecutor

ray = pytest.importorskip("ray")

# the chart structure of the scratch rule only (the previous rule's runs are test_reproduce's)
SETS = ["--set", "reproduce.train_sizes=[2, 4]", "--set", 'reproduce.structure_rules=["scratch"]']
GRID = ["--grid", "power.sigma_w=2,5"]
CELLS = ("000-sigma_w=2", "001-sigma_w=5")


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance with 2 CPUs for the module (every sweep below connects to it)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def _sweep(out, *extra, env=None):
    runner = CliRunner()
    args = ["sweep", "--config", "smoke", *SETS, *GRID, "--seeds", "2", "--out", str(out)]
    return runner.invoke(main, [*args, *extra], env=env)


def _metrics_without_times(m: dict) -> dict:
    return {k: v for k, v in m.items() if k != "elapsed_s"}


@pytest.fixture(scope="module")
def swept(local_ray, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    result = _sweep(out)
    assert result.exit_code == 0, result.output
    return out


def test_sweep_writes_sweep_json_and_a_folder_per_cell(swept):
    doc = json.loads((swept / "sweep.json").read_text())
    assert doc["grid"] == {"power.sigma_w": [2.0, 5.0]}
    assert doc["seeds"] == [0, 1]
    assert doc["executor"] == "ray"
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
        assert ev["executor"] == "ray" and ev["seeds"] == [0, 1]
        assert f"sigma_w = {cell['overrides']['power.sigma_w']!r}" in ev["config_toml"]
        assert not (folder / ".jobs.jsonl").exists()
        assert cell["headline"]["updates_from_scratch"]["mean"] is not None
    md = (swept / "SWEEP.md").read_text()
    assert "| paper |" in md and "## Best cell per metric" in md
    assert "## What the reproduction is sensitive to" in md and "**`power.sigma_w`**" in md
    assert (swept / "sweep_power.sigma_w.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_cell_equals_repro_reproduce_of_the_same_config(swept, tmp_path):
    config = load_config("smoke", (*SETS[1::2], "power.sigma_w=5"))
    metrics = rp.reproduce(
        config,
        2,
        tmp_path / "out",
        tmp_path / "rec",
        workers=2,
        executor="process",
        quiet=True,
        report=None,  # metrics.json only: the same metrics as the cell's report job's
    )
    cell = json.loads((swept / CELLS[1] / "metrics.json").read_text())
    assert _metrics_without_times(cell) == _metrics_without_times(metrics)
    assert metrics["elapsed_s"].keys() == cell["elapsed_s"].keys()


def test_an_existing_sweep_is_refused_without_resume_or_force(swept):
    before = (swept / "sweep.json").read_bytes()
    result = _sweep(swept)
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "already holds a sweep" in lines[0] and "--resume" in lines[0]
    assert (swept / "sweep.json").read_bytes() == before


def test_resume_recomputes_only_the_removed_cell(swept, tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(swept, out)
    kept = out / CELLS[0] / "recordings" / "evaluation.json"
    kept_mtime = kept.stat().st_mtime_ns
    removed = json.loads((out / CELLS[1] / "metrics.json").read_text())
    shutil.rmtree(out / CELLS[1])
    result = _sweep(out, "--resume")
    assert result.exit_code == 0, result.output
    assert "cell 000 (power.sigma_w=2) finished earlier, kept" in result.output
    ran = [line for line in result.output.splitlines() if line.startswith("  [")]
    assert ran and all("cell 001" in line for line in ran)
    assert kept.stat().st_mtime_ns == kept_mtime
    again = json.loads((out / CELLS[1] / "metrics.json").read_text())
    assert _metrics_without_times(again) == _metrics_without_times(removed)
    doc = json.loads((out / "sweep.json").read_text())
    assert [c["dir"] for c in doc["cells"]] == list(CELLS)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--grid", "power.sigma_x=1,2"], "sigma_x"),
        (["--grid", "power.sigma_w=1,-3"], "power.sigma_*"),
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
    result = _sweep(tmp_path / "out")
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "pip install 'repro[ray]'" in lines[0], lines
    assert "--executor process" in lines[0]


@pytest.mark.parametrize(
    ("fault", "reason"), [("raise", "fault injected"), ("exit", "worker process died")]
)
def test_a_failing_job_fails_the_sweep_with_one_line_naming_cell_and_seed(
    local_ray, tmp_path, fault, reason
):
    out = tmp_path / "out"
    env = {"REPRO_FAULT": f"{CELLS[1]}/test-s1:{fault}"}
    t0 = time.monotonic()
    result = _sweep(out, env=env)
    assert time.monotonic() - t0 < 120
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
    assert (out / CELLS[1] / ".jobs.jsonl").is_file()


def test_reproduce_on_ray_fails_with_one_line_naming_the_seed(local_ray, tmp_path):
    env = {"REPRO_FAULT": "evaluate-s0-plain-n2"}
    result = CliRunner().invoke(
        main,
        ["reproduce", "--config", "smoke", "--seeds", "1", "--out", str(tmp_path / "o")]
        + ["--recordings", str(tmp_path / "r"), "--executor", "ray", "--quiet"],
        env=env,
    )
    assert result.exit_code == 2
    # Ray's driver prints what its raylet reports, when it arrives, as "(raylet) ..." lines on
    # stdout: in this shared instance, the worker that the previous test's fault killed can be
    # reported during this run. Every other line is repro's.
    lines = [ln for ln in result.output.strip().splitlines() if "(raylet)" not in ln]
    assert len(lines) == 1, result.output
    assert "seed 0, evaluate (plain, n = 2) failed: RuntimeError: fault injected" in lines[0]


def test_ray_submits_no_job_after_a_failure_and_cancels_none(local_ray, tmp_path, monkeypatch):
    """The driver keeps two tasks per CPU submitted: when a job fails, the jobs behind them were
    never submitted, so nothing is cancelled (a cancel crossing a task's reply aborts Ray's
    driver) and the tasks submitted end on their own."""
    log = tmp_path / "started.txt"
    cancelled: list[object] = []
    monkeypatch.setattr(ray, "cancel", lambda ref, **kw: cancelled.append(ref))

    def job(key, fn, *args):
        return Job(key, f"job {key}", "test", fn, args, str(tmp_path))

    jobs = [
        job("slow", os.system, f"echo slow >> {log}; sleep 2"),
        job("bad", operator.truediv, 1, 0),
    ]
    jobs += [job(f"j{i}", os.system, f"echo j{i} >> {log}") for i in range(8)]
    with RayExecutor() as ex:  # the module's instance: 2 CPUs, so 4 tasks submitted
        assert ex.workers == 2 and ex.SUBMITTED_PER_CPU == 2
        with pytest.raises(JobFailed, match="job bad failed: ZeroDivisionError"):
            ex.run(jobs, lambda job, result: None)
    time.sleep(4)  # the slow job's 2 s, and time for any job submitted after the failure
    started = log.read_text().split()
    assert "slow" in started and set(started) <= {"slow", "j0", "j1"} and not cancelled
    ran = RayExecutor().__enter__()  # the instance is still usable: the same jobs, no fault
    try:
        ran.run([j for j in jobs if j.key != "bad"], lambda job, result: None)
    finally:
        ran.shutdown()
    assert sorted(log.read_text().split()) == sorted(
        [*started, "slow", *(f"j{i}" for i in range(8))]
    )


def test_a_killed_driver_loses_at_most_the_running_jobs(swept, tmp_path):
    """SIGKILL of the driver mid-sweep, then --resume: the finished jobs are not run again and
    the result equals an uninterrupted sweep's (process executor: no Ray start-up here)."""
    out = tmp_path / "out"
    args = [sys.executable, "-m", "repro.cli", "sweep", "--config", "smoke", *SETS]
    args += ["--grid", "power.sigma_w=2", "--seeds", "2", "--out", str(out)]
    args += ["--executor", "process", "--workers", "2"]
    env = {**os.environ, "MUJOCO_GL": "disable"}
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    journal = out / "000-sigma_w=2" / ".jobs.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if journal.is_file() and len(journal.read_text().splitlines()) >= 6:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = len(journal.read_text().splitlines()) - 1
    assert finished >= 5
    done = subprocess.run([*args, "--resume"], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert "jobs finished earlier, kept" in done.stderr
    ran = [line for line in done.stderr.splitlines() if line.startswith("  [")]
    total = len(rp.study_jobs(_study(tmp_path)))
    assert len(ran) <= total - finished
    whole = json.loads((swept / CELLS[0] / "metrics.json").read_text())  # uninterrupted, on Ray
    got = json.loads(Path(out / CELLS[0] / "metrics.json").read_text())
    assert _metrics_without_times(got) == _metrics_without_times(whole)


def _study(tmp_path):
    config = load_config("smoke", ("reproduce.train_sizes=[2, 4]",))
    return rp.prepare_study(config, 2, tmp_path / "x", tmp_path / "x" / "r")


def test_a_failed_report_job_is_named_and_resume_runs_only_the_report(swept, tmp_path):
    """A cell's report is a job of the executor: when it fails the sweep says so in one line,
    the cell's jobs stay finished, and --resume draws the report alone (process executor)."""
    out = tmp_path / "out"
    args = ["--grid", "power.sigma_w=2", "--executor", "process", "--workers", "2"]
    runner = CliRunner()
    base = ["sweep", "--config", "smoke", *SETS, "--seeds", "2", "--out", str(out), *args]
    failed = runner.invoke(main, base, env={"REPRO_FAULT": "*/report"})
    assert failed.exit_code == 2
    lines = failed.output.strip().splitlines()
    assert "cell 000 (power.sigma_w=2), report failed" in lines[-1]
    assert "fault injected" in lines[-1] and "--resume" in lines[-1]
    assert not (out / CELLS[0] / "metrics.json").exists()
    done = runner.invoke(main, [*base, "--resume"])
    assert done.exit_code == 0, done.output
    assert not [line for line in done.output.splitlines() if line.startswith("  [")]
    got = json.loads((out / CELLS[0] / "metrics.json").read_text())
    whole = json.loads((swept / CELLS[0] / "metrics.json").read_text())
    assert _metrics_without_times(got) == _metrics_without_times(whole)
    assert (out / CELLS[0] / "REPORT.md").is_file()
