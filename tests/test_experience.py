"""Issue 13, the researcher's experience: live progress in terminal and non-terminal modes,
nothing with --quiet, and commands the project prints that run as printed from the repository
root (`repro.core.commands`)."""

from __future__ import annotations

import io
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main
from repro.core.commands import command, program
from repro.core.config import load_config
from repro.core.progress import Bar
from repro.present import report as rp_report
from repro.runs.run import run_experiment
from repro.study import reproduce as rp

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--config", "smoke", "--set", "experiment.n_tasks=3"]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def at_root(monkeypatch):
    """Run from the repository root, as a user on a fresh clone does."""
    monkeypatch.chdir(ROOT)
    return ROOT


def _run_printed(cmd: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "disable"}
    return subprocess.run(
        cmd, shell=True, cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


# -- progress ------------------------------------------------------------------------------


def test_bar_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    with Bar("train", 10, "runs", stream=out, tty=False) as bar:
        for _ in range(10):
            bar.update(1, postfix="x")
    lines = out.getvalue().splitlines()
    assert len(lines) == 10 and "\r" not in out.getvalue()
    assert re.fullmatch(r"train: 4/10 runs \(40%\), [\d.]+ s elapsed, ETA [\d.]+ s; x", lines[3])
    assert lines[-1].startswith("train: 10/10 runs (100%)") and "ETA" not in lines[-1]


def test_bar_draws_in_place_on_a_terminal_and_is_silent_when_quiet():
    out = _Terminal()
    with Bar("evaluate", 4, "fitted skills", stream=out) as bar:
        bar.update(2, postfix="best so far 3.0 cm")
        bar.update(2)
    text = out.getvalue()
    assert "\r" in text and "evaluate:" in text and "4/4 fitted skills" in text
    assert "best so far 3.0 cm" in text
    quiet = _Terminal()
    with Bar("evaluate", 4, "fitted skills", stream=quiet, quiet=True) as bar:
        bar.update(4)
        bar.write("hello")
    assert quiet.getvalue() == ""


def test_run_prints_a_plain_line_per_task_with_best_distance_when_not_a_terminal(tmp_path):
    runner = CliRunner()
    result = runner.invoke(main, ["run", *SMALL, "--out", str(tmp_path / "r.mcap")])
    assert result.exit_code == 0, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("run:")]
    assert len(lines) == 3 and "\r" not in result.stderr
    assert lines[0].startswith("run: 1/3 tasks (33%)") and "ETA" in lines[0]
    assert re.search(
        r"task 0 \([+-]\d\.\d\d, \d\.\d\d\) m (NOT )?solved after \d+ updates, best", lines[0]
    )
    assert lines[-1].startswith("run: 3/3 tasks (100%)")
    quiet = runner.invoke(main, ["run", *SMALL, "--out", str(tmp_path / "q.mcap"), "--quiet"])
    assert quiet.exit_code == 0 and quiet.stderr == "" and quiet.stdout == ""


def test_run_draws_a_live_bar_with_the_best_distance_so_far_on_a_terminal(tmp_path, monkeypatch):
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    config = load_config("smoke")
    run_experiment(config, 0, tmp_path / "r.mcap", quiet=False)
    text = term.getvalue()
    n = config.experiment.n_tasks
    assert "\r" in text and "run:" in text and f"{n}/{n} tasks" in text
    assert re.search(r"task \d update \d+/30, best so far [\d.]+ cm", text)
    assert re.search(r"\rtask 3 \(.*\) m (NOT )?solved after", text)  # printed above the bar


@pytest.mark.integration
def test_reproduce_shows_each_stage_across_worker_processes_on_a_terminal(tmp_path, capsys):
    # the paper's skill (plain and with reuse) only: the stages of the comparisons beyond it
    # (C-REPS, the other methods, the selection of tasks) draw bars of the same code
    sets = ("reproduce.train_sizes=[2, 4]", "reproduce.n_test_tasks=2")
    sets += ('reproduce.methods=["paper", "paper_reuse"]', "reproduce.compare_selection=false")
    cfg = load_config("smoke", sets)
    options = rp.StudyOptions(
        out_dir=tmp_path / "out",
        recordings_dir=tmp_path / "rec",
        seeds=1,
        workers=2,
        other_rules=False,
        progress_tty=True,
        log=lambda _m: None,
        report=None,  # the bars are the jobs': the report is drawn by the driver, after them
    )
    rp.reproduce(cfg, options)
    err = capsys.readouterr().err
    assert "\r" in err
    assert "train:" in err and "1/1 runs" in err
    assert "test:" in err and "2/2 runs" in err
    assert "evaluate:" in err and "4/4 fitted skills" in err  # 2 variants x 2 sizes


# -- commands printed, run as printed ----------------------------------------------------------


def test_program_is_the_environment_script_spelled_from_the_current_folder(at_root):
    prog = program("repro")
    path = shlex.split(prog)[0]
    if os.sep not in path:  # the bare name: on PATH (an activated environment), and this one's
        found = shutil.which(path)
        assert found is not None
        path = found
    assert Path(path).resolve() == (Path(sys.executable).parent / "repro").resolve()
    assert command("repro", "report", "a b") == f"{prog} report 'a b'"


def test_reproduce_prints_plain_stage_lines_when_not_a_terminal(demo_study):
    err = demo_study["stderr"]
    assert demo_study["returncode"] == 0, err[-2000:]
    assert "\r" not in err and "\x1b" not in err
    for stage, unit, n in (
        ("train", "runs", 1),
        ("test", "runs", 2),
        ("evaluate", "fitted skills", 4),
    ):
        assert re.search(rf"^{stage}: {n}/{n} {unit} \(100%\), [\d.]+ s elapsed$", err, re.M), stage


def _visible_files(folder: Path) -> dict[str, bytes]:
    """Every file of `folder` but the hidden ones (a command's staging folders), by name."""
    return {p.name: p.read_bytes() for p in folder.iterdir() if not p.name.startswith(".")}


def test_the_report_redraw_command_runs_as_printed_from_the_repository_root(
    demo_study, monkeypatch
):
    """The command REPORT.md prints redraws it, as printed: the same files, byte for byte
    (so the shared study is left as it was). Drawn beside a reach report, the report links to
    it (tests/test_reproduce.py checks the sentence of a report with none beside it).

    The command's words run in this process, from the repository root: the program it names
    is checked to be `repro`, and the demo study itself ran as a program of its own."""
    out = demo_study["out"]
    before = _visible_files(out)
    text = before["REPORT.md"].decode()
    assert "[its report](../reach/REPORT.md)" in text
    cmd = re.search(r"Redraw this report without learning[^`]*`([^`]+)`", text).group(1)
    words = shlex.split(cmd)
    assert words[0] in ("repro", program("repro"))
    monkeypatch.chdir(ROOT)
    done = CliRunner().invoke(main, words[1:])
    assert done.exit_code == 0, done.output
    assert "report written to" in done.output
    assert _visible_files(out) == before
    assert set(rp_report.FIGURES.values()) <= before.keys()


@pytest.mark.integration
def test_the_config_printed_by_inspect_reruns_as_printed_to_the_same_digest(at_root, tmp_path):
    runner = CliRunner()
    src = tmp_path / "src.mcap"
    made = runner.invoke(
        main,
        ["run", *SMALL, "--set", "power.sigma_w=4.0", "--seed", "2", "--out", str(src), "--quiet"],
    )
    assert made.exit_code == 0, made.output
    printed = runner.invoke(main, ["inspect", str(src), "--config"])
    assert printed.exit_code == 0
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(printed.stdout)
    again = re.search(r"^# The same run again: (.+)$", printed.stdout, re.M).group(1)
    new = tmp_path / "new.mcap"
    cmd = (
        again.replace("THIS_FILE.toml", shlex.quote(str(cfg))).replace(
            "NEW.mcap", shlex.quote(str(new))
        )
        + " --quiet"
    )
    done = _run_printed(cmd, ROOT)
    assert done.returncode == 0, done.stderr
    assert rec.message_digest(new) == rec.message_digest(src)
    verify = re.search(r"^# \(or check the recording directly: (.+)\)$", printed.stdout, re.M)
    done = _run_printed(verify.group(1) + " --quiet", ROOT)
    assert done.returncode == 0 and "equal" in done.stdout, done.stdout + done.stderr


@pytest.mark.integration
def test_the_viewer_command_printed_by_view_names_a_program_that_runs(at_root, tmp_path):
    runner = CliRunner()
    src = tmp_path / "r.mcap"
    assert runner.invoke(main, ["run", *SMALL, "--out", str(src), "--quiet"]).exit_code == 0
    result = runner.invoke(main, ["view", str(src), "--out", str(tmp_path / "v.rrd")])
    assert result.exit_code == 0, result.output
    line = next(ln for ln in result.stdout.splitlines() if ln.startswith("open it: "))
    native = line.removeprefix("open it: ").split("   (web: ")[0]
    prog, rrd = shlex.split(native)
    assert Path(rrd) == tmp_path / "v.rrd"
    done = _run_printed(f"{shlex.quote(prog)} --version", ROOT)  # the viewer itself needs a display
    assert done.returncode == 0 and "rerun" in done.stdout.lower(), done.stderr


@pytest.mark.integration
def test_the_recover_hint_of_a_damaged_file_runs_as_printed(at_root, tmp_path):
    runner = CliRunner()
    src = tmp_path / "r.mcap"
    assert runner.invoke(main, ["run", *SMALL, "--out", str(src), "--quiet"]).exit_code == 0
    data = src.read_bytes()
    src.write_bytes(data[: len(data) * 2 // 3])  # a killed writer
    result = runner.invoke(main, ["inspect", str(src)])
    hint = re.search(r"([^\s`]*repro inspect \S+ --recover NEW\.mcap)", result.output)
    assert hint is not None, result.output
    cmd = hint.group(1).replace("NEW.mcap", shlex.quote(str(tmp_path / "fixed.mcap")))
    done = _run_printed(cmd, ROOT)
    assert done.returncode == 0, done.stderr
    assert rec.read_recording(tmp_path / "fixed.mcap", load_trajectories=False).complete
