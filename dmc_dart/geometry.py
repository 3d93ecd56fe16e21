"""Geometry of the dart domain: the room, the target surface, the ballistic flight, the model.

Pure functions and constants (numpy only, no dm_control), so that code which only needs them
(`repro.engine`, `repro predict`) does not pay for importing dm_control's suite. `dmc_dart.dart`
and `dmc_dart` re-export every name; `dmc_dart/dart.py` explains the frame and the surface
coordinate.
"""

from __future__ import annotations

import os

import numpy as np

ROOM_HALF_WIDTH = 2.0  # (metres) walls at x = -2 and x = +2.
ROOM_HEIGHT = 3.0  # (metres) floor at z = 0, ceiling at z = 3.
BASE_POSITION = (0.0, 1.5)  # (metres) the arm's base on the back wall, (x, z).
SURFACE_LENGTH = 10.0  # (metres) left wall 3 + ceiling 4 + right wall 3.
SUCCESS_RADIUS = 0.05  # (metres) the paper's minimum performance threshold.
REWARD_SCALE = 10.0  # (1/metre) reward exp(-10 d): 0.61 at 5 cm, 0.37 at 10 cm, 0.0067 at 50 cm.
_TOLERANCE = 1e-6  # (metres) how far off a surface a target may be and still be on it.


# Surfaces, as recorded in `surface` fields.
LEFT_WALL, CEILING, RIGHT_WALL, FLOOR = 0, 1, 2, 3
SURFACE_NAMES = ("left_wall", "ceiling", "right_wall", "floor")

JOINTS = ("shoulder", "elbow", "wrist")


def get_model_and_assets() -> tuple[str, dict]:
    """Returns the model XML string and its (empty) assets dictionary."""
    path = os.path.join(os.path.dirname(__file__), "dart.xml")
    with open(path) as f:
        return f.read(), {}


# Geometry of the target surface (pure functions, vectorised).


def surface_point(u) -> np.ndarray:
    """Point(s) (x, z) at arc length `u` in [0, 10] m along left wall, ceiling, right wall."""
    u = np.asarray(u, dtype=float)
    h, w = ROOM_HEIGHT, 2 * ROOM_HALF_WIDTH
    x = np.where(u < h, -ROOM_HALF_WIDTH, np.where(u < h + w, -ROOM_HALF_WIDTH + (u - h), 2.0))
    z = np.where(u < h, u, np.where(u < h + w, h, h - (u - h - w)))
    return np.stack([x, z], axis=-1)


def surface_coordinate(target) -> np.ndarray:
    """Arc length u (m) of point(s) (x, z) on the target surface; inverse of surface_point."""
    t = np.asarray(target, dtype=float)
    x, z = t[..., 0], t[..., 1]
    h, w = ROOM_HEIGHT, 2 * ROOM_HALF_WIDTH
    on_left = np.abs(x + ROOM_HALF_WIDTH) <= _TOLERANCE
    on_right = np.abs(x - ROOM_HALF_WIDTH) <= _TOLERANCE
    u_ceiling = h + (x + ROOM_HALF_WIDTH)
    u = np.where(on_left & (z < h - _TOLERANCE), z, u_ceiling)
    return np.where(on_right & (z < h - _TOLERANCE), h + w + (h - z), u)


def target_angle(target) -> np.ndarray:
    """Angle (rad) of point(s) (x, z) around the arm's base, as in the paper's figure 2.

    Measured from the horizontal pointing left, increasing clockwise as seen from the front:
    pi/2 straight above the base, pi level with it on the right wall. The cut is placed below the
    base so the angle grows monotonically along the surface from the bottom of the left wall
    (-0.64 rad) to the bottom of the right wall (3.79 rad).
    """
    t = np.asarray(target, dtype=float)
    a = np.arctan2(t[..., 1] - BASE_POSITION[1], -(t[..., 0] - BASE_POSITION[0]))
    return np.where(a < -np.pi / 2, a + 2 * np.pi, a)


def validate_target(target) -> np.ndarray:
    """Returns `target` as a float array (x, z) snapped onto its surface, or raises ValueError."""
    where = (
        "targets lie on the left wall (x = -2, 0 <= z <= 3), the ceiling (z = 3, -2 <= x <= 2) "
        "or the right wall (x = 2, 0 <= z <= 3), in metres"
    )
    try:
        t = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"target {target!r} is not a pair of numbers (x, z); {where}") from None
    if t.shape != (2,):
        raise ValueError(f"target must be a pair (x, z), got shape {t.shape}; {where}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"target {tuple(t.tolist())} is not finite; {where}")
    x, z = t
    tol = _TOLERANCE
    in_height = -tol <= z <= ROOM_HEIGHT + tol
    in_width = -ROOM_HALF_WIDTH - tol <= x <= ROOM_HALF_WIDTH + tol
    on_wall = abs(abs(x) - ROOM_HALF_WIDTH) <= tol and in_height
    on_ceiling = abs(z - ROOM_HEIGHT) <= tol and in_width
    if not (on_wall or on_ceiling):
        raise ValueError(f"target (x={x:g}, z={z:g}) is not on a target surface; {where}")
    if on_wall:
        x = np.sign(x) * ROOM_HALF_WIDTH
        z = min(max(z, 0.0), ROOM_HEIGHT)
    else:
        z = ROOM_HEIGHT
        x = min(max(x, -ROOM_HALF_WIDTH), ROOM_HALF_WIDTH)
    return np.array([x, z])


def ballistic_hit(position, velocity, gravity: float = 9.81):
    """Where drag-free darts first cross a wall, the ceiling or the floor.

    Parameters
    ----------
    position, velocity : array (..., 2)
        Release positions (x, z) inside the room and velocities (vx, vz).
    gravity : float
        Downward acceleration (m/s^2).

    Returns
    -------
    hit : array (..., 2), surface : int array (...), flight_time : array (...)
    """
    p = np.asarray(position, dtype=float)
    v = np.asarray(velocity, dtype=float)
    x0, z0, vx, vz = p[..., 0], p[..., 1], v[..., 0], v[..., 1]
    inf = np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        t_left = np.where(vx < 0, (-ROOM_HALF_WIDTH - x0) / vx, inf)
        t_right = np.where(vx > 0, (ROOM_HALF_WIDTH - x0) / vx, inf)
        disc_c = vz**2 - 2 * gravity * (ROOM_HEIGHT - z0)
        t_ceiling = np.where(
            (vz > 0) & (disc_c >= 0), (vz - np.sqrt(np.maximum(disc_c, 0))) / gravity, inf
        )
        t_floor = (vz + np.sqrt(vz**2 + 2 * gravity * z0)) / gravity
    times = np.stack([t_left, t_ceiling, t_right, t_floor], axis=-1)
    surface = np.argmin(times, axis=-1)
    t = np.take_along_axis(times, surface[..., None], axis=-1)[..., 0]
    hit = np.stack([x0 + vx * t, z0 + vz * t - 0.5 * gravity * t**2], axis=-1)
    # Snap the coordinate that defines the surface exactly onto it.
    hit[..., 0] = np.where(surface == LEFT_WALL, -ROOM_HALF_WIDTH, hit[..., 0])
    hit[..., 0] = np.where(surface == RIGHT_WALL, ROOM_HALF_WIDTH, hit[..., 0])
    hit[..., 1] = np.where(surface == CEILING, ROOM_HEIGHT, hit[..., 1])
    hit[..., 1] = np.where(surface == FLOOR, 0.0, hit[..., 1])
    return hit, surface, t


def segment_exit(a, b):
    """First crossing of the room's boundary on the segment a -> b (both (x, z)), or None.

    Returns (point, surface, fraction along the segment) for the earliest surface crossed.
    """
    a = np.asarray(a, dtype=float)
    d = np.asarray(b, dtype=float) - a
    best = None
    planes = (
        (LEFT_WALL, 0, -ROOM_HALF_WIDTH),
        (CEILING, 1, ROOM_HEIGHT),
        (RIGHT_WALL, 0, ROOM_HALF_WIDTH),
        (FLOOR, 1, 0.0),
    )
    for surface, axis, level in planes:
        if d[axis] == 0:
            continue
        f = (level - a[axis]) / d[axis]
        outward = d[axis] > 0 if surface in (CEILING, RIGHT_WALL) else d[axis] < 0
        if outward and 0.0 <= f <= 1.0 and (best is None or f < best[2]):
            point = a + f * d
            point[axis] = level
            best = (point, surface, f)
    return best


# ----------------------------------------------------------------------------------------------
