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
    right after the K-th output folder's swap, before its staging folder is removed.

The points are found by wrapping functions of `repro.core.replacing` in this process only:
the code under test carries no hook for them.
"""

from __future__ import annotations

import os
import signal
import sys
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


def main(argv: list[str]) -> None:
    install(argv[0])
    from repro.cli import main as cli

    cli(argv[1:], prog_name="repro")


if __name__ == "__main__":
    main(sys.argv[1:])
