"""pyproject.toml lists every package and its data files, so an installed (not editable) repro
has all its code, its MJCF, its configs and the report's templates."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


DATA_FOLDERS = {"repro.configs", "repro.present.templates"}
"""Folders that hold only data (no __init__.py), listed as packages so that setuptools ships
their files without a warning."""


def test_pyproject_lists_every_package_folder():
    listed = set(SETUPTOOLS["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for base in ("repro", "dmc_dart")
        for p in (ROOT / base).rglob("__init__.py")
    }
    assert found | DATA_FOLDERS == listed


def _shipped(path: Path) -> bool:
    """Whether a package-data pattern of the listed package holding `path` matches it."""
    rel = path.relative_to(ROOT)
    for depth in range(len(rel.parts) - 1, 0, -1):
        package = ".".join(rel.parts[:depth])
        if package in SETUPTOOLS["packages"]:
            inside = Path(*rel.parts[depth:])
            patterns = SETUPTOOLS["package-data"].get(package, [])
            return any(
                inside.match(p) and len(inside.parts) == len(Path(p).parts) for p in patterns
            )
    return False


def test_every_data_file_ships():
    data = [
        p
        for base in ("repro", "dmc_dart")
        for p in (ROOT / base).rglob("*")
        if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts
    ]
    templates = [p for p in data if p.parent.name == "templates"]
    assert (ROOT / "repro/present/templates/REPORT.md.j2") in templates
    assert not [str(p.relative_to(ROOT)) for p in data if not _shipped(p)]
