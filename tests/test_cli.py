"""The CLI: --help everywhere, wiring, one-line errors with exit code 2 (issues 2-4)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main

COMMANDS = [
    "run",
    "inspect",
    "fit",
    "predict",
    "bench",
    "view",
    "reproduce",
    "report",
    "calibrate",
    "ablation",
]


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


@pytest.fixture(scope="module")
def smoke_mcap(smoke_recording):
    return smoke_recording  # shared (tests/conftest.py): read-only


def test_usage_errors_are_one_line(runner):
    _one_line_error(runner.invoke(main, ["run", "--seed", "x"]), "--seed")
    _one_line_error(runner.invoke(main, ["frobnicate"]), "frobnicate")
    _one_line_error(runner.invoke(main, ["predict", "f.skops"]), "--target")


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(runner, command):
    result = runner.invoke(main, [command, "--help"])
    assert result.exit_code == 0 and "Usage" in result.output


def _one_line_error(result, pattern):
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("error:"), lines
    assert pattern in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    "args,pattern",
    [
        (["--set", "experiment.bogus=1"], "unknown key experiment.bogus"),
        (["--set", "experiment.n_tasks=zero"], "must be an integer"),
        (["--config", "nosuchconfig"], "built-in"),
        (["--config", "missing.toml"], "does not exist"),
        (["--seed", "-3"], "--seed"),
    ],
)
def test_run_bad_config_is_one_line_exit_2(runner, tmp_path, args, pattern):
    out = tmp_path / "x.mcap"
    result = runner.invoke(main, ["run", "--config", "smoke", *args, "--out", str(out)])
    _one_line_error(result, pattern)
    assert not out.exists()  # nothing started


def test_run_refuses_to_overwrite_and_keeps_the_file(runner, smoke_mcap):
    before = smoke_mcap.read_bytes()
    result = runner.invoke(main, ["run", "--config", "smoke", "--out", str(smoke_mcap)])
    _one_line_error(result, "--force")
    assert smoke_mcap.read_bytes() == before


def test_inspect_summary_and_damage(runner, smoke_mcap, tmp_path):
    result = runner.invoke(main, ["inspect", str(smoke_mcap)])
    assert result.exit_code == 0, result.output
    assert "6 of 6 recorded" in result.output and "CRC-checked" in result.output
    data = json.loads(runner.invoke(main, ["inspect", str(smoke_mcap), "--json"]).output)
    assert data["tasks"] == 6 and data["status"] == "complete"
    # truncated copy: readable part reported, recovery works
    cut = tmp_path / "cut.mcap"
    raw = smoke_mcap.read_bytes()
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    result = runner.invoke(main, ["inspect", str(cut)])
    assert result.exit_code == 0 and "--recover" in result.output, result.output
    fixed = tmp_path / "fixed.mcap"
    result = runner.invoke(main, ["inspect", str(cut), "--recover", str(fixed)])
    assert result.exit_code == 0, result.output
    r = rec.read_recording(fixed)
    assert r.complete and 1 <= len(r.tasks) < 6
    # bit flip inside the data: detected, exit 2
    flipped = tmp_path / "flip.mcap"
    b = bytearray(raw)
    b[len(b) // 2] ^= 0x10
    flipped.write_bytes(bytes(b))
    result = runner.invoke(main, ["inspect", str(flipped)])
    assert result.exit_code == 2 and "damaged" in result.output
    # not an MCAP file
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    _one_line_error(runner.invoke(main, ["inspect", str(junk)]), "error:")
    _one_line_error(runner.invoke(main, ["inspect", str(tmp_path / "nope.mcap")]), "no such")


def test_fit_and_predict_end_to_end(runner, smoke_mcap, tmp_path):
    skill = tmp_path / "skill.skops"
    result = runner.invoke(main, ["fit", str(smoke_mcap), "--out", str(skill)])
    assert result.exit_code == 0, result.output
    assert "charts:" in result.output and "cross-validation" in result.output
    summary = json.loads((tmp_path / "skill.skops.json").read_text())
    assert summary["n_charts"] >= 1 and summary["dataset"]["tasks"] == 6
    result = runner.invoke(main, ["predict", str(skill), "--target", "2", "1.5", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert set(out) >= {"chart", "policy", "hit", "distance"}
    assert len(out["policy"]) == 37 and len(out["hit"]) == 2 and out["distance"] >= 0
    _one_line_error(
        runner.invoke(main, ["predict", str(skill), "--target", "0", "0"]), "not on a target"
    )
    _one_line_error(
        runner.invoke(main, ["predict", str(smoke_mcap), "--target", "2", "1"]), "error:"
    )
    # reuse adds samples from the updates
    skill2 = tmp_path / "skill2.skops"
    result = runner.invoke(
        main, ["fit", str(smoke_mcap), "--out", str(skill2), "--reuse-trajectories"]
    )
    assert result.exit_code == 0, result.output
    s2 = json.loads((tmp_path / "skill2.skops.json").read_text())
    assert s2["dataset"]["samples"]["updates"] > 0
    assert (
        s2["n_samples"] == s2["dataset"]["samples"]["final"] + s2["dataset"]["samples"]["updates"]
    )
    _one_line_error(runner.invoke(main, ["fit", str(smoke_mcap), "--out", str(skill)]), "--force")


def test_bench_json_keys(runner):
    result = runner.invoke(main, ["bench", "--json", "--seconds", "0.3", "--no-recording"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output.strip().splitlines()[-1])
    assert {"fast_rollouts_per_s", "dm_control_rollouts_per_s", "ratio"} <= set(data)
    assert data["fast_rollouts_per_s"] > data["dm_control_rollouts_per_s"] > 0


def test_view_writes_an_rrd_and_refuses_bad_files(runner, smoke_mcap, tmp_path):
    out = tmp_path / "v.rrd"
    result = runner.invoke(main, ["view", str(smoke_mcap), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 10_000 and "rerun --serve-web" in result.output
    junk = tmp_path / "junk.mcap"
    junk.write_text("not an mcap")
    _one_line_error(runner.invoke(main, ["view", str(junk)]), "not an MCAP")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(smoke_mcap.read_bytes()[:200])
    _one_line_error(runner.invoke(main, ["view", str(cut)]), "error:")
    no_shot = tmp_path / "n.rrd"
    result = runner.invoke(
        main, ["view", str(smoke_mcap), "--out", str(no_shot), "--theme", "light"]
    )
    _one_line_error(result, "--theme needs --screenshot")
    assert not no_shot.exists()  # refused before anything is written


def test_bench_recording_section(runner, monkeypatch):
    """The recording benchmark's figures (their structure and consistency, not their speed),
    on the paper's config cut to 8 tasks: the same code path as the 60-task run, in a quarter
    of its time (5 runs of it: the warm-up and 2 pairs)."""
    from repro.bench import speed
    from repro.core.config import load_config

    cut = ("experiment.n_tasks=8",)
    monkeypatch.setattr(speed, "load_config", lambda name: load_config(name, cut))
    result = runner.invoke(
        main, ["bench", "--json", "--seconds", "0.2", "--recording", "--pairs", "2"]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.output.strip().splitlines()[-1])
    assert data["recording_pairs"] == 2
    assert data["paper_run_tasks"] == 8 and data["paper_run_rollouts"] > 8 * 20
    assert data["same_rollouts_on_and_off"] is True
    assert data["paper_run_s_recording_on"] > 0 and data["paper_run_s_recording_off"] > 0
    names = ("_min", "_90_low", "", "_90_high", "_max")
    lo, low, mid, high, hi = (data[f"recording_overhead{k}"] for k in names)
    assert lo <= low <= mid <= high <= hi
    assert data["recording_bytes"] > 8 * 20 * 1000  # every rollout with its trajectory
    bad = runner.invoke(main, ["bench", "--pairs", "0"])
    assert bad.exit_code == 2 and "--pairs" in bad.output


def test_median_interval_is_a_reproducible_bootstrap_of_the_median():
    from repro.bench.speed import median_interval

    assert median_interval([0.2] * 7) == (0.2, 0.2)
    rng = np.random.default_rng(1)
    few, many = rng.normal(0.15, 0.1, 9), rng.normal(0.15, 0.1, 400)
    lo, hi = median_interval(few)
    assert lo <= np.median(few) <= hi
    assert median_interval(few) == (lo, hi)  # fixed seed: same timings, same interval
    lo_many, hi_many = median_interval(many)
    assert lo_many <= 0.15 <= hi_many and hi_many - lo_many < hi - lo


def test_calibrate_prints_the_from_scratch_counts(runner):
    result = runner.invoke(
        main,
        ["calibrate", "--config", "smoke", "--values", "0.35,1.0", "--seeds", "1"]
        + ["--workers", "1", "--json"],
    )
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)
    assert [r["value"] for r in rows] == [0.35, 1.0]
    for r in rows:
        assert r["n"] == 3 and 0 <= r["censored"] <= 3 and r["cap"] == 10
        assert 0 <= r["median"] <= r["cap"] and 0 <= r["mean"] <= r["cap"]


@pytest.mark.parametrize(
    "args, match",
    [
        (["calibrate", "--values", "a,b"], "--values takes comma-separated numbers"),
        (["calibrate", "--param", "power.nope"], "unknown key power.nope"),
        (
            ["calibrate", "--param", "power.sigma_g", "--values", "-1"],
            "power.sigma_g must be in [0, 10] rad",
        ),
        (["ablation", "--set", "power.nope=1"], "unknown key power.nope"),
    ],
)
def test_calibrate_and_ablation_refuse_bad_input_in_one_line(runner, args, match, tmp_path):
    result = runner.invoke(main, [*args])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and match in lines[0], result.output


def test_the_executor_choices_are_the_study_executors():
    """repro.cli.options repeats the list (importing repro.jobs.executors takes seconds)."""
    from repro.cli.options import EXECUTORS
    from repro.jobs.executors import EXECUTORS as STUDY_EXECUTORS

    assert EXECUTORS == STUDY_EXECUTORS


@pytest.mark.parametrize("command", [["sweep"], ["report", "."]])
def test_a_required_out_folder_is_asked_for_in_one_line(runner, command):
    _one_line_error(runner.invoke(main, command), "Missing option '--out'")
