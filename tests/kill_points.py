"""`repro` that SIGKILLs itself at a chosen point of a ``--force`` replacement, for
tests/test_replace.py: ``python tests/kill_points.py POINT ARGS...`` runs ``repro ARGS...``.

POINT is one of

``staged``
    every new set is complete in its staging folder; the commit is not written yet;
``committed``
    the commit (the journal that decides the swap) is written; nothing is renamed yet;
``rename:K``
    right after the K-th file renamed out of a staging folder into its output folder;
``swapped:K``
    right after the K-th output folder's swap, before its staging folder is removed;
``never``
    no point: the command runs on (the test kills it when it sees fit).

The points are found by wrapping functions of `repro.core.replacing` in this process only:
the code under test carries no hook for them.

``python tests/kill_points.py POINT --copy REC OUT ARGS...`` replaces the study's work by
copies (`stand_ins`): `repro report` copies the report in OUT (the folder names its REPORT.md
holds, REC and OUT, replaced by those of this command) and `repro reproduce` copies the
recordings in REC and the report in OUT into the folders the command gives them, one file at
a time (`PAUSE_S` apart at the point ``never``). Everything else is the real command: its
recovery, its checks, its locks and its replacement of the real file names. A kill test then
costs a second, not a whole study; REC and OUT are an undisturbed run's.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _before(module: object, name: str, k: int = 1) -> None:
    """Dies on the k-th call of ``module.name``, before it runs."""
    original: Callable = getattr(module, name)
    calls = [0]

    def wrapper(*args, **kwargs):
        calls[0] += 1
        if calls[0] == k:
            _die()
        return original(*args, **kwargs)

    setattr(module, name, wrapper)


def install(point: str) -> None:
    from repro.core import replacing

    what, _, k = point.partition(":")
    if what == "never":
        return
    if what == "staged":
        _before(replacing, "_commit")
    elif what == "committed":
        _before(replacing, "_finish")
    elif what == "swapped":
        _before(replacing, "_remove_staging", int(k))
    elif what == "rename":
        original = os.replace
        renames = [0]

        def replace(src, dst, **kwargs):
            original(src, dst, **kwargs)
            s = Path(src)
            if s.parent.name.startswith(replacing.STAGING_PREFIX) and not s.name.startswith("."):
                renames[0] += 1
                if renames[0] == int(k):
                    _die()

        os.replace = replace  # type: ignore[assignment]
    else:
        raise SystemExit(f"unknown kill point {point!r}")


PAUSE_S = 0.1
"""Pause after each file copied (`stand_ins`) with the point ``never``: a test that kills
while files are staged sees them appear one by one (a report's 30 files: 3 s). At the other
points the files are copied at once."""


def _copy_files(src: Path, dst: Path, renames: dict[str, str], pause: float) -> None:
    """Every visible file of `src` into `dst`, with the texts of `renames` replaced, `pause`
    seconds after each."""
    dst.mkdir(parents=True, exist_ok=True)
    for file in sorted(src.iterdir()):
        if file.name.startswith(".") or not file.is_file():
            continue
        data = file.read_bytes()
        for old, new in renames.items():
            data = data.replace(old.encode(), new.encode())
        (dst / file.name).write_bytes(data)
        time.sleep(pause)


def stand_ins(rec: Path, out: Path, pause: float = 0.0) -> dict[str, types.ModuleType]:
    """Stand-ins of the modules `repro.present.report` and `repro.study.reproduce` (the
    commands import them when they run) that copy `rec` and `out` instead of learning and
    drawing: {module name: module}."""

    def report(recording_dir, out_dir, *, log=None, names=None, workers=None) -> dict:
        shown_rec, shown_out = names or (recording_dir, out_dir)
        renames = {str(out): str(shown_out), str(rec): str(shown_rec)}
        _copy_files(out, Path(out_dir), renames, pause)
        return json.loads((Path(out_dir) / "metrics.json").read_text())

    def reproduce(config, options) -> dict:
        _copy_files(rec, Path(options.recordings_dir), {}, pause)
        _copy_files(out, Path(options.out_dir), {}, pause)
        return json.loads((Path(options.out_dir) / "metrics.json").read_text())

    modules = {}
    for name, fn in (("repro.present.report", report), ("repro.study.reproduce", reproduce)):
        modules[name] = types.ModuleType(name, "stand-in of tests/kill_points.py")
        setattr(modules[name], name.rsplit(".", 1)[1], fn)
    return modules


def main(argv: list[str]) -> None:
    install(argv[0])
    args = argv[1:]
    if args[:1] == ["--copy"]:
        pause = PAUSE_S if argv[0] == "never" else 0.0
        sys.modules.update(stand_ins(Path(args[1]), Path(args[2]), pause))
        args = args[3:]
    from repro.cli import main as cli

    cli(args, prog_name="repro")


if __name__ == "__main__":
    main(sys.argv[1:])
