"""The `repro run` protocol without files (issue 3): real targets learned to 5 cm."""

import numpy as np

import dmc_dart
from repro.core.config import load_config
from repro.learning.dmp import default_policy
from repro.learning.engine import Engine
from repro.learning.experiment import initial_policy, learn_task
from repro.learning.selection import task_targets


def test_targets_are_seeded_and_splits_differ():
    t1, s1 = task_targets(3, 10)
    t2, s2 = task_targets(3, 10)
    t3, _ = task_targets(3, 10, "test")
    np.testing.assert_array_equal(t1, t2)
    assert s1 == s2 and len(set(s1)) == 10
    assert not np.allclose(t1, t3)
    for t in t1:
        dmc_dart.validate_target(t)


def test_learns_targets_on_both_walls_and_ceiling_to_threshold():
    config = load_config("smoke")
    targets = [
        (-2.0, 1.2),
        (-1.2, 3.0),
        (1.0, 3.0),
        (2.0, 1.8),
    ]  # not mid-ceiling: slow from scratch
    with Engine() as engine:
        for i, target in enumerate(targets):
            out = learn_task(engine, target, default_policy(), config, np.random.default_rng(i))
            assert out.solved, (target, out.best_distance)
            hit = engine.simulate(out.final_policy, target)
            assert hit.distances[0] <= 0.05  # the recorded final policy really hits
            assert len(out.thetas) == out.updates_used + 1


def test_same_seed_same_learning():
    config = load_config("smoke")
    with Engine() as engine:
        a = learn_task(engine, (2.0, 1.0), default_policy(), config, np.random.default_rng(5))
        b = learn_task(engine, (2.0, 1.0), default_policy(), config, np.random.default_rng(5))
    np.testing.assert_array_equal(a.final_policy, b.final_policy)
    assert a.updates_used == b.updates_used


def test_initialisation_rules():
    config = load_config("smoke")
    solved = [
        (0, np.array([-2.0, 1.0]), np.full(37, 1.0)),
        (1, np.array([2.0, 1.0]), np.full(37, 2.0)),
    ]
    p, src = initial_policy("nearest", (-2.0, 1.5), solved, config)
    assert src == 0 and p[0] == 1.0
    p, src = initial_policy("previous", (-2.0, 1.5), solved, config)
    assert src == 1
    p, src = initial_policy("scratch", (-2.0, 1.5), solved, config)
    assert src == -1 and np.array_equal(p, default_policy())
    p, src = initial_policy("nearest", (-2.0, 1.5), [], config)
    assert src == -1


def test_solved_by_policy_waits_for_the_mean_policy_itself():
    target = (2.0, 1.5)
    by_rollout = load_config("paper", ("experiment.max_updates=60",))
    by_policy = load_config("paper", ("experiment.max_updates=60", 'experiment.solved_by="policy"'))
    with Engine() as engine:
        a = learn_task(engine, target, default_policy(), by_rollout, np.random.default_rng(4))
        b = learn_task(engine, target, default_policy(), by_policy, np.random.default_rng(4))
        assert engine.simulate(b.final_policy, target).distances[0] <= 0.05
    assert a.solved and b.solved
    assert b.updates_used >= a.updates_used  # same random stream, a stricter criterion
    np.testing.assert_array_equal(b.final_policy, b.thetas[-1])  # the mean policy theta_k


def test_solved_by_policy_needs_the_mean_in_every_batch():
    import pytest

    from repro.core.config import ConfigError

    with pytest.raises(ConfigError, match="include_mean"):
        load_config("paper", ('experiment.solved_by="policy"', "power.include_mean=false"))
