"""Reading an ``.rrd`` back: its entities (`read_rrd`) and a digest of its content (`rrd_digest`).

For tests and summaries, and to check that a change to the view changed nothing it draws: the
same inputs give the same `rrd_digest` (the blueprint store, whose view ids are random, is not
part of it).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class RrdEntity:
    """What one entity of an ``.rrd`` holds (merged over its chunks)."""

    path: str
    static_rows: int = 0
    rows: int = 0
    timelines: set[str] = field(default_factory=set)
    components: set[str] = field(default_factory=set)
    times: dict[str, list[int]] = field(default_factory=dict)


def read_rrd(path: str | os.PathLike[str]) -> dict[str, RrdEntity]:
    """Entities of an ``.rrd`` file's (first) recording: rows, timelines, components, times.

    Times are the raw index values (sequence numbers, or nanoseconds for durations).
    """
    from rerun.chunk import RrdReader

    out: dict[str, RrdEntity] = {}
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        ent = out.setdefault(chunk.entity_path, RrdEntity(chunk.entity_path))
        batch = chunk.to_record_batch()
        if chunk.is_static:
            ent.static_rows += chunk.num_rows
        else:
            ent.rows += chunk.num_rows
        for name in chunk.timeline_names:
            ent.timelines.add(name)
            col = batch.column(name).cast("int64").to_pylist()
            ent.times.setdefault(name, []).extend(col)
        for name in batch.schema.names:
            if name != "rerun.controls.RowId" and name not in chunk.timeline_names:
                ent.components.add(name)
    return out


def rrd_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 of an ``.rrd`` recording's decoded content, ignoring ids and chunk order.

    Each chunk is reduced to its entity path, static flag and columns (sorted by name, the
    random row ids and all Arrow metadata, which holds the random chunk id, dropped), written
    as an Arrow IPC stream and hashed; the sorted chunk hashes are hashed again. `write_view`
    chunks deterministically (one chunk per ``send_columns`` call, one per static log), so the
    same recording gives the same digest. The blueprint store is not included.
    """
    import pyarrow as pa
    from rerun.chunk import RrdReader

    digests: list[bytes] = []
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = sorted(n for n in batch.schema.names if n != "rerun.controls.RowId")
        plain = pa.record_batch([batch.column(n) for n in names], names=names)
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, plain.schema) as writer:
            writer.write_batch(plain)
        h = hashlib.sha256(f"{chunk.entity_path}\0{chunk.is_static}\0".encode())
        h.update(sink.getvalue().to_pybytes())
        digests.append(h.digest())
    total = hashlib.sha256()
    for d in sorted(digests):
        total.update(d)
    return total.hexdigest()
