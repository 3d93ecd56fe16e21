"""Issue 26: faults that still escaped the one-line error path, or gave a wrong result or code.

Each test reproduces the fault at the command line (in-process with CliRunner, or a real
process for resource limits and signals) and checks the one ``error:`` line and the exit code.
"""

import errno
import os
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main
from repro.core import safeio
from repro.core.config import ConfigError, load_config

REPRO = str(Path(sys.executable).parent / "repro")
SMOKE = ["--config", "smoke", "--quiet"]


def env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": "disable", "PYTHONDONTWRITEBYTECODE": "1"}


def one_line_error(result, pattern: str, code: int = 2) -> str:
    """The result failed with ``code`` and its last line, its only ``error:`` line, contains
    ``pattern``; no traceback."""
    assert result.exit_code == code, (result.exit_code, result.output)
    lines = [line for line in result.output.strip().splitlines() if line]
    errors = [line for line in lines if line.startswith("error:")]
    assert len(errors) == 1 and errors[0] == lines[-1], lines
    assert pattern in errors[0], errors[0]
    assert "Traceback" not in result.output
    return errors[0]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    path = tmp_path_factory.mktemp("faults") / "smoke.mcap"
    result = CliRunner().invoke(main, ["run", *SMOKE, "--out", str(path)])
    assert result.exit_code == 0, result.output
    return path


# -- A. tracebacks --------------------------------------------------------------------------


def _file_size_limit(limit: int):
    def preexec():  # SIGXFSZ left at its default: repro itself must ignore it
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return preexec


def test_view_past_the_file_size_limit_is_one_line(smoke, tmp_path):
    out = tmp_path / "v.rrd"
    p = subprocess.run(
        [REPRO, "view", str(smoke), "--out", str(out)],
        preexec_fn=_file_size_limit(300_000),  # past rerun's first writes,
        env=env(),
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert p.returncode == 2, p.stderr
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert lines == [f"error: {out}: File too large (the file size limit, ulimit -f, was reached)"]
    assert sorted(os.listdir(tmp_path)) == []  # no temporary file left


def test_a_write_rerun_reports_in_words_names_the_likely_cause(tmp_path, monkeypatch):
    target = tmp_path / "v.rrd"
    err = safeio.failed_write(target, "File-writer thread shut down prematurely")
    limited = resource.getrlimit(resource.RLIMIT_FSIZE)[0] != resource.RLIM_INFINITY
    assert err.errno == (errno.EFBIG if limited else errno.EIO) and err.filename == str(target)

    class Full:
        f_bavail, f_frsize = 10, 4096

    monkeypatch.setattr(os, "statvfs", lambda _: Full())
    err = safeio.failed_write(target, "File-writer thread shut down prematurely")
    assert err.errno == errno.ENOSPC
    assert safeio.describe_error(err) == f"{target}: No space left on device (the disk is full)"


def test_a_float_setting_beyond_a_float_is_one_line(runner, tmp_path):
    huge = "1" + "0" * 400
    result = runner.invoke(main, ["run", *SMOKE, "--set", f"power.sigma_w={huge}"])
    one_line_error(result, "power.sigma_w is out of range, got an integer of 401 digits")
    config = tmp_path / "huge.toml"
    config.write_text(f"[power]\nsigma_g = {huge}\n")
    result = runner.invoke(main, ["run", "--config", str(config), "--quiet"])
    one_line_error(result, "power.sigma_g is out of range")


def test_an_integer_beyond_pythons_digit_limit_is_one_line(runner, tmp_path):
    result = runner.invoke(main, ["run", *SMOKE, "--set", "experiment.n_tasks=1" + "0" * 5000])
    one_line_error(result, "--set experiment.n_tasks: an integer of more than 4300 digits")
    config = tmp_path / "long.toml"
    config.write_text("[experiment]\nn_tasks = 1" + "0" * 5000 + "\n")
    with pytest.raises(ConfigError, match=f"config {config}: an integer of more than 4300 digits"):
        load_config(str(config))


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


def test_arrays_nested_too_deeply_are_one_line(runner, tmp_path):
    deep = "[" * 5000 + "]" * 5000
    config = tmp_path / "deep.toml"
    config.write_text(f"[power]\nsigma_w = {deep}\n")
    result = runner.invoke(main, ["run", "--config", str(config), "--quiet"])
    one_line_error(result, f"config {config}: arrays or tables nested too deeply")
    result = runner.invoke(main, ["run", *SMOKE, "--set", f"power.sigma_w={deep}"])
    one_line_error(result, "--set power.sigma_w: the value is nested too deeply")


# -- B. messages ----------------------------------------------------------------------------


def test_a_config_that_is_a_device_a_fifo_or_a_directory_says_so(runner, tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path, what in [
        ("/dev/zero", "is not a regular file (a device or a pipe)"),
        (str(fifo), "is not a regular file (a device or a pipe)"),  # never opened: no hang
        (str(tmp_path), "is a directory"),
        (str(tmp_path / "missing.toml"), "does not exist"),
    ]:
        result = runner.invoke(main, ["run", "--config", path, "--quiet"])
        one_line_error(result, f"config file {path} {what}")


def test_a_binary_config_names_the_file(runner, tmp_path):
    config = tmp_path / "binary.toml"
    config.write_bytes(b"[power]\nsigma_w = 1\n\xff\xfe\x00binary")
    result = runner.invoke(main, ["run", "--config", str(config), "--quiet"])
    one_line_error(result, f"config file {config} is not a text file (not UTF-8 at byte 20)")


# -- C. wrong results or codes --------------------------------------------------------------


def _slow(n_tasks: int) -> list[str]:
    return [
        *SMOKE,
        "--set",
        "experiment.threshold=0.0001",
        "--set",
        f"experiment.n_tasks={n_tasks}",
    ]


def test_a_run_whose_output_folder_is_deleted_fails(runner, tmp_path, monkeypatch):
    from repro.runs import run as run_module

    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "r.mcap"
    finish = run_module.TaskRecorder.finish

    def finish_then_delete(self, *args, **kwargs):
        finish(self, *args, **kwargs)
        if self.tasks_written == 1:
            for item in folder.iterdir():
                item.unlink()
            folder.rmdir()

    monkeypatch.setattr(run_module.TaskRecorder, "finish", finish_then_delete)
    result = runner.invoke(main, ["run", *_slow(2), "--out", str(out)])
    one_line_error(result, f"{out} was removed or replaced during the run")
    assert not folder.exists()


def test_a_run_whose_file_is_replaced_fails(runner, tmp_path, monkeypatch):
    from repro.runs import run as run_module

    out = tmp_path / "r.mcap"
    finish = run_module.TaskRecorder.finish

    def finish_then_replace(self, *args, **kwargs):
        finish(self, *args, **kwargs)
        if self.tasks_written == 1:
            out.unlink()
            out.write_bytes(b"someone else's")

    monkeypatch.setattr(run_module.TaskRecorder, "finish", finish_then_replace)
    result = runner.invoke(main, ["run", *_slow(2), "--out", str(out)])
    one_line_error(result, "the run's 2 tasks are not recorded there")
    assert out.read_bytes() == b"someone else's"


def _startup_leftovers(smoke, folder: Path) -> dict[str, bytes]:
    """What a run killed during its start-up can leave: nothing written, part of the MCAP
    magic, and the recording's beginning up to (and inside) its first task's messages."""
    data = smoke.read_bytes()
    first_task = rec.summarize(smoke)["per_task"][0]
    assert first_task is not None
    out = {"empty": b"", "magic": data[:5], "header": data[:60], "attachment": data[:2000]}
    # the run info, attachments and metadata, before any /task: cut well inside the first chunk
    out["no task"] = data[:6000]
    for name, content in out.items():
        (folder / f"{name}.mcap").write_bytes(content)
    return out


def test_resume_of_a_file_left_by_a_killed_start_up_starts_afresh(runner, smoke, tmp_path):
    leftovers = _startup_leftovers(smoke, tmp_path)
    for name in leftovers:
        path = tmp_path / f"{name}.mcap"
        summary = rec.summarize(path) if path.stat().st_size >= 8 else None
        assert summary is None or summary["tasks"] == 0, name
        result = runner.invoke(main, ["run", *SMOKE, "--out", str(path), "--resume"])
        assert result.exit_code == 0, (name, result.output)
        assert rec.message_digest(path) == rec.message_digest(smoke), name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.mcap" for n in leftovers)


def test_resume_still_refuses_what_is_not_a_start_up_leftover(runner, smoke, tmp_path):
    other = tmp_path / "other.mcap"
    other.write_bytes(b"not a recording at all")
    result = runner.invoke(main, ["run", *SMOKE, "--out", str(other), "--resume"])
    one_line_error(result, "not an MCAP file")
    assert other.read_bytes() == b"not a recording at all"


def test_resume_of_an_empty_file_in_use_is_refused(runner, tmp_path):
    import fcntl

    path = tmp_path / "r.mcap"
    path.write_bytes(b"")
    with open(path, "rb") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        result = runner.invoke(main, ["run", *SMOKE, "--out", str(path), "--resume"])
    one_line_error(result, "in use by another repro process")
    assert path.read_bytes() == b""


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize(
    ("signum", "code", "what"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
)
def test_serve_stopped_by_a_signal_exits_130_or_143(smoke, tmp_path, signum, code, what):
    from repro.present import view

    try:
        view.rerun_executable()
    except FileNotFoundError:
        pytest.skip("the rerun viewer executable is not installed")
    rrd = tmp_path / "v.rrd"
    proc = subprocess.Popen(
        [REPRO, "view", str(smoke), "--out", str(rrd), "--serve"],
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout or ()), daemon=True)
    reader.start()
    deadline = time.monotonic() + 120
    while not any("serving the web viewer" in line for line in lines):
        assert proc.poll() is None and time.monotonic() < deadline, lines
        time.sleep(0.2)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [f"error: {what}: stopped the web viewer"]


def test_serve_interrupted_while_printing_its_address_stops_the_viewer(
    smoke, tmp_path, monkeypatch
):
    """A Ctrl-C that lands while the address line is still being printed (the test above sends
    it once it has read the line; on a loaded machine that can come before the print returns)
    stops the web viewer and says so, as one that lands while it serves."""
    import click

    from repro.cli import viewer as cli_viewer

    stopped: list[str] = []

    class Served:  # the part of `WebViewer` that `repro view --serve` uses
        url = "http://127.0.0.1:1/"
        process = None  # never waited on: the interrupt comes first

        def terminate(self) -> None:
            stopped.append("terminated")

    echo = click.echo

    def interrupted_echo(message=None, *args, **kwargs):
        echo(message, *args, **kwargs)
        if str(message).startswith("serving the web viewer"):
            raise KeyboardInterrupt

    monkeypatch.setattr(cli_viewer, "_write", lambda *args: None)
    monkeypatch.setattr("repro.present.view.serve_web", lambda out, bind: Served())
    monkeypatch.setattr(click, "echo", interrupted_echo)
    result = CliRunner().invoke(
        main, ["view", str(smoke), "--out", str(tmp_path / "v.rrd"), "--serve"]
    )
    one_line_error(result, "error: interrupted: stopped the web viewer", code=130)
    assert stopped == ["terminated"]
