"""Reading a recording back into the record types (read_recording, completed_prefix), and the
resolved config it was made with (recorded_config)."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from google.protobuf.message import DecodeError

from repro.core.config import RunConfig, config_from_toml
from repro.recording import wire
from repro.recording.codec import decode_record, decode_run_info
from repro.recording.order import MessageOrder, OrderError
from repro.recording.records import (
    FORMAT_VERSION,
    NS_PER_ROLLOUT,
    TOPIC_ROLLOUT,
    TOPIC_RUN_INFO,
    TOPIC_TASK,
    TOPIC_UPDATE,
    Recording,
    RecordingError,
    RolloutMsg,
    RolloutTable,
    RunInfo,
    RunInfoMsg,
    TaskMsg,
    TaskRecord,
    UpdateMsg,
    UpdateRecord,
)
from repro.recording.scan import Scan, load_bytes

__all__ = ["completed_prefix", "read_recording", "recorded_config"]

_ROLLOUT_FLOATS = wire.DOUBLES
_ROLLOUT_INTS = ("task_id", "update", "index", "rollout", "surface", "release_step")


class _Decoder:
    """Feeds on ``(topic, log_time, payload)`` and builds the dataclasses of a `Recording`."""

    def __init__(self, load_trajectories: bool, load_rollouts: bool = True) -> None:
        self.load_trajectories = load_trajectories and load_rollouts
        self.load_rollouts = load_rollouts
        self.run_info: RunInfo | None = None
        self.seq: MessageOrder | None = None
        self.tasks: list[TaskRecord] = []
        self.updates: list[UpdateRecord] = []
        self.other_topics: Counter[str] = Counter()
        self.n_messages = 0
        self._ints: dict[str, list[int]] = {k: [] for k in _ROLLOUT_INTS}
        self._floats: dict[str, list[float]] = {k: [] for k in _ROLLOUT_FLOATS}
        self._thetas: list[np.ndarray] = []
        self._trajs: list[np.ndarray] = []

    def feed(self, topic: str, log_time: int, payload: bytes) -> None:
        """Decode one message; raises OrderError if it breaks a rule of the format."""
        self.n_messages += 1
        try:
            if self.run_info is None or self.seq is None:
                if topic != TOPIC_RUN_INFO:
                    raise OrderError(f"missing /run/info (the first message is on {topic})")
                self._run_info(log_time, payload)
            elif topic == TOPIC_ROLLOUT:
                if self.load_rollouts:
                    self._rollout(log_time, payload)
                else:
                    self._rollout_unread(log_time)
            elif topic == TOPIC_UPDATE:
                self._update(log_time, payload)
            elif topic == TOPIC_TASK:
                self._task(log_time, payload)
            elif topic == TOPIC_RUN_INFO:
                raise OrderError("a second /run/info message")
            else:
                self.other_topics[topic] += 1
        except DecodeError as err:
            raise OrderError(f"undecodable {topic} message ({err})") from None

    def _run_info(self, log_time: int, payload: bytes) -> None:
        msg = RunInfoMsg.FromString(payload)
        if msg.format_version != FORMAT_VERSION:
            raise RecordingError(
                f"unknown format_version {msg.format_version} (this repro reads {FORMAT_VERSION})"
            )
        if log_time != 0:
            raise OrderError(f"/run/info at log time {log_time}, not 0")
        try:
            self.run_info = decode_run_info(msg)
        except ValueError as err:
            raise OrderError(f"invalid /run/info ({err})") from None
        self.seq = MessageOrder(self.run_info.n_tasks)

    def _rollout(self, log_time: int, payload: bytes) -> None:
        assert self.seq is not None
        m = RolloutMsg.FromString(payload)
        if log_time != m.rollout * NS_PER_ROLLOUT:
            raise OrderError(f"/rollout {m.rollout} at log time {log_time}")
        if self.load_trajectories and not len(m.q1) == len(m.q2) == len(m.q3):
            raise OrderError(f"/rollout {m.rollout} has q1, q2, q3 of different lengths")
        self.seq.check_dim(len(m.theta), f"/rollout {m.rollout} theta")
        self.seq.rollouts(m.task_id, m.update, m.index, m.rollout, 1)
        for k in _ROLLOUT_INTS:
            self._ints[k].append(getattr(m, k))
        for k in _ROLLOUT_FLOATS:
            self._floats[k].append(getattr(m, k))
        self._thetas.append(np.array(m.theta, dtype=np.float64))
        if self.load_trajectories:
            self._trajs.append(np.array((m.q1, m.q2, m.q3), dtype=np.float32).T)

    def _rollout_unread(self, log_time: int) -> None:
        """A /rollout left undecoded (``load_rollouts=False``): its index, which its log time
        gives, must still be the next one; the rules that need its fields are not checked."""
        assert self.seq is not None
        rollout, rest = divmod(log_time, NS_PER_ROLLOUT)
        if rest:
            raise OrderError(f"a /rollout at log time {log_time}, not a multiple of a rollout")
        self.seq.rollout_unread(rollout)

    def _update(self, log_time: int, payload: bytes) -> None:
        assert self.seq is not None
        m = UpdateMsg.FromString(payload)
        if log_time != m.rollout * NS_PER_ROLLOUT:
            raise OrderError(f"/update {m.task_id}.{m.update} at log time {log_time}")
        self.seq.check_dim(len(m.theta), f"/update {m.task_id}.{m.update} theta")
        self.seq.update_msg(m.task_id, m.update, m.rollout)
        self.updates.append(decode_record(UpdateRecord, m))

    def _task(self, log_time: int, payload: bytes) -> None:
        assert self.seq is not None
        m = TaskMsg.FromString(payload)
        if log_time != m.last_rollout * NS_PER_ROLLOUT:
            raise OrderError(f"/task {m.task_id} at log time {log_time}")
        self.seq.check_dim(len(m.initial_policy), f"/task {m.task_id} initial_policy")
        self.seq.check_dim(len(m.final_policy), f"/task {m.task_id} final_policy")
        self.seq.task_msg(m.task_id, m.first_rollout, m.last_rollout, m.rollouts_used)
        self.tasks.append(decode_record(TaskRecord, m))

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
    """Result of `load_recording`: the scan, the decoder and the first problem (if any)."""

    path: Path
    scan: Scan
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
            rollouts_read=dec.load_rollouts,
            status="complete" if complete else (self.problem or scan.problem),
            path=self.path,
        )


def load_recording(
    path: str | os.PathLike[str],
    *,
    load_trajectories: bool,
    strict: bool,
    load_rollouts: bool = True,
) -> _Loaded:
    """Scan and decode a file. ``strict``: raise RecordingError on damage or inconsistency;
    otherwise stop at the first problem and keep what came before it."""
    data = load_bytes(path)
    scan = Scan(data)
    loaded = _Loaded(Path(path), scan, _Decoder(load_trajectories, load_rollouts))
    for topic, log_time, _, payload in scan.messages():
        try:
            loaded.decoder.feed(topic, log_time, payload)
        except OrderError as err:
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


def read_recording(
    path: str | os.PathLike[str], *, load_trajectories: bool = True, load_rollouts: bool = True
) -> Recording:
    """Read and validate a recording.

    Every CRC is checked and the order rules re-checked. A file without a footer (an
    interrupted run) is read up to its last complete chunk and returned with
    ``complete=False``.

    Parameters
    ----------
    path : str or Path
    load_trajectories : bool
        Also decode the joint trajectories (``rollouts.joint_samples``); False is faster.
    load_rollouts : bool
        Decode the /rollout messages. False reads the run, its updates and its tasks only, about
        four times faster on a long run: ``rollouts`` is then an empty table and
        ``rollouts_read`` False. Every CRC is still checked, and so is the order of the
        rollouts' indices (from their log times); the rules that need a rollout's own fields
        (its task, update and batch position) are not.

    Raises
    ------
    RecordingError
        Not an MCAP file, a damaged file (CRC mismatch, broken record), an inconsistent one,
        an unknown format_version or no /run/info. The one-line message says which and where.
    """
    loaded = load_recording(
        path, load_trajectories=load_trajectories, strict=True, load_rollouts=load_rollouts
    )
    return loaded.recording()


def completed_prefix(path: str | os.PathLike[str]) -> Recording:
    """The recording restricted to its completed tasks: every message up to and including the
    last /task (resume support). Raises RecordingError like `read_recording`."""
    return completed_recording(read_recording(path, load_trajectories=True))


def completed_recording(rec: Recording) -> Recording:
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


def recorded_config(recording: Recording | str | os.PathLike[str]) -> RunConfig:
    """The resolved config a recording was made with (``RunInfo.config_toml``), validated: the
    one place a recording's config is read. ConfigError (one line) when this version of repro
    cannot read it."""
    if not isinstance(recording, Recording):
        recording = read_recording(recording, load_trajectories=False, load_rollouts=False)
    return config_from_toml(recording.run_info.config_toml, "in the recording")
