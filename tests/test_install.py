"""The runtime install (`pip install .`, what `make demo` installs) is enough for the main job:
the study and its report import none of the extras (the Rerun SDK, Ray, Playwright, the dev
tools), and `repro view` without the Rerun SDK is one line saying how to install it."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from click.testing import CliRunner

from repro.cli import main

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~\[ ;]", requirement, maxsplit=1)[0].lower()


def test_runtime_dependencies_leave_the_extras_out():
    runtime = {_name(d) for d in PROJECT["dependencies"]}
    extras = {_name(d) for ds in PROJECT["optional-dependencies"].values() for d in ds}
    heavy = {"rerun-sdk", "ray", "playwright", "pytest", "ruff", "mypy"}
    assert runtime.isdisjoint(heavy)
    assert heavy <= extras


def test_the_study_and_its_report_run_without_the_extras(demo_study):
    """The demo study of tests/conftest.py ran with the extras' modules unimportable."""
    assert demo_study["returncode"] == 0, demo_study["stderr"][-2000:]
    assert (demo_study["out"] / "REPORT.md").is_file()
    assert (demo_study["out"] / "metrics.json").is_file()


def test_view_without_rerun_is_one_line(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "rerun" else real(name, *a)
    )
    rec = tmp_path / "run.mcap"
    rec.write_bytes(b"")
    result = CliRunner().invoke(main, ["view", str(rec)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: repro view needs the Rerun SDK")
    assert "pip install 'repro[view]'" in lines[0]
