"""Issue 12: no command loses a file, every failure is one clear line, every input is bounded.

One test per class of failure, at the command line: in-process with CliRunner where that is
enough, real processes for locks, signals and resource limits.
"""

import errno
import json
import os
import queue
import resource
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main

REPRO = str(Path(sys.executable).parent / "repro")
SMOKE = ["--config", "smoke", "--set", "experiment.n_tasks=6"]
# a run whose tasks take long enough (every task runs to max_updates) to be caught mid-way
SLOW = ["--config", "smoke", "--set", "experiment.threshold=0.0001", "--set"]


def slow_run(n_tasks: int) -> list[str]:
    return [*SLOW, f"experiment.n_tasks={n_tasks}"]


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


@pytest.fixture(scope="module")
def smoke(smoke_recording, smoke_skill):
    """A complete 6-task recording (`SMOKE`, seed 0) and a skill fitted on it (the shared ones of
    tests/conftest.py: never modified by the tests)."""
    return smoke_recording, smoke_skill


def one_line_error(result, pattern: str, code: int = 2) -> str:
    """The result failed with `code` and one line starting with error: that contains pattern."""
    assert result.exit_code == code, (result.exit_code, result.output)
    text = result.output if hasattr(result, "output") else result
    lines = [line for line in text.strip().splitlines() if line]
    errors = [line for line in lines if line.startswith("error:")]
    assert len(errors) == 1 and errors[0] == lines[-1], lines
    assert pattern in errors[0], errors[0]
    assert "Traceback" not in text
    return errors[0]


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*") if ".tmp" in p.name)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": "disable", "PYTHONDONTWRITEBYTECODE": "1"}


class Lines:
    """The stderr lines of a running process, read by a thread (never blocks the test)."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self.lines, self._q = proc, [], queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stderr:
            self._q.put(line)
        self._q.put(None)

    def wait_for(self, text: str, timeout: float = 180.0) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            left = deadline - time.monotonic()
            assert left > 0, f"no {text!r} on stderr: {self.lines}"
            try:
                line = self._q.get(timeout=left)
            except queue.Empty:
                continue
            assert line is not None, f"process ended before {text!r}: {self.lines}"
            self.lines.append(line)

    def rest(self, timeout: float = 60.0) -> str:
        self.proc.wait(timeout=timeout)
        while True:
            line = self._q.get(timeout=timeout)
            if line is None:
                return "".join(self.lines)
            self.lines.append(line)


def _default_sigint() -> None:
    # A shell starts background jobs with SIGINT ignored, and exec keeps an ignored signal
    # ignored: without this, a suite run in the background (`make test &`) would send its
    # Ctrl-C to processes that cannot receive it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(args, cwd, **kwargs) -> subprocess.Popen:
    kwargs.setdefault("preexec_fn", _default_sigint)
    return subprocess.Popen(
        [REPRO, *args],
        cwd=cwd,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def errors_of(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error:")]


# -- files are never destroyed by accident -----------------------------------------------------


def _writers(smoke, d: Path):
    rec_path, skill = smoke
    x = d / "existing"
    return {
        "run": (["run", *SMOKE, "--out", str(x)], x),
        "inspect --recover": (["inspect", str(rec_path), "--recover", str(x)], x),
        "fit": (["fit", str(rec_path), "--out", str(x)], x),
        "fit (its .json)": (
            ["fit", str(rec_path), "--out", str(d / "new.skops")],
            d / "new.skops.json",
        ),
        "view --out": (["view", str(rec_path), "--out", str(x)], x),
        "verify --keep": (["verify", str(rec_path), "--keep", str(x)], x),
        "view --screenshot": (
            ["view", str(rec_path), "--out", str(d / "new.rrd"), "--screenshot", str(x)],
            x,
        ),
        "report": (["report", str(d), "--out", str(d / "rep")], d / "rep" / "REPORT.md"),
        "reproduce": (
            [
                "reproduce",
                *SMOKE,
                "--seeds",
                "1",
                "--out",
                str(d / "rep"),
                "--recordings",
                str(d / "recs"),
            ],
            d / "rep" / "metrics.json",
        ),
        "ablation": (
            [
                "ablation",
                *SMOKE,
                "--seeds",
                "1",
                "--out",
                str(d / "abl"),
                "--recordings",
                str(d / "abl-recs"),
            ],
            d / "abl" / "ablation.json",
        ),
    }


WRITERS = [
    "run",
    "inspect --recover",
    "fit",
    "fit (its .json)",
    "view --out",
    "verify --keep",
    "view --screenshot",
    "report",
    "reproduce",
    "ablation",
]


@pytest.mark.parametrize("command", WRITERS)
def test_every_writing_command_refuses_an_existing_output(runner, smoke, tmp_path, command):
    args, existing = _writers(smoke, tmp_path)[command]
    existing.parent.mkdir(parents=True, exist_ok=True)
    existing.write_bytes(b"precious")
    before = snapshot(tmp_path)
    one_line_error(runner.invoke(main, args), "--force")
    assert snapshot(tmp_path) == before  # nothing replaced, nothing created
    assert temporaries(tmp_path) == []


@pytest.mark.parametrize(
    "command",
    [
        "view --out",
        "view --skill",
        "view --screenshot",
        "fit",
        "inspect --recover",
        "run",
        "verify --keep",
    ],
)
def test_no_command_writes_over_its_own_input_even_with_force(runner, smoke, tmp_path, command):
    rec_path, skill = (tmp_path / "in.mcap", tmp_path / "in.skops")
    shutil.copy(smoke[0], rec_path)
    shutil.copy(smoke[1], skill)
    args = {
        "view --out": ["view", str(rec_path), "--out", str(rec_path)],
        "view --skill": ["view", str(rec_path), "--skill", str(skill), "--out", str(skill)],
        "view --screenshot": [
            "view",
            str(rec_path),
            "--out",
            str(tmp_path / "v.rrd"),
            "--screenshot",
            str(rec_path),
        ],
        "fit": ["fit", str(rec_path), "--out", str(rec_path)],
        "inspect --recover": ["inspect", str(rec_path), "--recover", str(rec_path)],
        "verify --keep": ["verify", str(rec_path), "--keep", str(rec_path)],
        "run": ["run", "--config", str(tmp_path / "in.toml"), "--out", str(tmp_path / "in.toml")],
    }[command]
    (tmp_path / "in.toml").write_text("[experiment]\nn_tasks = 2\n")
    before = snapshot(tmp_path)
    message = one_line_error(runner.invoke(main, [*args, "--force"]), "in.")
    assert "input" in message or "source" in message
    assert snapshot(tmp_path) == before


def _fail_on_third_task(monkeypatch, exc):
    from repro.runs import run as experiment

    original, calls = experiment.TaskRecorder.finish, []

    def finish(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise exc
        return original(self, *args, **kwargs)

    monkeypatch.setattr(experiment.TaskRecorder, "finish", finish)


def _fail_while_writing(monkeypatch, module, name, exc):
    """Replaces module.name by a function that writes some bytes into its output, then fails."""

    def broken(*args, **kwargs):
        for a in args:
            if isinstance(a, str | os.PathLike) and ".tmp" in str(a):
                Path(a).write_bytes(b"half a file")
        raise exc

    monkeypatch.setattr(module, name, broken)


DISK_FULL = OSError(errno.ENOSPC, "No space left on device", "somewhere")


@pytest.mark.parametrize("command", ["run --force", "run --resume", "fit", "view", "recover"])
def test_force_replaces_atomically_under_an_injected_failure(
    runner, smoke, tmp_path, monkeypatch, command
):
    from repro.present.view import write as view  # where write_view looks up its parts
    from repro.skill import estimator as skill

    out = tmp_path / "good"
    if command.startswith("run"):
        shutil.copy(smoke[0], out)
        args = ["run", *SMOKE, "--out", str(out), "--quiet"]
        if command == "run --resume":
            # an interrupted file with a completed task (one without any starts afresh):
            # resume fails on its 3rd new task, the original must stay
            data = smoke[0].read_bytes()
            out.write_bytes(data[: len(data) * 2 // 3])
            assert rec.summarize(out)["tasks"] >= 1
            args.append("--resume")
        else:
            args.append("--force")
        _fail_on_third_task(monkeypatch, DISK_FULL)
    elif command == "fit":
        out.write_bytes(smoke[1].read_bytes())
        args = ["fit", str(smoke[0]), "--out", str(out), "--force"]
        _fail_while_writing(monkeypatch, skill, "save_skill", DISK_FULL)
    elif command == "view":
        out.write_bytes(b"an older view")
        args = ["view", str(smoke[0]), "--out", str(out), "--force"]
        monkeypatch.setattr(view, "log_progress", lambda *a: (_ for _ in ()).throw(DISK_FULL))
    else:
        out.write_bytes(b"an older recovery")
        args = ["inspect", str(smoke[0]), "--recover", str(out), "--force"]
        monkeypatch.setattr(
            rec.RecordingWriter, "copy_from", lambda *a, **k: (_ for _ in ()).throw(DISK_FULL)
        )
    before = out.read_bytes()
    one_line_error(runner.invoke(main, args), "No space left on device")
    assert out.read_bytes() == before, "the old file was changed"
    assert temporaries(tmp_path) == []
    assert not (tmp_path / "good.json").exists()


@pytest.mark.integration
def test_ctrl_c_during_run_force_keeps_the_old_file(runner, smoke, tmp_path, monkeypatch):
    out = tmp_path / "good.mcap"
    shutil.copy(smoke[0], out)
    _fail_on_third_task(monkeypatch, KeyboardInterrupt())
    result = runner.invoke(main, ["run", *SMOKE, "--out", str(out), "--force", "--quiet"])
    one_line_error(result, "is unchanged", code=130)
    assert out.read_bytes() == smoke[0].read_bytes()
    assert temporaries(tmp_path) == []


def _refused_while_running(args, running, out):
    """``repro run ARGS`` in this process, while the process `running` holds `out`: refused."""
    b = CliRunner().invoke(main, ["run", *args])
    assert running.poll() is None, f"the first process ended ({running.returncode}) first"
    assert b.exit_code == 2, (b.exit_code, b.output)
    assert errors_of(b.stderr) == [
        f"error: {out} is in use by another repro process; wait for it to finish"
    ], b.stderr


def _interrupt(proc, lines) -> str:
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=120)
    stderr = lines.rest()
    assert code == 130, (code, stderr)
    return stderr


@pytest.mark.integration
def test_a_lock_held_across_two_real_processes(tmp_path):
    out = tmp_path / "run.mcap"
    args = [*slow_run(1000), "--out", str(out)]
    procs = []
    try:
        a = start(["run", *args], tmp_path)
        procs.append(a)
        a_err = Lines(a)
        a_err.wait_for("; task 0 (")
        _refused_while_running([*args, "--force"], a, out)
        _interrupt(a, a_err)
        before = rec.summarize(out)["tasks"]
        assert before >= 1
        # two resumes of the same file at once: the second fails at once, the first goes on
        a = start(["run", *args, "--resume"], tmp_path)
        procs.append(a)
        a_err = Lines(a)
        a_err.wait_for(f"; task {before} (")
        _refused_while_running([*args, "--resume"], a, out)
        assert "Traceback" not in _interrupt(a, a_err)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    s = rec.summarize(out)
    assert s["status"] == "truncated" and s["tasks"] > before, s  # the resume's tasks were kept
    assert temporaries(tmp_path) == []


@pytest.mark.integration
def test_sigint_of_a_real_run_then_resume_reaches_the_uninterrupted_digest(runner, tmp_path):
    args = slow_run(8)
    ref = tmp_path / "ref.mcap"
    assert runner.invoke(main, ["run", *args, "--out", str(ref), "--quiet"]).exit_code == 0
    out = tmp_path / "run.mcap"
    proc = start(["run", *args, "--out", str(out)], tmp_path)
    lines = Lines(proc)
    try:
        lines.wait_for("; task 1 (")
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    stderr = lines.rest()
    assert code == 130, stderr
    assert "Traceback" not in stderr
    errors = errors_of(stderr)
    assert len(errors) == 1 and "--resume" in errors[0], stderr
    interrupted = rec.summarize(out)
    assert interrupted["status"] == "truncated" and 2 <= interrupted["tasks"] < 8
    result = runner.invoke(main, ["run", *args, "--out", str(out), "--resume", "--quiet"])
    assert result.exit_code == 0, result.output
    assert rec.message_digest(out) == rec.message_digest(ref)
    assert temporaries(tmp_path) == []


def _file_size_limit(limit: int):
    def preexec():  # SIGXFSZ is left at its default: repro itself must ignore it
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return preexec


@pytest.mark.integration
def test_disk_full_through_a_file_size_limit(smoke, tmp_path):
    good = tmp_path / "good.mcap"
    shutil.copy(smoke[0], good)
    limit = good.stat().st_size * 3 // 4  # room for its first task (over half the file), not all
    assert good.stat().st_size > limit
    run = [REPRO, "run", *SMOKE, "--quiet"]
    kw = dict(cwd=tmp_path, env=env(), capture_output=True, text=True, timeout=120)
    # --force over a complete recording: the old file survives
    p = subprocess.run(
        [*run, "--out", str(good), "--force"], preexec_fn=_file_size_limit(limit), **kw
    )
    assert p.returncode == 2, p.stderr
    assert errors_of(p.stderr) == [line for line in p.stderr.splitlines() if line], p.stderr
    assert "File too large" in p.stderr and str(good) in p.stderr and "unchanged" in p.stderr
    assert good.read_bytes() == smoke[0].read_bytes()
    assert temporaries(tmp_path) == []
    # a new recording keeps its completed tasks and says how to continue
    new = tmp_path / "new.mcap"
    p = subprocess.run([*run, "--out", str(new)], preexec_fn=_file_size_limit(limit), **kw)
    assert p.returncode == 2 and len(errors_of(p.stderr)) == 1, p.stderr
    assert "File too large" in p.stderr and "--resume" in p.stderr
    kept = rec.summarize(new)
    assert kept["status"] == "truncated" and kept["tasks"] >= 1
    result = CliRunner().invoke(main, ["run", *SMOKE, "--out", str(new), "--resume", "--quiet"])
    assert result.exit_code == 0, result.output
    assert rec.message_digest(new) == rec.message_digest(smoke[0])
    # a skill file: nothing half-written blocks the next attempt
    skill = tmp_path / "s.skops"
    fit = [REPRO, "fit", str(smoke[0]), "--out", str(skill)]
    p = subprocess.run(fit, preexec_fn=_file_size_limit(4000), **kw)
    assert p.returncode == 2 and len(errors_of(p.stderr)) == 1, p.stderr
    assert "File too large" in p.stderr
    assert not skill.exists() and not Path(str(skill) + ".json").exists()
    assert temporaries(tmp_path) == []
    assert CliRunner().invoke(main, fit[1:]).exit_code == 0


# -- every failure is one line ----------------------------------------------------------------


def _blocked_outputs(smoke, blocker: Path):
    rec_path, skill = smoke
    x = str(blocker / "x")
    return {
        "run": ["run", *SMOKE, "--out", x + ".mcap"],
        "inspect --recover": ["inspect", str(rec_path), "--recover", x + ".mcap"],
        "fit": ["fit", str(rec_path), "--out", x + ".skops"],
        "view": ["view", str(rec_path), "--out", x + ".rrd"],
        "view --screenshot": [
            "view",
            str(rec_path),
            "--out",
            str(blocker.parent / "v.rrd"),
            "--screenshot",
            x,
        ],
        "reproduce --out": ["reproduce", *SMOKE, "--seeds", "1", "--out", x],
        "reproduce --recordings": [
            "reproduce",
            *SMOKE,
            "--seeds",
            "1",
            "--out",
            str(blocker.parent / "r"),
            "--recordings",
            x,
        ],
        "report": ["report", str(blocker.parent), "--out", x],
    }


@pytest.mark.parametrize(
    "command",
    [
        "run",
        "inspect --recover",
        "fit",
        "view",
        "view --screenshot",
        "reproduce --out",
        "reproduce --recordings",
        "report",
    ],
)
def test_an_output_under_a_regular_file_is_one_line(runner, smoke, tmp_path, command):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    t0 = time.monotonic()
    one_line_error(
        runner.invoke(main, _blocked_outputs(smoke, blocker)[command]), "Not a directory"
    )
    assert time.monotonic() - t0 < 20  # refused before any learning
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


@pytest.mark.parametrize("command", ["run", "fit", "view", "inspect --recover"])
def test_a_directory_or_a_name_too_long_is_one_line(runner, smoke, tmp_path, command):
    rec_path = str(smoke[0])
    base = {
        "run": ["run", *SMOKE, "--out"],
        "fit": ["fit", rec_path, "--out"],
        "view": ["view", rec_path, "--out"],
        "inspect --recover": ["inspect", rec_path, "--recover"],
    }[command]
    folder = tmp_path / "a-folder"
    folder.mkdir()
    result = runner.invoke(main, [*base, str(folder), "--force"])
    assert result.exit_code == 2 and "directory" in one_line_error(result, str(folder))
    one_line_error(runner.invoke(main, [*base, str(tmp_path / ("n" * 300))]), "name too long")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-folder"]


def test_permission_denied_is_one_line(runner, smoke, tmp_path, monkeypatch):
    config = tmp_path / "mine.toml"
    config.write_text("[experiment]\nn_tasks = 2\n")
    ro = tmp_path / "read-only"
    ro.mkdir()
    if os.geteuid() == 0:
        # root reads and writes everything: inject what the kernel would answer a user
        real_read, real_mkstemp = Path.read_text, __import__("tempfile").mkstemp

        def read_text(self, *a, **k):
            if self.name == "mine.toml":
                raise PermissionError(errno.EACCES, "Permission denied", str(self))
            return real_read(self, *a, **k)

        def mkstemp(*a, dir=None, **k):
            if dir is not None and Path(dir).resolve() == ro.resolve():
                raise PermissionError(errno.EACCES, "Permission denied", str(dir))
            return real_mkstemp(*a, dir=dir, **k)

        monkeypatch.setattr(Path, "read_text", read_text)
        monkeypatch.setattr("tempfile.mkstemp", mkstemp)
    else:
        config.chmod(0)
        ro.chmod(0o500)
    try:
        one_line_error(
            runner.invoke(main, ["run", "--config", str(config), "--out", str(tmp_path / "x")]),
            f"{config}: Permission denied",
        )
        for args in (
            ["run", *SMOKE, "--out", str(ro / "x.mcap")],
            ["fit", str(smoke[0]), "--out", str(ro / "s.skops")],
            ["view", str(smoke[0]), "--out", str(ro / "v.rrd")],
            ["reproduce", *SMOKE, "--out", str(ro)],
        ):
            one_line_error(runner.invoke(main, args), "Permission denied")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_inspect_json_exits_nonzero_on_damaged_and_foreign_files(runner, smoke, tmp_path):
    from mcap.writer import Writer

    data = smoke[0].read_bytes()
    good = runner.invoke(main, ["inspect", str(smoke[0]), "--json"])
    assert good.exit_code == 0 and json.loads(good.output)["status"] == "complete"
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(
        data[: len(data) // 2] + bytes([data[len(data) // 2] ^ 0xFF]) + data[len(data) // 2 + 1 :]
    )
    for args in (["--json"], []):
        result = runner.invoke(main, ["inspect", str(damaged), *args])
        assert result.exit_code == 2, result.output
    assert (
        json.loads(runner.invoke(main, ["inspect", str(damaged), "--json"]).output)["status"]
        == "damaged"
    )
    headless = tmp_path / "headless.mcap"  # cut before /run/info: nothing readable
    headless.write_bytes(data[:200])
    assert runner.invoke(main, ["inspect", str(headless), "--json"]).exit_code == 2
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="another-tool 1.0")
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/pose", "json", sid)
        w.add_message(cid, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    for args in (["--json"], []):
        message = one_line_error(
            runner.invoke(main, ["inspect", str(foreign), *args]), "not a repro recording"
        )
        assert "damaged" not in message and "another-tool" in message


# -- every input bounded ----------------------------------------------------------------------


def test_inspect_refuses_a_huge_file_without_reading_it(runner, tmp_path):
    huge = tmp_path / "huge.mcap"
    with open(huge, "wb") as f:
        f.write(b"\x89MCAP0\r\n")
        f.truncate(3 << 30)  # sparse: 3 GiB that take no disk space
    tracemalloc.start()
    try:
        result = runner.invoke(main, ["inspect", str(huge)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    one_line_error(result, "3.0 GiB is more than the 2 GiB")
    assert peak < 50 << 20


@pytest.mark.parametrize(
    "override,allowed",
    [
        ("experiment.n_tasks=1000000000", "[1, 10000]"),
        ("power.rollouts_per_update=1000000000", "[2, 1000]"),
        ("recording.traj_stride=100000000000000000000", "[1, 1000]"),
        ("power.sigma_w=1e308", "[0, 1000]"),
        ("policy.g0=1e308", "[-10, 10] rad"),
        ("experiment.max_updates=1000000000", "[0, 10000]"),
    ],
)
def test_absurd_sizes_are_refused_before_anything_is_allocated(runner, tmp_path, override, allowed):
    out = tmp_path / "x.mcap"
    tracemalloc.start()
    try:
        result = runner.invoke(
            main, ["run", "--config", "smoke", "--set", override, "--out", str(out)]
        )
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    one_line_error(result, f"must be in {allowed}")
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert peak < 50 << 20


@pytest.mark.parametrize(
    "args,pattern",
    [
        (["bench", "--seconds", "nan"], "--seconds"),
        (["bench", "--seconds", "-1"], "--seconds"),
        (["bench", "--seconds", "inf"], "--seconds"),
        (["bench", "--pairs", "0"], "--pairs"),
        (["run", "--seed", "-1"], "--seed"),
        (["run", "--seed", str(2**64)], "--seed"),
        (["fit", "x.mcap", "--n-neighbors", "0"], "--n-neighbors"),
        (["fit", "x.mcap", "--max-tasks", "1"], "--max-tasks"),
        (["fit", "x.mcap", "--max-per-task", "0"], "--max-per-task"),
        (["reproduce", "--seeds", "0"], "--seeds"),
        (["reproduce", "--workers", "0"], "--workers"),
        (["reproduce", "--workers", "100000"], "--workers"),
        (["predict", "x.skops", "--target", "nan", "1"], "target"),
        (["view", "x.mcap", "--task", "-1"], "--task"),
    ],
)
def test_every_numeric_option_is_bounded(runner, tmp_path, monkeypatch, args, pattern):
    monkeypatch.chdir(tmp_path)
    for name in ("x.mcap", "x.skops"):
        Path(name).write_bytes(b"")
    t0 = time.monotonic()
    one_line_error(runner.invoke(main, args), pattern)
    assert time.monotonic() - t0 < 20  # refused at once, nothing ran
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap", "x.skops"]


def test_fit_warns_on_an_incomplete_recording_and_refuses_one_given_twice(runner, smoke, tmp_path):
    data = smoke[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    assert 2 <= rec.summarize(cut)["tasks"] < 6
    result = runner.invoke(main, ["fit", str(cut), "--out", str(tmp_path / "s.skops")])
    assert result.exit_code == 0, result.output
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "cut.mcap is incomplete" in warnings[0], result.stderr
    copy = tmp_path / "copy.mcap"
    shutil.copy(smoke[0], copy)
    one_line_error(
        runner.invoke(
            main, ["fit", str(smoke[0]), str(smoke[0]), "--out", str(tmp_path / "t.skops")]
        ),
        "given twice",
    )
    one_line_error(
        runner.invoke(main, ["fit", str(smoke[0]), str(copy), "--out", str(tmp_path / "t.skops")]),
        "same run",
    )
    assert not (tmp_path / "t.skops").exists()


def test_an_edited_skill_is_refused_at_load_in_one_line(runner, smoke, tmp_path):
    from repro.skill.estimator import load_skill, save_skill

    skill, meta = load_skill(smoke[1])
    model = skill.regressors_[0]
    fitted = [n for n in vars(model) if n.endswith("_") and not n.startswith("_")]
    assert fitted
    for name in fitted:
        delattr(model, name)
    edited = tmp_path / "edited.skops"
    save_skill(skill, edited, metadata=meta)
    one_line_error(
        runner.invoke(main, ["predict", str(edited), "--target", "0", "3"]), "incomplete or edited"
    )
    one_line_error(
        runner.invoke(
            main, ["view", str(smoke[0]), "--skill", str(edited), "--out", str(tmp_path / "v.rrd")]
        ),
        "incomplete or edited",
    )
    assert not (tmp_path / "v.rrd").exists()


# -- the viewer binds only where it should ---------------------------------------------------


def test_view_spawn_without_a_display_is_one_line_and_writes_nothing(
    runner, smoke, tmp_path, monkeypatch
):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    out = tmp_path / "v.rrd"
    one_line_error(
        runner.invoke(main, ["view", str(smoke[0]), "--out", str(out), "--spawn"]), "no display"
    )
    assert not out.exists()


@pytest.mark.integration
def test_serve_on_a_busy_port_fails_instead_of_reporting_success(smoke, tmp_path):
    from repro.present import view

    try:
        view.rerun_executable()
    except FileNotFoundError:
        pytest.skip("the rerun viewer executable is not installed")
    rrd = tmp_path / "v.rrd"
    assert CliRunner().invoke(main, ["view", str(smoke[0]), "--out", str(rrd)]).exit_code == 0
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(view.ViewerError, match="Address already in use"):
            view.serve_web(rrd, web_port=port, timeout=30)


@pytest.mark.slow
def test_ctrl_c_of_reproduce_with_workers_is_one_line(tmp_path):
    proc = start(
        [
            "reproduce",
            "--config",
            "smoke",
            "--seeds",
            "2",
            "--workers",
            "2",
            "--out",
            str(tmp_path / "rep"),
            "--recordings",
            str(tmp_path / "recs"),
        ],
        tmp_path,
        start_new_session=True,
    )
    lines = Lines(proc)
    try:
        lines.wait_for("startup", timeout=120)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole process group
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    stderr = lines.rest()
    assert code == 130, stderr
    assert "Traceback" not in stderr and len(errors_of(stderr)) == 1, stderr
    assert "--force" in errors_of(stderr)[0]
    deadline = time.monotonic() + 20
    while True:  # no worker left behind (zombies wait for a reaper and do not count)
        ps = subprocess.run(
            ["ps", "-o", "stat=", "-g", str(proc.pid)], capture_output=True, text=True
        )
        alive = [s for s in ps.stdout.split() if not s.startswith("Z")]
        if not alive:
            break
        assert time.monotonic() < deadline, f"processes left running: {ps.stdout}"
        time.sleep(0.5)


@pytest.mark.parametrize("outcome", ["failure", "ctrl-c", "success"])
def test_reproduce_force_puts_the_earlier_reproduction_back_unless_it_succeeds(
    runner, tmp_path, monkeypatch, outcome
):
    from repro.study import reproduce

    recs, rep = tmp_path / "recs", tmp_path / "rep"
    recs.mkdir()
    rep.mkdir()
    for name in ("train-s0.mcap", "test-s0.mcap", "evaluation.json", "notes.txt"):
        (recs / name).write_text(f"old {name}")
    for name in ("REPORT.md", "metrics.json", "fig5_param_error.png"):
        (rep / name).write_text(f"old {name}")
    before = snapshot(tmp_path)

    def fake(config, options):
        assert options.force
        out_dir, rec_dir = options.out_dir, options.recordings_dir
        assert not (Path(rec_dir) / "train-s0.mcap").exists()  # written beside the old set
        (Path(rec_dir) / "train-s0.mcap").write_text("new, half written")
        (Path(rec_dir) / "predicted-s0-n4.mcap").write_text("new")
        (Path(out_dir) / "REPORT.md").write_text("new")
        if outcome == "failure":
            raise OSError(errno.ENOSPC, "No space left on device", str(rec_dir))
        if outcome == "ctrl-c":
            raise KeyboardInterrupt
        return {}

    monkeypatch.setattr(reproduce, "reproduce", fake)
    args = ["reproduce", *SMOKE, "--out", str(rep), "--recordings", str(recs), "--force"]
    result = runner.invoke(main, [*args, "--quiet"])
    if outcome == "success":
        assert result.exit_code == 0, result.output
        assert sorted(p.name for p in recs.iterdir()) == [
            "notes.txt",
            "predicted-s0-n4.mcap",
            "train-s0.mcap",
        ]
        assert sorted(p.name for p in rep.iterdir()) == ["REPORT.md"]
    else:
        pattern = "No space left" if outcome == "failure" else "are as they were"
        one_line_error(result, pattern, code=2 if outcome == "failure" else 130)
        assert snapshot(tmp_path) == before
    assert not [p for p in tmp_path.rglob(".repro-replaced*")]


def test_report_force_keeps_the_old_report_when_redrawing_fails(runner, tmp_path, monkeypatch):
    from repro.present import report as reproduce

    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "REPORT.md").write_text("old")
    (rep / "fig2_policy_vs_angle.png").write_text("old")

    def fake(rec_dir, out_dir, **kwargs):
        (Path(out_dir) / "fig2_policy_vs_angle.png").write_text("new")
        raise OSError(errno.ENOSPC, "No space left on device", str(out_dir))

    monkeypatch.setattr(reproduce, "report", fake)
    before = snapshot(tmp_path)
    one_line_error(runner.invoke(main, ["report", str(tmp_path), "--out", str(rep)]), "--force")
    one_line_error(
        runner.invoke(main, ["report", str(tmp_path), "--out", str(rep), "--force"]),
        "No space left",
    )
    assert snapshot(tmp_path) == before
    assert not [p for p in tmp_path.rglob(".repro-replaced*")]


@pytest.mark.integration
def test_a_viewer_that_exits_at_start_is_one_line(runner, smoke, tmp_path, monkeypatch):
    from repro.present import view

    try:
        view.rerun_executable()
    except FileNotFoundError:
        pytest.skip("the rerun viewer executable is not installed")
    monkeypatch.setenv("DISPLAY", ":99")  # a display that does not exist: the viewer exits
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "v.rrd"
    one_line_error(
        runner.invoke(main, ["view", str(smoke[0]), "--out", str(out), "--spawn"]),
        "the rerun viewer exited with code",
    )
    assert out.is_file()  # the .rrd itself is complete


@pytest.mark.integration
def test_temporaries_of_killed_writers_are_removed_unless_in_use(runner, smoke, tmp_path):
    import fcntl

    stale = tmp_path / ".v.rrd.abcdefgh.tmp.rrd"
    busy = tmp_path / ".v.rrd.ijklmnop.tmp.rrd"
    stale.write_bytes(b"left by SIGKILL")
    busy.write_bytes(b"another writer's")
    with open(busy, "rb") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        result = runner.invoke(main, ["view", str(smoke[0]), "--out", str(tmp_path / "v.rrd")])
        assert result.exit_code == 0, result.output
    assert not stale.exists() and busy.exists()
    assert temporaries(tmp_path) == [busy.name]


def test_ctrl_c_during_fit_is_one_line_and_writes_nothing(runner, smoke, tmp_path, monkeypatch):
    from repro.skill import train as fitting

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(fitting, "fit_skill", interrupted)
    out = tmp_path / "s.skops"
    one_line_error(
        runner.invoke(main, ["fit", str(smoke[0]), "--out", str(out)]), "interrupted", 130
    )
    assert list(tmp_path.iterdir()) == []


def test_spawn_binds_the_viewer_to_loopback_on_a_free_port(smoke, tmp_path, monkeypatch):
    from repro.present.view import viewer as view  # where spawn_viewer looks up its helpers

    started = []

    class Alive:
        pid, returncode = 12345, None

        def poll(self):
            return None

    def fake_start(cmd):
        started.append(cmd)
        return Alive(), open(os.devnull, "rb")

    rrd = tmp_path / "v.rrd"
    rrd.write_bytes(b"x")
    monkeypatch.setattr(view, "display_available", lambda: True)
    monkeypatch.setattr(view, "_start", fake_start)
    view.spawn_viewer(rrd, startup=0.1)
    (cmd,) = started
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    port = int(cmd[cmd.index("--port") + 1])
    assert port != 9876
    with socket.socket() as sock:  # it was free when chosen
        sock.bind(("127.0.0.1", port))
