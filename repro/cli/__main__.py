"""``python -m repro.cli``: the same as the ``repro`` command."""

from repro.cli import main

main()
