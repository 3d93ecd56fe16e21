"""The Rerun view of a C-REPS recording (`repro.recording.creps`): `write_creps_view`.

A C-REPS run has no tasks: each rollout has its own target and each update changes one
policy for every target. The view therefore shows, on the ``update`` timeline, the batch of
each update in the room (its targets, its hits, the target-to-hit segments) and the
upper-level policy's progress (the batch's mean and best distance, mean return, the KL of the
update and eta), and on the ``rollout`` timeline every rollout's distance and return.
docs/RECORDING.md ("C-REPS views") lists the entities.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from repro.core import safeio
from repro.present.view.blueprint import room_bounds
from repro.present.view.log import ViewLog, as_strips, content_id, crosses, new_stream
from repro.present.view.scene import log_room
from repro.present.view.style import (
    MISS_COLOR,
    TIMELINE_ROLLOUT,
    TIMELINE_UPDATE,
    turbo,
)
from repro.recording.creps import CrepsRecording, read_creps

__all__ = ["write_creps_view"]

_PLOTS = (
    ("mean_distance", "mean distance (m)"),
    ("best_distance", "best distance (m)"),
    ("mean_return", "mean return"),
    ("kl", "KL of the update (nats)"),
    ("eta", "eta"),
)


def _colors(u: np.ndarray) -> np.ndarray:
    """The targets' colours: the turbo map over the arc length, as for PoWER's tasks."""
    return turbo(np.asarray(u, dtype=float) / 10.0)


def _log_batches(log: ViewLog, run: CrepsRecording) -> None:
    """Each update's batch in the room, one row per update (on ``update`` and ``rollout``)."""
    import rerun as rr

    r = run.rollouts
    for k, upd in enumerate(run.updates):
        rows = np.flatnonzero(r["update"] == k)
        if rows.size == 0:
            continue
        times = {TIMELINE_UPDATE: k, TIMELINE_ROLLOUT: int(upd["rollout"])}
        targets, hits = r["targets"][rows], r["hits"][rows]
        colors = _colors(r["target_u"][rows])
        log.at("world/creps/targets", times, rr.Points2D(targets, colors=colors, radii=0.05))
        log.at(
            "world/creps/hits",
            times,
            rr.LineStrips2D(as_strips(crosses(hits)), colors=np.repeat(colors, 2, axis=0)),
        )
        segments = np.stack([targets, hits], axis=1)
        log.at(
            "world/creps/misses",
            times,
            rr.LineStrips2D(as_strips(segments), colors=[MISS_COLOR], radii=0.005),
        )


def _log_progress(log: ViewLog, run: CrepsRecording) -> None:
    """Per update: the batch's distances and return, the KL and eta; per rollout: its own."""
    import rerun as rr

    if run.updates:
        idx = {
            TIMELINE_UPDATE: np.arange(len(run.updates)),
            TIMELINE_ROLLOUT: np.array([int(u["rollout"]) for u in run.updates]),
        }
        for key, name in _PLOTS:
            path = f"creps/{key}"
            log.static(path, rr.SeriesLines(names=[name], widths=[1.5]))
            values = np.array([float(u[key]) for u in run.updates])
            log.columns(path, idx, rr.Scalars.columns(scalars=values))
    r = run.rollouts
    if r["rollout"].size:
        ridx = {TIMELINE_ROLLOUT: r["rollout"], TIMELINE_UPDATE: r["update"]}
        for key, name in (("distances", "distance (m)"), ("returns", "return")):
            path = f"creps/rollout/{key[:-1]}"
            log.static(path, rr.SeriesPoints(names=[name], marker_sizes=[1.5]))
            log.columns(path, ridx, rr.Scalars.columns(scalars=r[key]))


def _description(run: CrepsRecording) -> str:
    r, ups = run.rollouts, run.updates
    lines = [
        f"# C-REPS run, seed {run.run_info.root_seed}",
        "",
        f"{r['rollout'].size} rollouts in {len(ups)} updates of the upper-level policy "
        "theta ~ N(a + A phi(target), Sigma); each rollout has its own target.",
    ]
    if ups:
        lines.append(
            f"Mean distance of a batch: {ups[0]['mean_distance'] * 100:.0f} cm at the first "
            f"update, {ups[-1]['mean_distance'] * 100:.0f} cm at the last."
        )
    lines += [
        "",
        "* Timeline `update`: the room shows the batch of the update at the cursor (targets "
        "as circles coloured by where they are on the surface, hits as crosses, misses magenta).",
        "* Plots: per update the batch's mean and best distance, mean return, the update's KL "
        "and eta; per rollout its distance and return.",
        "* Entity paths: docs/RECORDING.md, C-REPS views.",
    ]
    return "\n".join(lines)


def _blueprint() -> Any:
    import rerun.blueprint as rrb

    plots = [rrb.TimeSeriesView(name=name, origin=f"creps/{key}") for key, name in _PLOTS[:4]]
    rollouts = rrb.TimeSeriesView(name="every rollout's distance", origin="creps/rollout/distance")
    room = rrb.Spatial2DView(
        name="The batch at the cursor",
        origin="/",
        contents=["+ world/**"],
        visual_bounds=room_bounds(),
    )
    tab = rrb.Horizontal(
        rrb.Vertical(room, rrb.TextDocumentView(origin="description"), row_shares=[3, 1]),
        rrb.Vertical(*plots, rollouts),
        column_shares=[3, 2],
        name="C-REPS",
    )
    return rrb.Blueprint(
        tab,
        rrb.TimePanel(timeline=TIMELINE_UPDATE, state="collapsed", play_state="following"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def _recording_id(run: CrepsRecording) -> str:
    return content_id(
        run.run_info.config_toml.encode(),
        str((run.run_info.root_seed, len(run.updates))).encode(),
        np.ascontiguousarray(run.rollouts["distances"]).tobytes(),
    )


def write_creps_view(
    recording: str | os.PathLike[str], out_rrd: str | os.PathLike[str], *, overwrite: bool = True
) -> dict[str, Any]:
    """Writes a Rerun recording (``.rrd``) of a C-REPS recording, with its default blueprint;
    returns ``{path, rollouts, updates, entities, bytes, seconds}``. RecordingError (one line)
    when the file is not a readable C-REPS recording."""
    import errno

    import rerun as rr

    t0 = time.perf_counter()
    out = Path(out_rrd)
    safeio.check_output(out, force=overwrite, inputs=[recording])
    run = read_creps(recording)
    with safeio.atomic_output(out, force=overwrite, inputs=[recording]) as tmp:
        stream = new_stream(_recording_id(run))
        stream.save(tmp, default_blueprint=_blueprint())
        log = ViewLog(stream)
        log.static(
            "description", rr.TextDocument(_description(run), media_type=rr.MediaType.MARKDOWN)
        )
        log_room(log)
        _log_batches(log, run)
        _log_progress(log, run)
        try:
            stream.flush()
        except RuntimeError as exc:
            raise safeio.failed_write(out, exc) from None
        stream.disconnect()
        if tmp.stat().st_size == 0:
            raise OSError(errno.EIO, "rerun wrote nothing", str(out))
    return {
        "path": out,
        "rollouts": int(run.rollouts["rollout"].size),
        "updates": len(run.updates),
        "entities": len(log.entities),
        "bytes": out.stat().st_size,
        "seconds": time.perf_counter() - t0,
    }
