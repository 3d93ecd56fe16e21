"""`repro inspect`: integer counts, the per-task table, and --config as a file that re-runs the
recording to the same messages (issue 13)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("inspect") / "run.mcap"
    args = ["run", "--config", "smoke", "--set", "experiment.n_tasks=3", "--seed", "5"]
    result = CliRunner().invoke(main, [*args, "--set", "power.sigma_w=4.5", "--out", str(path)])
    assert result.exit_code == 0, result.output
    return path


def test_json_counts_are_integers(runner, recorded):
    data = json.loads(runner.invoke(main, ["inspect", str(recorded), "--json"]).output)
    for key in ("tasks", "solved", "updates", "rollouts", "messages", "n_tasks", "file_bytes"):
        assert type(data[key]) is int, key
    for key in ("updates_per_task", "batches_per_task", "rollouts_per_task"):
        assert type(data[key]["max"]) is int, key
    for t in data["per_task"]:
        assert all(type(t[k]) is int for k in ("task_id", "updates", "batches", "rollouts"))


def test_text_mode_has_a_per_task_table(runner, recorded):
    result = runner.invoke(main, ["inspect", str(recorded)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    head = next(i for i, line in enumerate(lines) if line.lstrip().startswith("task  target"))
    r = rec.read_recording(recorded, load_trajectories=False)
    rows = lines[head + 1 : head + 1 + len(r.tasks)]
    for row, t in zip(rows, r.tasks, strict=True):
        cells = row.replace(",", " ").split()
        assert int(cells[0]) == t.task_id
        assert float(cells[1]) == pytest.approx(t.target_x, abs=0.005)
        assert float(cells[2]) == pytest.approx(t.target_z, abs=0.005)
        assert cells[4] == ("yes" if t.solved else "NO")
        assert int(cells[5]) == t.updates_used and int(cells[6]) == t.rollouts_used
        assert float(cells[7]) == pytest.approx(100 * t.best_distance, abs=0.05)
    assert "max " in result.output and ".0," not in result.output.split("max ")[1][:6]


def test_config_round_trip_gives_the_same_digest(runner, recorded, tmp_path):
    result = runner.invoke(main, ["inspect", str(recorded), "--config"])
    assert result.exit_code == 0, result.output
    assert "sigma_w = 4.5" in result.output and "n_tasks = 3" in result.output
    cfg = tmp_path / "config.toml"
    cfg.write_text(result.output)
    again = tmp_path / "again.mcap"
    args = ["run", "--config", str(cfg), "--seed", "5", "--out", str(again), "--quiet"]
    assert runner.invoke(main, args).exit_code == 0
    assert rec.message_digest(again) == rec.message_digest(recorded)
    # the printed seed is the recording's
    assert "--seed 5" in result.output


def test_config_excludes_json(runner, recorded):
    result = runner.invoke(main, ["inspect", str(recorded), "--config", "--json"])
    assert result.exit_code == 2 and result.output.startswith("error:")
