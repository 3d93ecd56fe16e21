"""Encoding of the record types into protobuf messages, and decoding back."""

from __future__ import annotations

from typing import Any

from repro.recording import wire
from repro.recording.records import (
    FORMAT_VERSION,
    RolloutBatch,
    RunInfo,
    TaskRecord,
    UpdateRecord,
    _RunInfoMsg,
    _TaskMsg,
    _UpdateMsg,
)

_FAST_ENCODE = True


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
