"""Seeds kept apart (issue 21): ``--first-seed`` names the seeds a study runs, a study refuses its
config's calibration seeds, theta* never starts from a solution a skill is fitted on, and the
motion error is measured on the unclipped desired trajectory beside the clipped one."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.cli.options import seed_list
from repro.core.config import MAX_SEED, ConfigError, load_config
from repro.learning.dmp import DMP, default_policy
from repro.recording import read_recording
from repro.skill.metrics import motion_error
from repro.study import files as rp_files
from repro.study import jobs as rp_jobs
from repro.study import reproduce as rp

#: the paper's skill (plain and with reuse) and the protocol's rule only
PAPER_ONLY = (
    'reproduce.methods=["paper", "paper_reuse"]',
    "reproduce.compare_selection=false",
    "reproduce.structure_rules=[]",
)


@pytest.fixture(scope="module")
def studies(built_once, smoke_study):
    """The smoke study on seed 1 alone (as ``--first-seed 1 --seeds 1`` runs it, built once for
    all xdist workers, without its report: the tests read its recordings and evaluation) and
    the session's smoke study on seeds 0-1 (`smoke_study` of tests/conftest.py), both read
    only: seed 1 is in both."""

    def build(tmp: Path) -> list:
        rec = tmp / "shifted-rec"
        options = rp.StudyOptions(
            out_dir=tmp / "shifted",
            recordings_dir=rec,
            seeds=seed_list(1, 1),
            workers=2,
            quiet=True,
            report=None,
        )
        metrics = rp.reproduce(load_config("smoke", PAPER_ONLY), options)
        return [str(rec), json.loads((rec / "evaluation.json").read_text()), metrics]

    rec, evaluation, metrics = built_once("seeds-shifted", build)
    zero = smoke_study["rec"]
    return {
        "shifted": (Path(rec), evaluation, metrics),
        "zero": (zero, json.loads((zero / "evaluation.json").read_text()), smoke_study["metrics"]),
    }


def test_first_seed_gives_the_study_its_seeds(monkeypatch, tmp_path):
    """``repro reproduce --first-seed 1 --seeds 1`` runs the study on seed 1 (the study itself
    is stubbed: what it does with those seeds is `studies`')."""
    given = []

    def study(config, options):
        given.append(options.seeds)
        return {}

    monkeypatch.setattr(rp, "reproduce", study)
    args = ["reproduce", "--config", "smoke", "--out", str(tmp_path / "out"), "--quiet"]
    result = CliRunner().invoke(main, [*args, "--first-seed", "1", "--seeds", "1"])
    assert result.exit_code == 0, result.output
    assert given == [[1]]


def _one_line_error(result, match: str) -> None:
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), result.output
    assert match in lines[0], result.output


# -- --first-seed --------------------------------------------------------------------------------


def test_first_seed_names_the_seeds_in_recordings_and_evaluation(studies):
    rec, evaluation, metrics = studies["shifted"]
    assert evaluation["seeds"] == [1] and metrics["seeds"] == [1]
    assert sorted({r["seed"] for r in evaluation["results"]}) == [1]
    names = set(evaluation["recordings"])
    for name in (rp_files.train_name(1), rp_files.test_name(1), rp_files.scratch_name(1)):
        assert name in names
        assert read_recording(rec / name).run_info.root_seed == 1
    assert not any("-s0" in n for n in names)
    assert evaluation["figure4"]["seed"] == 1 and evaluation["figure4"]["recording"] in names


def test_a_seed_gives_the_same_numbers_whatever_the_first_seed(studies):
    """Seed 1 is the second seed of the session's study (every method, the comparisons and
    the other rules beside the paper's skill) and the first of the shifted one (the paper's
    skill only, no comparison): its rows of the paper's two variants are the same, so neither
    the first seed nor what runs beside the paper's skill changes its numbers."""
    _, shifted, shifted_metrics = studies["shifted"]
    _, zero, zero_metrics = studies["zero"]
    paper = {"paper", "paper_reuse"}
    assert set(shifted_metrics["methods"]) == paper < set(zero_metrics["methods"])
    a = [r for r in shifted["results"] if r["seed"] == 1]
    b = [r for r in zero["results"] if r["seed"] == 1 and r["variant"] in ("plain", "reuse")]
    assert a and a == b


# -- bad seeds: one line, exit code 2 ------------------------------------------------------------


@pytest.mark.parametrize("command", ["reproduce", "sweep", "ablation", "calibrate"])
def test_first_seed_out_of_range_is_one_line(command, tmp_path):
    out = ["--out", str(tmp_path / "out")] if command != "calibrate" else []
    runner = CliRunner()
    _one_line_error(runner.invoke(main, [command, *out, "--first-seed", "-1"]), "--first-seed")
    past = [command, *out, "--first-seed", str(MAX_SEED), "--seeds", "2"]
    _one_line_error(runner.invoke(main, past), "--first-seed")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["reproduce", "sweep", "ablation"])
def test_a_study_on_calibration_seeds_is_refused(command, tmp_path):
    args = [command, "--config", "smoke", "--out", str(tmp_path / "out")]
    args += ["--recordings", str(tmp_path / "rec")] if command != "sweep" else []
    args += ["--executor", "inline"] if command == "sweep" else []
    result = CliRunner().invoke(main, [*args, "--first-seed", "98", "--seeds", "4"])
    _one_line_error(result, "seeds 100-101 are calibration seeds")
    assert not (tmp_path / "rec").exists() or not any((tmp_path / "rec").iterdir())


def test_the_calibration_seeds_are_checked_only_when_the_config_says_so():
    config = load_config("smoke")
    assert config.calibration.seeds == list(range(100, 120))
    with pytest.raises(ConfigError, match="seeds 119 are calibration seeds"):
        config.check_study([5, 119, 120])
    config.check_study([5, 120])
    load_config("smoke", ("calibration.disjoint=false",)).check_study([100, 101])
    with pytest.raises(ConfigError, match="calibration.first_seed"):
        load_config("smoke", ("calibration.first_seed=-1",))


def test_calibrate_says_which_seeds_it_ran(tmp_path):
    result = CliRunner().invoke(
        main,
        ["calibrate", "--config", "smoke", "--values", "0.35", "--seeds", "1"]
        + ["--first-seed", "7", "--workers", "1"],
    )
    assert result.exit_code == 0, result.output
    first = result.output.splitlines()[0]
    assert first.startswith("seeds 7-7 (not the config's calibration seeds 100-119)"), first


# -- theta*'s pool -------------------------------------------------------------------------------


def test_theta_star_never_starts_from_a_training_set_task(studies):
    rec, evaluation, metrics = studies["shifted"]
    config = load_config("smoke")
    largest = max(config.reproduce.train_sizes)
    assert metrics["theta_star"]["pool"] == "unused"
    assert metrics["theta_star"]["pool_tasks"] == [largest, config.experiment.n_tasks - 1]
    started_from_pool = 0
    for s in evaluation["seeds"]:
        test = read_recording(rec / rp_files.test_name(s))
        assert test.provenance["init"] == metrics["theta_star"]["rule"]
        assert "never in a training set" in test.provenance["theta_star_pool"]
        for task in test.tasks:
            assert task.init_source_task == -1 or task.init_source_task >= largest
            started_from_pool += task.init_source_task >= largest
    assert started_from_pool > 0  # the rule is exercised, not only the default policy


def test_the_pools_of_the_two_rules():
    unused = load_config("paper")
    assert list(rp_jobs.theta_star_pool(unused)) == list(range(30, 60))
    leaky = load_config("paper", ("reproduce.theta_star_pool=all",))
    assert list(rp_jobs.theta_star_pool(leaky)) == list(range(60))
    assert rp_jobs.theta_star_entry(leaky)["rule"] == "nearest-training-task"
    with pytest.raises(ConfigError, match="theta_star_pool must be one of"):
        load_config("paper", ("reproduce.theta_star_pool=nearest",))


def test_no_task_left_for_the_pool_is_one_line(tmp_path):
    result = CliRunner().invoke(
        main,
        ["reproduce", "--config", "smoke", "--set", "reproduce.train_sizes=[2, 5]"]
        + ["--out", str(tmp_path / "out"), "--recordings", str(tmp_path / "rec")],
    )
    _one_line_error(result, "max(reproduce.train_sizes) (5)")


def test_metrics_name_the_calibration(studies):
    _, _, metrics = studies["shifted"]
    assert metrics["calibration"] == {
        "param": "power.sigma_g",
        "value": load_config("smoke").power.sigma_g,
        "seeds": list(range(100, 120)),
        "target": 22.0,
        "disjoint": True,
    }


# -- the motion error ----------------------------------------------------------------------------


def test_the_clip_hides_motion_errors():
    dmp = DMP()
    truth = default_policy(0.3, 6.0)[None]  # its desired angle passes the +-2.5 rad clip
    pred = default_policy(0.3, 9.0)[None]
    unclipped = motion_error(pred, truth, dmp)[0]
    clipped = motion_error(pred, truth, dmp, clipped=True)[0]
    q, _ = dmp.trajectory(truth, clip=False)
    assert np.max(np.abs(q)) > dmp.config.q_limit
    assert unclipped > clipped > 0
    inside = default_policy(0.5, 0.5)[None]  # never reaches the clip: the two agree
    near = default_policy(0.5, 0.6)[None]
    assert motion_error(near, inside, dmp)[0] == pytest.approx(
        motion_error(near, inside, dmp, clipped=True)[0]
    )


def test_unclipped_motion_error_is_at_least_the_clipped_one_on_a_run(studies):
    _, evaluation, _ = studies["zero"]
    both = [
        (u, c)
        for r in evaluation["results"]
        for u, c in zip(r["motion_error"], r["motion_error_clipped"], strict=True)
        if u is not None
    ]
    assert both
    unclipped, clipped = np.mean(both, axis=0)
    assert unclipped >= clipped > 0
