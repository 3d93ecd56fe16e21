"""The replay film: throws animated one after another on the ``replay_time`` timeline.

A film is a list of `_Throw` (joint samples up to release, release state, flight, hit, target,
colour, label): the recorded rollouts `select_animated` picked (`recorded_throws`) and the
skill sweep's predicted throws (`sweep_throws`). `_film_frames` turns them into frames (pure
arrays: each throw gets its own time slot, the swing at most 50 frames a second of simulated
time, the flight to the hit, a short hold), `log_film` logs them under ``ROOT/replay/``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dmc_dart.geometry import flight_path, forward_kinematics
from repro.present.view.data import PreparedRun
from repro.present.view.log import ViewLog, as_strips
from repro.present.view.style import (
    ARM_COLOR,
    COMET_POINTS,
    DART_COLOR,
    FLIGHT_POINTS,
    FPS,
    HAND_COLOR,
    HOLD,
    TIMELINE_REPLAY,
    chart_color,
)
from repro.skill.analysis import SkillSweep


@dataclass
class _Throw:
    """One throw of the film: joint samples, release state, flight and labels."""

    q: np.ndarray  # (T, 3)
    traj_dt: float
    release_pos: np.ndarray
    release_vel: np.ndarray
    flight_time: float
    hit: np.ndarray
    target: np.ndarray
    color: tuple[int, int, int]
    label: str


@dataclass
class _Frames:
    """Every frame of a film, and each throw's time slot (times in ns on replay_time)."""

    times: np.ndarray  # (N,)
    arm: np.ndarray  # (N, 4, 2); NaN rows: no arm to draw (a throw without joint samples)
    dart: np.ndarray  # (N, 2)
    trail: np.ndarray  # (N, P, 2): the flight so far (flight frames only)
    trail_on: np.ndarray  # (N,) bool: a flight frame
    comet: np.ndarray  # (N, C, 2): the hand's recent path (swing frames only)
    slot_start: np.ndarray  # (n_throws,)
    hit_time: np.ndarray  # (n_throws,): the landing frame of each throw
    end: int  # where the next film may start


def _throw_frames(th: _Throw, t: int) -> dict[str, np.ndarray]:
    """The frames of one throw starting at ``t`` ns: the swing, then the flight to the hit."""
    frame_dt = 1.0 / FPS
    T = len(th.q)
    if T:
        step = max(1, int(round(frame_dt / th.traj_dt))) if th.traj_dt > 0 else 1
        keep = np.unique(np.append(np.arange(0, T, step), T - 1))
        pts = forward_kinematics(th.q[keep])  # (S, 4, 2)
        swing_t = keep * th.traj_dt
        release_t = (T - 1) * th.traj_dt
    else:
        pts = np.zeros((0, 4, 2))
        swing_t = np.zeros(0)
        release_t = 0.0
    n_fl = max(1, int(math.ceil(th.flight_time / frame_dt)))
    fl_t = np.minimum(np.arange(1, n_fl + 1) * frame_dt, th.flight_time)
    path = flight_path(th.release_pos[None], th.release_vel[None], fl_t[None])[0]  # (F,P,2)
    path[-1, -1] = th.hit
    rel_arm = pts[-1] if len(pts) else np.full((4, 2), np.nan)
    S, F = len(pts), n_fl
    comet = np.zeros((S + F, COMET_POINTS, 2))
    for j in range(S):
        k = np.arange(j - COMET_POINTS + 1, j + 1).clip(0)
        comet[j] = pts[k, 3]
    return {
        "times": t + np.round(np.concatenate([swing_t, release_t + fl_t]) * 1e9).astype(np.int64),
        "arm": np.concatenate([pts, np.repeat(rel_arm[None], F, axis=0)])
        if S
        else np.full((F, 4, 2), np.nan),
        "dart": np.concatenate([pts[:, 3] if S else np.zeros((0, 2)), path[:, -1]]),
        "trail": np.concatenate([np.zeros((S, FLIGHT_POINTS, 2)), path]),
        "trail_on": np.concatenate([np.zeros(S, bool), np.ones(F, bool)]),
        "comet": comet,
    }


def _film_frames(throws: Sequence[_Throw], t0_ns: int) -> _Frames:
    """All throws' frames, one time slot after another from ``t0_ns`` (``throws`` not empty)."""
    parts: list[dict[str, np.ndarray]] = []
    slot_start, hit_time = [], []
    t = t0_ns
    for th in throws:
        parts.append(_throw_frames(th, t))
        slot_start.append(t)
        hit_time.append(int(parts[-1]["times"][-1]))
        t = hit_time[-1] + int(HOLD * 1e9)

    def joined(key: str) -> np.ndarray:
        return np.concatenate([p[key] for p in parts])

    return _Frames(
        times=joined("times"),
        arm=joined("arm"),
        dart=joined("dart"),
        trail=joined("trail"),
        trail_on=joined("trail_on"),
        comet=joined("comet"),
        slot_start=np.asarray(slot_start, dtype=np.int64),
        hit_time=np.asarray(hit_time, dtype=np.int64),
        end=t,
    )


def log_film(log: ViewLog, root: str, throws: Sequence[_Throw], t0_ns: int) -> tuple[int, int]:
    """Animate ``throws`` one after another on replay_time from ``t0_ns``.

    Returns (frames written, end time in ns).
    """
    if not throws:
        return 0, t0_ns
    frames = _film_frames(throws, t0_ns)
    _log_motion(log, root, frames)
    _log_slots(log, root, throws, frames)
    return len(frames.times), frames.end


def _log_motion(log: ViewLog, root: str, fr: _Frames) -> None:
    """``ROOT/replay/{arm,dart,trail,hand_trail}``: what moves, frame by frame."""
    import rerun as rr

    ok = ~np.isnan(fr.arm[:, 0, 0])
    n_frames = len(fr.times)
    idx = {TIMELINE_REPLAY: fr.times}
    log.columns(
        f"{root}/replay/arm",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(fr.arm[ok])).partition(ok.astype(int)),
    )
    log.static(f"{root}/replay/arm", rr.LineStrips2D.from_fields(colors=[ARM_COLOR], radii=0.035))
    log.columns(
        f"{root}/replay/dart",
        idx,
        rr.Points2D.columns(positions=fr.dart).partition(np.ones(n_frames, int)),
    )
    log.static(f"{root}/replay/dart", rr.Points2D.from_fields(colors=[DART_COLOR], radii=0.04))
    on = fr.trail_on
    log.columns(
        f"{root}/replay/trail",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(fr.trail[on])).partition(on.astype(int)),
    )
    log.static(
        f"{root}/replay/trail", rr.LineStrips2D.from_fields(colors=[(255, 215, 90)], radii=0.012)
    )
    comet_on = ~on
    log.columns(
        f"{root}/replay/hand_trail",
        idx,
        rr.LineStrips2D.columns(strips=as_strips(fr.comet[comet_on])).partition(
            comet_on.astype(int)
        ),
    )
    log.static(
        f"{root}/replay/hand_trail",
        rr.LineStrips2D.from_fields(colors=[HAND_COLOR], radii=0.01),
    )


def _log_slots(log: ViewLog, root: str, throws: Sequence[_Throw], fr: _Frames) -> None:
    """Per slot: the target with a label (at the start), the hit (cleared at the start, set at
    the landing frame)."""
    import rerun as rr

    starts = fr.slot_start
    colors = np.array([th.color for th in throws], dtype=np.uint8)
    log.columns(
        f"{root}/replay/target",
        {TIMELINE_REPLAY: starts},
        rr.Points2D.columns(
            positions=np.array([th.target for th in throws]),
            colors=colors,
            labels=[th.label for th in throws],
        ).partition(np.ones(len(throws), int)),
    )
    log.static(f"{root}/replay/target", rr.Points2D.from_fields(radii=0.09, show_labels=True))
    hit_t = np.empty(2 * len(throws), dtype=np.int64)
    hit_t[0::2], hit_t[1::2] = starts, fr.hit_time
    hit_n = np.tile([0, 1], len(throws))
    log.columns(
        f"{root}/replay/hit",
        {TIMELINE_REPLAY: hit_t},
        rr.Points2D.columns(
            positions=np.array([th.hit for th in throws]),
            colors=colors,
        ).partition(hit_n),
    )
    log.static(f"{root}/replay/hit", rr.Points2D.from_fields(radii=0.06))


def recorded_throws(run: PreparedRun, rows: np.ndarray) -> list[_Throw]:
    """The recorded rollouts ``rows`` as film throws, labelled with task, update and kind."""
    ro = run.rec.rollouts
    finals = set(run.final_rollout.tolist())
    out = []
    for i in rows.tolist():
        k = int(run.task_row[i])
        kind = "final policy" if i in finals else "mean policy" if ro.index[i] == 0 else "explored"
        out.append(
            _Throw(
                q=ro.joint_traj(i).astype(np.float64),
                traj_dt=float(ro.traj_dt[i]),
                release_pos=ro.release_pos[i],
                release_vel=ro.release_vel[i],
                flight_time=float(run.flight_time[i]),
                hit=ro.hits[i],
                target=run.targets[k],
                color=tuple(int(c) for c in run.task_colors[k]),  # type: ignore[arg-type]
                label=f"task {ro.task_id[i]} · update {ro.update[i]} · #{ro.rollout[i]} ({kind}) · "
                f"{100 * ro.distances[i]:.1f} cm",
            )
        )
    return out


def sweep_throws(sweep: SkillSweep) -> list[_Throw]:
    """The skill sweep's predicted throws as film throws, coloured by chart."""
    out = []
    for j in range(len(sweep.u)):
        out.append(
            _Throw(
                q=sweep.joint_traj[j],
                traj_dt=sweep.traj_dt,
                release_pos=sweep.release_pos[j],
                release_vel=sweep.release_vel[j],
                flight_time=float(sweep.flight_time[j]),
                hit=sweep.hits[j],
                target=sweep.targets[j],
                color=chart_color(int(sweep.charts[j])),
                label=f"skill: u = {sweep.u[j]:.2f} m, chart {sweep.charts[j]} · "
                f"{100 * sweep.distances[j]:.1f} cm",
            )
        )
    return out
