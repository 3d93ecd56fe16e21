"""The executors' follow-up jobs (repro.jobs.executors): a job that an `on_done` callback
returns runs after the jobs it needs, before the jobs not started yet, with the files it reads
(the sweep's cell reports run this way; tests/test_sweep.py checks them on Ray)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from repro.jobs.executors import FileRef, InlineExecutor, Job, JobFailed, ProcessExecutor


def write_text(path: str, text: str) -> str:
    Path(path).write_text(text)
    return text


def join_files(*paths: str) -> str:
    return "+".join(Path(p).read_text() for p in paths)


def _jobs(folder: Path) -> list[Job]:
    def job(key, fn, args, needs=(), inputs=(), outputs=()):
        return Job(key, f"job {key}", "test", fn, args, str(folder), needs, inputs, outputs)

    return [
        job("a", write_text, (FileRef("a.txt"), "A"), outputs=("a.txt",)),
        job("b", join_files, (FileRef("a.txt"),), needs=("a",), inputs=("a.txt",)),
        job("c", write_text, (FileRef("c.txt"), "C"), outputs=("c.txt",)),
        job("d", write_text, (FileRef("d.txt"), "D"), outputs=("d.txt",)),
    ]


def _follow_up(folder: Path, key: str) -> Job:
    return Job(
        key,
        f"job {key}",
        "report",
        join_files,
        (FileRef("a.txt"), FileRef("c.txt")),
        str(folder),
        (),
        ("a.txt", "c.txt"),
        (),
    )


@pytest.mark.parametrize("make", [InlineExecutor, lambda: ProcessExecutor(1)])
def test_a_follow_up_runs_next_with_its_files(tmp_path, make):
    order: list[tuple[str, object]] = []

    def on_done(job, result):
        order.append((job.key, result.value))
        if job.key == "c":  # c's follow-up reads a.txt and c.txt, both written by then
            return [_follow_up(tmp_path, "c-report")]
        return None

    with make() as ex:
        ex.run(_jobs(tmp_path), on_done)
    keys = [k for k, _ in order]
    assert sorted(keys) == ["a", "b", "c", "c-report", "d"]
    assert dict(order)["c-report"] == "A+C" and dict(order)["b"] == "A"
    # one worker: the follow-up runs before d, which had not started when c finished
    assert keys.index("c-report") == keys.index("c") + 1 < keys.index("d")


def test_a_follow_up_that_fails_is_named_and_a_repeated_key_refused(tmp_path):
    def failing(job, result):
        if job.key == "d":
            bad = _follow_up(tmp_path, "d-report")
            return [Job(**{**vars(bad), "inputs": ("missing.txt",), "args": ("/nonexistent",)})]
        return None

    with ProcessExecutor(2) as ex, pytest.raises(JobFailed, match="job d-report failed"):
        ex.run(_jobs(tmp_path), failing)

    with InlineExecutor() as ex, pytest.raises(ValueError, match="two jobs named a"):
        ex.run(_jobs(tmp_path), lambda job, result: [_follow_up(tmp_path, "a")])


def test_pool_workers_give_the_inline_results_and_start_once(tmp_path):
    """The pool's workers (forked on Linux: `worker_context`) compute what this process does;
    a pool is started once (entering `with` starts it; a second start is refused)."""
    import threading

    from repro.core.config import load_config
    from repro.jobs.executors import worker_context
    from repro.study.jobs import scratch_updates_job

    cfg = load_config("smoke")
    jobs = [
        Job(f"s{s}", f"seed {s}", "test", scratch_updates_job, (cfg, s), str(tmp_path), (), (), ())
        for s in (0, 1)
    ]
    got = {}
    for make in (InlineExecutor, lambda: ProcessExecutor(2)):
        values: dict[str, object] = {}
        with make() as ex:
            ex.run(jobs, lambda job, result, v=values: v.update({job.key: result.value}))
            if isinstance(ex, ProcessExecutor):
                with pytest.raises(RuntimeError, match="already started"):
                    ex.start()
        got[make] = values
    inline, pool = got.values()
    assert inline == pool and len(inline["s0"]) == cfg.reproduce.n_test_tasks
    if sys.platform == "linux" and threading.active_count() == 1:
        assert worker_context().get_start_method() == "fork"
    done = threading.Event()
    t = threading.Thread(target=done.wait)
    t.start()
    try:
        assert worker_context().get_start_method() == "spawn"  # another thread runs: spawn
    finally:
        done.set()
        t.join()


@pytest.mark.integration
@pytest.mark.skipif(
    sys.platform != "linux", reason="reads /proc; the parent-death signal is Linux's"
)
def test_pool_workers_die_with_a_killed_driver():
    """SIGKILL of the driver takes its pool's workers with it (forked workers hold copies of the
    pool's pipes and would otherwise wait for jobs forever)."""
    import signal
    import subprocess

    from tests import processes

    code = (
        "import time\n"
        "from repro.jobs.executors import ProcessExecutor\n"
        "ex = ProcessExecutor(2).__enter__()\n"
        "print(' '.join(str(p) for p in ex._pool._processes), flush=True)\n"
        "time.sleep(120)\n"
    )
    driver = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert driver.stdout is not None
    pids = [int(p) for p in driver.stdout.readline().split()]
    assert len(pids) == 2
    driver.send_signal(signal.SIGKILL)
    driver.wait()

    left = processes.kill_left(lambda: {p: "pool worker" for p in pids if processes.alive(p)}, 10)
    assert not left, f"workers {sorted(left)} outlived the driver"
