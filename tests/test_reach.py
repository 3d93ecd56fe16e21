"""The 2-D task space (interior targets, the flight's closest approach) and the measures of
`make reach` (repro.study.reach): the protocol's loop, the split against the boundary, the
report's verdicts."""

import numpy as np
import pytest

import dmc_dart
from dmc_dart import geometry
from repro.core.config import load_config
from repro.learning.dmp import default_policy
from repro.learning.engine import Engine
from repro.learning.interior import (
    InteriorEngine,
    in_region,
    interior_targets,
    learn_interior,
    learn_targets,
)
from repro.learning.selection import task_targets
from repro.present.reach_report import verdicts_markdown
from repro.recording import read_recording
from repro.runs.run import run_experiment
from repro.study.reach import _protocol_metrics, family_split, structure


def _flights(n=100, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform([-0.6, 0.9], [0.6, 2.1], (n, 2))
    v = rng.normal(0.0, 5.0, (n, 2))
    _, _, t = geometry.ballistic_hit(p, v)
    return p, v, t


@pytest.mark.parametrize("target", [(0.3, 2.4), (-1.5, 1.8), (1.0, 0.2)])
def test_flight_distance_is_the_closest_approach_of_the_sampled_flight(target):
    p, v, t = _flights()
    d = geometry.flight_distance(target, p, v, t)
    points = geometry.flight_path(p, v, t, n_points=20001)
    sampled = np.min(np.linalg.norm(points - np.asarray(target), axis=2), axis=1)
    assert np.all(d <= sampled + 1e-12)  # never farther than a point of the flight
    assert np.max(sampled - d) < 1e-6  # and as near as the nearest sample


def test_flight_distance_is_zero_at_the_hit_and_at_most_the_landing_distance():
    p, v, t = _flights()
    hits, _, _ = geometry.ballistic_hit(p, v)
    assert np.max(geometry.flight_distance(hits[0], p[:1], v[:1], t[:1])) < 1e-9
    target = np.array([2.0, 1.0])
    landing = np.linalg.norm(hits - target, axis=1)
    assert np.all(geometry.flight_distance(target, p, v, t) <= landing + 1e-12)


def test_interior_targets_fill_the_region_on_both_sides():
    t = interior_targets(np.random.default_rng(0), 400)
    assert t.shape == (400, 2) and np.all(in_region(t))
    assert np.all(np.hypot(t[:, 0], t[:, 1] - 1.5) >= 1.4)  # out of the arm's reach
    assert (t[:, 0] < -1).any() and (t[:, 0] > 1).any() and (np.ptp(t[:, 1]) > 1.0)
    assert not in_region([[0.0, 2.0], [0.0, 2.9], [1.9, 2.0], [1.0, 1.0]]).any()


def test_interior_engine_scores_the_flight_not_the_landing():
    rng = np.random.default_rng(1)
    policies = np.tile(default_policy(0.5, 1.0), (6, 1))
    policies[:, 2:] += rng.normal(0, 5, (6, 35))
    target = (0.8, 2.2)
    with InteriorEngine(nthread=0, variant="reach") as inner, Engine(nthread=0) as plain:
        got = inner.simulate(policies, target)
        surface = plain.simulate(policies, (2.0, 1.0))
        with pytest.raises(ValueError, match="finite pair"):
            inner.simulate(policies, (np.nan, 1.0))
    want = geometry.flight_distance(target, got.release_pos, got.release_vel, got.flight_times)
    assert np.allclose(got.distances, want) and np.allclose(got.returns, dmc_dart.reward(want))
    assert np.all(got.distances < np.linalg.norm(got.hits - target, axis=1) + 1e-12)
    assert np.all(got.release_steps <= surface.release_steps)  # the variant's window applies


def test_learn_targets_is_the_recorded_runs_protocol(tmp_path):
    cfg = load_config("smoke", ("experiment.n_tasks=4", "experiment.max_updates=6"))
    path = tmp_path / "run.mcap"
    run_experiment(cfg, 0, path, force=True, quiet=True, command_line="test")
    tasks = read_recording(path).tasks
    assert 0 < sum(t.solved for t in tasks) < 4  # warm starts and a failure both occur
    targets, seeds = task_targets(0, 4, cfg.experiment.split)
    with Engine(nthread=0) as engine:
        got = learn_targets(engine, cfg, targets, seeds)
    assert got["solved"].tolist() == [t.solved for t in tasks]
    assert np.allclose(got["policies"], [t.final_policy for t in tasks])
    assert not got["retried"].any()


def test_a_failed_warm_start_is_retried_from_the_default_policy():
    """In the reach variant a g > 0 solution of the left ceiling cannot be carried down the left
    wall; the retry from the other family's default policy (g < 0) lands there."""
    cfg = load_config("reach", ("experiment.max_updates=25",))
    targets, seeds = [(1.0, 3.0), (-0.5, 3.0), (-2.0, 1.0)], [1, 2, 3]
    with Engine(nthread=0, variant="reach") as engine:
        plain = learn_targets(engine, cfg, targets, seeds)
        retry = learn_targets(engine, cfg, targets, seeds, retry_scratch=True)
    assert plain["solved"].tolist() == [True, True, False]
    assert np.all(plain["policies"][:, 1] > 0)  # every warm start kept the g > 0 family
    assert retry["retried"].tolist() == [False, False, True]
    assert retry["solved"].all() and retry["policies"][2, 1] < 0
    assert np.array_equal(retry["policies"][:2], plain["policies"][:2])


def test_learn_interior_targets_depend_on_the_seed_only():
    cfg = load_config("smoke", ("experiment.n_tasks=2", "experiment.max_updates=1"))
    with InteriorEngine(nthread=0) as engine:
        a, b = learn_interior(engine, cfg, 5), learn_interior(engine, cfg, 5)
        c = learn_interior(engine, cfg, 6)
    assert np.array_equal(a["targets"], b["targets"]) and np.all(in_region(a["targets"]))
    assert np.array_equal(a["policies"], b["policies"])
    assert not np.array_equal(a["targets"], c["targets"])


def _seed(n_charts, switches, dims, fams=(0, 10, 10, 0)):
    keys = ("left_g_pos", "left_g_neg", "right_g_pos", "right_g_neg")
    return {
        "solved": sum(fams),
        "tasks": 30,
        "n_charts": n_charts,
        "family_split_rad": switches[0] if switches else None,
        "switches_rad": switches,
        "families": dict(zip(keys, fams, strict=True)),
        "charts": [{"intrinsic_dim": d} for d in dims],
    }


def test_split_is_the_switch_nearest_the_boundary_and_counted_within_0_2_rad():
    runs = {0: _seed(2, [0.9, 1.5], [1, 1]), 1: _seed(2, [1.9], [1, 2]), 2: _seed(1, [], [1])}
    m = _protocol_metrics(runs, 1.6)
    assert m["chart_split_rad"] == {"0": 1.5, "1": 1.9, "2": None}
    assert m["split_minus_boundary_rad"]["0"] == pytest.approx(-0.1)
    assert m["seeds_split_within_0.2_rad"] == 1 and m["n_charts"]["seeds_with_2"] == 2
    assert m["intrinsic_dim_counts"] == {"1": 4, "2": 1}
    assert m["intrinsic_dim_interval"]["mean"] == pytest.approx((1 + 1.5 + 1) / 3)


def test_verdicts_follow_the_measures():
    boundary = 1.6
    good = {s: _seed(2, [1.55 + 0.02 * s], [1, 1]) for s in range(5)}
    bad = {s: _seed(1, [], [1], (10, 0, 10, 0)) for s in range(5)}
    inner = {s: _seed(1, [], [2]) for s in range(5)}
    metrics = {
        "protocols": {
            "surface": _protocol_metrics(bad, boundary),
            "surface_retry": _protocol_metrics(good, boundary),
            "interior": _protocol_metrics(inner, boundary),
        }
    }
    text = verdicts_markdown(metrics)
    assert "`surface`: two charts in 0 of 5 seeds" in text
    assert "boundary does not appear" in text.split("`surface_retry`")[0]
    assert "boundary appears" in text.split("`surface_retry`")[1]
    assert "100 of 100 solutions use their side's family" in text  # the retry's 5 x 20
    assert "paper's protocol: surface task (1-D) 1.00 [1.00, 1.00]" in text
    assert "The most common dimension follows the task space's" in text
    assert "intervals of the mean do not overlap" in text
    assert "with the retry: not measured" in text
    metrics["protocols"]["interior"] = _protocol_metrics(bad, boundary)
    assert "does not follow" in verdicts_markdown(metrics)
    # the family split against the stretch both families reach on the map
    metrics["release_by_s"] = 0.21
    metrics["reach_map"] = {
        "0.21": {"extent_g_pos_rad": [1.5, 3.6], "extent_g_neg_rad": [-0.5, 1.6]}
    }
    text = verdicts_markdown(metrics)
    assert "inside the stretch both reach (1.50 to 1.60 rad on the map's grid) in 3 of 5" in text


def test_structure_counts_charts_and_families_of_two_families():
    cfg = load_config("reach")
    u = np.linspace(0.2, 9.8, 24)
    tasks = dmc_dart.surface_point(u)
    rng = np.random.default_rng(0)
    policies = np.tile(default_policy(0.5, 1.0), (24, 1))
    policies[:, 1] = np.where(tasks[:, 0] < 0, -3.0, 3.0) + rng.normal(0, 0.01, 24)
    policies[:, 2:] = u[:, None] * np.linspace(-1, 1, 35) + rng.normal(0, 0.01, (24, 35))
    r = structure(tasks, policies, cfg)
    assert r["n_charts"] == 2 and r["solved"] == 24
    assert r["families"] == {"left_g_pos": 0, "left_g_neg": 12, "right_g_pos": 12, "right_g_neg": 0}
    assert len(r["switches_rad"]) == 1 and abs(r["switches_rad"][0] - np.pi / 2) < 0.3
    assert sorted((c["left"], c["right"]) for c in r["charts"]) == [(0, 12), (12, 0)]


def test_reach_refuses_an_earlier_study_without_force(tmp_path):
    from click.testing import CliRunner

    from repro.cli import main

    out, rec = tmp_path / "out", tmp_path / "rec"
    out.mkdir()
    rec.mkdir()
    (out / "REPORT.md").write_text("earlier\n")
    args = ["reach", "--seeds", "1", "--out", str(out), "--recordings", str(rec), "--quiet"]
    result = CliRunner().invoke(main, args)
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1 and "pass --force" in lines[0]
    (out / "REPORT.md").unlink()
    (rec / "train-s0.mcap").write_bytes(b"")
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2 and "already holds this study's runs" in result.output
    assert (out / "REPORT.md").exists() is False and (rec / "train-s0.mcap").read_bytes() == b""


def _small_reach(tmp_path, sets: list[str], map_updates: int):
    """`repro reach` of one seed on a map of 4 targets, with `sets`, into ``tmp_path/out`` and
    ``tmp_path/rec``: the click result."""
    from click.testing import CliRunner

    from repro.cli import main

    args = ["reach", "--seeds", "1", "--grid", "4", "--map-updates", str(map_updates), "--quiet"]
    args += [x for s in sets for x in ("--set", s)]
    args += ["--out", str(tmp_path / "out"), "--recordings", str(tmp_path / "rec")]
    return CliRunner().invoke(main, args)


def test_a_run_without_a_solved_task_is_one_line_naming_the_settings(tmp_path):
    """Too few updates to solve any task: one `error:` line saying so and which settings to
    raise, not the chart analysis's own complaint about an empty input."""
    sets = ["experiment.n_tasks=4", "experiment.max_updates=0", "reproduce.train_sizes=[2]"]
    result = _small_reach(tmp_path, sets, map_updates=1)
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert lines[0].startswith("error: no task was solved") and "experiment.max_updates" in lines[0]
    assert not (tmp_path / "out" / "REPORT.md").exists()


@pytest.mark.integration
def test_reach_writes_its_metrics_and_the_report_they_word(tmp_path):
    """A small `repro reach` (one seed, 6 tasks, a coarse map): metrics.json, and REPORT.md as
    `reach_markdown` words those metrics, every protocol and the verdicts in it."""
    import json

    from repro.present.reach_report import reach_markdown

    out, rec = tmp_path / "out", tmp_path / "rec"
    sets = ["experiment.n_tasks=6", "experiment.max_updates=15", "reproduce.train_sizes=[2]"]
    result = _small_reach(tmp_path, sets, map_updates=2)
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    text = (out / "REPORT.md").read_text()
    assert text == reach_markdown(metrics)
    for name in metrics["protocols"]:
        assert f"## `{name}`: " in text
    assert text.count("| none (the paper's domain) |") == 1 and "## What the measures say" in text
    assert (rec / "train-s0.mcap").stat().st_size > 0


def test_family_split_is_the_cut_with_fewest_solutions_of_the_wrong_family():
    u = np.array([0.5, 1.5, 2.5, 4.0, 5.0, 6.0, 7.5, 8.5])
    tasks = dmc_dart.surface_point(u)
    angles = dmc_dart.target_angle(tasks)
    policies = np.zeros((8, 37))
    policies[:, 1] = [-1, -1, 1, -1, -1, 1, 1, 1]  # one g > 0 among the g < 0
    split, misplaced = family_split(tasks, policies)
    assert misplaced == 1 and split == pytest.approx(0.5 * (angles[4] + angles[5]))
    policies[:, 1] = 1.0
    assert family_split(tasks, policies) == (None, 0)
