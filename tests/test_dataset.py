"""The training set K and trajectory reuse (issue 4)."""

import numpy as np
import pytest

import dmc_dart
from repro import recording as rec
from repro.core.config import load_config
from repro.learning.engine import Engine
from repro.runs.run import run_experiment
from repro.skill.dataset import ReuseRules, training_set
from repro.skill.fitting import fit_dataset, recording_config, sample_charts


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("ds") / "r.mcap"
    # a tight update budget so that some tasks stay unsolved
    run_experiment(
        load_config("smoke", ("experiment.n_tasks=8", "experiment.max_updates=5")), 1, path
    )
    return rec.read_recording(path, load_trajectories=False)


def test_plain_set_is_the_solved_tasks(recording):
    ds = training_set([recording])
    solved = [t for t in recording.tasks if t.solved]
    assert len(ds) == len(solved) == ds.report["solved"]
    assert ds.report["unsolved_left_out"] == len(recording.tasks) - len(solved)
    for t, x, p in zip(solved, ds.tasks, ds.policies, strict=True):
        np.testing.assert_array_equal(x, [t.target_x, t.target_z])
        np.testing.assert_array_equal(p, t.final_policy)
    assert len(training_set([recording], max_tasks=3)) == sum(t.solved for t in recording.tasks[:3])


@pytest.mark.parametrize("source", ["updates", "rollouts"])
def test_reused_samples_obey_the_rules(recording, source):
    rules = ReuseRules(source=source, max_per_task=4)
    ds = training_set([recording], reuse=rules)
    extra = ds.source == source
    assert extra.sum() == ds.report["samples"][source] > 0
    table = recording.rollouts
    solved_ids = {t.task_id for t in recording.tasks if t.solved}
    engine = Engine(nthread=0)
    per_task = {}
    for x, p, tid in zip(ds.tasks[extra], ds.policies[extra], ds.task_id[extra], strict=True):
        assert int(tid) in solved_ids  # only solved tasks' trajectories
        per_task[int(tid)] = per_task.get(int(tid), 0) + 1
        dmc_dart.validate_target(x)  # landed on a wall or the ceiling, never the floor
        # the policy was executed while learning that task (a warm start repeats policies
        # across tasks, so look within the task)
        row = np.flatnonzero(np.all(table.thetas == p, axis=1) & (table.task_id == tid))
        assert row.size >= 1
        if source == "updates":
            assert np.any(table.index[row] == 0)  # the batch's mean policy
        # the label is exactly where this policy's dart lands
        np.testing.assert_array_equal(engine.simulate(p, x).hits[0], x)
        task = next(t for t in recording.tasks if t.task_id == tid)
        assert not np.array_equal(p, task.final_policy)
        assert not np.array_equal(p, task.initial_policy)
    assert max(per_task.values()) <= 4


def test_reused_samples_inherit_their_tasks_chart(recording):
    ds = training_set([recording], reuse=ReuseRules(source="rollouts", max_per_task=3))
    skill, analysis = fit_dataset(ds, n_neighbors=2, config=recording_config([recording]))
    labels = sample_charts(ds, analysis)
    finals = ds.source == "final"
    np.testing.assert_array_equal(labels[finals], analysis.labels)
    for i in np.flatnonzero(~finals):
        j = np.flatnonzero(finals & (ds.task_id == ds.task_id[i]))[0]
        assert labels[i] == labels[j]
    assert skill.predict(ds.tasks[:2]).shape == (2, 37)


def test_rules_refuse_bad_values():
    with pytest.raises(ValueError, match="updates or rollouts"):
        ReuseRules(source="everything")
    with pytest.raises(ValueError, match="max_per_task"):
        ReuseRules(max_per_task=0)
