"""Creating a recording file: the one place where a new MCAP file is opened, its stream started
(ZSTD chunks with CRCs), its provenance and attachments written and its channels registered.

Both writers use it: `repro.recording.writer.RecordingWriter` (PoWER runs) and
`repro.recording.creps.CrepsWriter` (C-REPS runs). It never replaces a file unless asked
(`RecordingExistsError` otherwise), checks what it writes before it creates anything, turns
an OS error into one ``ValueError`` naming the path,
and closes the file again if anything after opening it fails, so a failed start leaves no open
descriptor behind.
"""

from __future__ import annotations

import hashlib
import inspect
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from repro import __version__ as _REPRO_VERSION
from repro.recording.provenance import media_type
from repro.recording.records import (
    MJCF_ATTACHMENT,
    PROVENANCE_METADATA,
    RecordingExistsError,
    str_map,
)

__all__ = ["NewMcap", "create_mcap"]

_MCAP_DEFAULT_CHUNK = inspect.signature(Writer).parameters["chunk_size"].default
"""The mcap library's own default chunk size (C-REPS recordings keep it)."""


@dataclass
class NewMcap:
    """An MCAP file just started: the open file, its writer and each topic's channel id."""

    file: BinaryIO
    writer: Writer
    channels: dict[str, int]


def create_mcap(
    path: str | os.PathLike[str],
    *,
    overwrite: bool,
    provenance: Mapping[str, str],
    attachments: Mapping[str, bytes],
    topics: Mapping[str, tuple[str, bytes]],
    mjcf_sha256: str,
    chunk_size: int | None = None,
) -> NewMcap:
    """Creates `path` (replacing it only with `overwrite`) and starts its MCAP stream: the
    provenance metadata record, the attachments, then one protobuf schema and channel per topic
    of `topics` (``{topic: (schema name, FileDescriptorSet bytes)}``, in its order).
    ``chunk_size`` None keeps the mcap library's default.

    Checked before the file is touched (ValueError): the provenance maps str to str, the
    attachments map str to bytes, and an attached MJCF has the SHA-256 the run's `RunInfo`
    names (`mjcf_sha256`)."""
    provenance = str_map(provenance, "provenance")
    for name, blob in attachments.items():
        if not isinstance(name, str) or not isinstance(blob, bytes | bytearray):
            raise ValueError(f"attachments must map str to bytes, got {name!r}")
    mjcf = attachments.get(MJCF_ATTACHMENT)
    if mjcf is not None and hashlib.sha256(mjcf).hexdigest() != mjcf_sha256:
        raise ValueError(f"attachment {MJCF_ATTACHMENT} does not match RunInfo.mjcf_sha256")
    path = Path(path)
    try:
        file = open(path, "wb" if overwrite else "xb")
    except FileExistsError:
        raise RecordingExistsError(f"{path} already exists (refusing to overwrite it)") from None
    except OSError as err:
        raise ValueError(f"cannot create {path}: {err.strerror}") from None
    try:
        writer = Writer(
            file,
            chunk_size=_MCAP_DEFAULT_CHUNK if chunk_size is None else chunk_size,
            compression=CompressionType.ZSTD,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        writer.start(profile="", library=f"repro {_REPRO_VERSION}; {LIBRARY_IDENTIFIER}")
        writer.add_metadata(PROVENANCE_METADATA, provenance)
        for name, blob in attachments.items():
            writer.add_attachment(
                create_time=0, log_time=0, name=name, media_type=media_type(name), data=bytes(blob)
            )
        channels = {}
        for topic, (schema_name, schema_data) in topics.items():
            schema_id = writer.register_schema(schema_name, "protobuf", schema_data)
            channels[topic] = writer.register_channel(topic, "protobuf", schema_id)
    except BaseException:
        file.close()
        raise
    return NewMcap(file, writer, channels)
