"""Inspection of recordings: message iteration, digest, summary, recovery, text formatting."""

from __future__ import annotations

import hashlib
import os
import struct
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from repro.core import safeio
from repro.core.commands import command, program
from repro.recording.codec import message_to_dict
from repro.recording.creps import TOPIC_CREPS_ROLLOUT, TOPIC_CREPS_UPDATE, is_creps_recording
from repro.recording.reader import completed_recording, load_recording
from repro.recording.records import (
    FORMAT_VERSION,
    MJCF_ATTACHMENT,
    RECOVER_HINT,
    RecordingError,
    RecordingExistsError,
    TaskRecord,
)
from repro.recording.scan import U32, Scan, load_bytes
from repro.recording.schemas import TOPIC_SCHEMAS, message_class
from repro.recording.writer import RecordingWriter

__all__ = [
    "RawMessage",
    "config_file_text",
    "decode_message",
    "digest_of",
    "format_summary",
    "format_task_table",
    "iter_messages",
    "message_digest",
    "raw_messages",
    "recover",
    "summarize",
]


RawMessage = tuple[str, int, int, bytes]
"""A message as the file holds it: ``(topic, log_time, publish_time, payload)``."""

_CLASSES: dict[str, Callable[[bytes], Any]] = {}


def decode_message(topic: str, payload: bytes) -> dict[str, Any] | None:
    """The fields of a message of `topic` as a dict (None for a topic repro does not write)."""
    if topic not in TOPIC_SCHEMAS:
        return None
    if topic not in _CLASSES:
        _CLASSES[topic] = message_class(TOPIC_SCHEMAS[topic]).FromString
    return message_to_dict(_CLASSES[topic](payload))


def raw_messages(path: str | os.PathLike[str]) -> tuple[list[RawMessage], str]:
    """Every message of a file as it holds it (`RawMessage`), and the file's state
    ("complete" or "truncated"). RecordingError on a damaged file."""
    scan = Scan(load_bytes(path))
    messages = [(t, lt, pt, bytes(p)) for t, lt, pt, p in scan.messages()]
    if scan.state == "damaged":
        raise RecordingError(f"{Path(path)}: damaged: {scan.problem}")
    return messages, scan.state


def digest_of(messages: Iterable[RawMessage]) -> str:
    """SHA-256 (hex) over `messages` in order: for each, the topic, log time, publish time and
    payload, each length-prefixed (``<I`` topic length, topic, ``<QQ`` times, ``<Q`` payload
    length, payload). The same messages, byte for byte, give the same digest."""
    h = hashlib.sha256()
    for topic, log_time, publish_time, payload in messages:
        t = topic.encode()
        h.update(U32.pack(len(t)))
        h.update(t)
        h.update(struct.pack("<QQQ", log_time, publish_time, len(payload)))
        h.update(payload)
    return h.hexdigest()


def iter_messages(path: str | os.PathLike[str]) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Yield ``(topic, log_time, fields as a dict)`` for every message, in file order.

    For tests and inspection. CRCs are checked; RecordingError is raised when damage is met.
    """
    scan = Scan(load_bytes(path))
    for topic, log_time, _, payload in scan.messages():
        fields = decode_message(topic, payload)
        if fields is not None:
            yield topic, log_time, fields
    if scan.state == "damaged":
        raise RecordingError(f"{Path(path)}: damaged: {scan.problem}")


def message_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) over the messages of a file (`digest_of`), ignoring metadata, attachments
    and chunking: two files with the same digest hold the same messages, byte for byte.
    Raises RecordingError on a damaged file.
    """
    scan = Scan(load_bytes(path))
    digest = digest_of(scan.messages())
    if scan.state == "damaged":
        raise RecordingError(f"{Path(path)}: damaged: {scan.problem}")
    return digest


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
    loaded = load_recording(path, load_trajectories=False, strict=False)
    scan, dec = loaded.scan, loaded.decoder
    p = Path(path)
    status = "damaged" if loaded.damaged else scan.state
    info = dec.run_info
    tasks = dec.tasks
    batches = Counter(u.task_id for u in dec.updates)
    problem, advice = _diagnosis(loaded, status, p)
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
        **_task_counts(tasks, batches),
        "partial_task": _partial_task(dec, tasks, batches),
        "per_task": [_task_row(t, batches[t.task_id]) for t in tasks],
        "recoverable_tasks": len(tasks) if info is not None else 0,
        "root_seed": info.root_seed if info is not None else None,
        "config_toml": info.config_toml if info is not None else None,
        "versions": info.versions if info is not None else None,
        "provenance": dict(scan.provenance),
        "attachments": {k: len(v) for k, v in scan.attachments.items()},
        "other_topics": dict(dec.other_topics),
        "advice": advice,
    }


def _stats(x: np.ndarray) -> dict[str, float | int] | None:
    """{mean, median, max} of per-task counts (the max is a count, an int), None when empty."""
    if x.size == 0:
        return None
    return {"mean": float(x.mean()), "median": float(np.median(x)), "max": int(x.max())}


def _task_counts(tasks: list[TaskRecord], batches: Counter[int]) -> dict[str, Any]:
    """Counts over the completed tasks (summary keys tasks .. rollouts_per_task)."""
    batches_per = np.array([batches[t.task_id] for t in tasks], dtype=float)
    return {
        "tasks": len(tasks),
        "solved": sum(t.solved for t in tasks),
        "updates": int(batches_per.sum()),
        "rollouts": tasks[-1].last_rollout + 1 if tasks else 0,
        "updates_per_task": _stats(np.array([t.updates_used for t in tasks], dtype=float)),
        "batches_per_task": _stats(batches_per),
        "rollouts_per_task": _stats(np.array([t.rollouts_used for t in tasks], dtype=float)),
    }


def _partial_task(dec: Any, tasks: list[TaskRecord], batches: Counter[int]) -> dict | None:
    """The task that was running when the file ends (its updates and rollouts), or None."""
    n_rollouts_done = tasks[-1].last_rollout + 1 if tasks else 0
    n_updates_done = sum(batches[t.task_id] for t in tasks)
    seq = dec.seq
    if seq is None or not (seq.next_rollout > n_rollouts_done or seq.batch is not None):
        return None
    return {
        "task_id": seq.task,
        "updates": len(dec.updates) - n_updates_done,
        "rollouts": seq.next_rollout - n_rollouts_done,
    }


def _task_row(t: TaskRecord, batches: int) -> dict[str, Any]:
    return {
        "task_id": t.task_id,
        "target_x": t.target_x,
        "target_z": t.target_z,
        "target_u": t.target_u,
        "solved": t.solved,
        "updates": t.updates_used,
        "batches": batches,
        "rollouts": t.rollouts_used,
        "best_distance": t.best_distance,
    }


def _diagnosis(loaded: Any, status: str, p: Path) -> tuple[str, str | None]:
    """(problem, advice): where the file went wrong and what can be salvaged, and how."""
    scan, info, n = loaded.scan, loaded.decoder.run_info, len(loaded.decoder.tasks)
    if info is None:
        problem = loaded.problem or f"missing /run/info ({scan.problem or 'no data'})"
        return problem, "nothing can be salvaged: the run information is unreadable"
    problem = loaded.problem or (scan.problem if status != "complete" else "")
    if status != "complete" and is_creps_recording(scan.provenance):
        return problem, "a C-REPS run is recorded whole: run the study again to record it"
    hint = RECOVER_HINT.format(repro=program(), src=p)
    if status == "truncated":
        return problem, (
            f"interrupted run: {n} of {info.n_tasks} tasks complete; resume the run, "
            f"or `{hint}` writes them to a new valid file"
        )
    if status == "damaged":
        return problem, (
            f"damaged file: the {n} tasks before the damage are intact; "
            f"`{hint}` writes them to a new valid file"
        )
    return problem, None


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

    src_p, dst_p = Path(src), Path(dst)
    if dst_p.exists() and src_p.exists() and os.path.samefile(src_p, dst_p):
        raise ValueError(f"recover would overwrite its source {src_p}; give another destination")
    if dst_p.exists() and not overwrite:
        raise RecordingExistsError(
            f"{dst_p} already exists (refusing to overwrite it; pass --force to replace it)"
        )
    safeio.check_output(dst_p, force=overwrite, inputs=[src_p])
    loaded = load_recording(src_p, load_trajectories=True, strict=False)
    if loaded.decoder.run_info is None:
        raise RecordingError(
            f"{src_p}: nothing to recover, /run/info is unreadable "
            f"({loaded.problem or loaded.scan.problem})"
        )
    if is_creps_recording(loaded.scan.provenance):
        raise RecordingError(
            f"{src_p}: a C-REPS run has no tasks to recover; run the study again to record it"
        )
    rec = loaded.recording()
    prefix = completed_recording(rec)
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


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable lines of a `summarize` result (what `repro inspect` prints)."""
    s = summary
    lines = [f"{s['path']}: {s['file_bytes'] / 1e6:.2f} MB, {s['status']}"]
    if s.get("problem"):
        lines.append(f"problem: {s['problem']}")
    other = s.get("other_topics") or {}
    if is_creps_recording(s.get("provenance") or {}):
        lines.append(
            f"C-REPS run: {other.get(TOPIC_CREPS_ROLLOUT, 0)} rollouts, "
            f"{other.get(TOPIC_CREPS_UPDATE, 0)} updates of the upper-level policy; "
            f"{s['chunks_validated']} chunks CRC-checked"
        )
    else:
        lines.append(
            f"tasks: {s['tasks']} of {s['n_tasks']} recorded, {s['solved']} solved; "
            f"{s['rollouts']} rollouts, {s['updates']} updates; "
            f"{s['chunks_validated']} chunks CRC-checked"
        )
    upt = s.get("updates_per_task")
    if upt:
        lines.append(
            "policy updates per task: "
            + ", ".join(f"{k} {v:.1f}" if k == "mean" else f"{k} {v:g}" for k, v in upt.items())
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
    if s.get("per_task"):
        lines.append("")
        lines.extend(format_task_table(s["per_task"]))
    if s.get("config_toml"):
        lines.append("")
        lines.append("config (resolved; `repro inspect FILE --config` prints it as a TOML file):")
        lines.extend("  " + line for line in s["config_toml"].strip().splitlines())
    if s.get("advice"):
        lines.append(s["advice"])
    return "\n".join(lines)


def format_task_table(per_task: Sequence[Mapping[str, Any]]) -> list[str]:
    """The per-task table of `repro inspect`: target, solved, updates, rollouts, best distance."""
    head = f"{'task':>4}  {'target x, z (m)':>15}  {'u (m)':>5}  {'solved':<6}  {'updates':>7}"
    head += f"  {'rollouts':>8}  {'best (cm)':>9}"
    rows = [head]
    for t in per_task:
        target = f"{t['target_x']:+.2f}, {t['target_z']:.2f}"
        rows.append(
            f"{t['task_id']:>4}  {target:>15}  {t['target_u']:5.2f}  "
            f"{'yes' if t['solved'] else 'NO':<6}  {t['updates']:>7}  {t['rollouts']:>8}  "
            f"{100 * t['best_distance']:9.1f}"
        )
    return rows


def config_file_text(summary: Mapping[str, Any]) -> str:
    """The recording's resolved config as a TOML file for ``--config`` (what
    ``repro inspect FILE --config`` prints), headed by comments saying how to re-run it."""
    if not summary.get("config_toml"):
        raise RecordingError(f"{summary['path']}: no readable /run/info, so no config")
    seed = summary["root_seed"]
    rerun = f"{program()} run --config THIS_FILE.toml --seed {seed} --out NEW.mcap"
    head = (
        f"# The resolved config of {summary['path']} (root seed {seed}).\n"
        f"# The same run again: {rerun}\n"
        f"# (or check the recording directly: {command('repro', 'verify', summary['path'])})\n\n"
    )
    return head + summary["config_toml"].strip() + "\n"
