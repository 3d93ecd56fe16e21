"""pyproject.toml lists every package, so an installed (not editable) repro has all its code."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package_folder():
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for base in ("repro", "dmc_dart")
        for p in (ROOT / base).rglob("__init__.py")
    }
    assert found | {"repro.configs"} == listed
