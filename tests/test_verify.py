"""`repro verify`: a recording re-runs to the same messages, and a doctored one is caught where
it was changed (issue 13)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from repro import recording as rec
from repro.cli import main
from repro.runs.verify import verify_recording

SMALL = ["--config", "smoke", "--set", "experiment.n_tasks=3"]


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("verify") / "run.mcap"
    result = CliRunner().invoke(main, ["run", *SMALL, "--seed", "3", "--out", str(path), "--quiet"])
    assert result.exit_code == 0, result.output
    return path


def _rewrite(src, dst, *, run_info=None, edit=None):
    """Read a recording, change it, write it again as a valid file (fresh CRCs)."""
    r = rec.read_recording(src, load_trajectories=True)
    if edit is not None:
        edit(r)
    info = run_info or r.run_info
    with rec.RecordingWriter(dst, info, provenance=r.provenance, attachments=r.attachments) as w:
        w.copy_from(r, check_run_info=False)
    return r


def test_untouched_recording_verifies_equal(runner, recorded):
    result = runner.invoke(main, ["verify", str(recorded), "--quiet"])
    assert result.exit_code == 0, result.output
    assert "equal:" in result.output
    assert rec.message_digest(recorded)[:16] in result.output
    assert "package versions: the same" in result.output


def test_recording_made_with_set_overrides_verifies_equal(runner, tmp_path):
    path = tmp_path / "set.mcap"
    args = ["run", *SMALL, "--set", "power.sigma_w=4.0", "--set", "experiment.max_updates=12"]
    assert runner.invoke(main, [*args, "--out", str(path), "--quiet"]).exit_code == 0
    result = runner.invoke(main, ["verify", str(path), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["verdict"] == "equal" and data["first_difference"] is None
    assert data["recorded_digest"] == data["rerun_digest"] == rec.message_digest(path)
    # the re-run used the recording's resolved config, not the built-in smoke config
    kept = tmp_path / "kept.mcap"
    verify_recording(path, keep=kept)
    assert "sigma_w = 4.0" in rec.read_recording(kept, load_trajectories=False).run_info.config_toml
    assert rec.message_digest(kept) == rec.message_digest(path)


def test_altered_hit_is_found_at_its_task_and_rollout(runner, recorded, tmp_path):
    doctored = tmp_path / "doctored.mcap"
    original = rec.read_recording(recorded, load_trajectories=False)
    task = original.tasks[1]
    k = task.first_rollout + 3  # a rollout of task 1

    def edit(r):
        r.rollouts.hits[k, 0] += 0.25

    _rewrite(recorded, doctored, edit=edit)
    assert rec.read_recording(doctored).complete  # valid file, CRCs and all
    assert rec.message_digest(doctored) != rec.message_digest(recorded)
    result = runner.invoke(main, ["verify", str(doctored), "--quiet"])
    assert result.exit_code == 1, result.output
    assert "DIFFERS" in result.output
    assert f"/rollout of task 1, update {original.rollouts.update[k]}, rollout {k}" in result.output
    assert "hit_x" in result.output
    d = verify_recording(doctored).first_difference
    assert d is not None and (d.topic, d.task_id, d.rollout) == ("/rollout", 1, k)
    assert set(d.fields) == {"hit_x"}
    assert d.fields["hit_x"][0] == pytest.approx(d.fields["hit_x"][1] + 0.25)


def test_only_versions_differ_is_reported_as_such(recorded, tmp_path):
    other = tmp_path / "old-numpy.mcap"
    r = rec.read_recording(recorded, load_trajectories=False)
    info = dataclasses.replace(r.run_info, versions={**r.run_info.versions, "numpy": "1.0.0"})
    _rewrite(recorded, other, run_info=info)
    result = verify_recording(other)
    assert result.verdict == "equal apart from versions" and result.equal
    assert result.versions_differ == {"numpy": ("1.0.0", rec.library_versions()["numpy"])}
    assert any("numpy" in line and "recorded 1.0.0" in line for line in result.lines())


def test_truncated_recording_is_compared_with_the_rerun_prefix(recorded, tmp_path):
    cut = tmp_path / "cut.mcap"
    raw = recorded.read_bytes()
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    result = verify_recording(cut)
    assert result.truncated and result.verdict == "equal"
    assert 0 < result.messages < result.rerun_messages


def test_verify_bad_input_is_one_line_exit_2(runner, tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    for args in (["verify", str(junk)], ["verify", str(tmp_path / "missing.mcap")]):
        result = runner.invoke(main, args)
        lines = [x for x in result.output.splitlines() if x]
        assert result.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error:")


def test_verify_compares_every_rollout_field(recorded, tmp_path):
    """A changed joint trajectory sample (not only a summary number) is a difference too."""
    doctored = tmp_path / "traj.mcap"

    def edit(r):
        r.rollouts.joint_samples[5, 1] = np.float32(r.rollouts.joint_samples[5, 1] + 0.5)

    _rewrite(recorded, doctored, edit=edit)
    d = verify_recording(doctored).first_difference
    assert d is not None and d.topic == "/rollout" and set(d.fields) == {"q2"}


def test_verify_has_help(runner):
    result = runner.invoke(main, ["verify", "--help"])
    assert result.exit_code == 0 and "message digest" in result.output


def test_keep_refuses_an_existing_file_and_replaces_it_with_force(runner, recorded, tmp_path):
    kept = tmp_path / "kept.mcap"
    kept.write_bytes(b"precious")
    refused = runner.invoke(main, ["verify", str(recorded), "--quiet", "--keep", str(kept)])
    assert refused.exit_code == 2 and "--force" in refused.output
    assert kept.read_bytes() == b"precious"
    args = ["verify", str(recorded), "--quiet", "--keep", str(kept), "--force"]
    result = runner.invoke(main, args)
    assert result.exit_code == 0, result.output
    assert rec.message_digest(kept) == rec.message_digest(recorded)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.mcap"]  # no temporaries left


def test_a_recording_gives_back_the_config_it_was_made_with(recorded):
    from repro.core.config import ConfigError, load_config

    expected = load_config("smoke", ("experiment.n_tasks=3",))
    assert rec.recorded_config(recorded) == expected
    r = rec.read_recording(recorded, load_trajectories=False)
    assert rec.recorded_config(r) == expected
    broken = dataclasses.replace(r, run_info=dataclasses.replace(r.run_info, config_toml="[x"))
    with pytest.raises(ConfigError, match="not valid TOML") as info:
        rec.recorded_config(broken)
    assert "\n" not in str(info.value)
    unknown = dataclasses.replace(
        r, run_info=dataclasses.replace(r.run_info, config_toml="[experiment]\nnope = 1\n")
    )
    with pytest.raises(ConfigError, match="unknown key experiment.nope"):
        rec.recorded_config(unknown)
