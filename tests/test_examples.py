"""The scripts in examples/ run as a user runs them (a fresh interpreter, from the repository
root) and do what they say: learn tasks, fit a skill, throw its prediction."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def test_there_are_examples():
    assert EXAMPLES, "examples/ holds the scripts using the library's API"


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    env = {**os.environ, "MUJOCO_GL": "disable", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, str(script), "5"],
        cwd=tmp_path,  # writes nothing: the folder it runs in stays empty
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert list(tmp_path.iterdir()) == []
    lines = done.stdout.strip().splitlines()
    if script.name == "learn_and_fit.py":
        assert [int(re.match(r"task (\d+):", line)[1]) for line in lines[:-1]] == list(range(5))
        found = re.search(r"fitted on (\d+) solved tasks.*, ([\d.]+) cm away", lines[-1])
        assert found, lines[-1]
        assert 2 <= int(found[1]) <= 5
        assert sum(", solved after" in line for line in lines[:-1]) == int(found[1])
        assert 0 <= float(found[2]) < 1000  # a hit on the room's walls, ceiling or floor
