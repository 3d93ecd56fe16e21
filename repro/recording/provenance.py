"""Provenance of a recording: library versions, the command line, the git commit, the host."""

from __future__ import annotations

import functools
import importlib.metadata
import platform
import shlex
import socket
import subprocess
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

__all__ = ["git_commit", "library_versions", "make_provenance"]

_VERSION_PACKAGES = {
    "repro": "repro",
    "numpy": "numpy",
    "mujoco": "mujoco",
    "dm_control": "dm-control",
    "scikit-learn": "scikit-learn",
    "mcap": "mcap",
    "protobuf": "protobuf",
}


def library_versions() -> dict[str, str]:
    """Versions for `RunInfo.versions`: repro, python, numpy, mujoco, dm_control, scikit-learn,
    mcap, protobuf (installed distribution metadata; nothing is imported).

    Read once per process (reading the metadata is not free, and a run asks for it often): the
    modules a process has imported do not change version under it.
    """
    return dict(_library_versions())


@functools.cache
def _library_versions() -> tuple[tuple[str, str], ...]:
    out = {"python": platform.python_version()}
    for key, dist in _VERSION_PACKAGES.items():
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = "not installed"
    return tuple(sorted(out.items()))


def make_provenance(argv: Sequence[str] | None = None) -> dict[str, str]:
    """Provenance for the metadata record: command line, git commit, hostname, start time.

    Parameters
    ----------
    argv : sequence of str, optional
        The command line (default ``sys.argv``).
    """
    argv = list(sys.argv if argv is None else argv)
    return {
        "command_line": shlex.join(argv),
        "git_commit": git_commit(),
        "hostname": socket.gethostname(),
        "start_time_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


@functools.cache
def git_commit() -> str:
    """The checkout's commit (``-dirty`` if tracked files differ from it), or "unknown".

    Asked of git once per process (two subprocesses): a `repro` command records
    the code it started with, even if files change while it runs.
    """
    repo = Path(__file__).resolve().parents[2]  # the checkout holding repro/recording/
    commit = "unknown"
    try:
        out = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        if out.returncode == 0:
            commit = out.stdout.strip()
            dirty = subprocess.run(
                ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                timeout=5,
                check=False,
            )
            if dirty.returncode == 0 and dirty.stdout.strip():
                commit += "-dirty"
    except (OSError, subprocess.SubprocessError):
        pass
    return commit


def media_type(name: str) -> str:
    suffix = Path(name).suffix.lower()
    return {
        ".xml": "application/xml",
        ".toml": "application/toml",
        ".json": "application/json",
        ".txt": "text/plain",
        ".png": "image/png",
    }.get(suffix, "application/octet-stream")
