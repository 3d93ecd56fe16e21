"""MCAP recordings of a run: writer, validating reader, inspection, recovery and resume support.

The format of a recording, and nothing else: it imports repro.core alone (what writes a run
into it is `repro.runs.run`, a later stage); the public API is re-exported here.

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
``FileDescriptorSet`` from `repro.recording.schemas`), so Rerun and Foxglove decode every field
without our code. Chunks are zstd-compressed and carry a CRC of their uncompressed content; the
DataEnd record carries a CRC of every byte before it and the footer a CRC of the summary.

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
  block calls `RecordingWriter.abort`, which cuts the file back to the last finished task and
  leaves it without a footer, exactly like a kill, so resume and recovery treat both the same
  way (and a chunk an interrupt caught half-built never reaches the file).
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

from repro.recording.inspect import (
    RawMessage,
    config_file_text,
    decode_message,
    digest_of,
    format_summary,
    format_task_table,
    iter_messages,
    message_digest,
    raw_messages,
    recover,
    summarize,
)
from repro.recording.provenance import git_commit, library_versions, make_provenance
from repro.recording.reader import completed_prefix, read_recording, recorded_config
from repro.recording.records import (
    DEFAULT_CHUNK_SIZE,
    FORMAT_VERSION,
    MAX_RECORDING_BYTES,
    MJCF_ATTACHMENT,
    NS_PER_ROLLOUT,
    PROVENANCE_METADATA,
    RECOVER_HINT,
    TOPIC_ROLLOUT,
    TOPIC_RUN_INFO,
    TOPIC_TASK,
    TOPIC_UPDATE,
    Recording,
    RecordingError,
    RecordingExistsError,
    RolloutBatch,
    RolloutTable,
    RunInfo,
    TaskRecord,
    UpdateRecord,
)
from repro.recording.schemas import Surface
from repro.recording.writer import RecordingWriter

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "FORMAT_VERSION",
    "MAX_RECORDING_BYTES",
    "MJCF_ATTACHMENT",
    "NS_PER_ROLLOUT",
    "PROVENANCE_METADATA",
    "RECOVER_HINT",
    "RawMessage",
    "Recording",
    "RecordingError",
    "RecordingExistsError",
    "RecordingWriter",
    "RolloutBatch",
    "RolloutTable",
    "RunInfo",
    "Surface",
    "TOPIC_ROLLOUT",
    "TOPIC_RUN_INFO",
    "TOPIC_TASK",
    "TOPIC_UPDATE",
    "TaskRecord",
    "UpdateRecord",
    "completed_prefix",
    "decode_message",
    "digest_of",
    "format_summary",
    "git_commit",
    "config_file_text",
    "format_task_table",
    "iter_messages",
    "library_versions",
    "make_provenance",
    "message_digest",
    "raw_messages",
    "read_recording",
    "recorded_config",
    "recover",
    "summarize",
]
