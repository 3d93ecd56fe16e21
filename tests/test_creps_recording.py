"""C-REPS runs recorded to MCAP (`repro.recording.creps`): content, determinism, side output."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import dmc_dart
from repro.cli import main
from repro.learning.creps import KL_TOLERANCE
from repro.learning.creps_dart import DartCrepsConfig, run_creps_dart
from repro.learning.engine import Engine
from repro.recording import RecordingError, message_digest, read_recording
from repro.recording.creps import read_creps
from repro.study import creps_eval
from repro.study import files as study_files
from repro.study.creps_eval import creps_job, creps_name, creps_writer

FIXED = {"hostname": "h", "start_time_utc": "t", "git_commit": "c"}


@pytest.fixture(scope="module")
def engine():
    with Engine(nthread=0) as e:
        yield e


def _record(path, engine, smoke_config, seed=0):
    """A short C-REPS run (3 updates of 20 rollouts) recorded to `path`, provenance fixed."""
    cfg = DartCrepsConfig(rollouts_per_update=20)
    targets = np.asarray(dmc_dart.surface_point(np.array([1.0, 5.0, 9.0])))
    with creps_writer(path, smoke_config, seed, "test", FIXED) as writer:
        result = run_creps_dart(
            engine, 60, targets, cfg, seed=seed, on_batch=creps_eval._recorder(writer, 0.5)
        )
    return result


@pytest.fixture
def smoke_config():
    from repro.core.config import load_config

    return load_config("smoke")


def test_every_rollout_and_update_is_recorded_and_replays(tmp_path, engine, smoke_config):
    path = tmp_path / "creps.mcap"
    result = _record(path, engine, smoke_config)
    run = read_creps(path)
    r = run.rollouts
    assert r["rollout"].tolist() == list(range(60))
    assert r["update"].tolist() == [i // 20 for i in range(60)]
    assert len(run.updates) == len(result.updates) == 3
    # the throw replays from its recorded parameters and lands where it was recorded
    sim = engine.simulate(r["thetas"], r["targets"][0])
    np.testing.assert_array_equal(sim.hits, r["hits"])
    np.testing.assert_array_equal(sim.surfaces, r["surfaces"])
    np.testing.assert_allclose(r["distances"], np.linalg.norm(r["hits"] - r["targets"], axis=1))
    np.testing.assert_allclose(r["target_u"], dmc_dart.surface_coordinate(r["targets"]))
    np.testing.assert_allclose(r["returns"], -dmc_dart.REWARD_SCALE * r["distances"])
    # the last update's policy is the learner's, and every KL within the bound
    policy = result.learner.policy
    last = run.updates[-1]
    np.testing.assert_array_equal(last["a"], policy.a)
    np.testing.assert_array_equal(last["gain"], policy.A)
    np.testing.assert_array_equal(last["sigma"], policy.cov)
    for u, info in zip(run.updates, result.updates, strict=True):
        assert u["kl"] == info.kl <= u["epsilon"] * (1 + KL_TOLERANCE)
        assert u["n_rollouts"] == 20
    assert run.updates[1]["mean_distance"] == pytest.approx(r["distances"][20:40].mean())
    assert run.provenance["kind"] == "creps" and run.run_info.n_tasks == 0
    assert "dart.xml" in run.attachments


def test_the_same_seed_gives_the_same_bytes(tmp_path, engine, smoke_config):
    a, b, c = tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "c.mcap"
    _record(a, engine, smoke_config, seed=4)
    _record(b, engine, smoke_config, seed=4)
    _record(c, engine, smoke_config, seed=5)
    assert a.read_bytes() == b.read_bytes()
    assert message_digest(a) == message_digest(b) != message_digest(c)


def test_the_official_mcap_reader_reads_it(tmp_path, engine, smoke_config):
    from mcap.reader import make_reader

    path = tmp_path / "creps.mcap"
    _record(path, engine, smoke_config)
    with open(path, "rb") as f:
        topics = [ch.topic for _, ch, _ in make_reader(f, validate_crcs=True).iter_messages()]
    assert topics.count("/creps/rollout") == 60 and topics.count("/creps/update") == 3
    assert topics[0] == "/run/info"


def test_inspect_describes_it_and_verify_refuses_in_one_line(tmp_path, engine, smoke_config):
    path = tmp_path / "creps.mcap"
    _record(path, engine, smoke_config)
    out = CliRunner().invoke(main, ["inspect", str(path)])
    assert out.exit_code == 0, out.output
    assert "C-REPS run: 60 rollouts, 3 updates" in out.output
    out = CliRunner().invoke(main, ["verify", str(path)])
    assert out.exit_code == 2
    (line,) = out.output.strip().splitlines()
    assert line.startswith("error:") and "C-REPS" in line


def test_a_damaged_file_is_refused(tmp_path, engine, smoke_config):
    path = tmp_path / "creps.mcap"
    _record(path, engine, smoke_config)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError):
        read_creps(path)
    out = CliRunner().invoke(main, ["inspect", str(path)])
    assert "damaged" in out.output and "Traceback" not in out.output
    # cut short (no footer): the data is intact, but a C-REPS run is not recovered in part
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data[:-300]))
    with pytest.raises(RecordingError, match="ends inside"):
        read_creps(path)
    out = CliRunner().invoke(main, ["inspect", str(path)])
    assert "run the study again" in out.output
    out = CliRunner().invoke(main, ["inspect", str(path), "--recover", str(tmp_path / "r.mcap")])
    assert out.exit_code == 2 and not (tmp_path / "r.mcap").exists()
    (line,) = out.output.strip().splitlines()
    assert line.startswith("error:") and "C-REPS" in line


def test_the_study_records_creps_as_a_pure_side_output(smoke_study, tmp_path, monkeypatch):
    """The study's C-REPS rows are those of the same job run without a recording, its
    recording is listed in evaluation.json and the same job records the same messages again."""
    rec_dir = smoke_study["rec"]
    evaluation = json.loads((rec_dir / "evaluation.json").read_text())
    seed = evaluation["seeds"][0]
    name = creps_name(seed)
    assert set(evaluation["seeds"]) and all(
        creps_name(s) in evaluation["recordings"] for s in evaluation["seeds"]
    )
    recorded = read_creps(rec_dir / name)
    assert recorded.provenance["command_line"] == evaluation["command_line"]
    assert recorded.run_info.config_toml == evaluation["config_toml"]
    assert recorded.run_info.root_seed == seed
    study_rows = [
        r for r in evaluation["methods_results"] if r["method"] == "creps" and r["seed"] == seed
    ]
    args = (
        smoke_study["config"],
        seed,
        rec_dir / study_files.train_name(seed),
        rec_dir / study_files.test_name(seed),
    )
    again = creps_job(*args)
    rows = json.loads(json.dumps(again["rows"]))
    assert rows == study_rows
    assert again["record_cpu_s"] == 0.0
    assert evaluation["creps_cpu_s"][str(seed)]["record"] > 0.0
    # the largest budget: every rollout of the run is in the recording
    assert recorded.rollouts["rollout"].size == max(r["rollouts"] for r in again["extra_rows"])
    path = tmp_path / name
    creps_job(*args, path, evaluation["command_line"])
    assert message_digest(path) == message_digest(rec_dir / name)
    assert read_recording(path).run_info == recorded.run_info


def test_view_writes_the_room_the_batches_and_the_progress(tmp_path, engine, smoke_config):
    pytest.importorskip("rerun")
    from repro.present.view import read_rrd

    path = tmp_path / "creps-s0.mcap"
    _record(path, engine, smoke_config)
    out = tmp_path / "creps.rrd"
    result = CliRunner().invoke(main, ["view", str(path), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "C-REPS, 60 rollouts, 3 updates" in result.output
    ents = read_rrd(out)
    assert ents["/world/room/walls"].static_rows == 1
    for name in ("/world/creps/targets", "/world/creps/hits", "/world/creps/misses"):
        assert ents[name].times["update"] == [0, 1, 2]
        assert ents[name].times["rollout"] == [19, 39, 59]
    for key in ("mean_distance", "best_distance", "mean_return", "kl", "eta"):
        assert ents[f"/creps/{key}"].rows == 3
    assert sorted(ents["/creps/rollout/distance"].times["rollout"]) == list(range(60))
    # a C-REPS run has no tasks: --task is refused in one line
    again = CliRunner().invoke(main, ["view", str(path), "--out", str(out), "--task", "0"])
    assert again.exit_code == 2 and again.output.startswith("error:")
    assert len(again.output.strip().splitlines()) == 1
