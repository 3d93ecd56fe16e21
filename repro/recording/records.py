"""The record types of a recording (plain dataclasses at the boundary), its constants and errors."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from repro.recording.schemas import MESSAGE_FIELDS, TOPIC_SCHEMAS, Surface, message_class

__all__ = [
    "FORMAT_VERSION",
    "NS_PER_ROLLOUT",
    "Recording",
    "RecordingError",
    "RecordingExistsError",
    "RolloutBatch",
    "RolloutTable",
    "RunInfo",
    "TaskRecord",
    "UpdateRecord",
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

RECOVER_HINT = "{repro} inspect {src} --recover NEW.mcap"  # {repro}: commands.program()
"""How `summarize` tells a user to salvage a file (``{src}`` is replaced by the path)."""

MAX_RECORDING_BYTES = 2 << 30
"""Larger files are refused by every reader (they are read into memory; a paper-size run is
2 MB, the largest run the config bounds allow in reasonable time some hundred MB)."""

MAX_CHUNK_BYTES = 1 << 30  # an uncompressed chunk claiming more than this is damage, not data
MAGIC = b"\x89MCAP0\r\n"

RunInfoMsg = message_class(TOPIC_SCHEMAS[TOPIC_RUN_INFO])
TaskMsg = message_class(TOPIC_SCHEMAS[TOPIC_TASK])
UpdateMsg = message_class(TOPIC_SCHEMAS[TOPIC_UPDATE])
RolloutMsg = message_class(TOPIC_SCHEMAS[TOPIC_ROLLOUT])


class RecordingError(ValueError):
    """A file that is not a readable recording (one-line message naming the problem)."""


class RecordingExistsError(FileExistsError, ValueError):
    """Refusal to overwrite an existing file (a ValueError, so the CLI exits with code 2)."""


# ----------------------------------------------------------------------------------------------
# Dataclasses at the boundary
# ----------------------------------------------------------------------------------------------


def values_equal(a: Any, b: Any) -> bool:
    """Equality for dataclass fields: arrays by shape and value (NaN equals NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        if a.dtype.kind in "fc" or b.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(values_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


class _FieldsEqual:
    """Mixin: ``==`` compares every dataclass field with `values_equal`."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            values_equal(getattr(self, f.name), getattr(other, f.name))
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


def str_map(value: Mapping[str, str], name: str) -> dict[str, str]:
    out = dict(value)
    for k, v in out.items():
        if not isinstance(k, str) or not isinstance(v, str):
            raise ValueError(f"{name} must map str to str, got {k!r}: {v!r}")
    return out


_COERCE: dict[str, Callable[[Any, str], Any]] = {
    "uint32": lambda v, name: _uint(v, name, 32),
    "uint64": lambda v, name: _uint(v, name),
    "int32": _int32,
    "double": lambda v, name: float(v),
    "string": lambda v, name: str(v),
    "bool": lambda v, name: bool(v),
    "repeated double": _vector,
    "repeated uint64": lambda v, name: [_uint(x, name + "[]") for x in v],
    "map<string,string>": str_map,
}
"""How a record field of each schema type is checked and converted (`coerce_fields`)."""


FIELD_KINDS: dict[str, dict[str, str]] = {m: dict(f) for m, f in MESSAGE_FIELDS.items()}
"""Message -> {field: schema type}, read once from `MESSAGE_FIELDS`."""


def coerce_fields(record: Any, message: str) -> None:
    """Checks and converts every dataclass field of ``record`` by its type in the schema
    message ``message`` (`repro.recording.schemas.MESSAGE_FIELDS`): the one place a record
    type's field types are spelled out. A field missing from the schema is a programming
    error (`tests/test_recording.py` checks that every record field is in its message)."""
    kinds = FIELD_KINDS[message]
    for f in fields(record):
        name = f"{type(record).__name__}.{f.name}"
        setattr(record, f.name, _COERCE[kinds[f.name]](getattr(record, f.name), name))


RECORD_MESSAGES: dict[str, str] = {
    "RunInfo": "RunInfo",
    "TaskRecord": "Task",
    "UpdateRecord": "Update",
}
"""Record type -> its protobuf message, for the records encoded field by field (`repro.recording.
codec`); a /rollout batch is laid out column-wise by `repro.recording.wire` instead."""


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
        coerce_fields(self, "RunInfo")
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
        coerce_fields(self, "Update")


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
        `repro.learning.experiment`: the updates performed before the batch that first reached the
        threshold, ``max_updates`` if none did). Not checked against the /update messages,
        which are one per evaluated batch (often ``updates_used + 1``).
    rollouts_used : int
        Number of /rollout messages of the task (``last_rollout - first_rollout + 1``).
    best_distance : float
        Best distance (m) over the task's rollouts.
    first_rollout, last_rollout : int
        Global indices of the task's first and last rollout.
    selection_rule : str
        Which rule chose this task (`repro.learning.selection`): "uniform" or "active" ("uniform"
        for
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
        coerce_fields(self, "Task")
        # files written before these fields existed hold "" and 0.0
        self.selection_rule = self.selection_rule or "uniform"
        if self.selection_rule != "active":
            self.acquisition = float("nan")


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
    rollouts_read : bool
        False when read with ``load_rollouts=False``: `rollouts` is then empty although the file
        holds rollouts.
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
    rollouts_read: bool = True

    @property
    def finished(self) -> bool:
        """Complete file holding all ``run_info.n_tasks`` tasks."""
        return self.complete and len(self.tasks) == self.run_info.n_tasks

    def task_updates(self, task_id: int) -> list[UpdateRecord]:
        """The updates of one task, in order."""
        return [u for u in self.updates if u.task_id == task_id]
