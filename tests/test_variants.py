"""Domain variants: the dm_control task and the fast engine apply the same release window, and
the paper's domain is unchanged by the option (same config text, same recorded messages)."""

import numpy as np
import pytest

import dmc_dart
from dmc_dart.variants import VARIANTS, get_variant
from repro.core.config import ConfigError, load_config
from repro.learning.dmp import default_policy
from repro.learning.engine import Engine, run_dm_control
from repro.recording import message_digest
from repro.runs.run import run_experiment


def _late_policies(n=4, seed=0):
    """Policies whose own release comes after the reach variant's 0.21 s deadline."""
    rng = np.random.default_rng(seed)
    th = np.tile(default_policy(0.2, 3.0), (n, 1))  # lambda 0.2: release at 0.40 s
    th[:, 2:] += rng.normal(0, 10, (n, 35))
    return th


def test_reach_variant_engine_matches_dm_control():
    policies = _late_policies()
    target = (2.0, 1.0)
    with Engine(nthread=0, variant="reach") as fast, Engine(nthread=0) as plain:
        got = fast.simulate(policies, target)
        free = plain.simulate(policies, target)
    deadline = round(get_variant("reach").release_by / 0.002)
    assert np.all(got.release_steps == deadline)
    assert np.all(free.release_steps > deadline)
    assert np.max(np.linalg.norm(got.hits - free.hits, axis=1)) > 0.1  # the window matters
    env = dmc_dart.load("throw", task_kwargs={"target": target, "variant": "reach"})
    for b, theta in enumerate(policies):
        hit, surface, _, _, _ = run_dm_control(theta, target, env=env)
        assert surface == got.surfaces[b]
        assert np.linalg.norm(hit - got.hits[b]) < 1e-4


def test_unknown_variant_is_refused():
    with pytest.raises(ValueError, match="unknown domain variant 'far'"):
        dmc_dart.load("throw", task_kwargs={"variant": "far"})
    with pytest.raises(ConfigError, match="domain.variant must be one of"):
        load_config("smoke", ("domain.variant=far",))
    assert set(VARIANTS) >= {"default", "reach"}


def test_config_text_names_only_a_non_default_variant():
    assert "[domain]" not in load_config("smoke").to_toml()
    text = load_config("reach").to_toml()
    assert '[domain]\nvariant = "reach"' in text
    assert load_config("reach").domain.variant == "reach"


def test_default_variant_records_the_same_messages(tmp_path):
    overrides = ("experiment.n_tasks=2", "experiment.max_updates=3")
    plain = load_config("smoke", overrides)
    explicit = load_config("smoke", (*overrides, 'domain.variant="default"'))
    reach = load_config("smoke", (*overrides, 'domain.variant="reach"'))
    paths = {}
    for name, cfg in (("plain", plain), ("explicit", explicit), ("reach", reach)):
        paths[name] = tmp_path / f"{name}.mcap"
        run_experiment(cfg, 0, paths[name], force=True, quiet=True, command_line="test")
    assert message_digest(paths["plain"]) == message_digest(paths["explicit"])
    assert message_digest(paths["plain"]) != message_digest(paths["reach"])


def test_engine_of_another_variant_is_refused(tmp_path):
    cfg = load_config("smoke", ('domain.variant="reach"',))
    with Engine(nthread=0) as engine, pytest.raises(ValueError, match="variant"):
        run_experiment(cfg, 0, None, quiet=True, engine=engine)


def test_families_count_g_signs_per_side():
    from repro.study.reach import families

    tasks = np.array([[-2.0, 1.0], [-1.0, 3.0], [1.0, 3.0], [2.0, 1.0]])
    policies = np.zeros((4, 37))
    policies[:, 1] = [-3.0, 2.0, 4.0, 5.0]
    assert families(tasks, policies) == {
        "left_g_pos": 1,
        "left_g_neg": 1,
        "right_g_pos": 2,
        "right_g_neg": 0,
    }


def test_reach_boundary_lies_between_the_two_reaches():
    from repro.learning.reach import ReachMap

    angles = np.linspace(0.0, 3.0, 7)
    m = ReachMap(
        get_variant("reach"),
        np.zeros((7, 2)),
        angles,
        {1: angles >= 1.0, -1: angles <= 2.0},
        {1: np.zeros(7, int), -1: np.zeros(7, int)},
    )
    assert m.extent(1) == (1.0, 3.0) and m.extent(-1) == (0.0, 2.0)
    assert m.boundary() == pytest.approx(1.5)
    both = ReachMap(m.variant, m.targets, angles, {1: angles >= 0, -1: angles >= 0}, m.updates)
    assert both.boundary() is None  # one family everywhere: no boundary
