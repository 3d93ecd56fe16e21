"""Tests of the MCAP recording layer (repro.recording): round trip, determinism, resume,
truncation, corruption, recovery, and decoding by tools that only have the file."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import hypothesis.strategies as st
import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from hypothesis import HealthCheck, given, settings
from mcap.reader import make_reader
from mcap.writer import Writer

import repro.recording as recording
from repro.recording import (
    FORMAT_VERSION,
    NS_PER_ROLLOUT,
    RecordingError,
    RecordingExistsError,
    RecordingWriter,
    RolloutBatch,
    RunInfo,
    Surface,
    TaskRecord,
    UpdateRecord,
    completed_prefix,
    iter_messages,
    message_digest,
    read_recording,
    recover,
    summarize,
)
from repro.recording.schemas import MESSAGE_FIELDS, TOPIC_SCHEMAS, descriptor_set_bytes
from repro.skill.dataset import ReuseRules, training_set

ROOT = Path(__file__).resolve().parent.parent
MJCF = b"<mujoco model='dart'><worldbody/></mujoco>\n"
DIM = 37


# ----------------------------------------------------------------------------------------------
# A small synthetic run
# ----------------------------------------------------------------------------------------------


def make_run(n_tasks=4, seed=0, batch=5, max_updates=3):
    """RunInfo and, per task, ([(RolloutBatch, UpdateRecord), ...], TaskRecord).

    Tasks have different numbers of updates, trajectories different lengths (including 0),
    and some values are awkward (NaN distance, negative zero, huge seeds)."""
    rng = np.random.default_rng(seed)
    info = RunInfo(
        config_toml=f'[run]\nseed = {seed}\nname = "tést"\n',
        root_seed=2**64 - 1 - seed,
        task_seeds=rng.integers(0, 2**63, n_tasks).tolist(),
        versions={"repro": "0.1.0", "python": "3.11", "numpy": "2"},
        n_tasks=n_tasks,
        mjcf_sha256=hashlib.sha256(MJCF).hexdigest(),
    )
    tasks = []
    r = 0
    for t in range(n_tasks):
        first = r
        steps = []
        n_updates = 1 + (t % max_updates)
        for k in range(n_updates):
            b = batch
            lengths = rng.integers(0, 12, b)
            distances = rng.random(b) * 3
            if t == 1 and k == 0:
                distances[-1] = np.nan
            thetas = rng.normal(size=(b, DIM))
            thetas[0, 0] = -0.0
            rb = RolloutBatch(
                task_id=t,
                update=k,
                first_rollout=r,
                thetas=thetas,
                returns=np.exp(-10 * np.nan_to_num(distances, nan=9.0)),
                hits=rng.normal(size=(b, 2)),
                distances=distances,
                surfaces=rng.integers(0, 4, b),
                release_steps=rng.integers(0, 500, b),
                release_times=rng.random(b),
                release_pos=rng.normal(size=(b, 2)),
                release_vel=rng.normal(size=(b, 2)) * 10,
                traj_dt=0.004 * (1 + t % 2),
                joint_traj=[rng.normal(size=(n, 3)) for n in lengths],  # float64 on purpose
            )
            r += b
            upd = UpdateRecord(
                task_id=t,
                update=k,
                theta=rng.normal(size=DIM),
                best_distance=float(np.nanmin(distances)),
                mean_distance=float(np.nanmean(distances)),
                best_distance_so_far=float(np.nanmin(distances)) / 2,
                mean_return=0.3,
                best_return=0.9,
                rollout=r - 1,
            )
            steps.append((rb, upd))
        task = TaskRecord(
            task_id=t,
            target_x=float(rng.uniform(-2, 2)),
            target_z=3.0,
            target_u=float(rng.uniform(0, 10)),
            seed=info.task_seeds[t],
            init_rule="default" if t == 0 else "nearest",
            init_source_task=-1 if t == 0 else t - 1,
            initial_policy=rng.normal(size=DIM),
            final_policy=rng.normal(size=DIM),
            solved=bool(t % 2),
            updates_used=n_updates - 1 + (t % 2),  # the experiment's count, not checked
            rollouts_used=r - first,
            best_distance=0.04,
            first_rollout=first,
            last_rollout=r - 1,
        )
        tasks.append((steps, task))
    return info, tasks


def write_run(path, info, tasks, *, provenance=None, chunk_size=None, stop_after=None):
    """Write a run; returns the file size after each write_task. ``stop_after=(k, u)`` writes
    tasks 0..k-1 and u update batches of task k, then aborts (no footer)."""
    kwargs = {} if chunk_size is None else {"chunk_size": chunk_size}
    sizes = []
    w = RecordingWriter(
        path,
        info,
        provenance=provenance or {"command_line": "pytest", "hostname": "a"},
        attachments={"dart.xml": MJCF, "config.toml": info.config_toml.encode()},
        **kwargs,
    )
    for t, (steps, task) in enumerate(tasks):
        for u, (rb, upd) in enumerate(steps):
            if stop_after is not None and (t, u) == stop_after:
                w.abort()
                return sizes
            w.write_rollouts(rb)
            w.write_update(upd)
        if stop_after is not None and (t, len(steps)) == stop_after:
            w.abort()
            return sizes
        w.write_task(task)
        sizes.append(Path(path).stat().st_size)
    w.close()
    return sizes


@pytest.fixture(scope="module")
def run():
    return make_run()


@pytest.fixture()
def written(tmp_path, run):
    info, tasks = run
    path = tmp_path / "run.mcap"
    sizes = write_run(path, info, tasks)
    return path, sizes


def flip_bit(src: Path, dst: Path, offset: int, bit: int = 0) -> None:
    data = bytearray(src.read_bytes())
    data[offset] ^= 1 << bit
    dst.write_bytes(bytes(data))


def chunk_spans(path: Path) -> list[tuple[int, int, int]]:
    """(record start, record length, compressed size) of each chunk, from the official reader."""
    with open(path, "rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert summary is not None
    return [
        (c.chunk_start_offset, c.chunk_length, c.compressed_size) for c in summary.chunk_indexes
    ]


# ----------------------------------------------------------------------------------------------
# Round trip and format
# ----------------------------------------------------------------------------------------------


def test_round_trip_returns_what_was_written(written, run):
    path, _ = written
    info, tasks = run
    rec = read_recording(path)
    assert rec.complete and rec.finished and rec.status == "complete"
    assert rec.run_info == info
    assert rec.provenance == {"command_line": "pytest", "hostname": "a"}
    assert rec.attachments == {"dart.xml": MJCF, "config.toml": info.config_toml.encode()}
    assert rec.tasks == [task for _, task in tasks]
    assert rec.updates == [upd for steps, _ in tasks for _, upd in steps]
    assert rec.task_updates(2) == [upd for _, upd in tasks[2][0]]
    batches = [rb for steps, _ in tasks for rb, _ in steps]
    table = rec.rollouts
    n = sum(len(b) for b in batches)
    assert len(table) == n
    np.testing.assert_array_equal(table.rollout, np.arange(n))
    np.testing.assert_array_equal(table.thetas, np.concatenate([b.thetas for b in batches]))
    assert np.signbit(table.thetas[0, 0])  # -0.0 survives
    np.testing.assert_array_equal(table.distances, np.concatenate([b.distances for b in batches]))
    assert np.isnan(table.distances).sum() == 1
    for name in (
        "returns",
        "hits",
        "surfaces",
        "release_steps",
        "release_times",
        "release_pos",
        "release_vel",
    ):
        np.testing.assert_array_equal(
            getattr(table, name), np.concatenate([getattr(b, name) for b in batches])
        )
    np.testing.assert_array_equal(table.index, np.concatenate([np.arange(len(b)) for b in batches]))
    np.testing.assert_array_equal(
        table.traj_dt, np.concatenate([np.full(len(b), b.traj_dt) for b in batches])
    )
    trajs = [q for b in batches for q in b.joint_traj]
    assert table.joint_samples.dtype == np.float32
    for i, q in enumerate(trajs):
        got = table.joint_traj(i)
        assert got.shape == q.shape
        np.testing.assert_array_equal(got, q.astype(np.float32))
    # the batches, rebuilt from the table, equal what was written (float32 joint angles)
    assert table.batch(0, len(batches[0])) == batches[0]
    fast = read_recording(path, load_trajectories=False)
    assert fast.rollouts.joint_samples is None and not fast.rollouts.trajectories_loaded
    np.testing.assert_array_equal(fast.rollouts.thetas, table.thetas)
    with pytest.raises(ValueError, match="load_trajectories"):
        fast.rollouts.joint_traj(0)


def test_tasks_only_read_skips_the_rollouts_and_keeps_every_check_it_can(tmp_path, written, run):
    """load_rollouts=False: the same run, updates and tasks, no rollouts; a damaged chunk is
    still refused, and so is a gap in the rollouts' indices (read from their log times)."""
    path, _ = written
    info, tasks = run
    full = read_recording(path)
    fast = read_recording(path, load_rollouts=False)
    assert fast.rollouts_read is False and full.rollouts_read is True
    assert len(fast.rollouts) == 0 and len(full.rollouts) > 0
    assert fast.run_info == full.run_info and fast.tasks == full.tasks
    assert fast.updates == full.updates and fast.attachments == full.attachments
    assert fast.complete and fast.finished
    start, length, csize = chunk_spans(path)[2]
    bad = tmp_path / "bad.mcap"
    flip_bit(path, bad, start + length - csize // 2)
    with pytest.raises(RecordingError, match=f"byte {start}"):
        read_recording(bad, load_rollouts=False)
    # a recording whose second batch of task 1 is missing (the rollouts jump ahead)
    gap = tmp_path / "gap.mcap"
    with RecordingWriter(gap, info, provenance={}, attachments={}) as w:
        for rb, up in tasks[0][0]:
            w.write_rollouts(rb)
            w.write_update(up)
        w.write_task(tasks[0][1])
        (rb0, up0), (rb1, _), *_ = tasks[1][0]
        w.write_rollouts(rb0)
        w.write_update(up0)
        w._seq.next_rollout += len(rb1)  # the writer would refuse the gap: skip its check
        w.write_rollouts(dataclasses.replace(rb1, first_rollout=rb1.first_rollout + len(rb1)))
    for rollouts in (True, False):
        with pytest.raises(RecordingError, match="rollout .* was expected"):
            read_recording(gap, load_rollouts=rollouts)
    # trajectory reuse needs the rollouts: refused, not silently empty
    with pytest.raises(ValueError, match="load_rollouts"):
        training_set([fast], reuse=ReuseRules("updates"))


def test_log_times_and_message_order(written, run):
    path, _ = written
    msgs = list(iter_messages(path))
    assert msgs[0][0] == "/run/info" and msgs[0][1] == 0
    assert msgs[0][2]["format_version"] == FORMAT_VERSION
    last_rollout = -1
    expect_next = "/rollout"
    for topic, log_time, m in msgs[1:]:
        if topic == "/rollout":
            assert m["rollout"] == last_rollout + 1
            last_rollout = m["rollout"]
            assert log_time == m["rollout"] * NS_PER_ROLLOUT
            expect_next = "/update"
        elif topic == "/update":
            assert expect_next == "/update"  # an update follows its rollouts
            assert log_time == m["rollout"] * NS_PER_ROLLOUT == last_rollout * NS_PER_ROLLOUT
        else:
            assert topic == "/task"
            assert log_time == m["last_rollout"] * NS_PER_ROLLOUT == last_rollout * NS_PER_ROLLOUT
    topics = [t for t, _, _ in msgs]
    assert topics[-1] == "/task" and topics.count("/task") == len(run[1])
    assert {m["surface"] for t, _, m in msgs if t == "/rollout"} <= {int(s) for s in Surface}


def test_official_mcap_reader_agrees(written):
    path, _ = written
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        official = [
            (ch.topic, m.log_time, m.publish_time, schema.name, schema.encoding)
            for schema, ch, m in reader.iter_messages(log_time_order=False)
        ]
        assert {c.message_encoding for c in summary.channels.values()} == {"protobuf"}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    ours = [(t, lt) for t, lt, _ in iter_messages(path)]
    assert [(t, lt) for t, lt, _, _, _ in official] == ours
    assert all(lt == pt for _, lt, pt, _, _ in official)
    assert all(name == TOPIC_SCHEMAS[t] and enc == "protobuf" for t, _, _, name, enc in official)
    assert summary.statistics.message_count == len(ours)
    assert metadata == {"provenance": {"command_line": "pytest", "hostname": "a"}}
    assert attachments["dart.xml"] == MJCF


def test_generic_protobuf_decoder_from_file_schema_only(written, run):
    """Decode with classes built only from the schema records in the file (what Rerun and
    Foxglove do), never from repro.recording.schemas."""
    path, _ = written
    decoded: dict[str, list] = {}
    with open(path, "rb") as f:
        pool = descriptor_pool.DescriptorPool()
        classes = {}
        for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            if schema.name not in classes:
                fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
                for fd in fds.file:
                    try:
                        pool.Add(fd)
                    except TypeError:
                        pass  # already added from an earlier schema record
                classes[schema.name] = message_factory.GetMessageClass(
                    pool.FindMessageTypeByName(schema.name)
                )
            decoded.setdefault(channel.topic, []).append(
                classes[schema.name].FromString(message.data)
            )
    info, tasks = run
    (run_info,) = decoded["/run/info"]
    assert run_info.config_toml == info.config_toml and run_info.root_seed == info.root_seed
    assert dict(run_info.versions) == info.versions
    assert [m.task_id for m in decoded["/task"]] == list(range(len(tasks)))
    batches = [rb for steps, _ in tasks for rb, _ in steps]
    rollouts = decoded["/rollout"]
    dist = np.concatenate([b.distances for b in batches])
    np.testing.assert_array_equal([m.distance for m in rollouts], dist)
    trajs = [q for b in batches for q in b.joint_traj]
    for m, q in zip(rollouts, trajs, strict=True):
        np.testing.assert_array_equal(np.array(m.q2, dtype=np.float32), q[:, 1].astype(np.float32))
    assert rollouts[0].DESCRIPTOR.fields_by_name["surface"].enum_type.full_name == "repro.Surface"


def test_same_inputs_same_digest_whatever_the_provenance(tmp_path, run):
    info, tasks = run
    a, b, c = tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "c.mcap"
    write_run(a, info, tasks, provenance={"hostname": "one", "start_time_utc": "1"})
    write_run(b, info, tasks, provenance={"hostname": "two"}, chunk_size=2000)  # other chunking
    assert a.read_bytes() != b.read_bytes()
    assert message_digest(a) == message_digest(b)
    # a different number anywhere changes the digest
    info2, tasks2 = make_run()
    tasks2[2][0][0][0].distances[1] += 1e-12
    write_run(c, info2, tasks2)
    assert message_digest(c) != message_digest(a)


def test_docs_cover_every_topic_and_field():
    text = (ROOT / "docs" / "RECORDING.md").read_text()
    for topic, schema in TOPIC_SCHEMAS.items():
        section = re.search(rf"### `{re.escape(topic)}`(.*?)(?=\n### |\n## |\Z)", text, re.S)
        assert section, f"no section for {topic}"
        for name, _ in MESSAGE_FIELDS[schema.split(".")[1]]:
            assert f"`{name}`" in section.group(1), f"{topic}.{name} undocumented"
    assert "## Rerun entities" in text


# ----------------------------------------------------------------------------------------------
# Writer contract
# ----------------------------------------------------------------------------------------------


def test_overwrite_refused_unless_asked(written, run):
    path, _ = written
    before = path.read_bytes()
    info, tasks = run
    with pytest.raises(RecordingExistsError, match="already exists") as err:
        RecordingWriter(path, info, provenance={}, attachments={})
    assert isinstance(err.value, ValueError) and isinstance(err.value, FileExistsError)
    assert "\n" not in str(err.value)
    assert path.read_bytes() == before
    RecordingWriter(path, info, provenance={}, attachments={}, overwrite=True).close()
    assert read_recording(path).tasks == []


def test_writer_rejects_out_of_order_and_inconsistent_calls(tmp_path, run):
    info, tasks = run
    (rb0, up0), (rb1, up1) = tasks[1][0][:2]
    with pytest.raises(ValueError, match="mjcf_sha256"):
        RecordingWriter(tmp_path / "x.mcap", info, provenance={}, attachments={"dart.xml": b"x"})
    w = RecordingWriter(tmp_path / "w.mcap", info, provenance={}, attachments={})
    (rb, up), *_ = tasks[0][0]
    with pytest.raises(ValueError, match="without its rollouts"):
        w.write_update(up)
    with pytest.raises(ValueError, match="rollout 5 where rollout 0 was expected"):
        w.write_rollouts(rb0)  # task 1 before task 0
    w.write_rollouts(rb)
    with pytest.raises(ValueError, match="before the /update"):
        w.write_task(tasks[0][1])
    w.write_update(up)
    bad = TaskRecord(**{**vars(tasks[0][1]), "last_rollout": 7})
    with pytest.raises(ValueError, match="last_rollout=7"):
        w.write_task(bad)
    bad = TaskRecord(**{**vars(tasks[0][1]), "rollouts_used": 7})
    with pytest.raises(ValueError, match="rollouts_used=7"):
        w.write_task(bad)
    with pytest.raises(ValueError, match="shape"):
        RolloutBatch(**{**vars(rb), "hits": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="Surface"):
        RolloutBatch(**{**vars(rb), "surfaces": np.full(len(rb), 7)})
    w.write_task(tasks[0][1])
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write_rollouts(rb0)
    assert len(read_recording(tmp_path / "w.mcap").tasks) == 1


def test_batch_may_be_written_in_pieces(tmp_path, run):
    info, tasks = run
    whole, pieces = tmp_path / "whole.mcap", tmp_path / "pieces.mcap"
    write_run(whole, info, tasks)
    with RecordingWriter(pieces, info, provenance={}, attachments={}) as w:
        for steps, task in tasks:
            for rb, upd in steps:
                rows = rb.thetas.shape[0]
                for a, b in ((0, 2), (2, rows)):
                    part = {
                        k: (v[a:b] if isinstance(v, np.ndarray | list) else v)
                        for k, v in vars(rb).items()
                    }
                    w.write_rollouts(
                        RolloutBatch(**{**part, "first_rollout": rb.first_rollout + a})
                    )
                w.write_update(upd)
            w.write_task(task)
    assert message_digest(pieces) == message_digest(whole)


def test_exception_in_with_block_leaves_an_interrupted_file(tmp_path, run):
    info, tasks = run
    path = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError, match="boom"):
        with RecordingWriter(path, info, provenance={}, attachments={}) as w:
            for steps, task in tasks[:2]:
                for rb, upd in steps:
                    w.write_rollouts(rb)
                    w.write_update(upd)
                w.write_task(task)
            w.write_rollouts(tasks[2][0][0][0])
            raise RuntimeError("boom")
    rec = read_recording(path)
    assert not rec.complete and len(rec.tasks) == 2
    # the file ends where task 1 ended: the unfinished task's batch is cut, as by a kill
    assert len(rec.rollouts) == tasks[1][1].last_rollout + 1
    prefix = completed_prefix(path)
    assert len(prefix.rollouts) == tasks[1][1].last_rollout + 1
    assert len(prefix.updates) == sum(len(s) for s, _ in tasks[:2])
    s = summarize(path)
    assert s["status"] == "truncated" and s["tasks"] == 2 and s["partial_task"] is None


# ----------------------------------------------------------------------------------------------
# Resume
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("stop_after", [(0, 0), (2, 1), (3, 0)])
def test_resume_rewrites_identical_messages(tmp_path, run, stop_after):
    info, tasks = run
    full, part, resumed = tmp_path / "full.mcap", tmp_path / "part.mcap", tmp_path / "res.mcap"
    write_run(full, info, tasks)
    write_run(part, info, tasks, stop_after=stop_after)
    prefix = completed_prefix(part)
    done = stop_after[0]
    assert len(prefix.tasks) == done
    with RecordingWriter(
        resumed, info, provenance={"resumed": "yes"}, attachments={"dart.xml": MJCF}
    ) as w:
        w.copy_from(prefix)
        for steps, task in tasks[done:]:
            for rb, upd in steps:
                w.write_rollouts(rb)
                w.write_update(upd)
            w.write_task(task)
    assert message_digest(resumed) == message_digest(full)
    assert read_recording(resumed).rollouts == read_recording(full).rollouts


def test_copy_from_refuses_another_run(tmp_path, run):
    info, tasks = run
    path = tmp_path / "a.mcap"
    write_run(path, info, tasks)
    other = RunInfo(**{**vars(info), "root_seed": 5})
    with RecordingWriter(tmp_path / "b.mcap", other, provenance={}, attachments={}) as w:
        with pytest.raises(ValueError, match="root_seed"):
            w.copy_from(completed_prefix(path))


@pytest.mark.integration
def test_killed_writer_loses_only_the_task_in_progress(tmp_path):
    """A real SIGKILL after task 2 (and half of task 3): tasks 0-2 survive."""
    path = tmp_path / "killed.mcap"
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        sys.path.insert(0, {str(ROOT)!r})
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_recording import make_run
        from repro.recording import RecordingWriter
        info, tasks = make_run()
        w = RecordingWriter({str(path)!r}, info, provenance={{}}, attachments={{}})
        for t, (steps, task) in enumerate(tasks):
            for rb, upd in steps:
                w.write_rollouts(rb)
                w.write_update(upd)
                if t == 3:
                    os.kill(os.getpid(), signal.SIGKILL)
            w.write_task(task)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    rec = read_recording(path)
    assert not rec.complete
    assert [t.task_id for t in rec.tasks] == [0, 1, 2]
    assert rec.tasks == [task for _, task in make_run()[1][:3]]


# ----------------------------------------------------------------------------------------------
# Truncation, corruption, recovery
# ----------------------------------------------------------------------------------------------


def test_truncated_file_is_readable_up_to_the_last_complete_chunk(tmp_path, written, run):
    path, sizes = written
    info, tasks = run
    data = path.read_bytes()
    full = read_recording(path)
    cut_path = tmp_path / "cut.mcap"
    cuts = []
    for k, size in enumerate(sizes):
        # exactly after task k, inside its last message index, inside the next chunk
        cuts += [(size, k + 1), (size - 1, k + 1), (size + 20, k + 1)]
        if k + 1 < len(sizes):
            cuts.append(((size + sizes[k + 1]) // 2, k + 1))
    cuts += [(len(data) - 1, len(tasks)), (len(data) - 40, len(tasks))]  # inside the summary
    for cut, n_tasks in cuts:
        cut_path.write_bytes(data[:cut])
        rec = read_recording(cut_path)
        assert not rec.complete, cut
        assert len(rec.tasks) == n_tasks, cut
        assert rec.tasks == full.tasks[:n_tasks]
        n = len(rec.rollouts)
        assert n >= rec.tasks[-1].last_rollout + 1
        np.testing.assert_array_equal(rec.rollouts.thetas, full.rollouts.thetas[:n])
        s = summarize(cut_path)
        assert s["status"] == "truncated" and s["tasks"] == n_tasks and not s["complete"]
        assert "recover" in s["advice"]
    # a file cut before the first task chunk has no run info
    for cut in (len(b"\x89MCAP0\r\n") + 3, sizes[0] // 4):
        cut_path.write_bytes(data[:cut])
        with pytest.raises(RecordingError, match="missing /run/info"):
            read_recording(cut_path)


def test_bit_flip_in_a_compressed_chunk_is_detected_and_recoverable(tmp_path, written, run):
    path, _ = written
    info, tasks = run
    spans = chunk_spans(path)
    assert len(spans) == len(tasks) + 1  # run-info chunk + one chunk per task
    bad, out = tmp_path / "bad.mcap", tmp_path / "out.mcap"
    for j in (1, 2, len(spans) - 1):
        start, length, csize = spans[j]
        data_start = start + length - csize
        for offset in (data_start + 3, data_start + csize // 2, start + length - 1):
            flip_bit(path, bad, offset, bit=offset % 8)
            with pytest.raises(RecordingError, match=f"byte {start}") as err:
                read_recording(bad)
            assert "\n" not in str(err.value)
            assert re.search("CRC|zstd|decompress", str(err.value))
            s = summarize(bad)
            assert s["status"] == "damaged" and s["tasks"] == j - 1
            assert s["chunks_validated"] == j and "recover" in s["advice"]
            with pytest.raises(RecordingError):
                message_digest(bad)
            out.unlink(missing_ok=True)
            counts = recover(bad, out)
            assert counts["tasks"] == j - 1 and counts["source_status"] == "damaged"
            rec = read_recording(out)
            assert rec.complete and rec.tasks == [t for _, t in tasks[: j - 1]]
            assert rec.attachments["dart.xml"] == MJCF
            assert rec.provenance["recovered_from"] == str(bad)


@pytest.fixture(scope="module")
def small_file(tmp_path_factory) -> tuple[Path, list[int]]:
    """A complete 2-task recording and the offsets the bit-flip tests flip: every 5th byte and
    each of the last 300 (the summary and the footer)."""
    info, tasks = make_run(n_tasks=2, batch=2, max_updates=2)
    path = tmp_path_factory.mktemp("flips") / "small.mcap"
    write_run(path, info, tasks)
    size = path.stat().st_size
    return path, sorted(set(range(0, size, 5)) | set(range(size - 300, size)))


def _flip_is_detected(path: Path, bad: Path, offset: int) -> None:
    flip_bit(path, bad, offset, bit=(offset * 3) % 8)
    with pytest.raises(RecordingError):
        read_recording(bad)
    if offset >= 8:  # past the leading magic, summarize reports instead of raising
        assert summarize(bad)["status"] == "damaged", offset


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_single_bit_flip_in_a_complete_file_is_detected(small_file, tmp_path, data):
    """A sample of the offsets of `test_every_single_bit_flip_in_a_complete_file_is_detected`
    (each example writes its own damaged copy, so the shared tmp_path is safe)."""
    path, offsets = small_file
    _flip_is_detected(path, tmp_path / "bad.mcap", data.draw(st.sampled_from(offsets)))


@pytest.mark.slow
def test_every_single_bit_flip_in_a_complete_file_is_detected(small_file, tmp_path):
    path, offsets = small_file
    for offset in offsets:
        _flip_is_detected(path, tmp_path / "bad.mcap", offset)


def test_bit_flip_in_an_interrupted_file_is_detected(tmp_path, run):
    info, tasks = run
    path, bad = tmp_path / "part.mcap", tmp_path / "bad.mcap"
    write_run(path, info, tasks, stop_after=(3, 1))
    start, length, csize = chunk_spans_from_scan(path)[2]
    flip_bit(path, bad, start + length - csize // 2)
    with pytest.raises(RecordingError, match="CRC|zstd"):
        read_recording(bad)
    with pytest.raises(RecordingError):
        completed_prefix(bad)
    assert summarize(bad)["tasks"] == 1


def chunk_spans_from_scan(path: Path) -> list[tuple[int, int, int]]:
    """Chunk spans of a file without a summary, by walking its records."""
    data = path.read_bytes()
    off, spans = 8, []
    while off + 9 <= len(data):
        opcode, length = int(data[off]), int.from_bytes(data[off + 1 : off + 9], "little")
        if off + 9 + length > len(data):
            break
        if opcode == 0x06:
            body = off + 9
            clen = int.from_bytes(data[body + 28 : body + 32], "little")
            csize = int.from_bytes(data[body + 32 + clen : body + 40 + clen], "little")
            spans.append((off, 9 + length, csize))
        off += 9 + length
    return spans


def test_recover_refuses_to_overwrite(written, tmp_path):
    path, _ = written
    with pytest.raises(ValueError, match="source"):
        recover(path, path)
    other = tmp_path / "exists.mcap"
    other.write_bytes(b"x")
    with pytest.raises(RecordingExistsError):
        recover(path, other)
    counts = recover(path, other, overwrite=True)
    assert counts["source_status"] == "complete" and counts["dropped_rollouts"] == 0
    assert message_digest(other) == message_digest(path)


def test_not_an_mcap_file_gives_a_one_line_error(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("hello\nworld\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    for bad, pattern in ((text, "not an MCAP file"), (empty, "empty file")):
        for fn in (read_recording, summarize, message_digest, completed_prefix):
            with pytest.raises(RecordingError, match=pattern) as err:
                fn(bad)
            assert "\n" not in str(err.value)
        with pytest.raises(RecordingError, match=pattern):
            recover(bad, tmp_path / "out.mcap")
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(tmp_path / "missing.mcap")


def test_unknown_format_version_is_refused(tmp_path, run, monkeypatch):
    info, tasks = run
    path = tmp_path / "future.mcap"
    monkeypatch.setattr(recording.codec, "FORMAT_VERSION", FORMAT_VERSION + 1)
    write_run(path, info, tasks[:1])
    monkeypatch.undo()
    for fn in (read_recording, summarize):
        with pytest.raises(RecordingError, match=f"unknown format_version {FORMAT_VERSION + 1}"):
            fn(path)


def test_missing_run_info_is_refused(tmp_path):
    """A valid MCAP file with our schema but no /run/info message."""
    path = tmp_path / "norun.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("repro.Rollout", "protobuf", descriptor_set_bytes())
        cid = w.register_channel("/rollout", "protobuf", sid)
        w.add_message(cid, log_time=0, data=b"", publish_time=0)
        w.finish()
    # written by another program (mcap's own writer): not ours, whatever its channels hold
    for fn in (read_recording, summarize):
        with pytest.raises(RecordingError, match="not a repro recording .*mcap-python") as err:
            fn(path)
        assert "\n" not in str(err.value)


def test_summarize_a_complete_file(written, run):
    path, _ = written
    info, tasks = run
    s = summarize(path)
    assert s["status"] == "complete" and s["complete"] and s["finished"]
    assert s["problem"] is None and s["advice"] is None
    assert s["tasks"] == s["n_tasks"] == len(tasks)
    assert s["solved"] == sum(t.solved for _, t in tasks)
    per_task = [t.updates_used for _, t in tasks]
    batches = [len(steps) for steps, _ in tasks]
    assert per_task != batches  # the two counts differ in this test run
    assert s["updates"] == sum(batches)
    assert s["batches_per_task"]["max"] == max(batches)
    assert s["updates_per_task"] == {
        "mean": float(np.mean(per_task)),
        "median": float(np.median(per_task)),
        "max": float(max(per_task)),
    }
    assert s["rollouts"] == tasks[-1][1].last_rollout + 1
    assert s["chunks_validated"] == len(tasks) + 1
    assert s["file_bytes"] == s["intact_bytes"] == path.stat().st_size
    assert s["config_toml"] == info.config_toml and s["attachments"]["dart.xml"] == len(MJCF)
    assert [p["updates"] for p in s["per_task"]] == per_task
    assert [p["batches"] for p in s["per_task"]] == batches
    assert [p["solved"] for p in s["per_task"]] == [t.solved for _, t in tasks]


def test_writer_reports_an_uncreatable_path(tmp_path, run):
    with pytest.raises(ValueError, match="cannot create"):
        RecordingWriter(tmp_path / "no" / "dir.mcap", run[0], provenance={}, attachments={})


def test_bench_writer_reports_rates(tmp_path):
    from repro.bench.synthetic import bench_writer

    out = bench_writer(400, traj_len=20, directory=tmp_path)
    assert out["rollouts"] == 400 and out["file_bytes"] > 400 * 20 * 3 * 4
    assert out["write_rollouts_per_s"] > 0 and out["read_rollouts_per_s"] > 0
    assert list(tmp_path.iterdir()) == []  # cleaned up


# ----------------------------------------------------------------------------------------------
# Rerun
# ----------------------------------------------------------------------------------------------


def _rerun_cli() -> str | None:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else shutil.which("rerun")


@pytest.mark.integration
def test_rerun_cli_decodes_the_protobuf_fields(written, run, tmp_path):
    exe = _rerun_cli()
    if exe is None:
        pytest.skip("no rerun CLI next to the interpreter")
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "cfg"), "HOME": str(tmp_path)}
    helps = subprocess.run([exe, "mcap", "--help"], capture_output=True, text=True, env=env)
    if helps.returncode != 0 or "convert" not in helps.stdout:
        pytest.skip("this rerun CLI has no `mcap convert` subcommand")
    path, _ = written
    rrd = tmp_path / "run.rrd"
    cmd = [exe, "mcap", "convert", "-d", "protobuf", "--disable-raw-fallback", str(path)]
    proc = subprocess.run(
        [*cmd, "-o", str(rrd)], capture_output=True, text=True, env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    from rerun.chunk import RrdReader

    distances = {}
    for chunk in RrdReader(str(rrd)).stream():
        batch = chunk.to_record_batch()
        if "repro.Rollout:message" in batch.schema.names:
            for row in batch.column("repro.Rollout:message").to_pylist():
                for m in row:
                    distances[m["rollout"]] = m["distance"]
    batches = [rb for steps, _ in run[1] for rb, _ in steps]
    expected = np.concatenate([b.distances for b in batches])
    got = np.array([distances[i] for i in range(len(expected))], dtype=float)
    np.testing.assert_array_equal(np.nan_to_num(got, nan=-1), np.nan_to_num(expected, nan=-1))


@pytest.mark.parametrize("chunk_size", [1 << 20, 2000])
def test_fast_encoder_writes_the_same_bytes_as_protobuf(tmp_path, run, monkeypatch, chunk_size):
    """The writer's fast encoder (`repro.recording.wire`) gives the same file, byte for byte, as
    protobuf's own serialization (messages go through mcap's public add_message either way)."""
    info, tasks = run
    files = []
    for fast in (True, False):
        monkeypatch.setattr(recording.codec, "_FAST_ENCODE", fast)
        path = tmp_path / f"fast-{fast}.mcap"
        with RecordingWriter(
            path, info, provenance={"a": "b"}, attachments={}, chunk_size=chunk_size
        ) as w:
            for steps, task in tasks:
                for batch, upd in steps:
                    w.write_rollouts(batch)
                    w.write_update(upd)
                w.write_task(task)
        files.append(path.read_bytes())
    assert files[0] == files[1]
    assert read_recording(tmp_path / "fast-True.mcap").complete


def test_each_record_field_is_declared_once_in_the_schema_and_documented():
    """A record's fields are its schema message's fields (the codec and the checks derive from
    the schema); every schema field of every message is in docs/RECORDING.md."""
    import dataclasses
    import pathlib

    from repro.recording.records import RECORD_MESSAGES

    types = {"RunInfo": RunInfo, "TaskRecord": TaskRecord, "UpdateRecord": UpdateRecord}
    for record_name, message in RECORD_MESSAGES.items():
        record = {f.name for f in dataclasses.fields(types[record_name])}
        schema = {name for name, _ in MESSAGE_FIELDS[message]} - {"format_version"}
        assert record == schema, (record_name, record ^ schema)
    docs = (pathlib.Path(__file__).parents[1] / "docs" / "RECORDING.md").read_text()
    for message, declared in MESSAGE_FIELDS.items():
        for name, _ in declared:
            assert f"`{name}`" in docs, f"{message}.{name} is not documented in docs/RECORDING.md"


def test_abort_cuts_the_file_back_to_the_last_finished_task(tmp_path):
    """An interrupt mid-task (even mid-chunk) leaves an interrupted file, never a damaged one:
    `abort` keeps exactly the bytes of the finished tasks."""
    from repro.bench.synthetic import synthetic_run

    info, tasks = synthetic_run(120, batch_size=20, updates_per_task=2, traj_len=30, dim=37, seed=0)
    path = tmp_path / "cut.mcap"
    writer = RecordingWriter(  # small chunks: some close in the middle of a task
        path, info, provenance={}, attachments={}, chunk_size=4096
    )
    batches, task = tasks[0]
    for batch, update in batches:
        writer.write_rollouts(batch)
        writer.write_update(update)
    writer.write_task(task)
    after_first = path.stat().st_size
    for batch, update in tasks[1][0]:  # the second task, never finished
        writer.write_rollouts(batch)
        writer.write_update(update)
    assert path.stat().st_size > after_first  # whole chunks of it already reached the file
    writer.abort()
    assert path.stat().st_size == after_first
    s = recording.summarize(path)
    assert s["status"] == "truncated" and s["tasks"] == 1 and s["partial_task"] is None
