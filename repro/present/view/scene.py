"""The scene in the room: walls and floor, the target boards, every rollout's still, the finals.

Everything under ``world/`` but the film (`repro.present.view.film`): the static room
(`log_room`), each task's target board and, with active selection, the order the targets were
picked (`log_targets`), a still of every rollout on the ``rollout`` timeline (arm at release,
hand path, flight, hit, miss; `log_stills`), every hit point (``world/hits``) and each solved
task's final throw on the ``task`` timeline (`_log_finals`).
"""

from __future__ import annotations

import numpy as np

import dmc_dart
from dmc_dart.geometry import flight_path, forward_kinematics
from repro.present.view.data import PreparedRun
from repro.present.view.log import ViewLog, as_strips, crosses, log_z_up
from repro.present.view.style import (
    ARM_COLOR,
    FLOOR_COLOR,
    HAND_COLOR,
    HAND_PATH_POINTS,
    MISS_COLOR,
    ROOM_COLOR,
    TIMELINE_ROLLOUT,
    TIMELINE_TASK,
)


def log_room(log: ViewLog) -> None:
    """The room: walls and ceiling (the target surfaces), floor, the arm's base."""
    import rerun as rr

    w, h = dmc_dart.ROOM_HALF_WIDTH, dmc_dart.ROOM_HEIGHT
    log_z_up(log, "world")
    log.static(
        "world/room/walls",
        rr.LineStrips2D(
            [[[-w, 0.0], [-w, h]], [[-w, h], [w, h]], [[w, h], [w, 0.0]]],
            colors=[ROOM_COLOR],
            radii=0.03,
        ),
    )
    # The surfaces' names sit inside the room, off the walls, where no target board, hit cross
    # or skill marker along a wall covers them (labels on the strips themselves were covered).
    inset = 0.45
    log.static(
        "world/room/labels",
        rr.Points2D(
            [[-w + inset, 0.55 * h], [0.0, h - 0.3], [w - inset, 0.55 * h]],
            colors=[ROOM_COLOR],
            radii=0.0,
            labels=["left wall", "ceiling", "right wall"],
            show_labels=True,
        ),
    )
    log.static(
        "world/room/floor",
        rr.LineStrips2D(
            [[[-w, 0.0], [w, 0.0]]], colors=[FLOOR_COLOR], radii=0.03, labels=["floor"]
        ),
    )
    log.static(
        "world/room/base",
        rr.Points2D([dmc_dart.BASE_POSITION], colors=[ARM_COLOR], radii=0.05, labels=["arm base"]),
    )


def _boards(targets: np.ndarray, half: float) -> np.ndarray:
    """Segments (n, 2, 2) of length 2*half along the surface at each target."""
    out = np.empty((len(targets), 2, 2))
    for i, (x, z) in enumerate(targets):
        on_wall = abs(abs(x) - dmc_dart.ROOM_HALF_WIDTH) < 1e-6 and z < dmc_dart.ROOM_HEIGHT - 1e-6
        d = np.array([0.0, half]) if on_wall else np.array([half, 0.0])
        out[i] = [[x, z] - d, [x, z] + d]
    return out


def log_targets(log: ViewLog, run: PreparedRun) -> None:
    """Every task's target board (labelled), and with active selection the order picked."""
    import rerun as rr

    labels = [
        f"task {t.task_id}: ({t.target_x:+.2f}, {t.target_z:.2f}) m, "
        f"{'solved' if t.solved else 'unsolved'} after {t.updates_used} updates"
        + (
            f", chosen by active selection (expected improvement {100 * t.acquisition:.1f} cm)"
            if t.selection_rule == "active"
            else ""
        )
        for t in run.rec.tasks
    ]
    log.static(
        "world/targets",
        rr.LineStrips2D(
            _boards(run.targets, dmc_dart.SUCCESS_RADIUS),
            colors=run.task_colors,
            radii=0.04,
            labels=labels,
            show_labels=False,
        ),
    )
    if any(t.selection_rule == "active" for t in run.rec.tasks) and len(run.targets) > 1:
        # the order in which the tasks were picked (repro.learning.selection): a numbered path
        log.static(
            "world/selection_order",
            rr.Points2D(
                run.targets,
                colors=run.task_colors,
                radii=0.05,
                labels=[f"{i + 1}" for i in range(len(run.targets))],
                show_labels=True,
            ),
        )
        log.static(
            "world/selection_order/path",
            rr.LineStrips2D([run.targets], colors=[(120, 120, 120, 160)], radii=0.01),
        )


def _still_geometry(run: PreparedRun) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per rollout: the arm at release (n, 4, 2), the hand's path (n, P, 2), the flight (n, F, 2).

    Rollouts without joint samples get a placeholder pose (joint sample 0; their rows are
    left empty, nothing is drawn); the flight ends exactly at the recorded hit.
    """
    ro = run.rec.rollouts
    assert ro.joint_offsets is not None and ro.joint_samples is not None
    has = run.traj_len > 0
    start = ro.joint_offsets[:-1]
    last = np.where(has, start + run.traj_len - 1, 0)
    q = ro.joint_samples.astype(np.float64)
    if len(q) == 0:
        q = np.zeros((1, 3))
    arm = forward_kinematics(q[last])  # (n, 4, 2)
    frac = np.linspace(0.0, 1.0, HAND_PATH_POINTS)
    sel = start[:, None] + np.round(frac[None] * np.maximum(run.traj_len - 1, 0)[:, None]).astype(
        np.int64
    )
    hand = forward_kinematics(q[np.where(has[:, None], sel, 0)])[..., 3, :]  # (n, P, 2)
    flight = flight_path(ro.release_pos, ro.release_vel, run.flight_time)
    flight[:, -1] = ro.hits
    return arm, hand, flight


def log_stills(log: ViewLog, run: PreparedRun) -> None:
    """The still of every rollout on the rollout timeline, every hit point, and the finals."""
    arm, hand, flight = _still_geometry(run)
    _log_still_throws(log, run, arm, hand, flight)
    _log_still_marks(log, run)
    _log_finals(log, run, arm, hand, flight)


def _log_still_throws(
    log: ViewLog, run: PreparedRun, arm: np.ndarray, hand: np.ndarray, flight: np.ndarray
) -> None:
    """``world/throw/{arm,hand_path,flight}``: each rollout's arm, hand path and flight."""
    import rerun as rr

    ro = run.rec.rollouts
    idx = {TIMELINE_ROLLOUT: ro.rollout}
    colors = run.task_colors[run.task_row]
    has = run.traj_len > 0
    arm_rows = has.astype(int)
    log.columns(
        "world/throw/arm",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(arm[has])).partition(arm_rows),
    )
    log.static("world/throw/arm", rr.LineStrips2D.from_fields(colors=[ARM_COLOR], radii=0.03))
    log.columns(
        "world/throw/hand_path",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(hand[has])).partition(arm_rows),
    )
    log.static(
        "world/throw/hand_path",
        rr.LineStrips2D.from_fields(colors=[HAND_COLOR], radii=0.008),
    )
    log.columns(
        "world/throw/flight",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(flight), colors=colors).partition(
            np.ones(run.n_rollouts, int)
        ),
    )
    log.static("world/throw/flight", rr.LineStrips2D.from_fields(radii=0.012))


def _log_still_marks(log: ViewLog, run: PreparedRun) -> None:
    """Each rollout's hit (labelled), target, hit cross and miss segment; ``world/hits``."""
    import rerun as rr

    ro = run.rec.rollouts
    n = run.n_rollouts
    idx = {TIMELINE_ROLLOUT: ro.rollout}
    task_of, row = ro.task_id, run.task_row
    colors = run.task_colors[row]
    labels = [
        f"task {a} · update {b} · #{c} · {100 * d:.1f} cm"
        for a, b, c, d in zip(task_of, ro.update, ro.rollout, ro.distances, strict=True)
    ]
    log.columns(
        "world/throw/hit",
        idx,
        rr.Points2D.columns(positions=ro.hits, colors=colors, labels=labels).partition(
            np.ones(n, int)
        ),
    )
    log.static("world/throw/hit", rr.Points2D.from_fields(radii=0.05, show_labels=True))
    log.columns(
        "world/throw/target",
        idx,
        rr.Points2D.columns(positions=run.targets[row], colors=colors).partition(np.ones(n, int)),
    )
    log.static("world/throw/target", rr.Points2D.from_fields(radii=0.09))
    log.columns(
        "world/throw/hit_mark",
        idx,
        rr.LineStrips2D.columns(
            strips=as_strips(crosses(ro.hits)), colors=np.repeat(colors, 2, 0)
        ).partition(np.full(n, 2)),
    )
    log.static("world/throw/hit_mark", rr.LineStrips2D.from_fields(radii=0.012))
    log.columns(
        "world/throw/miss",
        idx,
        rr.LineStrips2D.columns(
            strips=as_strips(np.stack([run.targets[row], ro.hits], axis=1))
        ).partition(np.ones(n, int)),
    )
    log.static("world/throw/miss", rr.LineStrips2D.from_fields(colors=[MISS_COLOR], radii=0.01))
    # every hit point, also on the task timeline (all of a task's rollouts at its id)
    log.columns(
        "world/hits",
        {**idx, TIMELINE_TASK: task_of},
        rr.Points2D.columns(positions=ro.hits, colors=colors).partition(np.ones(n, int)),
    )
    log.static("world/hits", rr.Points2D.from_fields(radii=0.025))


def _log_finals(
    log: ViewLog, run: PreparedRun, arm: np.ndarray, hand: np.ndarray, flight: np.ndarray
) -> None:
    """Each solved task's final (solving) throw on the task timeline, at the task's id.

    The viewer opens on the task timeline at its end, so the Overview's throw view shows the
    last solved task's final throw (not the last explored rollout of the run).
    """
    import rerun as rr

    ro = run.rec.rollouts
    solved = np.flatnonzero(run.solved)
    if not len(solved):
        return
    rows = run.final_rollout[solved]
    tid = np.array([run.rec.tasks[k].task_id for k in solved], dtype=np.int64)
    idx = {TIMELINE_TASK: tid}
    colors = run.task_colors[solved]
    has = run.traj_len[rows] > 0
    log.columns(
        "world/final/arm",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(arm[rows][has])).partition(has.astype(int)),
    )
    log.static("world/final/arm", rr.LineStrips2D.from_fields(colors=[ARM_COLOR], radii=0.03))
    log.columns(
        "world/final/hand_path",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(hand[rows][has])).partition(has.astype(int)),
    )
    log.static(
        "world/final/hand_path", rr.LineStrips2D.from_fields(colors=[HAND_COLOR], radii=0.008)
    )
    ones = np.ones(len(rows), int)
    log.columns(
        "world/final/flight",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(flight[rows]), colors=colors).partition(ones),
    )
    log.static("world/final/flight", rr.LineStrips2D.from_fields(radii=0.012))
    log.columns(
        "world/final/hit_mark",
        idx,
        rr.LineStrips2D.columns(
            strips=as_strips(crosses(ro.hits[rows])), colors=np.repeat(colors, 2, 0)
        ).partition(np.full(len(rows), 2)),
    )
    log.static("world/final/hit_mark", rr.LineStrips2D.from_fields(radii=0.014))
    labels = [
        f"task {t}: final throw, #{ro.rollout[r]}, {100 * ro.distances[r]:.1f} cm"
        for t, r in zip(tid, rows, strict=True)
    ]
    log.columns(
        "world/final/target",
        idx,
        rr.Points2D.columns(positions=run.targets[solved], colors=colors, labels=labels).partition(
            ones
        ),
    )
    log.static("world/final/target", rr.Points2D.from_fields(radii=0.09, show_labels=True))
