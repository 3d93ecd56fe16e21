"""A vectorised encoder of ``repro.Rollout`` messages in protobuf's wire format.

Why: `RecordingWriter` writes one /rollout message per rollout (thousands in the paper
run). Building a protobuf message object per rollout (``tolist()`` of every array, then
``SerializeToString``) was most of the recording's overhead (`repro bench` measures it). Here the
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
import against `repro.recording.schemas.MESSAGE_FIELDS`, the layout this encoder was written for.
"""

from __future__ import annotations

import sys
from typing import cast

import numpy as np

from repro.recording.records import RolloutBatch
from repro.recording.schemas import MESSAGE_FIELDS, TOPIC_SCHEMAS, message_class

__all__ = ["encode_rollouts", "encode_rollouts_reference", "varint"]

_ROLLOUT_FIELDS = list(MESSAGE_FIELDS["Rollout"])
"""The Rollout message's fields, in field-number order, from the schema (`MESSAGE_FIELDS`)."""

_FRAME = [
    ("task_id", "uint32"),
    ("update", "uint32"),
    ("index", "uint32"),
    ("rollout", "uint64"),
    ("theta", "repeated double"),
    ("surface", "Surface"),
    ("release_step", "uint32"),
    ("q1", "repeated float"),
    ("q2", "repeated float"),
    ("q3", "repeated float"),
]
"""The fields this encoder writes one by one, in order. Every other Rollout field must be a
scalar double between ``theta`` and ``surface`` (block A) or between ``release_step`` and ``q1``
(block B): those are laid out from the schema, so adding a double to the schema there needs no
change here (tests/test_wire.py checks the bytes against protobuf's own encoder)."""


def _check_layout(fields: list[tuple[str, str]]) -> None:
    """ImportError unless `fields` is `_FRAME` with scalar doubles only in blocks A and B."""
    names = [name for name, _ in fields]
    ok = [f for f in fields if f[1] != "double"] == _FRAME
    if ok:
        a = fields[names.index("theta") + 1 : names.index("surface")]
        b = fields[names.index("release_step") + 1 : names.index("q1")]
        ok = len(a) + len(b) == sum(kind == "double" for _, kind in fields)
    if not ok:
        raise ImportError(
            "repro.recording.wire: the Rollout schema changed beyond new scalar doubles in its "
            "two blocks of doubles; update the encoder"
        )


_check_layout(_ROLLOUT_FIELDS)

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


DOUBLES = tuple(name for name, kind in _ROLLOUT_FIELDS if kind == "double")
"""The Rollout message's scalar doubles, in field order."""
_N_A = sum(kind == "double" for _, kind in _ROLLOUT_FIELDS[: _NUMBER["surface"] - 1])
"""How many of them come before ``surface`` and ``release_step`` (block A of a message), the
others after them (block B)."""


def _record_layout() -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int]], int]:
    """Where the (key, value) pairs of the scalar doubles sit in one row's record: the key
    byte columns and their values, the 80 value byte columns (10 little-endian doubles in
    field order), each pair's span, and the width of block A."""
    key_cols: list[int] = []
    key_bytes: list[int] = []
    val_cols: list[int] = []
    spans = []
    pos = 0
    width_a = 0
    for j, name in enumerate(DOUBLES):
        key = _key(name, _FIXED64)
        key_cols += range(pos, pos + len(key))
        key_bytes += key
        val_cols += range(pos + len(key), pos + len(key) + 8)
        spans.append((pos, pos + len(key) + 8))
        pos += len(key) + 8
        if j == _N_A - 1:
            width_a = pos
    return (
        np.array(key_cols),
        np.array(key_bytes, np.uint8),
        np.array(val_cols),
        spans,
        width_a,
    )


_KEY_COLS, _KEY_BYTES, _VAL_COLS, _SPANS, _WIDTH_A = _record_layout()
_WIDTH = _SPANS[-1][1]
_K_TASK, _K_UPDATE = _key("task_id", _VARINT), _key("update", _VARINT)
_K_INDEX, _K_ROLLOUT = _key("index", _VARINT), _key("rollout", _VARINT)
_K_THETA = _key("theta", _LEN)
_K_SURFACE, _K_STEP = _key("surface", _VARINT), _key("release_step", _VARINT)
_K_Q = (_key("q1", _LEN), _key("q2", _LEN), _key("q3", _LEN))
_LITTLE_ENDIAN = sys.byteorder == "little"


def _strip(record: bytes, omit: list[bool]) -> tuple[bytes, bytes]:
    """Blocks A and B of a row's record without the pairs of the omitted doubles."""
    kept = [record[a:b] for (a, b), o in zip(_SPANS, omit, strict=True) if not o]
    n_a = _N_A - sum(omit[:_N_A])
    return b"".join(kept[:n_a]), b"".join(kept[n_a:])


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


def _scalar_records(batch: RolloutBatch) -> tuple[bytes, np.ndarray]:
    """The fixed-width (key, double) records of every row, laid out at once, and which of the
    doubles proto3 leaves out (bits all zero: +0.0, not -0.0)."""
    n = len(batch)
    scalars = np.empty((n, len(DOUBLES)))
    scalars[:, 0] = batch.returns
    scalars[:, 1:3] = batch.hits
    scalars[:, 3] = batch.distances
    scalars[:, 4] = batch.release_times
    scalars[:, 5:7] = batch.release_pos
    scalars[:, 7:9] = batch.release_vel
    scalars[:, 9] = batch.traj_dt
    records = np.empty((n, _WIDTH), np.uint8)
    records[:, _KEY_COLS] = _KEY_BYTES
    records[:, _VAL_COLS] = scalars.view(np.uint8)
    return records.tobytes(), (scalars == 0.0) & ~np.signbit(scalars)


def _joint_columns(trajs: list[np.ndarray]) -> tuple[list[int], bytes, np.ndarray]:
    """Byte offsets of each row's joint samples, the little-endian float32 columns (all q1,
    all q2, all q3) and the samples themselves."""
    offsets = [0]
    for q in trajs:
        offsets.append(offsets[-1] + 4 * q.shape[0])
    joints = np.concatenate(trajs)
    return offsets, np.ascontiguousarray(joints.T, "<f4").tobytes(), joints


def _reference_rows(batch: RolloutBatch, joints: np.ndarray, offsets: list[int]) -> list[bool]:
    """Rows with a non-finite angle or theta (NaN payloads may change on protobuf's way through
    Python floats): protobuf itself encodes those."""
    if np.isfinite(batch.thetas).all() and np.isfinite(joints).all():
        return [False] * len(batch)
    bad = ~np.isfinite(batch.thetas).all(axis=1)
    cum = np.concatenate([[0], np.cumsum(~np.isfinite(joints).all(axis=1))])
    ends = np.asarray(offsets) // 4
    return cast(list[bool], (bad | (cum[ends[1:]] != cum[ends[:-1]])).tolist())


def encode_rollouts(batch: RolloutBatch, first_index: int) -> list[bytes]:
    """One serialized /rollout message per row of `batch`; row 0 has batch position
    ``first_index``. Byte-identical to `encode_rollouts_reference`, several times faster."""
    n = len(batch)
    if not _LITTLE_ENDIAN:  # pragma: no cover - every platform we run on is little-endian
        return encode_rollouts_reference(batch, first_index)
    trajs = batch.joint_traj or [np.zeros((0, 3), np.float32)] * n
    record_bytes, omit = _scalar_records(batch)
    strip = cast(list[bool], omit.any(axis=1).tolist())
    offsets, columns, joints = _joint_columns(trajs)
    col = 4 * joints.shape[0]
    reference = _reference_rows(batch, joints, offsets)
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
    k_q1, k_q2, k_q3 = _K_Q
    out = []
    for i in range(n):
        if reference[i]:
            out.append(_reference_row(batch, first_index, i))
            continue
        index, rollout = first_index + i, batch.first_rollout + i
        surface, step = surfaces[i], steps[i]
        lo = i * _WIDTH
        if strip[i]:
            rec_a, rec_b = _strip(record_bytes[lo : lo + _WIDTH], omit[i].tolist())
        else:
            rec_a = record_bytes[lo : lo + _WIDTH_A]
            rec_b = record_bytes[lo + _WIDTH_A : lo + _WIDTH]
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
        a, b = offsets[i], offsets[i + 1]
        if b > a:
            size = _uvarint(b - a)
            parts += [
                k_q1,
                size,
                columns[a:b],
                k_q2,
                size,
                columns[col + a : col + b],
                k_q3,
                size,
                columns[2 * col + a : 2 * col + b],
            ]
        out.append(b"".join(parts))
    return out
