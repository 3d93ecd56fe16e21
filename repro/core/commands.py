"""Commands the project prints, spelled so that they run as printed.

`make setup` installs `repro` and `rerun` into ``.venv/bin``, which is not on PATH unless the
environment is activated. Every command repro prints for the user to type (hints in errors,
`repro view`'s "open it", REPORT.md's "redraw", `repro inspect --config`'s header) therefore
names the program with `program`: the bare name when it is on PATH and is this environment's,
otherwise its path relative to the current directory (``.venv/bin/repro`` from the repository
root), or its absolute path when that is outside the current directory.
"""

from __future__ import annotations

import os
import shlex
import shutil
import sys
from pathlib import Path

__all__ = ["command", "program"]


def program(name: str = "repro") -> str:
    """How to type the console script `name` of this Python environment (see the module)."""
    script = Path(sys.executable).parent / name
    if not script.is_file():
        return name
    found = shutil.which(name)
    if found is not None and Path(found).resolve() == script.resolve():
        return name
    try:
        rel = os.path.relpath(script)
    except ValueError:  # another drive (Windows)
        return str(script)
    if rel.startswith(".."):
        return str(script)
    return rel if os.sep in rel else os.path.join(".", rel)


def command(name: str, *args: object) -> str:
    """A whole command line: `program(name)` and the arguments, quoted for a POSIX shell."""
    return shlex.join([program(name), *(str(a) for a in args)])
