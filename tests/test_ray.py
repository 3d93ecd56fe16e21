"""The executors on a local Ray instance (`local_ray` of tests/conftest.py, 2 CPUs): a failing
job is named, a failure submits nothing more and cancels nothing, and `repro reproduce` on Ray
fails with one line naming the seed. (The real sweep on Ray is tests/test_sweep.py's.)

Its own module, in the xdist group "local_ray": the instance is shut down once the module's
tests are done, before the worker runs any other module's (a pool started while Ray runs spawns
its workers instead of forking them).
"""

from __future__ import annotations

import operator
import os
import time

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.jobs.executors import Job, JobFailed, RayExecutor
from tests import sweep_stubs

ray = pytest.importorskip("ray")


@pytest.mark.integration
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


@pytest.mark.parametrize(("fault", "reason"), sweep_stubs.FAULTS)
def test_a_failing_job_is_named_on_ray(local_ray, tmp_path, monkeypatch, fault, reason):
    """As on the other executors (tests/test_sweep.py): the job is named, whether it raised or
    its worker died."""
    monkeypatch.setenv("REPRO_FAULT", f"j2:{fault}")
    sweep_stubs.a_failing_job_is_named(RayExecutor(), tmp_path, reason)


@pytest.mark.integration
def test_reproduce_on_ray_fails_with_one_line_naming_the_seed(local_ray, tmp_path):
    """The study's first job fails: the run stops there, with one line naming its seed."""
    env = {"REPRO_FAULT": "train-s0"}
    result = CliRunner().invoke(
        main,
        ["reproduce", "--config", "smoke", "--seeds", "1", "--out", str(tmp_path / "o")]
        + ["--recordings", str(tmp_path / "r"), "--executor", "ray", "--quiet"],
        env=env,
    )
    assert result.exit_code == 2
    # Ray's driver prints what its raylet reports, when it arrives, as "(raylet) ..." lines on
    # stdout: in this shared instance, the worker that an earlier test's fault killed can be
    # reported during this run. Every other line is repro's.
    lines = [ln for ln in result.output.strip().splitlines() if "(raylet)" not in ln]
    assert len(lines) == 1, result.output
    assert "seed 0, train (" in lines[0]
    assert "failed: RuntimeError: fault injected" in lines[0]
