"""RecordingWriter: writes a run to MCAP, flushing per task (crash-safe)."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from repro.recording.codec import encode_rollouts, encode_run_info, encode_task, encode_update
from repro.recording.mcapfile import create_mcap
from repro.recording.order import MessageOrder
from repro.recording.records import (
    DEFAULT_CHUNK_SIZE,
    NS_PER_ROLLOUT,
    TOPIC_ROLLOUT,
    TOPIC_RUN_INFO,
    TOPIC_TASK,
    TOPIC_UPDATE,
    Recording,
    RolloutBatch,
    RunInfo,
    TaskRecord,
    UpdateRecord,
    values_equal,
)
from repro.recording.schemas import TOPIC_SCHEMAS, descriptor_set_bytes

__all__ = ["RecordingWriter"]


class RecordingWriter:
    """Writes one run to an MCAP file; call the write methods in the order the run happens.

    Per task: ``write_rollouts(batch)`` then ``write_update(rec)`` for each update (a batch may
    also be given in several ``write_rollouts`` calls before its update), then
    ``write_task(rec)``, which makes everything so far survive a crash. ``close()`` (or leaving
    a ``with`` block normally) writes the summary and footer.

    Parameters
    ----------
    path : str or Path
        The file to create.
    run_info : RunInfo
        Written first, as /run/info at log time 0.
    provenance : dict of str to str
        Stored as the ``provenance`` metadata record (not a message; see `make_provenance`).
    attachments : dict of str to bytes
        Stored as MCAP attachments; ``dart.xml`` must match ``run_info.mjcf_sha256``.
    overwrite : bool
        Replace an existing file instead of refusing with `RecordingExistsError`.
    chunk_size : int
        A chunk is closed once it holds this many uncompressed bytes (and at every task).
    fsync : bool
        Also ``os.fsync`` at every task (survives power loss, not only a killed process).
    Raises
    ------
    RecordingExistsError
        ``path`` exists and ``overwrite`` is False.
    ValueError
        Bad arguments, or a write that breaks the order rules (the message says which).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        run_info: RunInfo,
        *,
        provenance: Mapping[str, str],
        attachments: Mapping[str, bytes],
        overwrite: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        fsync: bool = False,
    ) -> None:
        if not isinstance(run_info, RunInfo):
            raise ValueError(f"run_info must be a RunInfo, got {type(run_info).__name__}")
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        self.path = Path(path)
        self.run_info = run_info
        self._fsync = fsync
        self._closed = False
        self._seq = MessageOrder(run_info.n_tasks)
        self._n_sequence: Counter[int] = Counter()
        schema_data = descriptor_set_bytes()
        opened = create_mcap(
            self.path,
            overwrite=overwrite,
            provenance=provenance,
            attachments=attachments,
            topics={topic: (name, schema_data) for topic, name in TOPIC_SCHEMAS.items()},
            mjcf_sha256=run_info.mjcf_sha256,
            chunk_size=chunk_size,
        )
        self._file, self._mcap, self._channels = opened.file, opened.writer, opened.channels
        try:
            self._add(TOPIC_RUN_INFO, 0, encode_run_info(run_info))
            self._mcap.flush()
            self._file.flush()
            self._safe_size = self._file.tell()
        except BaseException:
            self._file.close()
            raise

    # -- context manager ------------------------------------------------------------------------

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # -- writing --------------------------------------------------------------------------------

    def _add_many(self, topic: str, log_times: Sequence[int], payloads: Sequence[bytes]) -> None:
        """Adds messages one by one through mcap's public `Writer.add_message`.

        An earlier version appended whole groups to the current chunk through mcap's private
        (name-mangled) writer state, about 1.4x faster at writing (20,000 rollouts: 0.69-1.08 s
        against 0.95-1.50 s, `bench_writer` side by side on 2026-12-17); private members can
        change with any mcap release without notice, so only the public API is used.
        """
        for t, data in zip(log_times, payloads, strict=True):
            self._add(topic, t, data)

    def _add(self, topic: str, log_time: int, data: bytes) -> None:
        channel = self._channels[topic]
        self._mcap.add_message(
            channel,
            log_time=log_time,
            data=data,
            publish_time=log_time,
            sequence=self._n_sequence[channel],
        )
        self._n_sequence[channel] += 1

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"the recording {self.path} is already closed")

    def write_rollouts(self, batch: RolloutBatch) -> None:
        """Write a batch of rollouts (all or part of one update's batch)."""
        self._check_open()
        if not isinstance(batch, RolloutBatch):
            raise ValueError(f"write_rollouts needs a RolloutBatch, got {type(batch).__name__}")
        seq = self._seq
        index = 0 if seq.batch is None else seq.batch[3]
        n = len(batch)
        seq.check_dim(batch.thetas.shape[1], "RolloutBatch.thetas")
        seq.rollouts(batch.task_id, batch.update, index, batch.first_rollout, n)

        payloads = encode_rollouts(batch, index)
        times = [(batch.first_rollout + i) * NS_PER_ROLLOUT for i in range(len(payloads))]
        self._add_many(TOPIC_ROLLOUT, times, payloads)

    def write_update(self, rec: UpdateRecord) -> None:
        """Write the /update message that follows its batch's rollouts."""
        self._check_open()
        if not isinstance(rec, UpdateRecord):
            raise ValueError(f"write_update needs an UpdateRecord, got {type(rec).__name__}")
        self._seq.check_dim(rec.theta.shape[0], "UpdateRecord.theta")
        self._seq.update_msg(rec.task_id, rec.update, rec.rollout)
        self._add_many(TOPIC_UPDATE, [rec.rollout * NS_PER_ROLLOUT], [encode_update(rec)])

    def write_task(self, rec: TaskRecord) -> None:
        """Write the /task message of a finished task, then flush the file (crash-safe point)."""
        self._check_open()
        if not isinstance(rec, TaskRecord):
            raise ValueError(f"write_task needs a TaskRecord, got {type(rec).__name__}")
        self._seq.check_dim(rec.initial_policy.shape[0], "TaskRecord.initial_policy")
        self._seq.check_dim(rec.final_policy.shape[0], "TaskRecord.final_policy")
        self._seq.task_msg(rec.task_id, rec.first_rollout, rec.last_rollout, rec.rollouts_used)
        self._add_many(TOPIC_TASK, [rec.last_rollout * NS_PER_ROLLOUT], [encode_task(rec)])
        self.flush()

    def flush(self) -> None:
        """Close the current chunk and hand everything to the OS (and fsync if asked)."""
        self._check_open()
        self._mcap.flush()
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._safe_size = self._file.tell()  # `abort` cuts the file back to here

    def copy_from(self, recording: Recording, *, check_run_info: bool = True) -> None:
        """Write the completed tasks of ``recording`` again (resume support).

        Must be called before any other write. Each task's rollouts, updates and task message
        go through the normal write methods, so the messages are byte-identical to those of
        the recording they came from. Rollouts and updates after the last task are skipped.

        Parameters
        ----------
        recording : Recording
            Usually ``completed_prefix(path)``; trajectories must be loaded.
        check_run_info : bool
            Refuse (ValueError) when ``recording.run_info`` differs from this writer's.
        """
        self._check_open()
        if self._seq.next_rollout != 0 or self._seq.task != 0:
            raise ValueError("copy_from must be the first write to a RecordingWriter")
        if check_run_info and recording.run_info != self.run_info:
            diff = [
                f.name
                for f in fields(RunInfo)
                if not values_equal(
                    getattr(recording.run_info, f.name), getattr(self.run_info, f.name)
                )
            ]
            raise ValueError(
                f"cannot copy a recording with a different RunInfo ({', '.join(diff)})"
            )
        table = recording.rollouts
        if not table.trajectories_loaded:
            raise ValueError("copy_from needs a recording read with load_trajectories=True")
        updates = recording.updates
        u = 0
        for task in recording.tasks:
            start = task.first_rollout
            while u < len(updates) and updates[u].task_id == task.task_id:
                upd = updates[u]
                u += 1
                stop = upd.rollout + 1
                # split the batch where traj_dt changes (normally it does not)
                cuts = np.flatnonzero(np.diff(table.traj_dt[start:stop])) + start + 1
                for a, b in zip([start, *cuts.tolist()], [*cuts.tolist(), stop], strict=True):
                    self.write_rollouts(table.batch(a, b))
                self.write_update(upd)
                start = stop
            self.write_task(task)

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.finish()
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
        finally:
            self._file.close()

    def abort(self) -> None:
        """Close the file WITHOUT a footer (marks it interrupted), cut back to the last point
        `flush` completed (the end of the last finished task).

        Nothing after that point is kept: the task in progress is lost either way, and an
        interrupt (Ctrl-C) that arrived while a chunk was being built must not leave that chunk
        half-made on disk (a reader would call the file damaged, not interrupted)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._file.close()  # hands the buffer to the OS; may fail (disk full): cut anyway
        except OSError:
            pass
        finally:
            os.truncate(self.path, self._safe_size)
