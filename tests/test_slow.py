"""Long checks, kept out of the default run (`make test-slow`)."""

import numpy as np
import pytest

from repro import recording as rec
from repro.core.config import load_config
from repro.learning.engine import Engine, run_dm_control
from repro.runs.run import run_experiment

pytestmark = pytest.mark.slow


def test_paper_size_run_solves_every_target(tmp_path):
    path = tmp_path / "paper.mcap"
    summary = run_experiment(load_config("paper"), 0, path)
    r = rec.read_recording(path, load_trajectories=False)
    assert r.finished and len(r.tasks) == 60
    assert summary["solved"] == sum(t.solved for t in r.tasks) == 60
    assert len(r.rollouts) == summary["rollouts"]


def test_fast_engine_matches_dm_control_on_many_solved_policies(tmp_path):
    """Every final policy of a from-scratch run, thrown both ways: hit points agree."""
    path = tmp_path / "scratch.mcap"
    run_experiment(
        load_config("paper", ("experiment.n_tasks=30", "experiment.init=scratch")), 1, path
    )
    r = rec.read_recording(path, load_trajectories=False)
    engine = Engine(nthread=0)
    worst = 0.0
    for t in r.tasks:
        target = (t.target_x, t.target_z)
        fast = engine.simulate(t.final_policy, target)
        hit, surface, _, _, _ = run_dm_control(t.final_policy, target)
        assert surface == fast.surfaces[0]
        worst = max(worst, float(np.linalg.norm(hit - fast.hits[0])))
    assert worst < 1e-4, worst
