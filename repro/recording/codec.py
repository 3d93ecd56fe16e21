"""Encoding of the record types into protobuf messages, and decoding back."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, TypeVar

import numpy as np

from repro.recording import wire
from repro.recording.records import (
    FIELD_KINDS,
    FORMAT_VERSION,
    RECORD_MESSAGES,
    RolloutBatch,
    RunInfo,
    TaskRecord,
    UpdateRecord,
)
from repro.recording.schemas import PACKAGE, message_class

_FAST_ENCODE = True
"""Encode /rollout with `repro.recording.wire.encode_rollouts` (tests switch it off to compare
files)."""
_MESSAGE_CLASSES = {r: message_class(f"{PACKAGE}.{m}") for r, m in RECORD_MESSAGES.items()}
R = TypeVar("R")


def _record_message(record: Any, **extra: Any) -> bytes:
    """Serializes a record field by field: each dataclass field is the message field of the same
    name (`repro.recording.records.RECORD_MESSAGES`), arrays as lists; ``extra`` fills fields
    the record does not carry (RunInfo's ``format_version``)."""
    cls = _MESSAGE_CLASSES[type(record).__name__]
    values = {f.name: getattr(record, f.name) for f in fields(record)}
    values = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in values.items()}
    return cls(**values, **extra).SerializeToString(deterministic=True)


def encode_run_info(info: RunInfo) -> bytes:
    return _record_message(info, format_version=FORMAT_VERSION)


def encode_update(rec: UpdateRecord) -> bytes:
    return _record_message(rec)


def encode_task(rec: TaskRecord) -> bytes:
    return _record_message(rec)


def decode_record(record_type: type[R], msg: Any) -> R:
    """The record of a decoded message: the inverse of the encoding above (repeated fields as
    lists or float64 arrays, maps as dicts; the record's own checks then run)."""
    kinds = FIELD_KINDS[RECORD_MESSAGES[record_type.__name__]]
    values: dict[str, Any] = {}
    for f in fields(record_type):  # type: ignore[arg-type]
        value = getattr(msg, f.name)
        kind = kinds[f.name]
        if kind == "repeated double":
            value = np.array(value, dtype=np.float64)
        elif kind.startswith("repeated "):
            value = list(value)
        elif kind.startswith("map<"):
            value = dict(value)
        values[f.name] = value
    return record_type(**values)


def encode_rollouts(batch: RolloutBatch, first_index: int) -> list[bytes]:
    """One serialized /rollout message per row; ``first_index`` is row 0's batch position.

    `repro.recording.wire.encode_rollouts` lays the bytes out with numpy; it is byte-identical to
    protobuf's own serialization (`repro.recording.wire.encode_rollouts_reference`, used when
    ``_FAST_ENCODE`` is off; tests compare the two)."""
    if _FAST_ENCODE:
        return wire.encode_rollouts(batch, first_index)
    return wire.encode_rollouts_reference(batch, first_index)


def decode_run_info(msg: Any) -> RunInfo:
    return decode_record(RunInfo, msg)


def message_to_dict(msg: Any) -> dict[str, Any]:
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
