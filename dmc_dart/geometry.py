"""Geometry and physics of the dart domain in closed form: the one place for each of these facts.

Pure functions and constants (numpy only, no dm_control), so that code which only needs them
(`repro.learning.engine`, `repro predict`, the figures and the Rerun view) does not pay for
importing
dm_control's suite. `dmc_dart.dart` (the dm_control task) and `dmc_dart` re-export the names;
`dmc_dart/dart.py` explains the frame and the surface coordinate. The numbers come from the MJCF
(``dart.xml``) wherever it defines them (gravity, the arm's base and link lengths), so a changed
model cannot leave a re-typed copy behind.

Reward
    ``reward(d) = exp(-REWARD_SCALE * d)`` for a dart landing ``d`` metres from the target: the
    dm_control task's reward and the fast engine's return.

Arm
    Joint angles are 0 with the arm hanging down; the hinge axes point along -y, so with the
    cumulative angle ``phi_i = q_1 + .. + q_i`` link ``i`` of length ``L_i`` points along
    ``(sin phi_i, -cos phi_i)`` in (x, z).

Flight
    After release the dart flies drag-free: ``p(t) = p0 + v0 t - (0, g t^2 / 2)``.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

ROOM_HALF_WIDTH = 2.0  # (metres) walls at x = -2 and x = +2.
ROOM_HEIGHT = 3.0  # (metres) floor at z = 0, ceiling at z = 3.
BASE_POSITION = (0.0, 1.5)  # (metres) the arm's base on the back wall, (x, z).
SURFACE_LENGTH = 10.0  # (metres) left wall 3 + ceiling 4 + right wall 3.
SUCCESS_RADIUS = 0.05  # (metres) the paper's minimum performance threshold.
REWARD_SCALE = 10.0  # (1/metre) reward exp(-10 d): 0.61 at 5 cm, 0.37 at 10 cm, 0.0067 at 50 cm.
SURFACE_TOLERANCE = 1e-6  # (metres) how far off a surface a target may be and still be on it.


# Surfaces, as recorded in `surface` fields.
LEFT_WALL, CEILING, RIGHT_WALL, FLOOR = 0, 1, 2, 3
SURFACE_NAMES = ("left_wall", "ceiling", "right_wall", "floor")

JOINTS = ("shoulder", "elbow", "wrist")


_XML_PATH = os.path.join(os.path.dirname(__file__), "dart.xml")


def model_xml() -> str:
    """The domain's MJCF, as text."""
    with open(_XML_PATH) as f:
        return f.read()


def gravity_of(xml: str) -> float:
    """Downward acceleration (m/s^2) of an MJCF's ``<option gravity="gx gy gz">`` (MuJoCo's
    default 9.81 when absent); only gravity along -z is a valid dart domain."""
    option = ET.fromstring(xml).find("option")
    text = option.get("gravity") if option is not None else None
    g = np.array([0.0, 0.0, -9.81] if text is None else [float(v) for v in text.split()])
    if g.shape != (3,) or g[0] != 0.0 or g[1] != 0.0 or g[2] >= 0.0:
        raise ValueError(f"the dart domain needs gravity along -z, the MJCF gives {text!r}")
    return float(-g[2])


GRAVITY = gravity_of(model_xml())
"""(m/s^2) the MJCF's gravity, the one the dm_control task, the engine and the drawings use."""


def reward(distance: Any) -> Any:
    """The episode's return for landing ``distance`` metres from the target, in (0, 1]."""
    return np.exp(-REWARD_SCALE * distance)


def get_model_and_assets() -> tuple[str, dict]:
    """Returns the model XML string and its (empty) assets dictionary."""
    return model_xml(), {}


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
    on_left = np.abs(x + ROOM_HALF_WIDTH) <= SURFACE_TOLERANCE
    on_right = np.abs(x - ROOM_HALF_WIDTH) <= SURFACE_TOLERANCE
    u_ceiling = h + (x + ROOM_HALF_WIDTH)
    u = np.where(on_left & (z < h - SURFACE_TOLERANCE), z, u_ceiling)
    return np.where(on_right & (z < h - SURFACE_TOLERANCE), h + w + (h - z), u)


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
    tol = SURFACE_TOLERANCE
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


def ballistic_hit(position, velocity, gravity: float = GRAVITY):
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


def flight_path(
    release_pos: Any,
    release_vel: Any,
    flight_time: Any,
    n_points: int = 16,
    gravity: float = GRAVITY,
) -> np.ndarray:
    """Points of drag-free flights from release until ``flight_time``.

    Parameters
    ----------
    release_pos, release_vel : arrays of shape (n, 2)
        Position (m) and velocity (m/s) at release, (x, z).
    flight_time : array of shape (n,) or (n, k)
        Flight duration (s) of each dart, or ``k`` end times per dart.
    n_points : int
        Samples per flight, evenly spaced in time from release to the end time.

    Returns
    -------
    array of shape (n, n_points, 2), or (n, k, n_points, 2) for 2-D ``flight_time``
    """
    p = np.asarray(release_pos, dtype=np.float64)
    v = np.asarray(release_vel, dtype=np.float64)
    t_end = np.asarray(flight_time, dtype=np.float64)
    s = np.linspace(0.0, 1.0, n_points)
    extra = t_end.ndim - 1
    shape = p.shape[:1] + (1,) * extra
    t = t_end[..., None] * s  # (n[, k], n_points)
    px = p[:, 0].reshape(shape + (1,)) + v[:, 0].reshape(shape + (1,)) * t
    pz = p[:, 1].reshape(shape + (1,)) + v[:, 1].reshape(shape + (1,)) * t - 0.5 * gravity * t**2
    return np.stack([px, pz], axis=-1)


@dataclass(frozen=True)
class ArmGeometry:
    """The arm as an MJCF defines it: base position and link lengths in the x-z plane."""

    base: tuple[float, float]
    """(x, z) of the shoulder joint (m)."""
    lengths: tuple[float, float, float]
    """Lengths (m) of link 1 (shoulder to elbow), link 2 (elbow to wrist), link 3 (to the hand)."""


def arm_geometry(model: Any = None) -> ArmGeometry:
    """Base and link lengths of a compiled model, an MJCF text, or (None) the domain's MJCF.

    Links hang along -z in the zero pose, so link 2's body offset is link 1's length, link 3's
    offset link 2's, the hand site's link 3's.
    """
    if model is None:
        return _domain_geometry()
    if isinstance(model, str):
        return _geometry_of_xml(model)
    base = model.body("base").pos[[0, 2]] + model.body("link1").pos[[0, 2]]
    l1, l2, l3 = (
        -model.body("link2").pos[2],
        -model.body("link3").pos[2],
        -model.site("hand").pos[2],
    )
    return ArmGeometry(
        base=(float(base[0]), float(base[1])), lengths=(float(l1), float(l2), float(l3))
    )


@functools.lru_cache(maxsize=8)
def _geometry_of_xml(xml: str) -> ArmGeometry:
    import mujoco

    return arm_geometry(mujoco.MjModel.from_xml_string(xml))


def _domain_geometry() -> ArmGeometry:
    return _geometry_of_xml(model_xml())


def hand_state(
    qpos_arm: np.ndarray, qvel_arm: np.ndarray, geometry: ArmGeometry | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Hand positions (B, 2) and velocities (B, 2) from arm angles and velocities (B, 3).

    Planar forward kinematics in closed form, vectorised over the batch (see the module
    docstring). The sums are written out, not a matrix product whose rounding may depend on the
    batch size: one rollout's result must not depend on the other rollouts of its batch.
    """
    geo = geometry or _domain_geometry()
    lengths = np.asarray(geo.lengths)
    phi = np.cumsum(qpos_arm, axis=1)
    dphi = np.cumsum(qvel_arm, axis=1)
    s, c = np.sin(phi) * lengths, np.cos(phi) * lengths
    pos = np.stack(
        [
            geo.base[0] + s[:, 0] + s[:, 1] + s[:, 2],
            geo.base[1] - c[:, 0] - c[:, 1] - c[:, 2],
        ],
        axis=1,
    )
    vc, vs = c * dphi, s * dphi
    vel = np.stack([vc[:, 0] + vc[:, 1] + vc[:, 2], vs[:, 0] + vs[:, 1] + vs[:, 2]], axis=1)
    return pos, vel


def forward_kinematics(q: Any, geometry: ArmGeometry | None = None) -> np.ndarray:
    """Positions of the shoulder, elbow, wrist and hand for joint angles ``q``.

    Parameters
    ----------
    q : array of shape (..., 3)
        Joint angles (q1, q2, q3) in radians.
    geometry : ArmGeometry, optional
        Base and link lengths; default the domain's (`arm_geometry`).

    Returns
    -------
    array of shape (..., 4, 2)
        (x, z) of shoulder (the base), elbow, wrist and hand, in metres.
    """
    geo = geometry or _domain_geometry()
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (3,):
        raise ValueError(f"joint angles must have shape (..., 3), got {q.shape}")
    phi = np.cumsum(q, axis=-1)
    steps = np.stack([np.sin(phi), -np.cos(phi)], axis=-1) * np.asarray(geo.lengths)[:, None]
    out = np.empty(q.shape[:-1] + (4, 2))
    out[..., 0, :] = geo.base
    out[..., 1:, :] = np.asarray(geo.base) + np.cumsum(steps, axis=-2)
    return out


def flight_distance(
    target: Any, release_pos: Any, release_vel: Any, flight_time: Any
) -> np.ndarray:
    """Closest approach (m) of drag-free flights to a point `target` (x, z) anywhere in the room.

    The flight ``p(t) = p0 + v t - (0, g t^2 / 2)`` for ``0 <= t <= flight_time`` (release to
    the hit): the squared distance to the target is a quartic in t, so its minimum lies at an
    end of the flight or at a real root of the cubic ``d/dt |p(t) - target|^2 / 2 = 0``,
    ``(g^2/2) t^3 - (3/2) g v_z t^2 + (|v|^2 - g d_z) t + d . v = 0`` with ``d = p0 - target``.
    Arrays of shape (n, 2), (n, 2), (n,); returns (n,).
    """
    q = np.asarray(target, dtype=float)
    p = np.asarray(release_pos, dtype=float)
    v = np.asarray(release_vel, dtype=float)
    t_end = np.asarray(flight_time, dtype=float)
    g = GRAVITY
    d = p - q
    coeffs = np.stack(
        [
            np.full(t_end.shape, 0.5 * g * g),
            -1.5 * g * v[:, 1],
            np.sum(v * v, axis=1) - g * d[:, 1],
            np.sum(d * v, axis=1),
        ],
        axis=1,
    )
    companion = np.zeros((len(t_end), 3, 3))  # roots of the monic cubic: its companion's eigvals
    companion[:, 0, :] = -coeffs[:, 1:] / coeffs[:, :1]
    companion[:, 1, 0] = companion[:, 2, 1] = 1.0
    roots = np.linalg.eigvals(companion)
    real = np.where(np.abs(roots.imag) <= 1e-9 * (1 + np.abs(roots.real)), roots.real, 0.0)
    times = np.concatenate([np.clip(real, 0.0, t_end[:, None]), np.stack([0 * t_end, t_end], 1)], 1)
    x = p[:, :1] + v[:, :1] * times - q[0]
    z = p[:, 1:] + v[:, 1:] * times - 0.5 * g * times**2 - q[1]
    return np.sqrt(np.min(x * x + z * z, axis=1))
