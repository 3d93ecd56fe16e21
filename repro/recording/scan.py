"""The strict scanner: one linear, CRC-checked pass over the records of an MCAP file."""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

import zstandard

from repro.recording.records import (
    MAGIC,
    MAX_CHUNK_BYTES,
    MAX_RECORDING_BYTES,
    PROVENANCE_METADATA,
    RecordingError,
)
from repro.recording.schemas import TOPIC_SCHEMAS

_OP_NAMES = {
    0x01: "Header",
    0x02: "Footer",
    0x03: "Schema",
    0x04: "Channel",
    0x05: "Message",
    0x06: "Chunk",
    0x07: "MessageIndex",
    0x08: "ChunkIndex",
    0x09: "Attachment",
    0x0A: "AttachmentIndex",
    0x0B: "Statistics",
    0x0C: "Metadata",
    0x0D: "MetadataIndex",
    0x0E: "SummaryOffset",
    0x0F: "DataEnd",
}
_SUMMARY_OPS = {0x03, 0x04, 0x08, 0x0A, 0x0B, 0x0D, 0x0E}
_U16 = struct.Struct("<H")
U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


class _Malformed(Exception):
    """A record whose bytes do not parse (caught by the scanner and reported as damage)."""


class _Cursor:
    """Reads fields from one record body ``buf[pos:end]``, never past ``end``."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: bytes | memoryview, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def _fmt(self, st: struct.Struct) -> int:
        if self.pos + st.size > self.end:
            raise _Malformed("record body too short")
        (value,) = st.unpack_from(self.buf, self.pos)
        self.pos += st.size
        return int(value)

    def u16(self) -> int:
        return self._fmt(_U16)

    def u32(self) -> int:
        return self._fmt(U32)

    def u64(self) -> int:
        return self._fmt(_U64)

    def take(self, n: int) -> bytes | memoryview:
        if self.pos + n > self.end:
            raise _Malformed("record body too short")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def string(self) -> str:
        try:
            return bytes(self.take(self.u32())).decode("utf-8")
        except UnicodeDecodeError:
            raise _Malformed("invalid UTF-8 string") from None

    def string_map(self) -> dict[str, str]:
        length = self.u32()
        end = self.pos + length
        if end > self.end:
            raise _Malformed("map longer than its record")
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        if self.pos != end:
            raise _Malformed("map length mismatch")
        return out

    def done(self) -> None:
        if self.pos != self.end:
            raise _Malformed(f"{self.end - self.pos} unexpected bytes at the end of the record")


class Scan:
    """One pass over the bytes of a recording; `messages` yields decoded-channel messages.

    After `messages` is exhausted, ``state`` is "complete", "truncated" (no valid footer: an
    interrupted write) or "damaged" (``problem`` says what and where); ``intact_bytes`` is the
    end of the last record that passed every check.
    """

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.view = memoryview(data)
        self.size = len(data)
        self.state = "reading"
        self.problem = ""
        self.intact_bytes = 0
        self.chunks_ok = 0
        self.n_messages = 0
        self.provenance: dict[str, str] = {}
        self.attachments: dict[str, bytes] = {}
        self.topics: dict[int, str] = {}
        self.library: str | None = None  # the Header's library field, once read
        self._schemas: dict[int, tuple[str, str]] = {}  # id -> (name, encoding)
        self._decompressor = zstandard.ZstdDecompressor()
        # Only a finished file ends with the magic bytes: a record running past the end of such
        # a file is damage (a flipped length field), in any other file it is truncation.
        self.ends_with_magic = self.size >= 2 * len(MAGIC) and data.endswith(MAGIC)

    def _stop(self, state: str, problem: str) -> None:
        self.state, self.problem = state, problem

    def messages(self) -> Iterator[tuple[str, int, int, bytes]]:
        """Yield ``(topic, log_time, publish_time, payload)`` in file order."""
        off = len(MAGIC)
        self.intact_bytes = off
        phase = "header"  # header -> data -> summary -> end (or "stopped")
        while phase != "end":
            framed = self._frame(off)
            if framed is None:
                return
            opcode, name, end = framed
            try:
                cur = _Cursor(self.view, off + 9, end)
                if phase == "header":
                    phase = self._header(opcode, cur)
                elif phase == "data" and opcode == 0x06:
                    messages = self._chunk(cur)
                    self.chunks_ok += 1
                    self.intact_bytes = end
                    for msg in messages:
                        self.n_messages += 1
                        yield msg
                elif phase == "data":
                    phase = self._data_record(opcode, cur, off, end)
                else:
                    phase = self._summary_record(opcode, cur, off, end)
            except _Malformed as err:
                self._stop("damaged", f"{name} record at byte {off}: {err}")
                return
            if phase == "stopped":
                return
            off = end
            self.intact_bytes = off if phase != "end" else self.size
        self._stop("complete", "")

    def _frame(self, off: int) -> tuple[int, str, int] | None:
        """(opcode, name, end) of the record at ``off``; None (after `_stop`) when the file
        ends before the record does."""
        n = self.size
        if off + 9 > n:
            if self.ends_with_magic:
                self._stop("damaged", f"no valid footer before the final magic (byte {off})")
            elif off == n:
                self._stop("truncated", f"file ends at byte {n} without a footer")
            else:
                self._stop("truncated", f"file ends inside a record header at byte {off}")
            return None
        opcode, length = _REC.unpack_from(self.data, off)
        name = _OP_NAMES.get(opcode, f"unknown (opcode 0x{opcode:02x})")
        end = off + 9 + length
        if end > n:
            if self.ends_with_magic:
                self._stop("damaged", f"{name} record at byte {off} runs past the end")
            else:
                self._stop("truncated", f"file ends inside a {name} record at byte {off}")
            return None
        return opcode, name, end

    def _header(self, opcode: int, cur: _Cursor) -> str:
        if opcode != 0x01:
            raise _Malformed("the first record is not a Header")
        cur.string()  # profile
        self.library = cur.string()
        cur.done()
        return "data"

    def _data_record(self, opcode: int, cur: _Cursor, off: int, end: int) -> str:
        """A data-section record other than a chunk; the next phase."""
        if opcode == 0x07:  # MessageIndex (unused, checked)
            cur.u16()
            size = cur.u32()
            if size % 16:
                raise _Malformed("bad MessageIndex length")
            cur.take(size)
            cur.done()
        elif opcode == 0x0C:
            md_name = cur.string()
            md = cur.string_map()
            cur.done()
            if md_name == PROVENANCE_METADATA:
                self.provenance = md
        elif opcode == 0x09:
            self._attachment(cur, off, end)
        elif opcode == 0x0F:
            stored = cur.u32()
            cur.done()
            computed = zlib.crc32(self.view[:off])
            if stored != computed:
                raise _Malformed(
                    f"data section CRC mismatch (stored {stored:08x}, computed {computed:08x})"
                )
            return "summary"
        else:
            raise _Malformed("unexpected record in the data section")
        return "data"

    def _summary_record(self, opcode: int, cur: _Cursor, off: int, end: int) -> str:
        """A summary-section record or the footer (checking the summary CRC); the next phase."""
        if opcode in _SUMMARY_OPS:
            return "summary"  # covered by the summary CRC checked at the footer
        if opcode != 0x02:
            raise _Malformed("unexpected record in the summary section")
        summary_start = cur.u64()
        cur.u64()  # summary_offset_start
        stored = cur.u32()
        cur.done()
        if not 0 < summary_start <= off:
            raise _Malformed("bad summary_start")
        computed = zlib.crc32(self.view[summary_start : off + 25])
        if stored != computed:
            raise _Malformed(f"summary CRC mismatch (stored {stored:08x}, computed {computed:08x})")
        trailer = self.data[end:]
        if trailer != MAGIC:
            if len(trailer) < len(MAGIC) and MAGIC.startswith(trailer):
                self._stop("truncated", f"file ends inside the final magic at byte {self.size}")
                return "stopped"
            raise _Malformed("no MCAP magic after the footer")
        return "end"

    def _attachment(self, cur: _Cursor, off: int, end: int) -> None:
        cur.u64()  # log_time
        cur.u64()  # create_time
        name = cur.string()
        cur.string()  # media type
        blob = bytes(cur.take(cur.u64()))
        stored = cur.u32()
        cur.done()
        computed = zlib.crc32(self.view[off + 9 : end - 4])
        if stored != computed:
            raise _Malformed(f"attachment {name!r} CRC mismatch")
        if name in self.attachments:
            raise _Malformed(f"duplicate attachment {name!r}")
        self.attachments[name] = blob

    def _chunk(self, cur: _Cursor) -> list[tuple[str, int, int, bytes]]:
        cur.u64()  # message_start_time
        cur.u64()  # message_end_time
        size = cur.u64()
        stored = cur.u32()
        compression = cur.string()
        compressed = cur.take(cur.u64())
        cur.done()
        if size > MAX_CHUNK_BYTES:
            raise _Malformed(f"implausible uncompressed size {size}")
        if compression == "zstd":
            try:
                # a flipped bit in the frame header can claim a huge size: check it first
                declared = zstandard.frame_content_size(compressed)
                if declared not in (-1, size):
                    raise _Malformed(f"zstd frame declares {declared} bytes, the chunk {size}")
                raw = self._decompressor.decompress(compressed, max_output_size=size)
            except (zstandard.ZstdError, MemoryError) as err:
                raise _Malformed(f"zstd decompression failed ({err})") from None
        elif compression == "":
            raw = bytes(compressed)
        else:
            raise _Malformed(f"unsupported compression {compression!r}")
        if len(raw) != size:
            raise _Malformed(f"decompressed to {len(raw)} bytes, expected {size}")
        if stored == 0:
            raise _Malformed("chunk has no CRC")
        computed = zlib.crc32(raw)
        if stored != computed:
            raise _Malformed(f"chunk CRC mismatch (stored {stored:08x}, computed {computed:08x})")
        return self._chunk_records(raw)

    def _chunk_records(self, raw: bytes) -> list[tuple[str, int, int, bytes]]:
        out = []
        topics = self.topics
        pos, n = 0, len(raw)
        while pos < n:
            if pos + 9 > n:
                raise _Malformed("chunk content ends inside a record header")
            opcode, length = _REC.unpack_from(raw, pos)
            body, end = pos + 9, pos + 9 + length
            if end > n:
                raise _Malformed("chunk content ends inside a record")
            if opcode == 0x05:
                if length < _MSG.size:
                    raise _Malformed("Message record too short")
                channel, _, log_time, publish_time = _MSG.unpack_from(raw, body)
                topic = topics.get(channel)
                if topic is None:
                    raise _Malformed(f"message on unknown channel {channel}")
                out.append((topic, log_time, publish_time, raw[body + _MSG.size : end]))
            elif opcode == 0x03:
                cur = _Cursor(raw, body, end)
                sid, sname, senc = cur.u16(), cur.string(), cur.string()
                cur.take(cur.u32())  # schema data
                cur.done()
                self._schemas[sid] = (sname, senc)
            elif opcode == 0x04:
                cur = _Cursor(raw, body, end)
                cid, sid, topic, menc = cur.u16(), cur.u16(), cur.string(), cur.string()
                cur.string_map()
                cur.done()
                schema = self._schemas.get(sid)
                expected = TOPIC_SCHEMAS.get(topic)
                if menc != "protobuf" or schema is None or schema[1] != "protobuf":
                    raise _Malformed(f"channel {topic} is not protobuf with a protobuf schema")
                if expected is not None and schema[0] != expected:
                    raise _Malformed(f"channel {topic} has schema {schema[0]}, not {expected}")
                topics[cid] = topic
            else:
                raise _Malformed(f"unexpected {_OP_NAMES.get(opcode, hex(opcode))} in a chunk")
            pos = end
        return out


def load_bytes(path: str | os.PathLike[str]) -> bytes:
    """The file's bytes; RecordingError if it is missing or is not an MCAP file."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such file") from None
    if size > MAX_RECORDING_BYTES:
        raise RecordingError(
            f"{p}: {size / 2**30:.1f} GiB is more than the {MAX_RECORDING_BYTES / 2**30:.0f} GiB "
            "a recording may have (this reader holds a file in memory)"
        )
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise RecordingError(f"{p}: is a directory, not an MCAP file") from None
    if len(data) == 0:
        raise RecordingError(f"{p}: empty file, not an MCAP recording")
    if not data.startswith(MAGIC):
        if MAGIC.startswith(data):
            raise RecordingError(f"{p}: truncated inside the MCAP magic ({len(data)} bytes)")
        raise RecordingError(f"{p}: not an MCAP file (bad magic bytes)")
    return data
