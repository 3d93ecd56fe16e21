"""The dart domain's geometry and physics in closed form: the one place for each of these facts.

Everything that draws or simulates the domain outside MuJoCo reads it from here: the fast
engine (`repro.learning.engine`), the dm_control task's reward (`dmc_dart.dart.Throw`), the
report's figure 4 and the Rerun view. The numbers come from the MJCF (``dart.xml``) wherever it
defines them (gravity, the arm's base and link lengths), so a changed model cannot leave a
re-typed copy behind.

Room and surfaces
    x in [-2, 2] m, z in [0, 3] m; the targets lie on the left wall, the ceiling and the right
    wall (arc length u in [0, 10] m), the floor is no target.

Reward
    ``reward(d) = exp(-REWARD_SCALE * d)`` for a dart landing ``d`` metres from the target.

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

__all__ = [
    "BASE_POSITION",
    "CEILING",
    "FLOOR",
    "GRAVITY",
    "LEFT_WALL",
    "REWARD_SCALE",
    "RIGHT_WALL",
    "ROOM_HALF_WIDTH",
    "ROOM_HEIGHT",
    "SUCCESS_RADIUS",
    "SURFACE_LENGTH",
    "SURFACE_NAMES",
    "ArmGeometry",
    "arm_geometry",
    "ballistic_hit",
    "flight_path",
    "forward_kinematics",
    "gravity_of",
    "hand_state",
    "model_xml",
    "reward",
]

ROOM_HALF_WIDTH = 2.0  # (metres) walls at x = -2 and x = +2.
ROOM_HEIGHT = 3.0  # (metres) floor at z = 0, ceiling at z = 3.
BASE_POSITION = (0.0, 1.5)  # (metres) the arm's base on the back wall, (x, z).
SURFACE_LENGTH = 10.0  # (metres) left wall 3 + ceiling 4 + right wall 3.
SUCCESS_RADIUS = 0.05  # (metres) the paper's minimum performance threshold.
REWARD_SCALE = 10.0  # (1/metre) reward exp(-10 d): 0.61 at 5 cm, 0.37 at 10 cm, 0.0067 at 50 cm.

# Surfaces, as recorded in `surface` fields.
LEFT_WALL, CEILING, RIGHT_WALL, FLOOR = 0, 1, 2, 3
SURFACE_NAMES = ("left_wall", "ceiling", "right_wall", "floor")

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
