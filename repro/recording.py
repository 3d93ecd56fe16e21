"""MCAP recordings of a run: writer, validating reader, inspection, recovery and resume support.

One run (N tasks learned one after another with PoWER) is recorded in one MCAP file. The file
is the archive of the run: every later stage (charts, skill, plots, Rerun views) reads only the
recording. ``docs/RECORDING.md`` documents every topic, field and timestamp; this docstring
explains how the module is built and why.

Layout of a file
----------------
::

    magic, Header
    Metadata "provenance"            command line, git commit, host, wall-clock start time
    Attachment "dart.xml" (+ others) the MJCF and any other files the caller hands over
    Chunk 0                          schemas, channels and the /run/info message
    Chunk 1, 2, ...                  /rollout, /update, /task messages; at least one chunk per task
    DataEnd (CRC of the whole data section), summary section, Footer, magic

Messages are protobuf (schema encoding "protobuf", schema data = a serialized
``FileDescriptorSet`` from `repro.schemas`), so Rerun and Foxglove decode every field without
our code. Chunks are zstd-compressed and carry a CRC of their uncompressed content; the DataEnd
record carries a CRC of every byte before it and the footer a CRC of the summary.

Choices
-------
* **Plain dataclasses at the boundary.** The experiment loop hands over numpy arrays in
  `RolloutBatch`, `UpdateRecord` and `TaskRecord`; it never touches protobuf.
* **Logical time.** A rollout with global index ``n`` is logged at ``n`` seconds
  (``n * 1e9`` ns); an update or a task at the time of the last rollout it covers; /run/info
  at 0. The same seed and config therefore give the same messages, byte for byte, and the
  provenance that legitimately differs between two runs lives in a metadata record, outside the
  messages. `message_digest` hashes the messages only.
* **Order is a contract.** The writer enforces the sequence ``rollouts, update, rollouts,
  update, ..., task`` with contiguous global rollout indices (`_Sequence`), and the reader
  re-checks the same rules. A missing chunk then shows up as a gap, never as a silently shorter
  table.
* **Crash safety by flushing per task.** `RecordingWriter.write_task` closes the current chunk
  and flushes the file to the operating system, so a killed process (SIGKILL) loses at most the
  task in progress (``fsync=True`` also survives a power cut). An exception inside a ``with``
  block leaves the file without a footer, exactly like a kill, so resume and recovery treat
  both the same way.
* **Our own strict scanner for reading.** mcap 1.6's readers skip records with unknown opcodes
  and tolerate padding, so one flipped bit in a record header can silently drop a chunk; they
  also do not report where a file went wrong. `_Scan` walks the records once, accepts only
  what this module writes, checks every CRC (chunk, attachment, data section, summary) and
  stops at the first problem with its byte offset. Record bodies follow the MCAP spec; the
  official ``mcap`` reader (``make_reader(f, validate_crcs=True)``) reads our files too (the
  tests check it).
* **Truncated is not damaged.** A file that does not end with a footer and the closing magic
  is treated as an interrupted write: everything up to the last complete chunk is returned
  with ``complete=False``. A file whose bytes contradict their CRCs or structure is damaged:
  `read_recording` raises `RecordingError`, `summarize` reports what is intact and `recover`
  copies the complete tasks before the damage into a new file.
* **Resume by re-encoding.** `completed_prefix` returns the completed tasks as dataclasses and
  `RecordingWriter.copy_from` writes them again through the normal write methods. Decoding and
  re-encoding is exact (float64 stays float64, joint angles are float32 on both sides,
  serialization is deterministic), so a resumed run has the same `message_digest` as an
  uninterrupted one; the tests check it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import math
import os
import platform
import shlex
import socket
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from google.protobuf.message import DecodeError
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from repro import __version__ as _REPRO_VERSION
from repro import wire
from repro.schemas import TOPIC_SCHEMAS, Surface, descriptor_set_bytes, message_class

__all__ = [
    "FORMAT_VERSION",
    "NS_PER_ROLLOUT",
    "Recording",
    "RecordingError",
    "RecordingExistsError",
    "RecordingWriter",
    "RolloutBatch",
    "RolloutTable",
    "RunInfo",
    "Surface",
    "TaskRecord",
    "UpdateRecord",
    "bench_writer",
    "completed_prefix",
    "iter_messages",
    "library_versions",
    "make_provenance",
    "message_digest",
    "read_recording",
    "recover",
    "summarize",
]

FORMAT_VERSION = 1
"""Version of the recording format (the RunInfo.format_version field). Bump it when the meaning
of a field changes; readers refuse versions they do not know."""

NS_PER_ROLLOUT = 1_000_000_000
"""Logical time step: rollout ``n`` is logged at ``n * NS_PER_ROLLOUT`` nanoseconds."""

DEFAULT_CHUNK_SIZE = 1 << 20  # (bytes, uncompressed) a chunk is closed earlier at every task

TOPIC_RUN_INFO = "/run/info"
TOPIC_TASK = "/task"
TOPIC_UPDATE = "/update"
TOPIC_ROLLOUT = "/rollout"

PROVENANCE_METADATA = "provenance"
MJCF_ATTACHMENT = "dart.xml"

RECOVER_HINT = "repro inspect {src} --recover NEW.mcap"
"""How `summarize` tells a user to salvage a file (``{src}`` is replaced by the path)."""

MAX_RECORDING_BYTES = 2 << 30
"""Larger files are refused by every reader (they are read into memory; a paper-size run is
2 MB, the largest run the config bounds allow in reasonable time some hundred MB)."""

_MAX_CHUNK_BYTES = 1 << 30  # an uncompressed chunk claiming more than this is damage, not data
_MAGIC = b"\x89MCAP0\r\n"

_RunInfoMsg = message_class(TOPIC_SCHEMAS[TOPIC_RUN_INFO])
_TaskMsg = message_class(TOPIC_SCHEMAS[TOPIC_TASK])
_UpdateMsg = message_class(TOPIC_SCHEMAS[TOPIC_UPDATE])
_RolloutMsg = message_class(TOPIC_SCHEMAS[TOPIC_ROLLOUT])


class RecordingError(ValueError):
    """A file that is not a readable recording (one-line message naming the problem)."""


class RecordingExistsError(FileExistsError, ValueError):
    """Refusal to overwrite an existing file (a ValueError, so the CLI exits with code 2)."""


# ----------------------------------------------------------------------------------------------
# Dataclasses at the boundary
# ----------------------------------------------------------------------------------------------


def _values_equal(a: Any, b: Any) -> bool:
    """Equality for dataclass fields: arrays by shape and value (NaN equals NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        if a.dtype.kind in "fc" or b.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


class _FieldsEqual:
    """Mixin: ``==`` compares every dataclass field with `_values_equal`."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            _values_equal(getattr(self, f.name), getattr(other, f.name))
            for f in fields(self)  # type: ignore[arg-type]
        )


def _uint(value: Any, name: str, bits: int = 64) -> int:
    """``value`` as a Python int in ``[0, 2**bits)``, else ValueError naming ``name``."""
    try:
        out = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if out != value or not 0 <= out < (1 << bits):
        raise ValueError(f"{name} must be an integer in [0, 2**{bits}), got {value!r}")
    return out


def _int32(value: Any, name: str) -> int:
    try:
        out = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if out != value or not -(1 << 31) <= out < (1 << 31):
        raise ValueError(f"{name} must be a 32-bit signed integer, got {value!r}")
    return out


def _vector(value: Any, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


def _column(value: Any, name: str, n: int, dtype: type, width: int | None = None) -> np.ndarray:
    """``value`` as an array of shape (n,) or (n, width)."""
    arr: np.ndarray = np.asarray(value, dtype=dtype)
    shape = (n,) if width is None else (n, width)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _str_map(value: Mapping[str, str], name: str) -> dict[str, str]:
    out = dict(value)
    for k, v in out.items():
        if not isinstance(k, str) or not isinstance(v, str):
            raise ValueError(f"{name} must map str to str, got {k!r}: {v!r}")
    return out


@dataclass(eq=False)
class RunInfo(_FieldsEqual):
    """What a run is (topic ``/run/info``): everything needed to redo it.

    Attributes
    ----------
    config_toml : str
        The resolved configuration, as TOML text.
    root_seed : int
        The one seed every other seed is derived from.
    task_seeds : list of int
        The seed of each task, ``len(task_seeds) == n_tasks``.
    versions : dict of str to str
        Versions of the software that produced the run (see `library_versions`).
    n_tasks : int
        Number of tasks the run plans to learn.
    mjcf_sha256 : str
        SHA-256 (hex) of the MJCF model; the model itself is the ``dart.xml`` attachment.
    """

    config_toml: str
    root_seed: int
    task_seeds: list[int]
    versions: dict[str, str]
    n_tasks: int
    mjcf_sha256: str

    def __post_init__(self) -> None:
        self.config_toml = str(self.config_toml)
        self.root_seed = _uint(self.root_seed, "RunInfo.root_seed")
        self.task_seeds = [_uint(s, "RunInfo.task_seeds[]") for s in self.task_seeds]
        self.versions = _str_map(self.versions, "RunInfo.versions")
        self.n_tasks = _uint(self.n_tasks, "RunInfo.n_tasks", 32)
        self.mjcf_sha256 = str(self.mjcf_sha256)
        if len(self.task_seeds) != self.n_tasks:
            raise ValueError(
                f"RunInfo has {len(self.task_seeds)} task_seeds for n_tasks={self.n_tasks}"
            )


@dataclass(eq=False)
class RolloutBatch(_FieldsEqual):
    """The rollouts of one policy update (topic ``/rollout``), arrays with leading dimension B.

    Arrays are converted to the stored dtypes (not copied when they already have them). Row
    ``i`` is the rollout with global index ``first_rollout + i``.

    Attributes
    ----------
    task_id, update : int
        The task and the 0-based update (batch) index within the task.
    first_rollout : int
        Global index of row 0 (the run's rollouts are numbered 0, 1, 2, ... without gaps).
    thetas : (B, D) float64
        The executed policies ``theta_k + eps``.
    returns, distances : (B,) float64
        Episode return and distance (m) from the hit point to the target.
    hits : (B, 2) float64
        Where the dart hit, (x, z) in metres.
    surfaces : (B,) int
        `Surface` hit.
    release_steps : (B,) int
        Simulation step at which the dart was released.
    release_times : (B,) float64
        Release time (s).
    release_pos, release_vel : (B, 2) float64
        The dart's (x, z) position (m) and velocity (m/s) at release.
    traj_dt : float
        Seconds between two joint samples.
    joint_traj : list of (T_i, 3) float32, or None
        Joint angles (q1, q2, q3) from t = 0 to release, one array per rollout; lengths may
        differ. Stored as float32. None means no trajectories (each becomes shape (0, 3)).
    """

    task_id: int
    update: int
    first_rollout: int
    thetas: np.ndarray
    returns: np.ndarray
    hits: np.ndarray
    distances: np.ndarray
    surfaces: np.ndarray
    release_steps: np.ndarray
    release_times: np.ndarray
    release_pos: np.ndarray
    release_vel: np.ndarray
    traj_dt: float
    joint_traj: list[np.ndarray] | None = None

    def __post_init__(self) -> None:
        self.task_id = _uint(self.task_id, "RolloutBatch.task_id", 32)
        self.update = _uint(self.update, "RolloutBatch.update", 32)
        self.first_rollout = _uint(self.first_rollout, "RolloutBatch.first_rollout")
        self.thetas = np.asarray(self.thetas, dtype=np.float64)
        if self.thetas.ndim != 2 or self.thetas.shape[0] == 0:
            raise ValueError(
                f"RolloutBatch.thetas must have shape (B, D) with B >= 1, got {self.thetas.shape}"
            )
        n = self.thetas.shape[0]
        self.returns = _column(self.returns, "RolloutBatch.returns", n, np.float64)
        self.hits = _column(self.hits, "RolloutBatch.hits", n, np.float64, 2)
        self.distances = _column(self.distances, "RolloutBatch.distances", n, np.float64)
        self.surfaces = _column(self.surfaces, "RolloutBatch.surfaces", n, np.int64)
        if np.any((self.surfaces < 0) | (self.surfaces > max(Surface))):
            raise ValueError(f"RolloutBatch.surfaces must be Surface values, got {self.surfaces}")
        self.release_steps = _column(self.release_steps, "RolloutBatch.release_steps", n, np.int64)
        if np.any((self.release_steps < 0) | (self.release_steps >= 1 << 32)):
            raise ValueError("RolloutBatch.release_steps must be in [0, 2**32)")
        self.release_times = _column(
            self.release_times, "RolloutBatch.release_times", n, np.float64
        )
        self.release_pos = _column(self.release_pos, "RolloutBatch.release_pos", n, np.float64, 2)
        self.release_vel = _column(self.release_vel, "RolloutBatch.release_vel", n, np.float64, 2)
        self.traj_dt = float(self.traj_dt)
        if self.joint_traj is None:
            self.joint_traj = [np.zeros((0, 3), np.float32) for _ in range(n)]
        else:
            trajs = [np.asarray(q, dtype=np.float32) for q in self.joint_traj]
            if len(trajs) != n:
                raise ValueError(f"RolloutBatch.joint_traj has {len(trajs)} arrays for B={n}")
            for q in trajs:
                if q.ndim != 2 or q.shape[1] != 3:
                    raise ValueError(
                        f"RolloutBatch.joint_traj arrays must have shape (T, 3), got {q.shape}"
                    )
            self.joint_traj = trajs

    def __len__(self) -> int:
        return int(self.thetas.shape[0])


@dataclass(eq=False)
class UpdateRecord(_FieldsEqual):
    """One policy update (topic ``/update``), written after the rollouts of its batch.

    Attributes
    ----------
    task_id, update : int
        Task and 0-based update index within the task (the same as its `RolloutBatch`).
    theta : (D,) float64
        The mean policy theta_k the batch explored around.
    best_distance, mean_distance : float
        Best and mean distance (m) over the batch.
    best_distance_so_far : float
        Best distance over every rollout of the task up to and including this batch.
    mean_return, best_return : float
        Mean and best return over the batch.
    rollout : int
        Global index of the last rollout of the batch (sets the log time).
    """

    task_id: int
    update: int
    theta: np.ndarray
    best_distance: float
    mean_distance: float
    best_distance_so_far: float
    mean_return: float
    best_return: float
    rollout: int

    def __post_init__(self) -> None:
        self.task_id = _uint(self.task_id, "UpdateRecord.task_id", 32)
        self.update = _uint(self.update, "UpdateRecord.update", 32)
        self.theta = _vector(self.theta, "UpdateRecord.theta")
        for name in (
            "best_distance",
            "mean_distance",
            "best_distance_so_far",
            "mean_return",
            "best_return",
        ):
            setattr(self, name, float(getattr(self, name)))
        self.rollout = _uint(self.rollout, "UpdateRecord.rollout")


@dataclass(eq=False)
class TaskRecord(_FieldsEqual):
    """A finished task (topic ``/task``), written after its last update.

    Attributes
    ----------
    task_id : int
        0-based; tasks are recorded in order 0, 1, 2, ...
    target_x, target_z : float
        The target (m).
    target_u : float
        The target's arc length along the surface, 0..10 m.
    seed : int
        The task's seed.
    init_rule : str
        How the initial policy was chosen (e.g. "default", "nearest").
    init_source_task : int
        Task whose solution was the initial policy, -1 if none.
    initial_policy, final_policy : (D,) float64
        The policy PoWER started from, and the one that solved the task (or the best found).
    solved : bool
        Whether the task reached the distance threshold.
    updates_used : int
        Number of policy updates the task needed, as counted by the experiment loop (in
        `repro.experiment`: the updates performed before the batch that first reached the
        threshold, ``max_updates`` if none did). Not checked against the /update messages,
        which are one per evaluated batch (often ``updates_used + 1``).
    rollouts_used : int
        Number of /rollout messages of the task (``last_rollout - first_rollout + 1``).
    best_distance : float
        Best distance (m) over the task's rollouts.
    first_rollout, last_rollout : int
        Global indices of the task's first and last rollout.
    selection_rule : str
        Which rule chose this task (`repro.selection`): "uniform" or "active" ("uniform" for
        recordings written before the field existed).
    acquisition : float
        The acquisition value (expected improvement, m) the active rule gave it; NaN for uniform.
    """

    task_id: int
    target_x: float
    target_z: float
    target_u: float
    seed: int
    init_rule: str
    init_source_task: int
    initial_policy: np.ndarray
    final_policy: np.ndarray
    solved: bool
    updates_used: int
    rollouts_used: int
    best_distance: float
    first_rollout: int
    last_rollout: int
    selection_rule: str = "uniform"
    acquisition: float = float("nan")

    def __post_init__(self) -> None:
        self.selection_rule = str(self.selection_rule) or "uniform"
        self.acquisition = float(self.acquisition)
        self.task_id = _uint(self.task_id, "TaskRecord.task_id", 32)
        self.target_x = float(self.target_x)
        self.target_z = float(self.target_z)
        self.target_u = float(self.target_u)
        self.seed = _uint(self.seed, "TaskRecord.seed")
        self.init_rule = str(self.init_rule)
        self.init_source_task = _int32(self.init_source_task, "TaskRecord.init_source_task")
        self.initial_policy = _vector(self.initial_policy, "TaskRecord.initial_policy")
        self.final_policy = _vector(self.final_policy, "TaskRecord.final_policy")
        self.solved = bool(self.solved)
        self.updates_used = _uint(self.updates_used, "TaskRecord.updates_used", 32)
        self.rollouts_used = _uint(self.rollouts_used, "TaskRecord.rollouts_used", 32)
        self.best_distance = float(self.best_distance)
        self.first_rollout = _uint(self.first_rollout, "TaskRecord.first_rollout")
        self.last_rollout = _uint(self.last_rollout, "TaskRecord.last_rollout")


@dataclass(eq=False)
class RolloutTable(_FieldsEqual):
    """Every rollout of a recording as columns; row ``i`` is the rollout with global index ``i``.

    Attributes
    ----------
    task_id, update, index, rollout : (n,) int64
        Task, update within the task, position within the update's batch, global index.
    thetas : (n, D) float64
        Executed policies.
    returns, distances, release_times, traj_dt : (n,) float64
    hits, release_pos, release_vel : (n, 2) float64
    surfaces, release_steps : (n,) int64
    joint_offsets : (n + 1,) int64, or None
        Rollout ``i``'s joint samples are ``joint_samples[joint_offsets[i]:joint_offsets[i+1]]``.
        None when read with ``load_trajectories=False``.
    joint_samples : (S, 3) float32, or None
        All joint samples (q1, q2, q3) of all rollouts, concatenated.
    """

    task_id: np.ndarray
    update: np.ndarray
    index: np.ndarray
    rollout: np.ndarray
    thetas: np.ndarray
    returns: np.ndarray
    hits: np.ndarray
    distances: np.ndarray
    surfaces: np.ndarray
    release_steps: np.ndarray
    release_times: np.ndarray
    release_pos: np.ndarray
    release_vel: np.ndarray
    traj_dt: np.ndarray
    joint_offsets: np.ndarray | None
    joint_samples: np.ndarray | None

    def __len__(self) -> int:
        return int(self.rollout.shape[0])

    @property
    def trajectories_loaded(self) -> bool:
        """Whether the joint trajectories were read."""
        return self.joint_offsets is not None and self.joint_samples is not None

    def joint_traj(self, i: int) -> np.ndarray:
        """Joint angles of rollout ``i``, shape (T_i, 3) float32 (a view, not a copy)."""
        if self.joint_offsets is None or self.joint_samples is None:
            raise ValueError("joint trajectories were not loaded (load_trajectories=False)")
        return self.joint_samples[self.joint_offsets[i] : self.joint_offsets[i + 1]]

    def head(self, n: int) -> RolloutTable:
        """The first ``n`` rollouts (views)."""
        cols = {
            f.name: getattr(self, f.name)[:n]
            for f in fields(self)
            if f.name not in ("joint_offsets", "joint_samples")
        }
        offsets = samples = None
        if self.joint_offsets is not None and self.joint_samples is not None:
            offsets = self.joint_offsets[: n + 1]
            samples = self.joint_samples[: offsets[-1]]
        return RolloutTable(**cols, joint_offsets=offsets, joint_samples=samples)

    def batch(self, start: int, stop: int) -> RolloutBatch:
        """Rows ``start:stop`` as a `RolloutBatch` (they must share task, update and traj_dt)."""
        rows = slice(start, stop)
        if stop <= start or stop > len(self):
            raise ValueError(f"bad row range {start}:{stop} for {len(self)} rollouts")
        if len(set(self.task_id[rows].tolist())) != 1 or len(set(self.update[rows].tolist())) != 1:
            raise ValueError(f"rows {start}:{stop} span several updates")
        if np.unique(self.traj_dt[rows]).size != 1:
            raise ValueError(f"rows {start}:{stop} have different traj_dt")
        if self.joint_offsets is None or self.joint_samples is None:
            raise ValueError("joint trajectories were not loaded (load_trajectories=False)")
        return RolloutBatch(
            task_id=int(self.task_id[start]),
            update=int(self.update[start]),
            first_rollout=int(self.rollout[start]),
            thetas=self.thetas[rows],
            returns=self.returns[rows],
            hits=self.hits[rows],
            distances=self.distances[rows],
            surfaces=self.surfaces[rows],
            release_steps=self.release_steps[rows],
            release_times=self.release_times[rows],
            release_pos=self.release_pos[rows],
            release_vel=self.release_vel[rows],
            traj_dt=float(self.traj_dt[start]),
            joint_traj=[self.joint_traj(i) for i in range(start, stop)],
        )


@dataclass(eq=False)
class Recording:
    """What `read_recording` returns.

    Attributes
    ----------
    run_info : RunInfo
    provenance : dict of str to str
        The ``provenance`` metadata record (command line, git commit, host, start time).
    attachments : dict of str to bytes
        The attachments by name (``dart.xml`` is the MJCF).
    tasks : list of TaskRecord
        The finished tasks, in task order.
    updates : list of UpdateRecord
        Every update, in order (including those of a task that was still running when the
        file ends; `completed_prefix` drops them).
    rollouts : RolloutTable
        Every rollout, in order (same remark).
    complete : bool
        False when the file has no footer (an interrupted run); the data is then everything up
        to the last complete chunk.
    status : str
        One line: "complete", or how the file ends.
    path : Path or None
        The file it was read from.
    """

    run_info: RunInfo
    provenance: dict[str, str]
    attachments: dict[str, bytes]
    tasks: list[TaskRecord]
    updates: list[UpdateRecord]
    rollouts: RolloutTable
    complete: bool
    status: str = "complete"
    path: Path | None = None

    @property
    def finished(self) -> bool:
        """Complete file holding all ``run_info.n_tasks`` tasks."""
        return self.complete and len(self.tasks) == self.run_info.n_tasks

    def task_updates(self, task_id: int) -> list[UpdateRecord]:
        """The updates of one task, in order."""
        return [u for u in self.updates if u.task_id == task_id]


# ----------------------------------------------------------------------------------------------
# Helpers for the caller
# ----------------------------------------------------------------------------------------------

_VERSION_PACKAGES = {
    "repro": "repro",
    "numpy": "numpy",
    "mujoco": "mujoco",
    "dm_control": "dm-control",
    "scikit-learn": "scikit-learn",
    "mcap": "mcap",
    "protobuf": "protobuf",
}


def library_versions() -> dict[str, str]:
    """Versions for `RunInfo.versions`: repro, python, numpy, mujoco, dm_control, scikit-learn,
    mcap, protobuf (installed distribution metadata; nothing is imported).

    Read once per process (reading the metadata costs about 10 ms, as much as recording a
    tenth of the paper run): the modules a process has imported do not change version under it.
    """
    return dict(_library_versions())


@functools.cache
def _library_versions() -> tuple[tuple[str, str], ...]:
    out = {"python": platform.python_version()}
    for key, dist in _VERSION_PACKAGES.items():
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = "not installed"
    return tuple(sorted(out.items()))


def make_provenance(argv: Sequence[str] | None = None) -> dict[str, str]:
    """Provenance for the metadata record: command line, git commit, hostname, start time.

    Parameters
    ----------
    argv : sequence of str, optional
        The command line (default ``sys.argv``).
    """
    argv = list(sys.argv if argv is None else argv)
    return {
        "command_line": shlex.join(argv),
        "git_commit": git_commit(),
        "hostname": socket.gethostname(),
        "start_time_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


@functools.cache
def git_commit() -> str:
    """The checkout's commit (``-dirty`` if tracked files differ from it), or "unknown".

    Asked of git once per process (two subprocesses, about 8 ms): a `repro` command records
    the code it started with, even if files change while it runs.
    """
    repo = Path(__file__).resolve().parent.parent
    commit = "unknown"
    try:
        out = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        if out.returncode == 0:
            commit = out.stdout.strip()
            dirty = subprocess.run(
                ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                timeout=5,
                check=False,
            )
            if dirty.returncode == 0 and dirty.stdout.strip():
                commit += "-dirty"
    except (OSError, subprocess.SubprocessError):
        pass
    return commit


def _media_type(name: str) -> str:
    suffix = Path(name).suffix.lower()
    return {
        ".xml": "application/xml",
        ".toml": "application/toml",
        ".json": "application/json",
        ".txt": "text/plain",
        ".png": "image/png",
    }.get(suffix, "application/octet-stream")


# ----------------------------------------------------------------------------------------------
# Order rules shared by writer and reader
# ----------------------------------------------------------------------------------------------


class _PackedMessageIndex(MessageIndex):
    """An mcap MessageIndex record that packs its entries with one ``struct.pack`` (mcap's
    own writes two struct calls per entry); same bytes (tests compare files)."""

    def write(self, stream: Any) -> None:
        flat = [v for entry in self.records for v in entry]
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write(struct.pack(f"<HI{len(flat)}Q", self.channel_id, 8 * len(flat), *flat))
        stream.finish_record()


class _OrderError(ValueError):
    """A message that breaks the order rules (`_Sequence`)."""


class _Sequence:
    """State machine of the order rules: ``(rollouts+ update)+ task``, repeated per task.

    Tasks are numbered 0, 1, 2, ...; updates within a task 0, 1, 2, ...; rollouts globally 0,
    1, 2, ... without gaps, and within an update's batch by ``index`` 0, 1, 2, ... Every update
    follows its rollouts, every task its last update. All policies have the same dimension.
    """

    def __init__(self, n_tasks: int) -> None:
        self.n_tasks = n_tasks
        self.task = 0  # id of the task in progress
        self.update = 0  # index of the next update within the task
        self.next_rollout = 0  # global index of the next rollout
        self.task_first = 0  # first rollout of the task in progress
        self.batch: list[int] | None = None  # [task, update, first, count] awaiting its update
        self.dim: int | None = None

    def check_dim(self, d: int, what: str) -> None:
        if self.dim is None:
            self.dim = d
        elif d != self.dim:
            raise _OrderError(f"{what} has dimension {d}, earlier policies have {self.dim}")

    def rollouts(self, task: int, update: int, index: int, first: int, count: int) -> None:
        """``count`` rollouts starting at global index ``first`` and batch position ``index``."""
        if self.task >= self.n_tasks:
            raise _OrderError(f"rollouts after the last of n_tasks={self.n_tasks} tasks")
        if first != self.next_rollout:
            raise _OrderError(f"rollout {first} where rollout {self.next_rollout} was expected")
        if self.batch is None:
            if (task, update, index) != (self.task, self.update, 0):
                raise _OrderError(
                    f"rollouts of task {task} update {update} (index {index}) where task "
                    f"{self.task} update {self.update} index 0 was expected"
                )
            self.batch = [task, update, first, count]
        else:
            b_task, b_update, _, b_count = self.batch
            if (task, update, index) != (b_task, b_update, b_count):
                raise _OrderError(
                    f"rollouts of task {task} update {update} (index {index}) before the "
                    f"/update of task {b_task} update {b_update} (expected index {b_count})"
                )
            self.batch[3] += count
        self.next_rollout += count

    def update_msg(self, task: int, update: int, rollout: int) -> None:
        if self.batch is None:
            raise _OrderError(f"/update of task {task} update {update} without its rollouts")
        b_task, b_update = self.batch[0], self.batch[1]
        if (task, update) != (b_task, b_update):
            raise _OrderError(
                f"/update of task {task} update {update} after the rollouts of task {b_task} "
                f"update {b_update}"
            )
        if rollout != self.next_rollout - 1:
            raise _OrderError(
                f"/update.rollout={rollout} but its batch ends at rollout {self.next_rollout - 1}"
            )
        self.batch = None
        self.update += 1

    def task_msg(self, task: int, first: int, last: int, rollouts_used: int) -> None:
        if self.batch is not None:
            raise _OrderError(
                f"/task {task} before the /update of task {self.batch[0]} update {self.batch[1]}"
            )
        if task != self.task:
            raise _OrderError(f"/task {task} where task {self.task} was expected")
        if self.update == 0:
            raise _OrderError(f"/task {task} has no updates")
        expect = (self.task_first, self.next_rollout - 1)
        if (first, last) != expect:
            raise _OrderError(
                f"/task {task} says first_rollout={first}, last_rollout={last}; its rollouts "
                f"are {expect[0]}..{expect[1]}"
            )
        if rollouts_used != last - first + 1:
            raise _OrderError(
                f"/task {task} says rollouts_used={rollouts_used}, but it covers "
                f"{last - first + 1} rollouts"
            )
        self.task += 1
        self.update = 0
        self.task_first = self.next_rollout


# ----------------------------------------------------------------------------------------------
# Encoding (dataclass -> protobuf bytes) and decoding
# ----------------------------------------------------------------------------------------------


def _encode_run_info(info: RunInfo) -> bytes:
    msg = _RunInfoMsg(
        format_version=FORMAT_VERSION,
        config_toml=info.config_toml,
        root_seed=info.root_seed,
        task_seeds=info.task_seeds,
        versions=info.versions,
        n_tasks=info.n_tasks,
        mjcf_sha256=info.mjcf_sha256,
    )
    return msg.SerializeToString(deterministic=True)


def _encode_update(rec: UpdateRecord) -> bytes:
    msg = _UpdateMsg(
        task_id=rec.task_id,
        update=rec.update,
        theta=rec.theta.tolist(),
        best_distance=rec.best_distance,
        mean_distance=rec.mean_distance,
        best_distance_so_far=rec.best_distance_so_far,
        mean_return=rec.mean_return,
        best_return=rec.best_return,
        rollout=rec.rollout,
    )
    return msg.SerializeToString(deterministic=True)


def _encode_task(rec: TaskRecord) -> bytes:
    msg = _TaskMsg(
        task_id=rec.task_id,
        target_x=rec.target_x,
        target_z=rec.target_z,
        target_u=rec.target_u,
        seed=rec.seed,
        init_rule=rec.init_rule,
        init_source_task=rec.init_source_task,
        initial_policy=rec.initial_policy.tolist(),
        final_policy=rec.final_policy.tolist(),
        solved=rec.solved,
        updates_used=rec.updates_used,
        rollouts_used=rec.rollouts_used,
        best_distance=rec.best_distance,
        first_rollout=rec.first_rollout,
        last_rollout=rec.last_rollout,
        selection_rule=rec.selection_rule,
        acquisition=rec.acquisition,
    )
    return msg.SerializeToString(deterministic=True)


def _encode_rollouts(batch: RolloutBatch, first_index: int) -> list[bytes]:
    """One serialized /rollout message per row; ``first_index`` is row 0's batch position.

    `repro.wire.encode_rollouts` lays the bytes out with numpy; it is byte-identical to
    protobuf's own serialization (`repro.wire.encode_rollouts_reference`, used when
    ``_FAST_ENCODE`` is off; tests compare the two)."""
    if _FAST_ENCODE:
        return wire.encode_rollouts(batch, first_index)
    return wire.encode_rollouts_reference(batch, first_index)


def _decode_run_info(msg: Any) -> RunInfo:
    return RunInfo(
        config_toml=msg.config_toml,
        root_seed=msg.root_seed,
        task_seeds=list(msg.task_seeds),
        versions=dict(msg.versions),
        n_tasks=msg.n_tasks,
        mjcf_sha256=msg.mjcf_sha256,
    )


def _message_to_dict(msg: Any) -> dict[str, Any]:
    """A decoded protobuf message as a plain dict (repeated -> list, map -> dict, enum -> int)."""
    out: dict[str, Any] = {}
    for f in msg.DESCRIPTOR.fields:
        value = getattr(msg, f.name)
        if f.message_type is not None and f.message_type.GetOptions().map_entry:
            out[f.name] = dict(value)
        elif f.is_repeated:
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out


# ----------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------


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
        provenance = _str_map(provenance, "provenance")
        attachments = dict(attachments)
        for name, blob in attachments.items():
            if not isinstance(name, str) or not isinstance(blob, bytes | bytearray):
                raise ValueError(f"attachments must map str to bytes, got {name!r}")
        mjcf = attachments.get(MJCF_ATTACHMENT)
        if mjcf is not None and hashlib.sha256(mjcf).hexdigest() != run_info.mjcf_sha256:
            raise ValueError(f"attachment {MJCF_ATTACHMENT} does not match RunInfo.mjcf_sha256")
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        self.path = Path(path)
        self.run_info = run_info
        self._fsync = fsync
        self._closed = False
        self._seq = _Sequence(run_info.n_tasks)
        self._n_sequence: Counter[int] = Counter()
        try:
            self._file = open(self.path, "wb" if overwrite else "xb")
        except FileExistsError:
            raise RecordingExistsError(
                f"{self.path} already exists (refusing to overwrite it)"
            ) from None
        except OSError as err:
            raise ValueError(f"cannot create {self.path}: {err.strerror}") from None
        try:
            self._mcap = Writer(
                self._file,
                chunk_size=chunk_size,
                compression=CompressionType.ZSTD,
                enable_crcs=True,
                enable_data_crcs=True,
            )
            self._mcap.start(profile="", library=f"repro {_REPRO_VERSION}; {LIBRARY_IDENTIFIER}")
            self._mcap.add_metadata(PROVENANCE_METADATA, provenance)
            for name, blob in attachments.items():
                self._mcap.add_attachment(
                    create_time=0,
                    log_time=0,
                    name=name,
                    media_type=_media_type(name),
                    data=bytes(blob),
                )
            schema_data = descriptor_set_bytes()
            self._channels: dict[str, int] = {}
            for topic, schema_name in TOPIC_SCHEMAS.items():
                schema_id = self._mcap.register_schema(schema_name, "protobuf", schema_data)
                self._channels[topic] = self._mcap.register_channel(topic, "protobuf", schema_id)
            self._add(TOPIC_RUN_INFO, 0, _encode_run_info(run_info))
            self._mcap.flush()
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

    def _fast_state(self):
        """mcap's private writer state used by `_add_many`, or None if it is not as expected."""
        w = self._mcap
        builder = getattr(w, "_Writer__chunk_builder", None)
        stats = getattr(w, "_Writer__statistics", None)
        buf = getattr(getattr(builder, "record_writer", None), "_buffer", None)
        chunk_size = getattr(w, "_Writer__chunk_size", None)
        finalize = getattr(w, "_Writer__maybe_finalize_chunk", None)
        if None in (builder, stats, buf, chunk_size, finalize):
            return None
        if not hasattr(builder, "message_indices") or not hasattr(stats, "message_count"):
            return None
        return w, builder, stats, buf, chunk_size

    def _add_many(self, topic: str, log_times: Sequence[int], payloads: Sequence[bytes]) -> None:
        """Adds messages to the current chunk: what `_add` does, message by message, with less
        per-message Python.

        The mcap writer's per-message path (a Message dataclass, five struct calls and a seek
        per record, then two struct calls per message index entry) was most of the
        recording's cost once encoding got fast. Here the messages that fit in the current
        chunk are appended with one write, their header records packed with one
        ``struct.pack`` each, and the statistics, message index and chunk bounds updated once
        per group, exactly as mcap would have updated them message by message (a chunk is
        still closed right after the message that takes it past ``chunk_size``). It reaches
        into mcap 1.x's private writer state, so it is used only where that state has the
        expected shape (else it falls back to `_add`), and tests check that a file written
        either way is byte-identical.
        """
        state = self._fast_state() if _FAST_ADD else None
        if state is None:
            for t, data in zip(log_times, payloads, strict=True):
                self._add(topic, t, data)
            return
        w, builder, stats, buf, chunk_size = state
        channel = self._channels[topic]
        pack = _MESSAGE_HEADER.pack
        n, start = len(payloads), 0
        if len(log_times) != n:
            raise ValueError("log_times and payloads differ in length")
        while start < n:
            pos = buf.tell()
            parts, records = [], []
            seq = self._n_sequence[channel]
            stop = start
            while stop < n:
                t, data = log_times[stop], payloads[stop]
                records.append((t, pos))
                parts.append(pack(0x05, 22 + len(data), channel, seq, t, t))
                parts.append(data)
                pos += 31 + len(data)
                seq += 1
                stop += 1
                if pos > chunk_size:
                    break
            self._n_sequence[channel] = seq
            group = log_times[start:stop]
            t_min, t_max = min(group), max(group)
            if stats.message_count == 0:
                stats.message_start_time = t_min
            else:
                stats.message_start_time = min(t_min, stats.message_start_time)
            stats.message_end_time = max(t_max, stats.message_end_time)
            stats.channel_message_counts[channel] += stop - start
            stats.message_count += stop - start
            if builder.num_messages == 0:
                builder.message_start_time = t_min
            else:
                builder.message_start_time = min(builder.message_start_time, t_min)
            builder.message_end_time = max(builder.message_end_time, t_max)
            index = builder.message_indices.get(channel)
            if not index:
                index = _PackedMessageIndex(channel_id=channel, records=[])
                builder.message_indices[channel] = index
            index.records.extend(records)
            builder.num_messages += stop - start
            buf.write(b"".join(parts))
            if buf.tell() > chunk_size:
                w._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]
                buf = builder.record_writer._buffer  # a finished chunk gets a new buffer
            start = stop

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

        payloads = _encode_rollouts(batch, index)
        times = [(batch.first_rollout + i) * NS_PER_ROLLOUT for i in range(len(payloads))]
        self._add_many(TOPIC_ROLLOUT, times, payloads)

    def write_update(self, rec: UpdateRecord) -> None:
        """Write the /update message that follows its batch's rollouts."""
        self._check_open()
        if not isinstance(rec, UpdateRecord):
            raise ValueError(f"write_update needs an UpdateRecord, got {type(rec).__name__}")
        self._seq.check_dim(rec.theta.shape[0], "UpdateRecord.theta")
        self._seq.update_msg(rec.task_id, rec.update, rec.rollout)
        self._add_many(TOPIC_UPDATE, [rec.rollout * NS_PER_ROLLOUT], [_encode_update(rec)])

    def write_task(self, rec: TaskRecord) -> None:
        """Write the /task message of a finished task, then flush the file (crash-safe point)."""
        self._check_open()
        if not isinstance(rec, TaskRecord):
            raise ValueError(f"write_task needs a TaskRecord, got {type(rec).__name__}")
        self._seq.check_dim(rec.initial_policy.shape[0], "TaskRecord.initial_policy")
        self._seq.check_dim(rec.final_policy.shape[0], "TaskRecord.final_policy")
        self._seq.task_msg(rec.task_id, rec.first_rollout, rec.last_rollout, rec.rollouts_used)
        self._add_many(TOPIC_TASK, [rec.last_rollout * NS_PER_ROLLOUT], [_encode_task(rec)])
        self.flush()

    def flush(self) -> None:
        """Close the current chunk and hand everything to the OS (and fsync if asked)."""
        self._check_open()
        self._mcap.flush()
        if self._fsync:
            os.fsync(self._file.fileno())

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
                if not _values_equal(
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
        """Flush what was written and close the file WITHOUT a footer (marks it interrupted)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.flush()
        finally:
            self._file.close()


# ----------------------------------------------------------------------------------------------
# Scanner: one strict linear pass over the records
# ----------------------------------------------------------------------------------------------

_OP_NAMES = {
    0x01: "Header",
    0x02: "Footer",
    0x03: "Schema",
    0x04: "Channel",
    0x05: "Message",
    0x06: "Chunk",
    0x07: "MessageIndex",
    0x08: "ChunkIndex",
    0x09: "Attachment",
    0x0A: "AttachmentIndex",
    0x0B: "Statistics",
    0x0C: "Metadata",
    0x0D: "MetadataIndex",
    0x0E: "SummaryOffset",
    0x0F: "DataEnd",
}
_SUMMARY_OPS = {0x03, 0x04, 0x08, 0x0A, 0x0B, 0x0D, 0x0E}
_U16 = struct.Struct("<H")
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")
"""An MCAP Message record's opcode, length, channel id, sequence, log and publish time."""
_FAST_ADD = True
"""Use `RecordingWriter._add_many`'s fast path (tests switch it off to compare files)."""
_FAST_ENCODE = True
"""Encode /rollout with `repro.wire.encode_rollouts` (tests switch it off to compare files)."""
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


class _Malformed(Exception):
    """A record whose bytes do not parse (caught by the scanner and reported as damage)."""


class _Cursor:
    """Reads fields from one record body ``buf[pos:end]``, never past ``end``."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: bytes | memoryview, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def _fmt(self, st: struct.Struct) -> int:
        if self.pos + st.size > self.end:
            raise _Malformed("record body too short")
        (value,) = st.unpack_from(self.buf, self.pos)
        self.pos += st.size
        return int(value)

    def u16(self) -> int:
        return self._fmt(_U16)

    def u32(self) -> int:
        return self._fmt(_U32)

    def u64(self) -> int:
        return self._fmt(_U64)

    def take(self, n: int) -> bytes | memoryview:
        if self.pos + n > self.end:
            raise _Malformed("record body too short")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def string(self) -> str:
        try:
            return bytes(self.take(self.u32())).decode("utf-8")
        except UnicodeDecodeError:
            raise _Malformed("invalid UTF-8 string") from None

    def string_map(self) -> dict[str, str]:
        length = self.u32()
        end = self.pos + length
        if end > self.end:
            raise _Malformed("map longer than its record")
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        if self.pos != end:
            raise _Malformed("map length mismatch")
        return out

    def done(self) -> None:
        if self.pos != self.end:
            raise _Malformed(f"{self.end - self.pos} unexpected bytes at the end of the record")


class _Scan:
    """One pass over the bytes of a recording; `messages` yields decoded-channel messages.

    After `messages` is exhausted, ``state`` is "complete", "truncated" (no valid footer: an
    interrupted write) or "damaged" (``problem`` says what and where); ``intact_bytes`` is the
    end of the last record that passed every check.
    """

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.view = memoryview(data)
        self.size = len(data)
        self.state = "reading"
        self.problem = ""
        self.intact_bytes = 0
        self.chunks_ok = 0
        self.n_messages = 0
        self.provenance: dict[str, str] = {}
        self.attachments: dict[str, bytes] = {}
        self.topics: dict[int, str] = {}
        self.library: str | None = None  # the Header's library field, once read
        self._schemas: dict[int, tuple[str, str]] = {}  # id -> (name, encoding)
        self._decompressor = zstandard.ZstdDecompressor()
        # Only a finished file ends with the magic bytes: a record running past the end of such
        # a file is damage (a flipped length field), in any other file it is truncation.
        self.ends_with_magic = self.size >= 2 * len(_MAGIC) and data.endswith(_MAGIC)

    def _stop(self, state: str, problem: str) -> None:
        self.state, self.problem = state, problem

    def messages(self) -> Iterator[tuple[str, int, int, bytes]]:
        """Yield ``(topic, log_time, publish_time, payload)`` in file order."""
        data, n = self.data, self.size
        off = len(_MAGIC)
        self.intact_bytes = off
        phase = "header"  # header -> data -> summary -> end
        while True:
            if phase == "end":
                self._stop("complete", "")
                return
            if off + 9 > n:
                if self.ends_with_magic:
                    self._stop("damaged", f"no valid footer before the final magic (byte {off})")
                elif off == n:
                    self._stop("truncated", f"file ends at byte {n} without a footer")
                else:
                    self._stop("truncated", f"file ends inside a record header at byte {off}")
                return
            opcode, length = _REC.unpack_from(data, off)
            name = _OP_NAMES.get(opcode, f"unknown (opcode 0x{opcode:02x})")
            body, end = off + 9, off + 9 + length
            if end > n:
                if self.ends_with_magic:
                    self._stop("damaged", f"{name} record at byte {off} runs past the end")
                else:
                    self._stop("truncated", f"file ends inside a {name} record at byte {off}")
                return
            try:
                cur = _Cursor(self.view, body, end)
                if phase == "header":
                    if opcode != 0x01:
                        raise _Malformed("the first record is not a Header")
                    cur.string()  # profile
                    self.library = cur.string()
                    cur.done()
                    phase = "data"
                elif phase == "data" and opcode == 0x06:
                    messages = self._chunk(cur)
                    self.chunks_ok += 1
                    self.intact_bytes = end
                    for msg in messages:
                        self.n_messages += 1
                        yield msg
                elif phase == "data" and opcode == 0x07:  # MessageIndex (unused, checked)
                    cur.u16()
                    size = cur.u32()
                    if size % 16:
                        raise _Malformed("bad MessageIndex length")
                    cur.take(size)
                    cur.done()
                elif phase == "data" and opcode == 0x0C:
                    md_name = cur.string()
                    md = cur.string_map()
                    cur.done()
                    if md_name == PROVENANCE_METADATA:
                        self.provenance = md
                elif phase == "data" and opcode == 0x09:
                    self._attachment(cur, off, end)
                elif phase == "data" and opcode == 0x0F:
                    stored = cur.u32()
                    cur.done()
                    computed = zlib.crc32(self.view[:off])
                    if stored != computed:
                        raise _Malformed(
                            f"data section CRC mismatch (stored {stored:08x}, "
                            f"computed {computed:08x})"
                        )
                    phase = "summary"
                elif phase == "summary" and opcode in _SUMMARY_OPS:
                    pass  # covered by the summary CRC checked at the footer
                elif phase == "summary" and opcode == 0x02:
                    summary_start = cur.u64()
                    cur.u64()  # summary_offset_start
                    stored = cur.u32()
                    cur.done()
                    if not 0 < summary_start <= off:
                        raise _Malformed("bad summary_start")
                    computed = zlib.crc32(self.view[summary_start : off + 25])
                    if stored != computed:
                        raise _Malformed(
                            f"summary CRC mismatch (stored {stored:08x}, computed {computed:08x})"
                        )
                    trailer = data[end:]
                    if trailer != _MAGIC:
                        if len(trailer) < len(_MAGIC) and _MAGIC.startswith(trailer):
                            self._stop("truncated", f"file ends inside the final magic at byte {n}")
                            return
                        raise _Malformed("no MCAP magic after the footer")
                    phase = "end"
                else:
                    raise _Malformed(f"unexpected record in the {phase} section")
            except _Malformed as err:
                self._stop("damaged", f"{name} record at byte {off}: {err}")
                return
            off = end
            if phase != "end":
                self.intact_bytes = off
            else:
                self.intact_bytes = n

    def _attachment(self, cur: _Cursor, off: int, end: int) -> None:
        cur.u64()  # log_time
        cur.u64()  # create_time
        name = cur.string()
        cur.string()  # media type
        blob = bytes(cur.take(cur.u64()))
        stored = cur.u32()
        cur.done()
        computed = zlib.crc32(self.view[off + 9 : end - 4])
        if stored != computed:
            raise _Malformed(f"attachment {name!r} CRC mismatch")
        if name in self.attachments:
            raise _Malformed(f"duplicate attachment {name!r}")
        self.attachments[name] = blob

    def _chunk(self, cur: _Cursor) -> list[tuple[str, int, int, bytes]]:
        cur.u64()  # message_start_time
        cur.u64()  # message_end_time
        size = cur.u64()
        stored = cur.u32()
        compression = cur.string()
        compressed = cur.take(cur.u64())
        cur.done()
        if size > _MAX_CHUNK_BYTES:
            raise _Malformed(f"implausible uncompressed size {size}")
        if compression == "zstd":
            try:
                # a flipped bit in the frame header can claim a huge size: check it first
                declared = zstandard.frame_content_size(compressed)
                if declared not in (-1, size):
                    raise _Malformed(f"zstd frame declares {declared} bytes, the chunk {size}")
                raw = self._decompressor.decompress(compressed, max_output_size=size)
            except (zstandard.ZstdError, MemoryError) as err:
                raise _Malformed(f"zstd decompression failed ({err})") from None
        elif compression == "":
            raw = bytes(compressed)
        else:
            raise _Malformed(f"unsupported compression {compression!r}")
        if len(raw) != size:
            raise _Malformed(f"decompressed to {len(raw)} bytes, expected {size}")
        if stored == 0:
            raise _Malformed("chunk has no CRC")
        computed = zlib.crc32(raw)
        if stored != computed:
            raise _Malformed(f"chunk CRC mismatch (stored {stored:08x}, computed {computed:08x})")
        return self._chunk_records(raw)

    def _chunk_records(self, raw: bytes) -> list[tuple[str, int, int, bytes]]:
        out = []
        topics = self.topics
        pos, n = 0, len(raw)
        while pos < n:
            if pos + 9 > n:
                raise _Malformed("chunk content ends inside a record header")
            opcode, length = _REC.unpack_from(raw, pos)
            body, end = pos + 9, pos + 9 + length
            if end > n:
                raise _Malformed("chunk content ends inside a record")
            if opcode == 0x05:
                if length < _MSG.size:
                    raise _Malformed("Message record too short")
                channel, _, log_time, publish_time = _MSG.unpack_from(raw, body)
                topic = topics.get(channel)
                if topic is None:
                    raise _Malformed(f"message on unknown channel {channel}")
                out.append((topic, log_time, publish_time, raw[body + _MSG.size : end]))
            elif opcode == 0x03:
                cur = _Cursor(raw, body, end)
                sid, sname, senc = cur.u16(), cur.string(), cur.string()
                cur.take(cur.u32())  # schema data
                cur.done()
                self._schemas[sid] = (sname, senc)
            elif opcode == 0x04:
                cur = _Cursor(raw, body, end)
                cid, sid, topic, menc = cur.u16(), cur.u16(), cur.string(), cur.string()
                cur.string_map()
                cur.done()
                schema = self._schemas.get(sid)
                expected = TOPIC_SCHEMAS.get(topic)
                if menc != "protobuf" or schema is None or schema[1] != "protobuf":
                    raise _Malformed(f"channel {topic} is not protobuf with a protobuf schema")
                if expected is not None and schema[0] != expected:
                    raise _Malformed(f"channel {topic} has schema {schema[0]}, not {expected}")
                topics[cid] = topic
            else:
                raise _Malformed(f"unexpected {_OP_NAMES.get(opcode, hex(opcode))} in a chunk")
            pos = end
        return out


def _load_bytes(path: str | os.PathLike[str]) -> bytes:
    """The file's bytes; RecordingError if it is missing or is not an MCAP file."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such file") from None
    if size > MAX_RECORDING_BYTES:
        raise RecordingError(
            f"{p}: {size / 2**30:.1f} GiB is more than the {MAX_RECORDING_BYTES / 2**30:.0f} GiB "
            "a recording may have (this reader holds a file in memory)"
        )
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise RecordingError(f"{p}: is a directory, not an MCAP file") from None
    if len(data) == 0:
        raise RecordingError(f"{p}: empty file, not an MCAP recording")
    if not data.startswith(_MAGIC):
        if _MAGIC.startswith(data):
            raise RecordingError(f"{p}: truncated inside the MCAP magic ({len(data)} bytes)")
        raise RecordingError(f"{p}: not an MCAP file (bad magic bytes)")
    return data


# ----------------------------------------------------------------------------------------------
# Decoder: messages -> dataclasses, re-checking the order rules
# ----------------------------------------------------------------------------------------------

_ROLLOUT_FLOATS = wire.DOUBLES
_ROLLOUT_INTS = ("task_id", "update", "index", "rollout", "surface", "release_step")


class _Decoder:
    """Feeds on ``(topic, log_time, payload)`` and builds the dataclasses of a `Recording`."""

    def __init__(self, load_trajectories: bool) -> None:
        self.load_trajectories = load_trajectories
        self.run_info: RunInfo | None = None
        self.seq: _Sequence | None = None
        self.tasks: list[TaskRecord] = []
        self.updates: list[UpdateRecord] = []
        self.other_topics: Counter[str] = Counter()
        self.n_messages = 0
        self._ints: dict[str, list[int]] = {k: [] for k in _ROLLOUT_INTS}
        self._floats: dict[str, list[float]] = {k: [] for k in _ROLLOUT_FLOATS}
        self._thetas: list[np.ndarray] = []
        self._trajs: list[np.ndarray] = []

    def feed(self, topic: str, log_time: int, payload: bytes) -> None:
        """Decode one message; raises _OrderError if it breaks a rule of the format."""
        self.n_messages += 1
        try:
            if self.run_info is None or self.seq is None:
                if topic != TOPIC_RUN_INFO:
                    raise _OrderError(f"missing /run/info (the first message is on {topic})")
                self._run_info(log_time, payload)
            elif topic == TOPIC_ROLLOUT:
                self._rollout(log_time, payload)
            elif topic == TOPIC_UPDATE:
                self._update(log_time, payload)
            elif topic == TOPIC_TASK:
                self._task(log_time, payload)
            elif topic == TOPIC_RUN_INFO:
                raise _OrderError("a second /run/info message")
            else:
                self.other_topics[topic] += 1
        except DecodeError as err:
            raise _OrderError(f"undecodable {topic} message ({err})") from None

    def _run_info(self, log_time: int, payload: bytes) -> None:
        msg = _RunInfoMsg.FromString(payload)
        if msg.format_version != FORMAT_VERSION:
            raise RecordingError(
                f"unknown format_version {msg.format_version} (this repro reads {FORMAT_VERSION})"
            )
        if log_time != 0:
            raise _OrderError(f"/run/info at log time {log_time}, not 0")
        try:
            self.run_info = _decode_run_info(msg)
        except ValueError as err:
            raise _OrderError(f"invalid /run/info ({err})") from None
        self.seq = _Sequence(self.run_info.n_tasks)

    def _rollout(self, log_time: int, payload: bytes) -> None:
        assert self.seq is not None
        m = _RolloutMsg.FromString(payload)
        if log_time != m.rollout * NS_PER_ROLLOUT:
            raise _OrderError(f"/rollout {m.rollout} at log time {log_time}")
        if self.load_trajectories and not len(m.q1) == len(m.q2) == len(m.q3):
            raise _OrderError(f"/rollout {m.rollout} has q1, q2, q3 of different lengths")
        self.seq.check_dim(len(m.theta), f"/rollout {m.rollout} theta")
        self.seq.rollouts(m.task_id, m.update, m.index, m.rollout, 1)
        for k in _ROLLOUT_INTS:
            self._ints[k].append(getattr(m, k))
        for k in _ROLLOUT_FLOATS:
            self._floats[k].append(getattr(m, k))
        self._thetas.append(np.array(m.theta, dtype=np.float64))
        if self.load_trajectories:
            self._trajs.append(np.array((m.q1, m.q2, m.q3), dtype=np.float32).T)

    def _update(self, log_time: int, payload: bytes) -> None:
        assert self.seq is not None
        m = _UpdateMsg.FromString(payload)
        if log_time != m.rollout * NS_PER_ROLLOUT:
            raise _OrderError(f"/update {m.task_id}.{m.update} at log time {log_time}")
        self.seq.check_dim(len(m.theta), f"/update {m.task_id}.{m.update} theta")
        self.seq.update_msg(m.task_id, m.update, m.rollout)
        self.updates.append(
            UpdateRecord(
                task_id=m.task_id,
                update=m.update,
                theta=np.array(m.theta, dtype=np.float64),
                best_distance=m.best_distance,
                mean_distance=m.mean_distance,
                best_distance_so_far=m.best_distance_so_far,
                mean_return=m.mean_return,
                best_return=m.best_return,
                rollout=m.rollout,
            )
        )

    def _task(self, log_time: int, payload: bytes) -> None:
        assert self.seq is not None
        m = _TaskMsg.FromString(payload)
        if log_time != m.last_rollout * NS_PER_ROLLOUT:
            raise _OrderError(f"/task {m.task_id} at log time {log_time}")
        self.seq.check_dim(len(m.initial_policy), f"/task {m.task_id} initial_policy")
        self.seq.check_dim(len(m.final_policy), f"/task {m.task_id} final_policy")
        self.seq.task_msg(m.task_id, m.first_rollout, m.last_rollout, m.rollouts_used)
        self.tasks.append(
            TaskRecord(
                task_id=m.task_id,
                target_x=m.target_x,
                target_z=m.target_z,
                target_u=m.target_u,
                seed=m.seed,
                init_rule=m.init_rule,
                init_source_task=m.init_source_task,
                initial_policy=np.array(m.initial_policy, dtype=np.float64),
                final_policy=np.array(m.final_policy, dtype=np.float64),
                solved=m.solved,
                updates_used=m.updates_used,
                rollouts_used=m.rollouts_used,
                best_distance=m.best_distance,
                first_rollout=m.first_rollout,
                last_rollout=m.last_rollout,
                selection_rule=m.selection_rule or "uniform",
                acquisition=m.acquisition if m.selection_rule == "active" else float("nan"),
            )
        )

    def table(self) -> RolloutTable:
        """The rollouts decoded so far, as columns."""
        n = len(self._thetas)
        dim = 0 if self.seq is None or self.seq.dim is None else self.seq.dim
        ints = {k: np.array(v, dtype=np.int64) for k, v in self._ints.items()}
        fl = {k: np.array(v, dtype=np.float64) for k, v in self._floats.items()}
        offsets = samples = None
        if self.load_trajectories:
            lengths = np.array([len(q) for q in self._trajs], dtype=np.int64)
            offsets = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(lengths, out=offsets[1:])
            samples = (
                np.concatenate(self._trajs, axis=0) if n else np.zeros((0, 3), dtype=np.float32)
            )
        return RolloutTable(
            task_id=ints["task_id"],
            update=ints["update"],
            index=ints["index"],
            rollout=ints["rollout"],
            thetas=np.array(self._thetas).reshape(n, dim),
            returns=fl["episode_return"],
            hits=np.stack([fl["hit_x"], fl["hit_z"]], axis=1),
            distances=fl["distance"],
            surfaces=ints["surface"],
            release_steps=ints["release_step"],
            release_times=fl["release_time"],
            release_pos=np.stack([fl["release_x"], fl["release_z"]], axis=1),
            release_vel=np.stack([fl["release_vx"], fl["release_vz"]], axis=1),
            traj_dt=fl["traj_dt"],
            joint_offsets=offsets,
            joint_samples=samples,
        )


@dataclass
class _Loaded:
    """Result of `_load`: the scan, the decoder and the first problem (if any)."""

    path: Path
    scan: _Scan
    decoder: _Decoder
    problem: str = ""  # damage or inconsistency; "" when none
    damaged: bool = False

    def recording(self) -> Recording:
        dec, scan = self.decoder, self.scan
        assert dec.run_info is not None
        complete = scan.state == "complete" and not self.damaged
        return Recording(
            run_info=dec.run_info,
            provenance=dict(scan.provenance),
            attachments=dict(scan.attachments),
            tasks=list(dec.tasks),
            updates=list(dec.updates),
            rollouts=dec.table(),
            complete=complete,
            status="complete" if complete else (self.problem or scan.problem),
            path=self.path,
        )


def _load(path: str | os.PathLike[str], *, load_trajectories: bool, strict: bool) -> _Loaded:
    """Scan and decode a file. ``strict``: raise RecordingError on damage or inconsistency;
    otherwise stop at the first problem and keep what came before it."""
    data = _load_bytes(path)
    scan = _Scan(data)
    loaded = _Loaded(Path(path), scan, _Decoder(load_trajectories))
    for topic, log_time, _, payload in scan.messages():
        try:
            loaded.decoder.feed(topic, log_time, payload)
        except _OrderError as err:
            loaded.problem = f"inconsistent recording: {err}"
            loaded.damaged = True
            break
    if (
        loaded.decoder.run_info is None
        and scan.library is not None
        and not scan.library.startswith("repro ")
    ):
        raise RecordingError(
            f"{Path(path)}: not a repro recording (an MCAP file written by "
            f"{scan.library or 'an unnamed program'!r})"
        )
    if not loaded.damaged and scan.state == "damaged":
        loaded.problem, loaded.damaged = f"damaged: {scan.problem}", True
    if loaded.damaged:
        loaded.problem += f" (intact up to byte {scan.intact_bytes} of {scan.size})"
    if strict:
        if loaded.damaged:
            raise RecordingError(f"{Path(path)}: {loaded.problem}")
        if loaded.decoder.run_info is None:
            raise RecordingError(f"{Path(path)}: missing /run/info ({scan.problem or 'no data'})")
    return loaded


# ----------------------------------------------------------------------------------------------
# Public reading API
# ----------------------------------------------------------------------------------------------


def read_recording(path: str | os.PathLike[str], *, load_trajectories: bool = True) -> Recording:
    """Read and validate a recording.

    Every CRC is checked and the order rules re-checked. A file without a footer (an
    interrupted run) is read up to its last complete chunk and returned with
    ``complete=False``.

    Parameters
    ----------
    path : str or Path
    load_trajectories : bool
        Also decode the joint trajectories (``rollouts.joint_samples``); False is faster.

    Raises
    ------
    RecordingError
        Not an MCAP file, a damaged file (CRC mismatch, broken record), an inconsistent one,
        an unknown format_version or no /run/info. The one-line message says which and where.
    """
    return _load(path, load_trajectories=load_trajectories, strict=True).recording()


def completed_prefix(path: str | os.PathLike[str]) -> Recording:
    """The recording restricted to its completed tasks: every message up to and including the
    last /task (resume support). Raises RecordingError like `read_recording`."""
    return _completed(read_recording(path, load_trajectories=True))


def _completed(rec: Recording) -> Recording:
    n_rollouts = rec.tasks[-1].last_rollout + 1 if rec.tasks else 0
    n_updates = sum(1 for u in rec.updates if u.task_id < len(rec.tasks))
    return Recording(
        run_info=rec.run_info,
        provenance=rec.provenance,
        attachments=rec.attachments,
        tasks=rec.tasks,
        updates=rec.updates[:n_updates],
        rollouts=rec.rollouts.head(n_rollouts),
        complete=rec.complete,
        status=rec.status,
        path=rec.path,
    )


def iter_messages(path: str | os.PathLike[str]) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Yield ``(topic, log_time, fields as a dict)`` for every message, in file order.

    For tests and inspection. CRCs are checked; RecordingError is raised when damage is met.
    """
    data = _load_bytes(path)
    scan = _Scan(data)
    classes = {topic: message_class(name) for topic, name in TOPIC_SCHEMAS.items()}
    for topic, log_time, _, payload in scan.messages():
        cls = classes.get(topic)
        if cls is None:
            continue
        yield topic, log_time, _message_to_dict(cls.FromString(payload))
    if scan.state == "damaged":
        raise RecordingError(f"{Path(path)}: damaged: {scan.problem}")


def message_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) over the messages of a file, ignoring metadata, attachments and chunking.

    For each message in file order it hashes the topic, log time, publish time and payload,
    each length-prefixed (``<I`` topic length, topic, ``<QQ`` times, ``<Q`` payload length,
    payload). Two files with the same digest hold the same messages, byte for byte.
    Raises RecordingError on a damaged file.
    """
    data = _load_bytes(path)
    scan = _Scan(data)
    h = hashlib.sha256()
    for topic, log_time, publish_time, payload in scan.messages():
        t = topic.encode()
        h.update(_U32.pack(len(t)))
        h.update(t)
        h.update(struct.pack("<QQQ", log_time, publish_time, len(payload)))
        h.update(payload)
    if scan.state == "damaged":
        raise RecordingError(f"{Path(path)}: damaged: {scan.problem}")
    return h.hexdigest()


def summarize(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What `repro inspect` prints: a dict describing a recording, damaged or not.

    Numbers always come from data that passed every check. For an interrupted or damaged file
    ``status`` says so, ``problem`` says where, and ``recoverable_tasks`` / ``advice`` say what
    can be salvaged and how.

    Keys: path, file_bytes, status ("complete" | "truncated" | "damaged"), complete, finished,
    problem, intact_bytes, chunks_validated, messages, format_version, n_tasks (planned),
    tasks, solved, updates and rollouts (/update and /rollout messages of the completed tasks),
    updates_per_task (of Task.updates_used), batches_per_task (/update messages) and
    rollouts_per_task ({mean, median, max} or None), partial_task (None or {task_id, updates,
    rollouts}), per_task (one dict per completed task: task_id, target_u, solved, updates,
    batches, rollouts, best_distance), recoverable_tasks, root_seed, config_toml, versions,
    provenance, attachments ({name: bytes}), other_topics, advice.

    Raises
    ------
    RecordingError
        Only when the file is not an MCAP file at all or has an unknown format_version.
    """
    loaded = _load(path, load_trajectories=False, strict=False)
    scan, dec = loaded.scan, loaded.decoder
    p = Path(path)
    status = "damaged" if loaded.damaged else scan.state
    info = dec.run_info
    tasks = dec.tasks
    updates_per = np.array([t.updates_used for t in tasks], dtype=float)
    rollouts_per = np.array([t.rollouts_used for t in tasks], dtype=float)
    batches = Counter(u.task_id for u in dec.updates)
    batches_per = np.array([batches[t.task_id] for t in tasks], dtype=float)

    def stats(x: np.ndarray) -> dict[str, float] | None:
        if x.size == 0:
            return None
        return {"mean": float(x.mean()), "median": float(np.median(x)), "max": float(x.max())}

    n_rollouts_done = tasks[-1].last_rollout + 1 if tasks else 0
    n_updates_done = int(batches_per.sum())
    seq = dec.seq
    partial = None
    if seq is not None and (seq.next_rollout > n_rollouts_done or seq.batch is not None):
        partial = {
            "task_id": seq.task,
            "updates": len(dec.updates) - n_updates_done,
            "rollouts": seq.next_rollout - n_rollouts_done,
        }
    if info is None:
        problem = loaded.problem or f"missing /run/info ({scan.problem or 'no data'})"
        advice = "nothing can be salvaged: the run information is unreadable"
    else:
        problem = loaded.problem or (scan.problem if status != "complete" else "")
        advice = None
        hint = RECOVER_HINT.format(src=p)
        if status == "truncated":
            advice = (
                f"interrupted run: {len(tasks)} of {info.n_tasks} tasks complete; resume the run, "
                f"or `{hint}` writes them to a new valid file"
            )
        elif status == "damaged":
            advice = (
                f"damaged file: the {len(tasks)} tasks before the damage are intact; "
                f"`{hint}` writes them to a new valid file"
            )
    return {
        "path": str(p),
        "file_bytes": scan.size,
        "status": status,
        "complete": status == "complete",
        "finished": status == "complete" and info is not None and len(tasks) == info.n_tasks,
        "problem": problem or None,
        "intact_bytes": scan.intact_bytes,
        "chunks_validated": scan.chunks_ok,
        "messages": dec.n_messages,
        "format_version": FORMAT_VERSION if info is not None else None,
        "n_tasks": info.n_tasks if info is not None else None,
        "tasks": len(tasks),
        "solved": sum(t.solved for t in tasks),
        "updates": n_updates_done,
        "rollouts": n_rollouts_done,
        "updates_per_task": stats(updates_per),
        "batches_per_task": stats(batches_per),
        "rollouts_per_task": stats(rollouts_per),
        "partial_task": partial,
        "per_task": [
            {
                "task_id": t.task_id,
                "target_u": t.target_u,
                "solved": t.solved,
                "updates": t.updates_used,
                "batches": batches[t.task_id],
                "rollouts": t.rollouts_used,
                "best_distance": t.best_distance,
            }
            for t in tasks
        ],
        "recoverable_tasks": len(tasks) if info is not None else 0,
        "root_seed": info.root_seed if info is not None else None,
        "config_toml": info.config_toml if info is not None else None,
        "versions": info.versions if info is not None else None,
        "provenance": dict(scan.provenance),
        "attachments": {k: len(v) for k, v in scan.attachments.items()},
        "other_topics": dict(dec.other_topics),
        "advice": advice,
    }


def recover(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], *, overwrite: bool = False
) -> dict[str, Any]:
    """Copy every complete task of a damaged or interrupted recording into a new valid file.

    Takes everything that passes the checks up to the first damage (or the end of a truncated
    file), drops the messages after the last /task (a task that was still running), and writes
    run info, provenance (plus ``recovered_from``), the intact attachments and the complete
    tasks to ``dst`` with a proper footer.

    Returns
    -------
    dict
        source_status, problem, tasks, updates, rollouts (written), dropped_updates,
        dropped_rollouts (of the unfinished task), dropped_attachments, dst.

    Raises
    ------
    ValueError
        ``dst`` is ``src``; RecordingExistsError if ``dst`` exists and not ``overwrite``.
    RecordingError
        ``src`` is not an MCAP file or its /run/info is unreadable.
    """
    from repro import safeio

    src_p, dst_p = Path(src), Path(dst)
    if dst_p.exists() and src_p.exists() and os.path.samefile(src_p, dst_p):
        raise ValueError(f"recover would overwrite its source {src_p}; give another destination")
    if dst_p.exists() and not overwrite:
        raise RecordingExistsError(
            f"{dst_p} already exists (refusing to overwrite it; pass --force to replace it)"
        )
    safeio.check_output(dst_p, force=overwrite, inputs=[src_p])
    loaded = _load(src_p, load_trajectories=True, strict=False)
    if loaded.decoder.run_info is None:
        raise RecordingError(
            f"{src_p}: nothing to recover, /run/info is unreadable "
            f"({loaded.problem or loaded.scan.problem})"
        )
    rec = loaded.recording()
    prefix = _completed(rec)
    attachments = dict(prefix.attachments)
    dropped_attachments = []
    mjcf = attachments.get(MJCF_ATTACHMENT)
    if mjcf is not None and hashlib.sha256(mjcf).hexdigest() != prefix.run_info.mjcf_sha256:
        dropped_attachments.append(MJCF_ATTACHMENT)
        del attachments[MJCF_ATTACHMENT]
    provenance = dict(prefix.provenance)
    provenance["recovered_from"] = str(src_p)
    status = "damaged" if loaded.damaged else loaded.scan.state
    with (
        safeio.atomic_output(dst_p, force=overwrite, inputs=[src_p]) as tmp,
        RecordingWriter(
            tmp,
            prefix.run_info,
            provenance=provenance,
            attachments=attachments,
            overwrite=True,
        ) as writer,
    ):
        writer.copy_from(prefix)
    return {
        "source_status": status,
        "problem": rec.status if status != "complete" else None,
        "tasks": len(prefix.tasks),
        "updates": len(prefix.updates),
        "rollouts": len(prefix.rollouts),
        "dropped_updates": len(rec.updates) - len(prefix.updates),
        "dropped_rollouts": len(rec.rollouts) - len(prefix.rollouts),
        "dropped_attachments": dropped_attachments,
        "dst": str(dst_p),
    }


# ----------------------------------------------------------------------------------------------
# Benchmark
# ----------------------------------------------------------------------------------------------


def _synthetic_run(
    n_rollouts: int, *, batch_size: int, updates_per_task: int, traj_len: int, dim: int, seed: int
) -> tuple[RunInfo, list[tuple[list[tuple[RolloutBatch, UpdateRecord]], TaskRecord]]]:
    """Random data shaped like a real run (for `bench_writer`)."""
    rng = np.random.default_rng(seed)
    per_task = batch_size * updates_per_task
    n_tasks = max(1, -(-n_rollouts // per_task))
    mjcf = b"<mujoco/>"
    info = RunInfo(
        config_toml="[run]\nseed = 0\n",
        root_seed=seed,
        task_seeds=rng.integers(0, 2**63, n_tasks).tolist(),
        versions=library_versions(),
        n_tasks=n_tasks,
        mjcf_sha256=hashlib.sha256(mjcf).hexdigest(),
    )
    tasks = []
    r = 0
    for t in range(n_tasks):
        first = r
        steps = []
        for k in range(updates_per_task):
            b = batch_size
            batch = RolloutBatch(
                task_id=t,
                update=k,
                first_rollout=r,
                thetas=rng.normal(size=(b, dim)),
                returns=rng.random(b),
                hits=rng.normal(size=(b, 2)),
                distances=rng.random(b),
                surfaces=rng.integers(0, 4, b),
                release_steps=rng.integers(100, 400, b),
                release_times=rng.random(b),
                release_pos=rng.normal(size=(b, 2)),
                release_vel=rng.normal(size=(b, 2)),
                traj_dt=0.01,
                joint_traj=list(rng.normal(size=(b, traj_len, 3)).astype(np.float32)),
            )
            r += b
            upd = UpdateRecord(t, k, rng.normal(size=dim), 0.1, 0.5, 0.1, 0.5, 0.9, r - 1)
            steps.append((batch, upd))
        task = TaskRecord(
            task_id=t,
            target_x=0.0,
            target_z=1.0,
            target_u=2.0,
            seed=info.task_seeds[t],
            init_rule="default",
            init_source_task=-1,
            initial_policy=np.zeros(dim),
            final_policy=rng.normal(size=dim),
            solved=True,
            updates_used=updates_per_task,
            rollouts_used=r - first,
            best_distance=0.01,
            first_rollout=first,
            last_rollout=r - 1,
        )
        tasks.append((steps, task))
    return info, tasks


def bench_writer(
    n_rollouts: int = 20_000,
    *,
    traj_len: int = 100,
    batch_size: int = 20,
    updates_per_task: int = 5,
    directory: str | os.PathLike[str] | None = None,
) -> dict[str, float]:
    """Time writing (protobuf encoding included) and reading back a synthetic recording.

    Returns
    -------
    dict
        rollouts, write_s, write_rollouts_per_s, read_s, read_rollouts_per_s, read_fast_s
        (without trajectories), file_bytes, bytes_per_rollout.
    """
    info, tasks = _synthetic_run(
        n_rollouts,
        batch_size=batch_size,
        updates_per_task=updates_per_task,
        traj_len=traj_len,
        dim=37,
        seed=0,
    )
    n = sum(len(b) for steps, _ in tasks for b, _ in steps)
    with tempfile.TemporaryDirectory(dir=directory) as tmp:
        path = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        with RecordingWriter(
            path, info, provenance={"bench": "1"}, attachments={MJCF_ATTACHMENT: b"<mujoco/>"}
        ) as w:
            for steps, task in tasks:
                for batch, upd in steps:
                    w.write_rollouts(batch)
                    w.write_update(upd)
                w.write_task(task)
        t1 = time.perf_counter()
        rec = read_recording(path)
        t2 = time.perf_counter()
        read_recording(path, load_trajectories=False)
        t3 = time.perf_counter()
        size = path.stat().st_size
    assert len(rec.rollouts) == n
    return {
        "rollouts": float(n),
        "write_s": t1 - t0,
        "write_rollouts_per_s": n / (t1 - t0),
        "read_s": t2 - t1,
        "read_rollouts_per_s": n / (t2 - t1),
        "read_fast_s": t3 - t2,
        "file_bytes": float(size),
        "bytes_per_rollout": size / n,
    }


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable lines of a `summarize` result (what `repro inspect` prints)."""
    s = summary
    lines = [f"{s['path']}: {s['file_bytes'] / 1e6:.2f} MB, {s['status']}"]
    if s.get("problem"):
        lines.append(f"problem: {s['problem']}")
    lines.append(
        f"tasks: {s['tasks']} of {s['n_tasks']} recorded, {s['solved']} solved; "
        f"{s['rollouts']} rollouts, {s['updates']} updates; "
        f"{s['chunks_validated']} chunks CRC-checked"
    )
    upt = s.get("updates_per_task")
    if upt:
        lines.append(
            "policy updates per task: "
            + ", ".join(
                f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in upt.items()
            )
        )
    if s.get("partial_task"):
        p = s["partial_task"]
        lines.append(
            f"partial task {p['task_id']} ({p['updates']} updates, {p['rollouts']} rollouts) "
            "after the last complete one: dropped by --resume and --recover"
        )
    if s.get("root_seed") is not None:
        lines.append(f"root seed: {s['root_seed']}")
    prov = s.get("provenance") or {}
    if prov.get("command_line"):
        lines.append(f"command line: {prov['command_line']}")
    if prov.get("git_commit"):
        lines.append(f"git commit: {prov['git_commit']}")
    if s.get("versions"):
        lines.append("versions: " + ", ".join(f"{k} {v}" for k, v in sorted(s["versions"].items())))
    if s.get("config_toml"):
        lines.append("config:")
        lines.extend("  " + line for line in s["config_toml"].strip().splitlines())
    if s.get("advice"):
        lines.append(s["advice"])
    return "\n".join(lines)
