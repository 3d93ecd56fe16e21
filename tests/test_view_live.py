"""The live view of `repro run --connect URL` / `--spawn`: the run streamed to Rerun as it
learns, the MCAP file byte for byte the same as without it, and the refusals (one line, exit 2,
nothing recorded) before the run starts."""

from __future__ import annotations

import socket
import subprocess
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main
from repro.cli.recording import _without_live_options
from repro.present.view import live as live_mod
from repro.present.view import read_rrd, rerun_executable, write_view

pytest.importorskip("rerun")
pytestmark = pytest.mark.filterwarnings("ignore:RRD file has no footer")

SMOKE = ["run", "--config", "smoke", "--quiet"]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _one_line_error(result, pattern: str) -> str:
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = [line for line in result.output.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("error:"), lines
    assert pattern in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def grpc_server(tmp_path):
    """A Rerun gRPC server on 127.0.0.1 saving what it receives: (its URL, the .rrd it saves)."""
    try:
        binary = rerun_executable()
    except FileNotFoundError:
        pytest.skip("the rerun viewer executable is not installed")
    port, saved = _free_port(), tmp_path / "received.rrd"
    cmd = [binary, "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port), "--save", saved]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 30
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                break
        except OSError:
            assert proc.poll() is None, "the rerun gRPC server exited"
            assert time.monotonic() < deadline, "the rerun gRPC server did not listen"
            time.sleep(0.1)
    server = {"url": f"rerun+http://127.0.0.1:{port}/proxy", "saved": saved, "proc": proc}
    yield server
    if proc.poll() is None:
        proc.terminate()
        proc.wait(timeout=20)


def _stop(server) -> Path:
    """Stop the server (it has written what it received) and return its .rrd."""
    proc = server["proc"]
    time.sleep(1.0)  # the last chunks in flight reach the file
    proc.terminate()
    proc.wait(timeout=20)
    return server["saved"]


def _last_text(rrd: Path, entity: str) -> str:
    """The text of the last row of a TextDocument entity in an .rrd."""
    from rerun.chunk import RrdReader

    texts = []
    for chunk in RrdReader(rrd).stream().to_chunks():
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            column = next(n for n in batch.schema.names if n.endswith(":text"))
            texts += [row[0] for row in batch.column(column).to_pylist()]
    return texts[-1]


def _blueprint_names(rrd: Path) -> set[str]:
    """The names of the containers and views of an .rrd's blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(rrd)
    (store,) = reader.blueprints()
    names = set()
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        for column in batch.schema.names:
            if column.endswith(":display_name"):
                names |= {str(v) for v in batch.column(column).to_pylist() if v}
    return names


@pytest.fixture
def fixed_clock(monkeypatch):
    """The provenance's start time fixed (the one field two runs a second apart differ in)."""
    made = rec.make_provenance

    def provenance(*args, **kwargs):
        return {**made(*args, **kwargs), "start_time_utc": "2026-01-01T00:00:00+00:00"}

    monkeypatch.setattr(rec, "make_provenance", provenance)


@pytest.mark.integration
def test_connect_streams_the_run_and_the_recording_is_the_same(grpc_server, fixed_clock, tmp_path):
    runner = CliRunner()
    (tmp_path / "live").mkdir()
    (tmp_path / "plain").mkdir()
    live, plain = tmp_path / "live" / "run.mcap", tmp_path / "plain" / "run.mcap"
    result = runner.invoke(main, [*SMOKE, "--out", str(live), "--connect", grpc_server["url"]])
    assert result.exit_code == 0, result.output
    result = runner.invoke(main, [*SMOKE, "--out", str(plain)])
    assert result.exit_code == 0, result.output
    assert live.read_bytes() == plain.read_bytes()

    received = _stop(grpc_server)
    got = read_rrd(received)
    recording = rec.read_recording(plain)
    n_tasks, n_roll = len(recording.tasks), len(recording.rollouts)
    assert got["/world/hits"].rows == n_roll  # every throw's hit
    assert sorted(got["/world/throw/hit"].times["rollout"]) == list(range(n_roll))
    assert got["/learning/distance_rollouts"].rows == n_tasks  # each task's learning
    assert sorted(got["/tasks/updates_used"].times["task"]) == [t.task_id for t in recording.tasks]
    # the run's progress: redrawn with the first task, at most every second, after the last
    assert 2 <= got["/description"].static_rows <= n_tasks
    assert f"Live: {n_tasks} of {n_tasks} tasks learned, the run has finished" in _last_text(
        received, "/description"
    )
    # the same entities as the view written after the run (no charts: a live run has none)
    view = read_rrd(write_view(recording, tmp_path / "after.rrd").path)
    assert set(got) == set(view)
    for path in ("/world/throw/arm", "/progress/distance/task_000", "/policy/g/task_001"):
        assert got[path].rows == view[path].rows, path
    # and the same layout: its tabs and views by name
    names = _blueprint_names(received)
    assert {"['Overview']", "['PoWER']", "['Policy']", "['Manifold']"} <= names
    assert names == _blueprint_names(tmp_path / "after.rrd")


def test_the_live_view_failing_leaves_the_run_going(fixed_clock, tmp_path, monkeypatch):
    lines: list[str] = []

    class _Stream:  # a stream that takes everything: the drawing fails before it
        def __getattr__(self, name):
            return lambda *a, **k: None

    def broken(*args):
        raise RuntimeError("drawing broke\nsecond line")

    monkeypatch.setattr(live_mod, "log_stills", broken)
    view = live_mod.LiveView(_Stream(), warn=lines.append)
    from repro.core.config import load_config
    from repro.runs.run import run_experiment

    summary = run_experiment(load_config("smoke"), 0, tmp_path / "a.mcap", on_task=view.task)
    assert summary["learned_now"] == summary["tasks"]
    assert lines == [
        "warning: the live view stopped (RuntimeError: drawing broke); the run goes on"
    ]
    run_experiment(load_config("smoke"), 0, tmp_path / "b.mcap", command_line="")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_spawn_without_a_display_is_one_line_and_records_nothing(tmp_path, monkeypatch):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    out = tmp_path / "run.mcap"
    result = CliRunner().invoke(main, [*SMOKE, "--out", str(out), "--spawn"])
    _one_line_error(result, "--spawn: no display for the native viewer")
    assert list(tmp_path.iterdir()) == []


def test_connect_refusals_before_the_run(tmp_path):
    out = tmp_path / "run.mcap"
    runner = CliRunner()
    nobody = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    _one_line_error(
        runner.invoke(main, [*SMOKE, "--out", str(out), "--connect", nobody]),
        f"no Rerun viewer answers at {nobody}",
    )
    for bad in ("http://127.0.0.1:9876", "rerun+http://127.0.0.1:9876/other", "localhost"):
        _one_line_error(
            runner.invoke(main, [*SMOKE, "--out", str(out), "--connect", bad]),
            "is not a Rerun gRPC URL",
        )
    _one_line_error(
        runner.invoke(main, [*SMOKE, "--out", str(out), "--spawn", "--connect", nobody]),
        "--spawn and --connect exclude each other",
    )
    assert list(tmp_path.iterdir()) == []


def test_the_recorded_command_line_leaves_the_live_options_out():
    assert _without_live_options("repro run --spawn --seed 3") == "repro run --seed 3"
    assert (
        _without_live_options("repro run --connect rerun+http://h:1/proxy --out 'a b.mcap'")
        == "repro run --out 'a b.mcap'"
    )
    assert _without_live_options("repro run --connect=rerun://h:1/proxy -q") == "repro run -q"


@pytest.mark.integration
def test_spawn_whose_viewer_cannot_open_is_one_line_and_records_nothing(tmp_path, monkeypatch):
    try:
        rerun_executable()
    except FileNotFoundError:
        pytest.skip("the rerun viewer executable is not installed")
    monkeypatch.setenv("DISPLAY", ":9797")  # no X server there: the viewer exits at once
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    out = tmp_path / "run.mcap"
    result = CliRunner().invoke(main, [*SMOKE, "--out", str(out), "--spawn"])
    _one_line_error(result, "the rerun viewer exited with code")
    assert list(tmp_path.iterdir()) == []


def test_a_run_stopped_early_says_so_in_the_live_view(tmp_path):
    from repro.core.config import load_config
    from repro.runs.run import RunInterrupted, run_experiment

    stream = live_mod._stream()
    stream.save(tmp_path / "live.rrd")  # the stream to a file instead of a viewer
    view = live_mod.LiveView(stream, redraw_every=1e9)  # redrawn only first, last and at close

    def two_tasks_then_ctrl_c(*records):
        view.task(*records)
        if len(view.tasks) == 2:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted):
        run_experiment(load_config("smoke"), 0, tmp_path / "a.mcap", on_task=two_tasks_then_ctrl_c)
    view.close()
    got = read_rrd(tmp_path / "live.rrd")
    assert got["/tasks/updates_used"].times["task"] == [0, 1]
    assert got["/description"].static_rows == 2  # the first task, and at close
    text = _last_text(tmp_path / "live.rrd", "/description")
    assert "Live: 2 of 5 tasks learned, the run has stopped; task 1 solved" in text
