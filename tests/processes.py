"""Processes that must not outlive what started them, found in /proc (Linux): whether one is
alive, those whose command line names a folder, and the wait-then-kill of those left."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from pathlib import Path


def _state(pid: int) -> str | None:
    """The process's state letter (``/proc/PID/stat``), None when it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[0]  # after the name, which may hold spaces


def alive(pid: int) -> bool:
    """The process exists and is not a zombie (one that has exited, not yet reaped)."""
    return _state(pid) not in (None, "Z")


def naming(folder: Path) -> dict[int, str]:
    """The live processes other than this one whose command line names a path under
    `folder`: pid -> command line."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # it has just exited
            continue
        if str(folder) in cmdline and alive(int(entry.name)):
            found[int(entry.name)] = cmdline.strip()
    return found


def kill_left(find: Callable[[], dict[int, str]], seconds: float) -> dict[int, str]:
    """Gives the processes `find()` reports (pid -> what it is) `seconds` to end, kills those
    still running with SIGKILL and returns them (empty: none was left)."""
    deadline = time.monotonic() + seconds
    while (left := find()) and time.monotonic() < deadline:
        time.sleep(0.1)
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:  # it ended meanwhile
            pass
    return left
