"""A vectorised encoder of ``repro.Rollout`` messages in protobuf's wire format.

Why: `recording.RecordingWriter` writes one /rollout message per rollout (3240 in the paper
run). Building a protobuf message object per rollout (``tolist()`` of every array, then
``SerializeToString``) cost about 12 us a message, most of the recording's overhead. Here the
fixed-width fields of a whole batch are laid out with numpy in one go, and each message is a
join of a few byte slices.

Exactness: the output is byte-for-byte what ``SerializeToString(deterministic=True)`` of the
generated class gives for the same values (tests/test_wire.py checks both on real and awkward
batches). Proto3 rules that matter here: fields are written in field-number order; a scalar with
implicit presence is omitted when it is zero (for a double: when its bits are all zero, so -0.0
is written and +0.0 is not); repeated numbers are packed (key, byte length, raw little-endian
values) and omitted when empty. A row with a zero double (a throw that hits the floor has
hit_z = 0) gets that field's (key, value) pair cut out. A row with a non-finite joint angle or
policy parameter (a NaN's payload may change on protobuf's way through Python floats) is
encoded by protobuf itself (`encode_rollouts_reference`). The Rollout fields are checked at
import against `repro.schemas.MESSAGE_FIELDS`, the layout this encoder was written for.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, cast

import numpy as np

from repro.schemas import MESSAGE_FIELDS, TOPIC_SCHEMAS, message_class

if TYPE_CHECKING:
    from repro.recording import RolloutBatch

__all__ = ["encode_rollouts", "encode_rollouts_reference", "varint"]

_ROLLOUT_FIELDS = [
    ("task_id", "uint32"),
    ("update", "uint32"),
    ("index", "uint32"),
    ("rollout", "uint64"),
    ("theta", "repeated double"),
    ("episode_return", "double"),
    ("hit_x", "double"),
    ("hit_z", "double"),
    ("distance", "double"),
    ("surface", "Surface"),
    ("release_step", "uint32"),
    ("release_time", "double"),
    ("release_x", "double"),
    ("release_z", "double"),
    ("release_vx", "double"),
    ("release_vz", "double"),
    ("traj_dt", "double"),
    ("q1", "repeated float"),
    ("q2", "repeated float"),
    ("q3", "repeated float"),
]
if MESSAGE_FIELDS["Rollout"] != _ROLLOUT_FIELDS:  # pragma: no cover - a schema change
    raise ImportError("repro.wire was written for another Rollout schema; update it")

_NUMBER = {name: i + 1 for i, (name, _) in enumerate(_ROLLOUT_FIELDS)}
_VARINT, _FIXED64, _LEN = 0, 1, 2
_RolloutMsg = message_class(TOPIC_SCHEMAS["/rollout"])


def varint(n: int) -> bytes:
    """Protobuf's base-128 varint of a non-negative integer."""
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _key(name: str, wire_type: int) -> bytes:
    return varint(_NUMBER[name] << 3 | wire_type)


_SMALL = [varint(n) for n in range(1 << 14)]  # varints of 0..16383: one list lookup


def _uvarint(n: int) -> bytes:
    return _SMALL[n] if n < 16384 else varint(n)


def _block_dtype(names: tuple[str, ...]) -> np.dtype:
    """Packed (key, value) pairs of double fields, as one numpy record per message."""
    spec: list[tuple] = []
    for name in names:
        key = _key(name, _FIXED64)
        spec.append((f"k_{name}", "u1", (len(key),)))
        spec.append((name, "<f8"))
    return np.dtype(spec)


_BLOCK_A = ("episode_return", "hit_x", "hit_z", "distance")
_BLOCK_B = ("release_time", "release_x", "release_z", "release_vx", "release_vz", "traj_dt")
_DTYPE_A, _DTYPE_B = _block_dtype(_BLOCK_A), _block_dtype(_BLOCK_B)
_K_TASK, _K_UPDATE = _key("task_id", _VARINT), _key("update", _VARINT)
_K_INDEX, _K_ROLLOUT = _key("index", _VARINT), _key("rollout", _VARINT)
_K_THETA = _key("theta", _LEN)
_K_SURFACE, _K_STEP = _key("surface", _VARINT), _key("release_step", _VARINT)
_K_Q = (_key("q1", _LEN), _key("q2", _LEN), _key("q3", _LEN))
_LITTLE_ENDIAN = sys.byteorder == "little"


def _template(dtype: np.dtype, names: tuple[str, ...]) -> np.ndarray:
    """One record of `dtype` with every key filled in (values are set per batch)."""
    out = np.zeros(1, dtype)
    for name in names:
        out[f"k_{name}"] = np.frombuffer(_key(name, _FIXED64), np.uint8)
    return out


def _spans(dtype: np.dtype, names: tuple[str, ...]) -> list[tuple[int, int]]:
    """Byte span (start, stop) of each (key, value) pair within a record of `dtype`."""
    fields = dtype.fields
    assert fields is not None
    spans = []
    for name in names:
        spans.append((fields[f"k_{name}"][1], fields[name][1] + 8))
    return spans


_TEMPLATE_A, _TEMPLATE_B = _template(_DTYPE_A, _BLOCK_A), _template(_DTYPE_B, _BLOCK_B)
_SPANS_A, _SPANS_B = _spans(_DTYPE_A, _BLOCK_A), _spans(_DTYPE_B, _BLOCK_B)


def _block(template: np.ndarray, names: tuple[str, ...], columns: list[np.ndarray]) -> np.ndarray:
    """The batch's (key, value) records: one record per row."""
    out = np.repeat(template, columns[0].shape[0])
    for name, column in zip(names, columns, strict=True):
        out[name] = column
    return out


def _omitted(columns: np.ndarray) -> np.ndarray:
    """Which doubles proto3 leaves out: those whose bits are all zero (+0.0, not -0.0)."""
    return (columns == 0.0) & ~np.signbit(columns)


def _strip(record: bytes, spans: list[tuple[int, int]], omit: list[bool]) -> bytes:
    """A record without the (key, value) pairs of omitted fields."""
    return b"".join(record[a:b] for (a, b), o in zip(spans, omit, strict=True) if not o)


def encode_rollouts_reference(batch: RolloutBatch, first_index: int) -> list[bytes]:
    """One serialized /rollout message per row, built by protobuf itself (the reference)."""
    return [_reference_row(batch, first_index, i) for i in range(len(batch))]


def _reference_row(batch: RolloutBatch, first_index: int, i: int) -> bytes:
    trajs = batch.joint_traj or []
    q1, q2, q3 = trajs[i].T.tolist() if trajs else ([], [], [])
    msg = _RolloutMsg(
        task_id=batch.task_id,
        update=batch.update,
        index=first_index + i,
        rollout=batch.first_rollout + i,
        theta=batch.thetas[i].tolist(),
        episode_return=float(batch.returns[i]),
        hit_x=float(batch.hits[i, 0]),
        hit_z=float(batch.hits[i, 1]),
        distance=float(batch.distances[i]),
        surface=int(batch.surfaces[i]),
        release_step=int(batch.release_steps[i]),
        release_time=float(batch.release_times[i]),
        release_x=float(batch.release_pos[i, 0]),
        release_z=float(batch.release_pos[i, 1]),
        release_vx=float(batch.release_vel[i, 0]),
        release_vz=float(batch.release_vel[i, 1]),
        traj_dt=batch.traj_dt,
        q1=q1,
        q2=q2,
        q3=q3,
    )
    return msg.SerializeToString(deterministic=True)


def encode_rollouts(batch: RolloutBatch, first_index: int) -> list[bytes]:
    """One serialized /rollout message per row of `batch`; row 0 has batch position
    ``first_index``. Byte-identical to `encode_rollouts_reference`, several times faster."""
    n = len(batch)
    if not _LITTLE_ENDIAN:  # pragma: no cover - every platform we run on is little-endian
        return encode_rollouts_reference(batch, first_index)
    trajs = batch.joint_traj or [np.zeros((0, 3), np.float32)] * n
    a_cols = [batch.returns, batch.hits[:, 0], batch.hits[:, 1], batch.distances]
    b_cols = [
        batch.release_times,
        batch.release_pos[:, 0],
        batch.release_pos[:, 1],
        batch.release_vel[:, 0],
        batch.release_vel[:, 1],
        np.full(n, batch.traj_dt),
    ]
    lengths = [q.shape[0] for q in trajs]
    offsets = [0]
    for k in lengths:
        offsets.append(offsets[-1] + 4 * k)
    joints = np.concatenate(trajs)
    # rows with a non-finite angle or theta (NaN payloads may change on protobuf's way through
    # Python floats) are encoded by protobuf itself
    reference = ~np.isfinite(batch.thetas).all(axis=1)
    bad_q = ~np.isfinite(joints).all(axis=1)
    if bad_q.any():
        cum = np.concatenate([[0], np.cumsum(bad_q)])
        ends = np.asarray(offsets) // 4
        reference |= cum[ends[1:]] != cum[ends[:-1]]
    omit_a = _omitted(np.stack(a_cols, axis=1))
    omit_b = _omitted(np.stack(b_cols, axis=1))
    strip_a = cast(list[bool], omit_a.any(axis=1).tolist())
    strip_b = cast(list[bool], omit_b.any(axis=1).tolist())
    block_a = _block(_TEMPLATE_A, _BLOCK_A, a_cols).tobytes()
    block_b = _block(_TEMPLATE_B, _BLOCK_B, b_cols).tobytes()
    size_a, size_b = _DTYPE_A.itemsize, _DTYPE_B.itemsize
    q1, q2, q3 = (np.ascontiguousarray(joints[:, j], "<f4").tobytes() for j in range(3))
    dim = batch.thetas.shape[1]
    theta_bytes = np.ascontiguousarray(batch.thetas, "<f8").tobytes()
    theta_len = 8 * dim
    head = b"".join(
        [
            _K_TASK + _uvarint(batch.task_id) if batch.task_id else b"",
            _K_UPDATE + _uvarint(batch.update) if batch.update else b"",
        ]
    )
    theta_head = _K_THETA + _uvarint(theta_len) if dim else b""
    surfaces = batch.surfaces.tolist()
    steps = batch.release_steps.tolist()
    use_reference = reference.tolist()
    k_q1, k_q2, k_q3 = _K_Q
    out = []
    for i in range(n):
        if use_reference[i]:
            out.append(_reference_row(batch, first_index, i))
            continue
        index, rollout = first_index + i, batch.first_rollout + i
        surface, step = surfaces[i], steps[i]
        rec_a = block_a[i * size_a : (i + 1) * size_a]
        if strip_a[i]:
            rec_a = _strip(rec_a, _SPANS_A, omit_a[i].tolist())
        rec_b = block_b[i * size_b : (i + 1) * size_b]
        if strip_b[i]:
            rec_b = _strip(rec_b, _SPANS_B, omit_b[i].tolist())
        parts = [
            head,
            _K_INDEX + _uvarint(index) if index else b"",
            _K_ROLLOUT + _uvarint(rollout) if rollout else b"",
            theta_head,
            theta_bytes[i * theta_len : (i + 1) * theta_len],
            rec_a,
            _K_SURFACE + _SMALL[surface] if surface else b"",
            _K_STEP + _uvarint(step) if step else b"",
            rec_b,
        ]
        lo, hi = offsets[i], offsets[i + 1]
        if hi > lo:
            size = _uvarint(hi - lo)
            parts += [k_q1, size, q1[lo:hi], k_q2, size, q2[lo:hi], k_q3, size, q3[lo:hi]]
        out.append(b"".join(parts))
    return out
