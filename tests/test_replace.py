"""`repro report --force` and `repro reproduce --force` killed with SIGKILL at several points
(while they draw or learn, and at the points of tests/kill_points.py): after each kill the
folders hold the complete old result or the complete new one, the next command puts right what
the kill left (one ``note:`` line) and no hidden folder is left after it.

The old results are stand-ins (every file says "old NAME", plus a figure the new result does
not have and a file of the user's), so that old, new and a mixture are told apart by content.

The killed commands are real processes. Those killed while they draw or learn do the real
work; those killed at a point of the replacement itself have their work (the drawing, the
learning) replaced by copies of an undisturbed run's files (``kill_points.py --copy``), so that
each point costs a second rather than a study: the command's recovery, checks, locks and
replacement of its real file names are the real ones. The next command, which finds what the
kill left, runs in this process (`CliRunner`); where it replaces the result, its work is copied
too (`copied`): that a report drawn again equals the study's, byte for byte, is
tests/test_experience.py's redraw as printed. The study, whose report the tests compare
with, is the session's demo study (read-only: a test that runs `repro report` on the
recordings copies them first, since every command locks the folders it reads), whose users run
on one xdist worker (tests/conftest.py).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.core import replacing, safeio
from repro.study.files import file_sha256
from tests import kill_points

KILL_POINTS = Path(__file__).with_name("kill_points.py")
REPRO = [sys.executable, "-m", "repro.cli"]
USER_FILE = "notes.txt"
#: the killed reproductions: one seed, the paper's skill only, no extra rules
SMALL = [
    *("--config", "smoke", "--seeds", "1", "--workers", "1", "--quiet"),
    *("--set", 'reproduce.methods=["paper"]', "--set", "reproduce.compare_selection=false"),
    *("--set", 'reproduce.structure_rules=["nearest"]'),
]


def kills(test):
    """Marks a test that kills commands: integration (real processes, a small study)."""
    return pytest.mark.integration(test)


def env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": "disable", "PYTHONDONTWRITEBYTECODE": "1"}


def run(args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(args, env=env(), capture_output=True, text=True, timeout=timeout)


def folders_of(args: list[str]) -> list[Path]:
    """The folders ``repro ARGS`` locks: its output folders, and the recordings a report reads."""
    found = [Path(args[1])] if args[0] == "report" else []
    found += [Path(args[i + 1]) for i, a in enumerate(args) if a in ("--out", "--recordings")]
    return found


def released(args: list[str], timeout: float = 60) -> None:
    """Waits until no process holds the folders of ``repro ARGS``: the processes a killed
    command forked (the report's figure workers) hold its locks until they end, and the next
    command would rightly find the folders in use."""
    deadline = time.monotonic() + timeout
    for folder in folders_of(args):
        if not folder.is_dir():
            continue
        fd = os.open(folder, os.O_RDONLY)
        try:
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    assert time.monotonic() < deadline, f"{folder} still locked"
                    time.sleep(0.02)
        finally:
            os.close(fd)  # releases the lock


def copying(copy: tuple[Path, Path] | None) -> list[str]:
    """kill_points.py's options that replace the work by copies of ``copy`` = (REC, OUT)."""
    return [] if copy is None else ["--copy", str(copy[0]), str(copy[1])]


def killed_at(point: str, args: list[str], copy: tuple[Path, Path] | None = None) -> None:
    """Runs ``repro ARGS`` until it SIGKILLs itself at ``point`` (tests/kill_points.py), its
    work replaced by copies of ``copy`` = (REC, OUT) if given."""
    done = run([sys.executable, str(KILL_POINTS), point, *copying(copy), *args])
    assert done.returncode == -signal.SIGKILL, (point, done.returncode, done.stderr)
    released(args)


def killed_when(
    ready: Callable[[], bool],
    args: list[str],
    copy: tuple[Path, Path] | None = None,
    timeout: float = 300,
) -> None:
    """Runs ``repro ARGS`` (its work replaced by copies of ``copy`` if given) and SIGKILLs it
    as soon as ``ready()`` holds."""
    command = [sys.executable, str(KILL_POINTS), "never", *copying(copy)] if copy else REPRO
    proc = subprocess.Popen(
        [*command, *args], env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + timeout
    try:
        while not ready():
            assert proc.poll() is None, f"ended before the kill: {proc.stderr.read()!r}"
            assert time.monotonic() < deadline, "never ready to be killed"
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=60) == -signal.SIGKILL
        released(args)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()


def hidden(*folders: Path) -> list[str]:
    return sorted(p.name for f in folders for p in f.iterdir() if p.name.startswith(".repro-"))


def staged(folder: Path, suffix: str) -> int:
    """Files ending in ``suffix`` in the staging folders of ``folder`` so far."""
    found = folder.glob(f".repro-replacing.*/*{suffix}")
    return sum(1 for p in found if not p.name.startswith("."))


def visible(folder: Path) -> dict[str, bytes]:
    return {
        p.name: p.read_bytes()
        for p in folder.iterdir()
        if p.is_file() and not p.name.startswith(".") and p.name != USER_FILE
    }


def plant_old(folder: Path, names: list[str], gone: str) -> dict[str, bytes]:
    """An old result of the given file names (plus ``gone``) and a file of the user's."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in [*names, gone]:
        (folder / name).write_bytes(f"old {name}".encode())
    (folder / USER_FILE).write_text("mine")
    return visible(folder)


def in_process(args: list[str]):
    """``repro ARGS`` in this process (the killed command's locks died with it)."""
    return CliRunner().invoke(main, args, env={"MUJOCO_GL": "disable"})


def copied(monkeypatch, copy: tuple[Path, Path]) -> None:
    """This process's next command copies ``copy`` = (REC, OUT) instead of learning and drawing
    (`kill_points.stand_ins`), as a killed command given ``--copy`` does."""
    for name, module in kill_points.stand_ins(*copy).items():
        monkeypatch.setitem(sys.modules, name, module)


def next_run(args: list[str], outcome: str) -> str:
    """The next command on the folders: its one ``note:`` line, which says ``outcome``."""
    done = in_process(args)
    notes = [line for line in done.stderr.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and outcome in notes[0], done.stderr
    assert done.exception is None or isinstance(done.exception, SystemExit), done.exception
    assert "Traceback" not in done.stderr, done.stderr
    return done.stderr


# ----------------------------------------------------------------------------------------------
# A small study, and repro report --force of its recordings


@pytest.fixture(scope="module")
def reproduced(demo_study) -> dict:
    """An undisturbed `repro reproduce`: the session's demo study (tests/conftest.py,
    read-only): its recordings folder, and the file names it writes ({"rec": path,
    "rec_names", "report_names", "copy": (the recordings, the report)})."""
    assert demo_study["returncode"] == 0, demo_study["stderr"][-2000:]
    rec, out = demo_study["rec"], demo_study["out"]
    names = {"rec_names": sorted(visible(rec)), "report_names": sorted(visible(out))}
    return {"rec": rec, **names, "copy": (rec, out)}


def normalized(out: Path, rec: Path) -> dict[str, bytes]:
    """The report in ``out``, the names of its folder and of its recordings' replaced by OUT
    and REC (REPORT.md names both)."""
    files = visible(out).items()
    return {
        k: v.replace(str(out).encode(), b"OUT").replace(str(rec).encode(), b"REC") for k, v in files
    }


@pytest.fixture(scope="module")
def drawn(reproduced) -> dict:
    """The report of `reproduced`, undisturbed (a report drawn again from its recordings is
    the same files, the folders' names aside: tests/test_experience.py's redraw as printed).
    {"rec": those recordings, "report": name -> bytes, normalized, "copy": (the recordings,
    the report) for kill_points.py --copy}."""
    rec, out = reproduced["copy"]
    return {"rec": rec, "report": normalized(out, rec), "copy": (rec, out)}


@pytest.fixture
def recordings(drawn, tmp_path) -> Path:
    """This test's copy of the shared recordings: the commands lock what they read."""
    return Path(shutil.copytree(drawn["rec"], tmp_path / "rec"))


def report_state(out: Path, rec: Path, old: dict[str, bytes], drawn: dict) -> str:
    if normalized(out, rec) == drawn["report"]:
        return "new"
    return "old" if visible(out) == old else "mixed"


@kills
@pytest.mark.parametrize(
    ("point", "now", "then", "outcome"),
    [
        ("staged", "old", "old", "removed an unfinished replacement of the report"),
        ("committed", "old", "new", "finished replacing the report"),
        ("rename:1", "mixed", "new", "finished replacing the report"),
        ("swapped:1", "new", "new", "finished replacing the report"),
    ],
)
def test_report_force_killed_in_its_commit(drawn, recordings, tmp_path, point, now, then, outcome):
    out = tmp_path / "rpt"
    old = plant_old(out, sorted(drawn["report"]), "fig9_gone.png")
    args = ["report", str(recordings), "--out", str(out), "--force"]
    killed_at(point, args, copy=drawn["copy"])
    assert report_state(out, recordings, old, drawn) == now
    assert hidden(out)  # what the next command puts right
    # the next command (here one that then refuses to replace the report) repairs it
    next_run(["report", str(recordings), "--out", str(out)], outcome)
    assert report_state(out, recordings, old, drawn) == then
    assert hidden(out, recordings) == []
    assert (out / USER_FILE).read_text() == "mine"


@kills
@pytest.mark.parametrize(("figures", "work"), [(1, "copied"), (3, "drawn")])
def test_report_force_killed_while_drawing_keeps_the_old_report(
    drawn, recordings, tmp_path, monkeypatch, figures, work
):
    out = tmp_path / "rpt"
    old = plant_old(out, ["REPORT.md", "metrics.json", "fig5_param_error.png"], "fig9_gone.png")
    args = ["report", str(recordings), "--out", str(out), "--force"]
    copy = drawn["copy"] if work == "copied" else None
    killed_when(lambda: staged(out, ".png") >= figures, args, copy=copy)
    assert report_state(out, recordings, old, drawn) == "old"
    copied(monkeypatch, drawn["copy"])  # the next command's drawing (test_experience redraws)
    next_run(args, "removed an unfinished replacement of the report")  # and "draws" it anew
    assert report_state(out, recordings, old, drawn) == "new"
    assert hidden(out) == []
    assert (out / USER_FILE).read_text() == "mine"


# ----------------------------------------------------------------------------------------------
# repro reproduce --force


def reproduction_state(rec: Path, out: Path, old: dict, names: dict) -> str:
    """ "old", "new" (complete, the report drawn from these very recordings) or "mixed"."""
    if visible(rec) == old["rec"] and visible(out) == old["report"]:
        return "old"
    if sorted(visible(rec)) != names["rec_names"] or sorted(visible(out)) != names["report_names"]:
        return "mixed"
    evaluation = json.loads((rec / "evaluation.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    digests = {name: file_sha256(rec / name) for name in evaluation["recordings"]}
    if digests != evaluation["recordings"] or metrics["elapsed_s"] != evaluation["elapsed_s"]:
        return "mixed"
    return "new"


@pytest.fixture
def old_reproduction(reproduced, tmp_path) -> dict:
    rec, out = tmp_path / "rec", tmp_path / "out"
    old = {
        "rec": plant_old(rec, reproduced["rec_names"], "train-previous-s0.mcap"),
        "report": plant_old(out, reproduced["report_names"], "fig9_gone.png"),
    }
    args = ["reproduce", *SMALL, "--out", str(out), "--recordings", str(rec), "--force"]
    return {"rec": rec, "out": out, "old": old, "args": args}


@kills
@pytest.mark.parametrize(
    ("point", "then", "outcome"),
    [
        ("learning", "old", "removed an unfinished replacement of the recordings"),
        ("rename:3", "new", "finished replacing the recordings and report"),
        ("swapped:1", "new", "finished replacing the recordings and report"),
        ("rename:last", "new", "finished replacing the recordings and report"),
    ],
)
def test_reproduce_force_killed_keeps_one_whole_reproduction(
    reproduced, old_reproduction, point, then, outcome
):
    rec, out, old, args = (old_reproduction[k] for k in ("rec", "out", "old", "args"))
    if point == "learning":  # the training run is recorded, the held-out tasks are learned
        killed_when(lambda: staged(rec, ".mcap") >= 2, args)
        assert reproduction_state(rec, out, old, reproduced) == "old"
    else:  # the report's files are renamed first, then the recordings'
        last = len(reproduced["report_names"]) + len(reproduced["rec_names"]) - 1
        killed_at(point.replace("last", str(last)), args, copy=reproduced["copy"])
    assert hidden(rec, out)
    # `repro report` of those recordings repairs both folders, then refuses to replace
    stderr = next_run(["report", str(rec), "--out", str(out)], outcome)
    assert "already holds a report" in stderr
    assert reproduction_state(rec, out, old, reproduced) == then
    assert hidden(rec, out) == []
    assert (rec / USER_FILE).read_text() == (out / USER_FILE).read_text() == "mine"


@kills
def test_a_killed_reproduce_force_is_cleaned_up_by_the_next_one(
    reproduced, old_reproduction, monkeypatch
):
    rec, out, old, args = (old_reproduction[k] for k in ("rec", "out", "old", "args"))
    killed_at("staged", args, copy=reproduced["copy"])
    assert reproduction_state(rec, out, old, reproduced) == "old"
    assert len(hidden(rec, out)) == 2
    copied(monkeypatch, reproduced["copy"])  # the learning and drawing (`reproduced`'s are real)
    done = in_process(args)
    assert done.exit_code == 0, done.output
    notes = [line for line in done.stderr.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "removed an unfinished replacement of the recordings and" in notes[0]
    assert reproduction_state(rec, out, old, reproduced) == "new"
    assert hidden(rec, out) == []


# ----------------------------------------------------------------------------------------------
# What the recovery does with what it finds (no process killed: the leftovers are made by hand)


def report_set(folder: Path) -> replacing.FileSet:
    from repro.cli.study import _report_set

    return _report_set(folder)


def test_an_old_report_moved_aside_by_an_older_version_comes_back(tmp_path):
    out = tmp_path / "rpt"
    stash = out / ".repro-replaced.abcdefgh"
    stash.mkdir(parents=True)
    for name in ("REPORT.md", "metrics.json", "fig5_param_error.png"):
        (stash / name).write_text(f"old {name}")
    (out / "fig5_param_error.png").write_text("new, drawn before the kill")
    (out / "fig6_distance_before_learning.png").write_text("new, drawn before the kill")
    (out / USER_FILE).write_text("mine")
    notes: list[str] = []
    replacing.recover_replacements(report_set(out), note=notes.append)
    assert len(notes) == 1 and "restored the previous report" in notes[0]
    assert visible(out) == {
        n: f"old {n}".encode() for n in ("REPORT.md", "metrics.json", "fig5_param_error.png")
    }
    assert hidden(out) == [] and (out / USER_FILE).read_text() == "mine"


def test_an_old_report_moved_aside_is_dropped_when_a_complete_one_replaced_it(tmp_path):
    out = tmp_path / "rpt"
    stash = out / ".repro-replaced.abcdefgh"
    stash.mkdir(parents=True)
    (stash / "REPORT.md").write_text("old")
    new = {"REPORT.md": b"new", "metrics.json": b"{}"}
    for name, data in new.items():
        (out / name).write_bytes(data)
    notes: list[str] = []
    replacing.recover_replacements(report_set(out), note=notes.append)
    assert len(notes) == 1 and "removed the previous report" in notes[0]
    assert visible(out) == new and hidden(out) == []


def test_a_journal_naming_files_elsewhere_is_not_obeyed(tmp_path):
    out, elsewhere = tmp_path / "rpt", tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "REPORT.md").write_text("keep")
    staging = out / ".repro-replacing.abcdefgh"
    staging.mkdir(parents=True)
    (out / "REPORT.md").write_text("old")
    parts = [
        {"folder": str(out), "staging": str(staging), "what": "report", "move": ["../x"]},
        {
            "folder": str(elsewhere),
            "staging": str(elsewhere),
            "what": "report",
            "remove": ["REPORT.md"],
        },
    ]
    doc = {"format": "repro-replace", "state": "swap", "parts": parts}
    (staging / ".replace.json").write_text(json.dumps(doc))
    notes: list[str] = []
    replacing.recover_replacements(report_set(out), note=notes.append)
    assert len(notes) == 1 and "removed an unfinished replacement" in notes[0]
    assert (out / "REPORT.md").read_text() == "old" and hidden(out) == []
    assert (elsewhere / "REPORT.md").read_text() == "keep"


def test_a_folder_that_a_live_command_holds_is_left_alone(tmp_path):
    out = tmp_path / "rpt"
    staging = out / ".repro-replacing.abcdefgh"
    staging.mkdir(parents=True)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDONLY);"
            " fcntl.flock(fd, fcntl.LOCK_EX); print(flush=True); time.sleep(60)",
            str(out),
        ],
        stdout=subprocess.PIPE,
    )
    try:
        holder.stdout.readline()  # the lock is held
        with pytest.raises(safeio.OutputInUseError, match="in use by another repro process"):
            replacing.recover_replacements(report_set(out), note=lambda _m: None)
        assert staging.is_dir()
    finally:
        holder.kill()
        holder.wait()
