"""The executors' follow-up jobs (repro.study.executors): a job that an `on_done` callback
returns runs after the jobs it needs, before the jobs not started yet, with the files it reads
(the sweep's cell reports run this way; tests/test_sweep.py checks them on Ray)."""

from __future__ import annotations

from pathlib import Path

import pytest

from repro.study.executors import FileRef, InlineExecutor, Job, JobFailed, ProcessExecutor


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
