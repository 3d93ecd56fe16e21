"""Runs `repro` with the extras' modules made unimportable: what the runtime install alone
(`pip install .`, as `make demo` installs it) gives a user.

``python tests/blocked_extras.py ARGS...`` is ``repro ARGS...`` in a process where importing
a top-level module of `EXTRAS_ONLY` raises ImportError, so a command that needs one of them
fails the way it would without it.
"""

from __future__ import annotations

import sys

EXTRAS_ONLY = ("rerun", "ray", "playwright", "pytest", "ruff", "mypy")
"""Top-level modules of the extras: `dev`, `ray`, `web` and `view`."""


class Block:
    """A meta path finder that refuses the modules of `EXTRAS_ONLY`."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in EXTRAS_ONLY:
            raise ImportError("blocked for the test: " + name)


if __name__ == "__main__":
    sys.meta_path.insert(0, Block())
    sys.argv = ["repro", *sys.argv[1:]]
    from repro.cli import main

    main()
