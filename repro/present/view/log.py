"""The one place that talks to the Rerun stream, and the small drawing helpers all parts share.

`new_stream` makes every recording stream of repro's views, `content_id` the id of a view
written from a recording. `ViewLog` wraps a ``rerun.RecordingStream``: static rows
(`ViewLog.static`), single rows at given times (`ViewLog.at`) and columns of rows on the
timelines (`ViewLog.columns`), remembering every entity path written (the summary counts them).
`as_strips` packs equal-length polylines for rerun-sdk, `crosses` draws a hit, `series_style`
styles one plotted series, `log_z_up` flips a 2-D root so that z points up.
"""

from __future__ import annotations

import hashlib
import uuid
from typing import Any

import numpy as np

from repro.present.view.style import APPLICATION_ID, CROSS, TIMELINE_REPLAY


def new_stream(recording_id: str, *, chunk_per_row: bool = True) -> Any:
    """A Rerun recording stream as every view makes it: application `APPLICATION_ID`, no
    wall-clock timelines, no properties. ``chunk_per_row``: one chunk per logged row (what a
    written ``.rrd`` needs: the batcher's default also cuts chunks by elapsed time, which would
    make the chunks, hence `rrd_digest`, of two writes of one view differ); a live view keeps
    the batcher's default."""
    import rerun as rr

    stream = rr.RecordingStream(
        APPLICATION_ID,
        recording_id=recording_id,
        send_properties=False,
        batcher_config=rr.ChunkBatcherConfig(flush_num_rows=1) if chunk_per_row else None,
    )
    stream.set_log_time_enabled(False)
    stream.set_log_tick_enabled(False)
    return stream


def content_id(*parts: bytes) -> str:
    """A recording id derived from content (the same recording gives the same id)."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part)
    return str(uuid.UUID(hex=h.hexdigest()[:32]))


class ViewLog:
    """A RecordingStream plus the set of entity paths written (for the summary)."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.entities: set[str] = set()

    def static(self, path: str, *archetypes: Any) -> None:
        self.entities.add(path)
        self.stream.log(path, *archetypes, static=True)

    def at(self, path: str, times: dict[str, int], *archetypes: Any) -> None:
        """One row at the given sequence times (e.g. a task's id on the task timeline)."""
        self.entities.add(path)
        for name, value in times.items():
            self.stream.set_time(name, sequence=int(value))
        self.stream.log(path, *archetypes)
        self.stream.reset_time()

    def columns(self, path: str, indexes: dict[str, Any], columns: Any) -> None:
        """send_columns; replay_time values are nanoseconds, the other timelines sequences."""
        import rerun as rr

        self.entities.add(path)
        cols = []
        for name, values in indexes.items():
            values = np.asarray(values, dtype=np.int64)
            if name == TIMELINE_REPLAY:
                cols.append(rr.TimeColumn(name, duration=values.astype("timedelta64[ns]")))
            else:
                cols.append(rr.TimeColumn(name, sequence=values))
        self.stream.send_columns(path, indexes=cols, columns=columns)


def as_strips(points: np.ndarray) -> np.ndarray:
    """Equal-length strips (n, P, 2) as one contiguous float32 array: rerun-sdk converts a 3-D
    array in one go, a list of n arrays one by one (about 30x slower)."""
    return np.ascontiguousarray(points, dtype=np.float32).reshape(len(points), -1, 2)


def crosses(points: np.ndarray, half: float = CROSS) -> np.ndarray:
    """Two strips (2n, 2, 2) per point: an x-shaped cross of half-size `half` (m)."""
    p = np.asarray(points, dtype=float).reshape(-1, 1, 2)
    d1 = np.array([[-half, -half], [half, half]])
    d2 = np.array([[-half, half], [half, -half]])
    out = np.empty((len(p), 2, 2, 2))
    out[:, 0], out[:, 1] = p + d1, p + d2
    return out.reshape(-1, 2, 2)


def series_style(log: ViewLog, path: str, color: Any, name: str, kind: str) -> None:
    """The static style of one plotted series: its colour, name and points or lines."""
    import rerun as rr

    c = [tuple(int(v) for v in color)]
    if kind == "points":
        log.static(path, rr.SeriesPoints(colors=c, names=[name], marker_sizes=[2.0]))
    else:
        log.static(path, rr.SeriesLines(colors=c, names=[name], widths=[1.5]))


def log_z_up(log: ViewLog, root: str) -> None:
    """The static flip that makes z point up in Rerun's y-down 2-D views, at ``root``."""
    import rerun as rr

    log.static(root, rr.Transform3D(scale=[1.0, -1.0, 1.0]))
