"""MCAP recordings of a C-REPS run: every rollout and every update of the upper-level policy.

A contextual REPS run (`repro.learning.creps_dart`) has no tasks: each rollout has its own
target, drawn from the task distribution, and each update changes one policy for all targets.
Its recording is therefore not a run of tasks but a file of its own kind, in the same format
and with the same rules where they apply (docs/RECORDING.md, "C-REPS recordings"):

* ``/run/info`` (``repro.RunInfo``, log time 0): the study's config, the seed, the versions,
  the MJCF's hash; ``n_tasks`` 0 and no task seeds. The ``provenance`` metadata record holds
  the command line, host and start time, and ``kind = "creps"``; ``dart.xml`` is attached.
* ``/creps/rollout`` (``repro.CrepsRollout``): one message per rollout, at log time
  ``rollout * NS_PER_ROLLOUT``: its target, the parameters thrown (enough to replay it), where
  the dart landed, the distance and C-REPS's return.
* ``/creps/update`` (``repro.CrepsUpdate``): one message per update, after its batch, at the
  time of the batch's last rollout: the new policy (a, A, the full Sigma), the dual's eta, the
  achieved KL, the effective sample size and the batch's returns and distances.

The schemas live in their own proto file (``repro/creps.proto``, importing
``repro/recording.proto`` for ``Surface``), so the PoWER recordings' schema data, and with it
their bytes, are those they always were. Messages are serialized deterministically and the
provenance lives outside the messages: the same seed and config give the same messages byte
for byte (`repro.recording.message_digest`), and with the same provenance the same file.
"""

from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from repro.recording.codec import decode_run_info, encode_run_info
from repro.recording.mcapfile import create_mcap
from repro.recording.records import (
    NS_PER_ROLLOUT,
    TOPIC_RUN_INFO,
    RecordingError,
    RunInfo,
    RunInfoMsg,
)
from repro.recording.scan import Scan, load_bytes
from repro.recording.schemas import (
    PACKAGE,
    TOPIC_SCHEMAS,
    add_message,
    descriptor_set_bytes,
    file_descriptor,
)

__all__ = [
    "CREPS_KIND",
    "CREPS_MESSAGE_FIELDS",
    "CREPS_TOPIC_SCHEMAS",
    "TOPIC_CREPS_ROLLOUT",
    "TOPIC_CREPS_UPDATE",
    "CrepsBatch",
    "CrepsRecording",
    "CrepsWriter",
    "is_creps_file",
    "is_creps_recording",
    "read_creps",
]

CREPS_KIND = "creps"
"""The ``kind`` of a C-REPS recording's provenance."""
TOPIC_CREPS_ROLLOUT = "/creps/rollout"
TOPIC_CREPS_UPDATE = "/creps/update"
CREPS_PROTO_FILE = "repro/creps.proto"

CREPS_MESSAGE_FIELDS: dict[str, list[tuple[str, str]]] = {
    "CrepsRollout": [
        ("update", "uint32"),
        ("index", "uint32"),
        ("rollout", "uint64"),
        ("target_x", "double"),
        ("target_z", "double"),
        ("target_u", "double"),
        ("theta", "repeated double"),
        ("episode_return", "double"),
        ("hit_x", "double"),
        ("hit_z", "double"),
        ("distance", "double"),
        ("surface", "Surface"),
    ],
    "CrepsUpdate": [
        ("update", "uint32"),
        ("rollout", "uint64"),
        ("n_rollouts", "uint32"),
        ("n_features", "uint32"),
        ("a", "repeated double"),
        ("gain", "repeated double"),
        ("sigma", "repeated double"),
        ("eta", "double"),
        ("kl", "double"),
        ("epsilon", "double"),
        ("ess", "double"),
        ("context_residual", "double"),
        ("dual_success", "bool"),
        ("mean_return", "double"),
        ("best_return", "double"),
        ("mean_distance", "double"),
        ("best_distance", "double"),
    ],
}
"""The C-REPS messages, in the notation of `repro.recording.schemas.MESSAGE_FIELDS`."""

CREPS_TOPIC_SCHEMAS = {
    TOPIC_RUN_INFO: TOPIC_SCHEMAS[TOPIC_RUN_INFO],
    TOPIC_CREPS_ROLLOUT: f"{PACKAGE}.CrepsRollout",
    TOPIC_CREPS_UPDATE: f"{PACKAGE}.CrepsUpdate",
}


@functools.cache
def _creps_file() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(
        name=CREPS_PROTO_FILE, package=PACKAGE, syntax="proto3"
    )
    fdp.dependency.append(file_descriptor().name)
    for name, fields in CREPS_MESSAGE_FIELDS.items():
        add_message(fdp, name, fields)
    return fdp


@functools.cache
def creps_descriptor_set_bytes() -> bytes:
    """Schema data of every channel of a C-REPS recording: both proto files."""
    fds = descriptor_pb2.FileDescriptorSet(file=[file_descriptor(), _creps_file()])
    return fds.SerializeToString(deterministic=True)


@functools.cache
def _message_class(name: str) -> Any:
    pool = _creps_pool()
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}"))


@functools.cache
def _creps_pool() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_descriptor())
    pool.Add(_creps_file())
    return pool


@dataclass(frozen=True)
class CrepsBatch:
    """One batch of a C-REPS run, one row per rollout: what ``/creps/rollout`` records."""

    targets: np.ndarray
    """(n, 2) each rollout's target (x, z)."""
    target_u: np.ndarray
    """(n,) the targets' coordinates along the surface (m)."""
    thetas: np.ndarray
    """(n, 37) the parameters thrown."""
    returns: np.ndarray
    """(n,) C-REPS's returns."""
    hits: np.ndarray
    """(n, 2) where each dart landed."""
    distances: np.ndarray
    """(n,) distance (m) from the hit to the target."""
    surfaces: np.ndarray
    """(n,) the surface each dart hit (``repro.Surface``)."""


class CrepsWriter:
    """Writes one C-REPS run: ``write_batch`` once per update, then ``close`` (or ``abort``).

    ``path`` is created (replaced with ``overwrite``); ``run_info`` must have ``n_tasks = 0``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        run_info: RunInfo,
        *,
        provenance: dict[str, str],
        attachments: dict[str, bytes],
        overwrite: bool = False,
    ) -> None:
        if run_info.n_tasks != 0:
            raise ValueError("a C-REPS recording's RunInfo has n_tasks = 0")
        self.path = Path(path)
        self._closed = False
        self._next_rollout = 0
        self._update = 0
        self._seq: dict[int, int] = {}
        self.cpu_s = 0.0
        """CPU seconds spent in `write_batch` and `close` (what recording costs)."""
        opened = create_mcap(
            self.path,
            overwrite=overwrite,
            provenance={**provenance, "kind": CREPS_KIND},
            attachments=attachments,
            topics={t: (name, file_descriptor_set(t)) for t, name in CREPS_TOPIC_SCHEMAS.items()},
            mjcf_sha256=run_info.mjcf_sha256,
        )
        self._file, self._mcap, self._channels = opened.file, opened.writer, opened.channels
        try:
            self._add(TOPIC_RUN_INFO, 0, encode_run_info(run_info))
        except BaseException:
            self._file.close()
            raise

    def _add(self, topic: str, log_time: int, data: bytes) -> None:
        channel = self._channels[topic]
        seq = self._seq.get(channel, 0)
        self._mcap.add_message(
            channel, log_time=log_time, data=data, publish_time=log_time, sequence=seq
        )
        self._seq[channel] = seq + 1

    def write_batch(self, batch: CrepsBatch, policy: Any, info: Any, epsilon: float) -> None:
        """The batch's /creps/rollout messages, then its /creps/update (``policy`` the policy
        after the update, a `repro.learning.creps.LinearGaussianPolicy`; ``info`` its
        `repro.learning.creps.UpdateInfo`)."""
        if self._closed:
            raise ValueError(f"the recording {self.path} is already closed")
        t0 = time.process_time()
        targets, target_u, thetas = batch.targets, batch.target_u, batch.thetas
        returns, hits, distances = batch.returns, batch.hits, batch.distances
        surfaces = batch.surfaces
        roll = _message_class("CrepsRollout")
        n = len(thetas)
        first = self._next_rollout
        for i in range(n):
            msg = roll(
                update=self._update,
                index=i,
                rollout=first + i,
                target_x=float(targets[i, 0]),
                target_z=float(targets[i, 1]),
                target_u=float(target_u[i]),
                theta=np.asarray(thetas[i], dtype=np.float64).tolist(),
                episode_return=float(returns[i]),
                hit_x=float(hits[i, 0]),
                hit_z=float(hits[i, 1]),
                distance=float(distances[i]),
                surface=int(surfaces[i]),
            )
            data = msg.SerializeToString(deterministic=True)
            self._add(TOPIC_CREPS_ROLLOUT, (first + i) * NS_PER_ROLLOUT, data)
        last = first + n - 1
        upd = _message_class("CrepsUpdate")(
            update=self._update,
            rollout=last,
            n_rollouts=n,
            n_features=int(policy.A.shape[1]),
            a=policy.a.tolist(),
            gain=policy.A.ravel().tolist(),
            sigma=policy.cov.ravel().tolist(),
            eta=float(info.eta),
            kl=float(info.kl),
            epsilon=float(epsilon),
            ess=float(info.ess),
            context_residual=float(info.context_residual),
            dual_success=bool(info.dual_success),
            mean_return=float(np.mean(returns)),
            best_return=float(np.max(returns)),
            mean_distance=float(np.mean(distances)),
            best_distance=float(np.min(distances)),
        )
        self._add(
            TOPIC_CREPS_UPDATE, last * NS_PER_ROLLOUT, upd.SerializeToString(deterministic=True)
        )
        self._next_rollout = last + 1
        self._update += 1
        self.cpu_s += time.process_time() - t0

    def close(self) -> None:
        """Summary and footer, then close (idempotent)."""
        if self._closed:
            return
        self._closed = True
        t0 = time.process_time()
        try:
            self._mcap.finish()
        finally:
            self._file.close()
            self.cpu_s += time.process_time() - t0

    def abort(self) -> None:
        """Close and remove the file (a C-REPS run is recorded whole or not at all)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._file.close()
        finally:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> CrepsWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def file_descriptor_set(topic: str) -> bytes:
    """Schema data of ``topic``'s channel: /run/info's is PoWER recordings' own."""
    if topic == TOPIC_RUN_INFO:
        return descriptor_set_bytes()
    return creps_descriptor_set_bytes()


@dataclass
class CrepsRecording:
    """What `read_creps` returns: the run and its rollouts and updates as arrays."""

    run_info: RunInfo
    provenance: dict[str, str]
    attachments: dict[str, bytes]
    rollouts: dict[str, np.ndarray]
    """Per rollout: ``update``, ``rollout``, ``targets`` (N, 2), ``target_u``, ``thetas``
    (N, D), ``returns``, ``hits`` (N, 2), ``distances``, ``surfaces``."""
    updates: list[dict[str, Any]]
    """Per update, the /creps/update fields (``a`` (D,), ``gain`` (D, F), ``sigma`` (D, D))."""
    path: Path


def is_creps_recording(provenance: dict[str, str]) -> bool:
    """Whether a recording's provenance names a C-REPS run."""
    return provenance.get("kind") == CREPS_KIND


def is_creps_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a C-REPS recording (its provenance says so; read up to its first
    message). RecordingError if it is not an MCAP file."""
    scan = Scan(load_bytes(path))
    for _ in scan.messages():
        break
    return is_creps_recording(scan.provenance)


def read_creps(path: str | os.PathLike[str]) -> CrepsRecording:
    """Reads a complete C-REPS recording, every CRC checked; RecordingError (one line) if it is
    damaged, interrupted or not a C-REPS recording."""
    scan = Scan(load_bytes(path))
    info: RunInfo | None = None
    cols: dict[str, list] = {k: [] for k in ("update", "rollout", "target_u", "returns")}
    cols.update({k: [] for k in ("targets", "thetas", "hits", "distances", "surfaces")})
    updates: list[dict[str, Any]] = []
    roll, upd = _message_class("CrepsRollout"), _message_class("CrepsUpdate")
    for topic, _t, _p, payload in scan.messages():
        if topic == TOPIC_RUN_INFO:
            info = decode_run_info(RunInfoMsg.FromString(payload))
        elif topic == TOPIC_CREPS_ROLLOUT:
            m = roll.FromString(payload)
            if m.rollout != len(cols["rollout"]):
                raise RecordingError(f"{path}: rollout {m.rollout} out of order")
            cols["update"].append(m.update)
            cols["rollout"].append(m.rollout)
            cols["target_u"].append(m.target_u)
            cols["returns"].append(m.episode_return)
            cols["targets"].append((m.target_x, m.target_z))
            cols["thetas"].append(list(m.theta))
            cols["hits"].append((m.hit_x, m.hit_z))
            cols["distances"].append(m.distance)
            cols["surfaces"].append(m.surface)
        elif topic == TOPIC_CREPS_UPDATE:
            m = upd.FromString(payload)
            d = len(m.a)
            u = {f.name: getattr(m, f.name) for f in m.DESCRIPTOR.fields}
            u["a"] = np.array(m.a)
            u["gain"] = np.array(m.gain).reshape(d, m.n_features)
            u["sigma"] = np.array(m.sigma).reshape(d, d)
            updates.append(u)
    if scan.state != "complete":
        raise RecordingError(f"{path}: {scan.problem or 'interrupted (no footer)'}")
    if info is None or not is_creps_recording(scan.provenance):
        raise RecordingError(f"{path}: not a C-REPS recording")
    rollouts = {k: np.array(v, dtype=np.float64) for k, v in cols.items()}
    for k in ("update", "rollout", "surfaces"):
        rollouts[k] = rollouts[k].astype(np.int64)
    return CrepsRecording(
        info, dict(scan.provenance), dict(scan.attachments), rollouts, updates, Path(path)
    )
