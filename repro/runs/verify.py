"""`repro verify`: re-run a recording's own config and seed and compare the messages.

A recording carries its resolved config (``RunInfo.config_toml``) and its root seed, and the
same config and seed give the same messages (logical timestamps, deterministic serialization:
see `repro.recording`). `verify_recording` therefore runs the experiment again into a temporary
file and compares the two files message by message:

* **equal**: every message is the same, byte for byte (the same `message_digest`);
* **equal apart from versions**: the only difference is the package versions stored in
  /run/info (the run itself is the same; the versions that differ are listed);
* **differs**: the first message that differs is named by its topic, task, update and rollout,
  with the fields that differ and both values.

A truncated recording (an interrupted run) is compared with the beginning of the re-run: its
messages must equal the re-run's first ones. Package versions and the git commit of the
recording are compared with the current ones and reported either way.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from repro import recording as rec
from repro.core import safeio
from repro.core.config import RunConfig
from repro.recording.creps import is_creps_recording
from repro.runs.run import engine_for, run_experiment

__all__ = ["Difference", "VerifyResult", "verify_recording"]


@dataclass
class Difference:
    """The first message where the re-run differs from the recording."""

    index: int
    """Position of the message in the file (0 is /run/info)."""
    topic: str
    task_id: int | None = None
    update: int | None = None
    rollout: int | None = None
    """The global rollout index (for /rollout messages; the last rollout covered for others)."""
    batch_index: int | None = None
    """The rollout's index in its batch (for /rollout messages)."""
    fields: dict[str, tuple[Any, Any]] = field(default_factory=dict)
    """Field name -> (recorded value, re-run value), for the fields that differ."""
    reason: str = ""
    """Set when the messages cannot be compared field by field (a missing message, another
    topic)."""

    def where(self) -> str:
        """'/rollout of task 3, update 2, rollout 187 (#7 of its batch)' and the like."""
        parts = []
        if self.task_id is not None:
            parts.append(f"task {self.task_id}")
        if self.update is not None:
            parts.append(f"update {self.update}")
        if self.rollout is not None:
            r = f"rollout {self.rollout}"
            if self.batch_index is not None:
                r += f" (#{self.batch_index} of its batch)"
            parts.append(r)
        return f"{self.topic} of " + ", ".join(parts) if parts else self.topic

    def line(self) -> str:
        head = f"first difference at message {self.index}: {self.where()}"
        if self.reason:
            return f"{head}: {self.reason}"
        shown = [
            f"{k} recorded {_short(a)}, re-run {_short(b)}" for k, (a, b) in self.fields.items()
        ]
        return f"{head}: " + "; ".join(shown[:4]) + (" ..." if len(shown) > 4 else "")

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "topic": self.topic,
            "task_id": self.task_id,
            "update": self.update,
            "rollout": self.rollout,
            "batch_index": self.batch_index,
            "fields": {k: [_jsonable(a), _jsonable(b)] for k, (a, b) in self.fields.items()},
            "reason": self.reason or None,
        }


@dataclass
class VerifyResult:
    """What `verify_recording` found."""

    path: str
    verdict: str
    """"equal", "equal apart from versions" or "differs"."""
    recorded_digest: str
    rerun_digest: str
    messages: int
    """Messages compared (those of the recording)."""
    rerun_messages: int
    truncated: bool
    """The recording is an interrupted run: compared with the beginning of the re-run."""
    root_seed: int
    n_tasks: int
    versions_differ: dict[str, tuple[str, str]]
    """Package -> (recorded version, current version), for those that differ."""
    recorded_commit: str
    current_commit: str
    first_difference: Difference | None
    elapsed_s: float

    @property
    def equal(self) -> bool:
        return self.verdict != "differs"

    def lines(self) -> list[str]:
        """What `repro verify` prints."""
        out = []
        what = (
            f"the recording's {self.messages} messages equal the re-run's first {self.messages} "
            f"(the recording is an interrupted run; the re-run has {self.rerun_messages})"
            if self.truncated
            else f"the re-run's {self.rerun_messages} messages equal the recording's "
            f"{self.messages}"
        )
        if self.verdict == "equal":
            out.append(f"equal: {what} (message digest {self.recorded_digest[:16]})")
        elif self.verdict == "equal apart from versions":
            out.append(
                f"equal apart from the package versions in /run/info: {what}; message digest "
                f"recorded {self.recorded_digest[:16]}, re-run {self.rerun_digest[:16]}"
            )
        else:
            out.append(
                f"DIFFERS: message digest recorded {self.recorded_digest[:16]}, "
                f"re-run {self.rerun_digest[:16]}"
            )
            assert self.first_difference is not None
            out.append(self.first_difference.line())
        if self.versions_differ:
            out.append(
                "package versions differ from the recording's: "
                + ", ".join(
                    f"{k} {now} (recorded {was})"
                    for k, (was, now) in sorted(self.versions_differ.items())
                )
            )
        else:
            out.append("package versions: the same as the recording's")
        if self.recorded_commit != self.current_commit:
            out.append(
                f"git commit: recorded {self.recorded_commit or 'unknown'}, "
                f"now {self.current_commit}"
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "verdict": self.verdict,
            "equal": self.equal,
            "recorded_digest": self.recorded_digest,
            "rerun_digest": self.rerun_digest,
            "messages": self.messages,
            "rerun_messages": self.rerun_messages,
            "truncated": self.truncated,
            "root_seed": self.root_seed,
            "n_tasks": self.n_tasks,
            "versions_differ": {
                k: {"recorded": a, "current": b} for k, (a, b) in self.versions_differ.items()
            },
            "recorded_commit": self.recorded_commit,
            "current_commit": self.current_commit,
            "first_difference": None
            if self.first_difference is None
            else self.first_difference.to_dict(),
            "elapsed_s": self.elapsed_s,
        }


def verify_recording(
    path: str | os.PathLike[str],
    *,
    quiet: bool = True,
    keep: str | os.PathLike[str] | None = None,
    force: bool = False,
    engine=None,
) -> VerifyResult:
    """Re-run a recording's config and seed and compare the messages (module docstring).

    Parameters
    ----------
    path : the recording (MCAP) to verify.
    quiet : no progress output of the re-run on stderr.
    keep : also keep the re-run's recording at this path (written atomically; an existing
        file is refused unless `force`).
    force : replace an existing `keep` file.
    engine : a `repro.learning.engine.Engine` to reuse (default: a new one).

    Raises
    ------
    RecordingError : the file is not a readable recording (damaged: recover it first).
    ConfigError : its config cannot be run by this version of repro.
    """
    t0 = time.perf_counter()
    if keep is not None:  # before minutes of re-running
        safeio.check_output(keep, force=force, inputs=[path])
    recorded = rec.read_recording(path, load_trajectories=False)
    if is_creps_recording(recorded.provenance):
        raise rec.RecordingError(
            f"{path}: a C-REPS run of `repro reproduce` (no tasks to re-run); verify re-runs "
            "recordings of `repro run`"
        )
    config = rec.recorded_config(recorded)
    info = recorded.run_info
    old, state = rec.raw_messages(path)
    new = _rerun(path, config, info.root_seed, quiet=quiet, keep=keep, force=force, engine=engine)
    truncated = state != "complete"
    compared_new = new[: len(old)] if truncated else new
    difference, only_versions = _first_difference(old, compared_new)
    if difference is None:
        verdict = "equal apart from versions" if only_versions else "equal"
    else:
        verdict = "differs"
    return VerifyResult(
        path=str(path),
        verdict=verdict,
        recorded_digest=rec.digest_of(old),
        rerun_digest=rec.digest_of(compared_new),
        messages=len(old),
        rerun_messages=len(new),
        truncated=truncated,
        root_seed=info.root_seed,
        n_tasks=info.n_tasks,
        versions_differ=_versions_differ(info.versions),
        recorded_commit=recorded.provenance.get("git_commit", ""),
        current_commit=rec.git_commit(),
        first_difference=difference,
        elapsed_s=time.perf_counter() - t0,
    )


def _rerun(
    path: str | os.PathLike[str],
    config: RunConfig,
    root_seed: int,
    *,
    quiet: bool,
    keep: str | os.PathLike[str] | None,
    force: bool,
    engine,
) -> list[rec.RawMessage]:
    """The messages of `config` run again with `root_seed` (into a temporary file, copied to
    `keep` when given), on `engine` or on a new engine closed afterwards (`engine_for`)."""
    with (
        engine_for(config, engine) as engine,
        tempfile.TemporaryDirectory(prefix="repro-verify-") as tmp,
    ):
        out = Path(tmp) / "rerun.mcap"
        run_experiment(
            config,
            root_seed,
            out,
            force=True,
            quiet=quiet,
            command_line=f"repro verify {path}",
            engine=engine,
        )
        new, _ = rec.raw_messages(out)
        if keep is not None:
            with safeio.atomic_output(keep, force=force, inputs=[path]) as tmp_keep:
                shutil.copyfile(out, tmp_keep)
    return new


def _versions_differ(recorded: dict[str, str]) -> dict[str, tuple[str, str]]:
    """Package -> (recorded version, current version) for those that differ ("absent" when
    one side does not have the package)."""
    current = rec.library_versions()
    return {
        k: (recorded.get(k, "absent"), current.get(k, "absent"))
        for k in sorted(set(recorded) | set(current))
        if recorded.get(k) != current.get(k)
    }


def _first_difference(
    old: list[rec.RawMessage], new: list[rec.RawMessage]
) -> tuple[Difference | None, bool]:
    """The first differing message (None if none) and whether /run/info differed only in its
    versions."""
    only_versions = False
    for i in range(max(len(old), len(new))):
        if i >= len(old) or i >= len(new):
            have = old[i] if i < len(old) else new[i]
            d = _locate(i, have[0], rec.decode_message(have[0], have[3]) or {})
            d.reason = (
                "the re-run has more messages than the recording from here on"
                if i >= len(old)
                else "the re-run ends here; the recording has more messages"
            )
            return d, only_versions
        if old[i] == new[i]:
            continue
        (t_old, lt_old, pt_old, p_old), (t_new, lt_new, pt_new, p_new) = old[i], new[i]
        a = rec.decode_message(t_old, p_old) or {}
        if t_old != t_new:
            d = _locate(i, t_old, a)
            d.reason = f"the recording has a {t_old} message, the re-run a {t_new} message"
            return d, only_versions
        b = rec.decode_message(t_new, p_new) or {}
        diff = {
            k: (a.get(k), b.get(k))
            for k in sorted(set(a) | set(b))
            if not _values_equal(a.get(k), b.get(k))
        }
        if lt_old != lt_new:
            diff["log_time"] = (lt_old, lt_new)
        if pt_old != pt_new:
            diff["publish_time"] = (pt_old, pt_new)
        if t_old == rec.TOPIC_RUN_INFO and set(diff) == {"versions"}:
            only_versions = True
            continue
        d = _locate(i, t_old, a)
        d.fields = diff
        if not diff:
            d.reason = "the payloads differ in bytes but decode to equal fields"
        return d, only_versions
    return None, only_versions


def _locate(index: int, topic: str, fields: dict[str, Any]) -> Difference:
    d = Difference(index=index, topic=topic)
    if topic == rec.TOPIC_ROLLOUT:
        d.task_id, d.update = fields.get("task_id"), fields.get("update")
        d.rollout, d.batch_index = fields.get("rollout"), fields.get("index")
    elif topic == rec.TOPIC_UPDATE:
        d.task_id, d.update, d.rollout = (
            fields.get("task_id"),
            fields.get("update"),
            fields.get("rollout"),
        )
    elif topic == rec.TOPIC_TASK:
        d.task_id = fields.get("task_id")
    return d


def _values_equal(a: Any, b: Any) -> bool:
    """Equal, with NaN equal to NaN and -0.0 different from 0.0 (as the bytes are)."""
    if isinstance(a, float) and isinstance(b, float):
        return (a != a and b != b) or (a == b and np.signbit(a) == np.signbit(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        if len(v) > 4:
            return "[" + ", ".join(_short(x) for x in v[:3]) + f", ... ({len(v)} values)]"
        return "[" + ", ".join(_short(x) for x in v) + "]"
    if isinstance(v, str) and len(v) > 40:
        return repr(v[:37] + "...")
    return repr(v)


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and v != v:
        return None
    return v
