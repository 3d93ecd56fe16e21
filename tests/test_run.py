"""`repro run` end to end: what is recorded, determinism, kill and resume (issue 3)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main
from repro.core.config import load_config
from repro.learning.engine import Engine
from repro.runs.run import run_experiment

SMOKE = ("experiment.n_tasks=4",)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "smoke.mcap"
    summary = run_experiment(load_config("smoke", SMOKE), 0, path, command_line="test")
    return path, summary


def test_recording_holds_what_the_run_computed(smoke_run):
    path, summary = smoke_run
    r = rec.read_recording(path)
    assert r.complete and r.finished and len(r.tasks) == 4 == summary["tasks"]
    assert len(r.rollouts) == summary["rollouts"]
    # every recorded rollout: rethrowing its policy gives exactly the recorded hit
    engine = Engine(nthread=0)
    for t in r.tasks:
        rows = np.arange(t.first_rollout, t.last_rollout + 1)
        target = (t.target_x, t.target_z)
        again = engine.simulate(r.rollouts.thetas[rows], target)
        np.testing.assert_array_equal(again.hits, r.rollouts.hits[rows])
        np.testing.assert_array_equal(again.returns, r.rollouts.returns[rows])
        # the final policy really solved the task
        d = engine.simulate(t.final_policy, target).distances[0]
        assert t.solved == (d <= 0.05)
        assert t.updates_used + 1 == len(r.task_updates(t.task_id))
        # joint trajectories end at release, with the recorded angles
        i = rows[0]
        q = r.rollouts.joint_traj(i)
        res = engine.simulate(r.rollouts.thetas[i], target, trajectories=True, traj_stride=10)
        np.testing.assert_allclose(q, res.joint_traj[0], atol=1e-6)
    # the run carries its configuration, seeds, versions and command line
    assert r.run_info.config_toml == load_config("smoke", SMOKE).to_toml()
    assert r.run_info.root_seed == 0 and len(r.run_info.task_seeds) == 4
    assert {"mujoco", "numpy", "python"} <= set(r.run_info.versions)
    assert r.provenance["command_line"] == "test"
    assert b"<mujoco" in r.attachments["dart.xml"]


def test_same_seed_same_content_other_seed_differs(smoke_run, tmp_path):
    path, _ = smoke_run
    again = tmp_path / "again.mcap"
    run_experiment(load_config("smoke", SMOKE), 0, again, command_line="other command")
    assert rec.message_digest(again) == rec.message_digest(path)
    other = tmp_path / "other.mcap"
    run_experiment(load_config("smoke", SMOKE), 1, other)
    assert rec.message_digest(other) != rec.message_digest(path)


def test_same_seed_same_skill(smoke_run, tmp_path):
    from repro.skill.train import fit_skill

    path, _ = smoke_run
    again = tmp_path / "again.mcap"
    run_experiment(load_config("smoke", SMOKE), 0, again)
    grid = dmc_dart_surface(25)
    preds = []
    for p in (path, again):
        skill, summary = fit_skill([rec.read_recording(p, load_trajectories=False)], cv_folds=0)
        preds.append((skill.predict(grid), skill.predict_chart(grid), summary["n_charts"]))
    np.testing.assert_array_equal(preds[0][0], preds[1][0])
    np.testing.assert_array_equal(preds[0][1], preds[1][1])
    assert preds[0][2] == preds[1][2]


def dmc_dart_surface(n):
    import dmc_dart

    return dmc_dart.surface_point(np.linspace(0.05, 9.95, n))


def test_existing_output_is_never_overwritten(smoke_run):
    path, _ = smoke_run
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="--force"):
        run_experiment(load_config("smoke", SMOKE), 0, path)
    assert path.read_bytes() == before


def _cli(*args, **kw):
    env = dict(os.environ, MUJOCO_GL="disable")
    return subprocess.Popen(
        [sys.executable, "-m", "repro.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


@pytest.mark.integration
def test_resume_after_a_real_kill_gives_the_uninterrupted_content(tmp_path):
    overrides = ["--set", "experiment.n_tasks=8", "--set", "experiment.init=scratch"]
    full = tmp_path / "full.mcap"  # uninterrupted, in this process
    args = ["run", "--config", "paper", *overrides, "--quiet"]
    assert CliRunner().invoke(main, [*args, "--out", str(full)]).exit_code == 0
    killed = tmp_path / "killed.mcap"
    p = _cli("run", "--config", "paper", *overrides, "--out", str(killed), "--quiet")
    # kill it once at least 2 tasks are safely on disk, well before the end
    deadline = time.time() + 120
    while time.time() < deadline:
        if killed.exists() and killed.stat().st_size > 0:
            try:
                n = len(rec.completed_prefix(killed).tasks)
            except rec.RecordingError:
                n = 0
            if n >= 2:
                break
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    partial = rec.read_recording(killed)
    assert not partial.complete, "the run finished before it could be killed"
    done = len(rec.completed_prefix(killed).tasks)
    assert 2 <= done < 8
    # the next command, in this process
    resumed = CliRunner().invoke(main, [*args, "--out", str(killed), "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert rec.read_recording(killed).finished
    assert rec.message_digest(killed) == rec.message_digest(full)
    assert not Path(str(killed) + ".resume-tmp").exists()


def test_resume_refuses_another_config(smoke_run, tmp_path):
    path, _ = smoke_run
    with pytest.raises(ValueError, match="different config"):
        run_experiment(load_config("smoke", ("experiment.n_tasks=5",)), 0, path, resume=True)


def test_interrupted_task_leaves_no_partial_data_and_resumes(smoke_run, tmp_path, monkeypatch):
    """Ctrl-C in the middle of a task: the file keeps every completed task and nothing of the
    interrupted one (its batches are written only when it ends), and --resume completes it to
    the uninterrupted content."""
    from repro.learning import experiment

    path, _ = smoke_run
    out = tmp_path / "interrupted.mcap"
    full = rec.read_recording(path, load_trajectories=False)
    first_task_batches = int(full.rollouts.update[full.tasks[0].last_rollout]) + 1
    real = experiment.Engine.simulate
    calls = {"n": 0}

    def simulate(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == first_task_batches + 2:  # a few batches into a later task
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(experiment.Engine, "simulate", simulate)
    with pytest.raises(KeyboardInterrupt):
        run_experiment(load_config("smoke", SMOKE), 0, out)
    monkeypatch.setattr(experiment.Engine, "simulate", real)
    partial = rec.read_recording(out)
    assert not partial.complete
    done = len(partial.tasks)
    assert 1 <= done < 4
    # nothing after the last completed task: no rollouts or updates of the interrupted one
    assert len(partial.rollouts) == partial.tasks[-1].last_rollout + 1
    assert partial.updates[-1].task_id == partial.tasks[-1].task_id
    summary = run_experiment(load_config("smoke", SMOKE), 0, out, resume=True)
    assert summary["resumed_from_task"] == done
    assert rec.message_digest(out) == rec.message_digest(path)


def test_a_run_refuses_an_engine_of_another_domain_variant(tmp_path):
    """Its throws would not be the config's: refused before anything is recorded, and the
    engine it was handed is left open for its owner."""
    out = tmp_path / "run.mcap"
    with Engine(nthread=0, variant="reach") as engine:
        with pytest.raises(ValueError, match="domain variant 'reach', the config 'default'"):
            run_experiment(load_config("smoke"), 0, out, engine=engine)
        assert engine.simulate(np.zeros((1, 37)), (2.0, 1.0)).distances.shape == (1,)
    assert not out.exists()
