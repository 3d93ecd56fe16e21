"""The executors on a local Ray instance (`local_ray` of tests/conftest.py, 2 CPUs, started
where a dead session's address is still on file): it starts despite that address and listens
on the loopback interface only; a failing job is named, a job whose worker dies is retried
before it fails the run, no job starts after a failure and nothing is cancelled, a follow-up
reads its files, and `repro reproduce` on Ray fails with one line naming the seed. (The real
sweep on Ray, on a cluster that loses a node, is tests/test_ray_cluster.py's.)

One instance for the module, in the xdist group "local_ray": it is shut down once the
module's tests are done, before the worker runs any other module's (a pool started while Ray
runs spawns its workers instead of forking them). The executor that started it runs every
test's jobs, each test a run of its own: another executor would start a gate of its own, one
more Ray worker process (`repro reproduce` on Ray, below, starts one, as a user's does).
"""

from __future__ import annotations

import operator
import os
import time

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.jobs.executors import FileRef, Job, JobFailed
from tests import ray_sockets, sweep_stubs

ray = pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")


def test_a_local_instance_starts_despite_a_dead_sessions_address(local_ray):
    # start() ran its warm-up task on the new instance, whose one node is this machine's loopback
    assert local_ray.workers == 2 and ray.is_initialized()
    assert [n["NodeManagerAddress"] for n in ray.nodes() if n["Alive"]] == ["127.0.0.1"]


def test_a_local_instance_listens_on_loopback_only(local_ray):
    sockets = ray_sockets.of_this_process()
    names = {name for name, _, _ in sockets}
    assert {"gcs_server", "raylet"} <= names, sockets  # the instance's processes were found
    exposed = sorted(s for s in sockets if not ray_sockets.is_loopback(s[1]))
    assert exposed == [], exposed


def test_the_workers_of_a_local_instance_have_the_drivers_environment(local_ray, tmp_path):
    """No runtime environment carries MUJOCO_GL to the workers (each worker would then start
    through Ray's runtime-env agent): a local instance's raylet inherits it from the driver,
    which set it before the instance started (tests/conftest.py), and its workers from the
    raylet."""
    assert os.environ["MUJOCO_GL"] == "disable"
    jobs = [
        Job(f"env{i}", "job env", "test", os.getenv, ("MUJOCO_GL",), str(tmp_path))
        for i in range(4)
    ]
    seen: list[object] = []
    local_ray.run(jobs, lambda job, result: seen.append(result.value))
    assert seen == ["disable"] * 4


def test_a_job_whose_worker_dies_is_retried_then_fails_in_one_line(
    local_ray, tmp_path, monkeypatch
):
    """Two tries: the module's executor allows one retry (each try of a job whose worker dies
    starts a worker), not `RayExecutor.MAX_RETRIES`."""
    job = Job("j", "cell 000, seed 0, test", "test", operator.add, (1, 2), str(tmp_path))
    monkeypatch.setenv("REPRO_FAULT", "j:exit")
    assert local_ray.MAX_RETRIES == 1
    with pytest.raises(JobFailed) as failed:
        local_ray.run([job], lambda *_: None)
    message = str(failed.value)
    assert message.startswith("cell 000, seed 0, test failed: its worker process died")
    assert "on the last of its 2 tries" in message and "\n" not in message


@pytest.mark.integration
def test_ray_starts_no_job_after_a_failure_and_cancels_none(local_ray, tmp_path, monkeypatch):
    """Every job is submitted at once; the job that raises closes the run's gate before its
    worker takes another task, so none of the jobs still queued starts (those waiting for a
    CPU, and those Ray holds until the slow job's result exists), and nothing is cancelled (a
    cancel crossing a task's reply aborts Ray's driver). The same executor runs them in its
    next run: a failed run closes its own gate, not the next one's."""
    log, done = tmp_path / "started.txt", tmp_path / "slow-done"
    cancelled: list[object] = []
    monkeypatch.setattr(ray, "cancel", lambda ref, **kw: cancelled.append(ref))

    def job(key, fn, *args, needs=()):
        return Job(key, f"job {key}", "test", fn, args, str(tmp_path), needs)

    jobs = [
        job("bad", operator.truediv, 1, 0),
        job("slow", os.system, f"echo slow >> {log}; sleep 1; touch {done}"),
    ]
    jobs += [job(f"j{i}", os.system, f"echo j{i} >> {log}") for i in range(4)]
    jobs += [job(f"k{i}", os.system, f"echo k{i} >> {log}", needs=("slow",)) for i in range(4)]
    assert local_ray.workers == 2
    with pytest.raises(JobFailed, match="job bad failed: ZeroDivisionError"):
        local_ray.run(jobs, lambda job, result: None)
    # time for any job started after the failure to write its line; if the slow job started,
    # its end too (the jobs that need it would start then), and that time again
    time.sleep(0.5)
    if log.exists() and "slow" in log.read_text().split():
        deadline = time.monotonic() + 60
        while not done.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
    started = log.read_text().split() if log.exists() else []
    assert set(started) <= {"slow"} and not cancelled, started
    local_ray.run([j for j in jobs if j.key != "bad"], lambda job, result: None)
    assert sorted(log.read_text().split()) == sorted(
        [*started, "slow", *(f"j{i}" for i in range(4)), *(f"k{i}" for i in range(4))]
    )


@pytest.mark.integration
def test_a_follow_up_on_ray_reads_its_files_from_the_drivers_disk(local_ray, tmp_path):
    """A job an `on_done` callback returns runs as a task of its own, with the files it reads
    (written by the driver as the jobs it follows finished), and its result reaches `on_done`;
    a job needing another gets that job's files through Ray's object store."""

    def job(key, fn, args, needs=(), inputs=(), outputs=()):
        return Job(key, f"job {key}", "test", fn, args, str(tmp_path), needs, inputs, outputs)

    jobs = [
        job("a", sweep_stubs.write_text, (FileRef("a.txt"), "A"), outputs=("a.txt",)),
        job("b", sweep_stubs.join_files, (FileRef("a.txt"),), needs=("a",), inputs=("a.txt",)),
        job("c", sweep_stubs.write_text, (FileRef("c.txt"), "C"), outputs=("c.txt",)),
    ]
    report = job("report", sweep_stubs.join_files, (FileRef("a.txt"), FileRef("c.txt")))
    report = Job(**{**vars(report), "inputs": ("a.txt", "c.txt")})
    values: dict[str, object] = {}
    returned: list[Job] = []

    def on_done(done, result):
        values[done.key] = result.value
        if returned or not {"a", "c"} <= values.keys():
            return None
        returned.append(report)
        return returned

    local_ray.run(jobs, on_done)
    assert values == {"a": "A", "b": "A", "c": "C", "report": "A+C"}
    assert (tmp_path / "a.txt").read_text() == "A" and (tmp_path / "c.txt").read_text() == "C"


@pytest.mark.parametrize(("fault", "reason"), sweep_stubs.FAULTS)
def test_a_failing_job_is_named_on_ray(local_ray, tmp_path, monkeypatch, fault, reason):
    """As on the other executors (tests/test_sweep.py): the job is named, whether it raised or
    its worker died (two tries: the retries are checked above)."""
    monkeypatch.setenv("REPRO_FAULT", f"j2:{fault}")
    sweep_stubs.a_failing_job_is_named(local_ray, tmp_path, reason)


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
