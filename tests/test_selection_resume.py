"""A resumed actively selected run continues the same order (the selector replays its tasks)."""

from __future__ import annotations

from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main

SETTINGS = [
    "--config",
    "smoke",
    "--set",
    "experiment.selection=active",
    "--set",
    "experiment.n_tasks=6",
    "--set",
    "experiment.active_candidates=40",
    "--seed",
    "4",
    "--quiet",
]


def test_resumed_active_run_gives_the_uninterrupted_content(tmp_path):
    runner = CliRunner()
    full = tmp_path / "full.mcap"
    assert runner.invoke(main, ["run", *SETTINGS, "--out", str(full)]).exit_code == 0
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(full.read_bytes()[: int(full.stat().st_size * 0.55)])
    part = tmp_path / "part.mcap"
    r = runner.invoke(main, ["inspect", str(damaged), "--recover", str(part)])
    assert part.is_file(), r.output
    done = len(rec.read_recording(part).tasks)
    assert 1 <= done < 6
    r = runner.invoke(main, ["run", *SETTINGS, "--out", str(part), "--resume"])
    assert r.exit_code == 0, r.output
    a, b = rec.read_recording(part), rec.read_recording(full)
    assert [t.target_u for t in a.tasks] == [t.target_u for t in b.tasks]
    assert [t.selection_rule for t in a.tasks] == [t.selection_rule for t in b.tasks]
    assert rec.message_digest(part) == rec.message_digest(full)
