"""Dart throwing domain (da Silva, Konidaris & Barto, ICML 2012, section 4), dm_control style.

A planar three-link arm hangs from the back wall at the centre of a room 4 m wide and 3 m high.
Only the second joint has a motor; the first and third joints are passive. The end of the third
link holds a dart that is released on command. The task's parameter is the target, a point on
the left wall, the ceiling or the right wall (10 m of surface in all; the floor is no target).

Frame and surface coordinate
    The arm moves in the world x-z plane, x in [-2, 2] m (x = 0 at the centre), z in [0, 3] m
    (z = 0 at the floor); the base is at (0, 1.5). The target surface has a natural 1-D
    coordinate, its arc length u in [0, 10] m: 0..3 the left wall going up, 3..7 the ceiling
    from left to right, 7..10 the right wall going down (`surface_point`, `surface_coordinate`).

Action (3 numbers, one per control step of 2 ms)
    ``[q_des, qd_des, release]``: the desired angle (rad) and angular velocity (rad/s) of joint 2,
    tracked by the PD actuator (``ctrl = q_des + (kv / kp) qd_des``, see dart.xml), and a release
    command: the first step with ``release >= 0.5`` lets go of the dart, at the state the step
    starts from.

Observation
    ``state`` (7): the paper's state, 3 joint angles, 3 joint velocities and 1.0 while the dart is
    held (0.0 after release); ``target`` (2): the target (x, z); ``dart`` (2): the dart's (x, z).

Reward and termination
    ``exp(-REWARD_SCALE * d)`` on the step the dart hits a wall, the ceiling or the floor, d the
    distance (m) from the hit point to the target; 0 before. The episode ends at the hit.

Flight
    After release the dart is a free body under gravity alone (no drag, no contacts). MuJoCo's
    semi-implicit Euler step advances position with the updated velocity, which on a parabola
    lags by g t dt / 2 (about 1 cm after 1 s); the release therefore starts the dart with the
    half-step velocity ``v - g dt / 2`` (a leapfrog start), which puts every simulated position
    exactly on the drag-free parabola. The hit point is found by interpolating the last two
    positions at the crossing of the surface (error below g dt^2 / 8 = 5 micrometres).
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs

from dmc_dart import geometry
from dmc_dart.geometry import (
    BASE_POSITION,
    CEILING,
    FLOOR,
    JOINTS,
    LEFT_WALL,
    REWARD_SCALE,
    RIGHT_WALL,
    ROOM_HALF_WIDTH,
    ROOM_HEIGHT,
    SUCCESS_RADIUS,
    SURFACE_LENGTH,
    SURFACE_NAMES,
    SURFACE_TOLERANCE,
    ballistic_hit,
    get_model_and_assets,
    segment_exit,
    surface_coordinate,
    surface_point,
    target_angle,
    validate_target,
)
from dmc_dart.variants import DEFAULT_VARIANT, get_variant, release_deadline_step

__all__ = [  # the geometry names are re-exported: dart.X keeps working
    "BASE_POSITION",
    "CEILING",
    "FLOOR",
    "JOINTS",
    "LEFT_WALL",
    "Physics",
    "REWARD_SCALE",
    "RIGHT_WALL",
    "ROOM_HALF_WIDTH",
    "ROOM_HEIGHT",
    "SUCCESS_RADIUS",
    "SUITE",
    "SURFACE_LENGTH",
    "SURFACE_NAMES",
    "Throw",
    "ballistic_hit",
    "get_model_and_assets",
    "segment_exit",
    "surface_coordinate",
    "surface_point",
    "target_angle",
    "throw",
    "validate_target",
]

_DEFAULT_TIME_LIMIT = 5.0  # (seconds) release happens by 2 s, the longest flight takes < 2 s.
_CONTROL_TIMESTEP = 0.002  # (seconds) one control step per physics step.

# Layout of MjData.userdata (see dart.xml).
_RELEASED, _HIT, _HIT_X, _HIT_Z, _SURFACE, _RELEASE_TIME, _PREV_X, _PREV_Z = range(8)

SUITE = containers.TaggedTasks()


@SUITE.add("benchmarking")
def throw(
    target=None,
    time_limit=_DEFAULT_TIME_LIMIT,
    random=None,
    environment_kwargs=None,
    variant=DEFAULT_VARIANT,
) -> control.Environment:
    """Returns the Throw task: hit `target` (x, z), or a uniformly drawn one when None, in the
    domain variant `variant` (`dmc_dart.variants`)."""
    physics = Physics.from_xml_string(*get_model_and_assets())
    task = Throw(target=target, random=random, variant=variant)
    environment_kwargs = environment_kwargs or {}
    return control.Environment(
        physics,
        task,
        time_limit=time_limit,
        control_timestep=_CONTROL_TIMESTEP,
        **environment_kwargs,
    )


class Physics(dm_mujoco.Physics):
    """Physics with named geometric queries for the dart domain."""

    def joint_angles(self) -> np.ndarray:
        """Angles (rad) of shoulder, elbow, wrist; 0 when hanging straight down."""
        return self.named.data.qpos[list(JOINTS)].copy()

    def joint_velocities(self) -> np.ndarray:
        """Angular velocities (rad/s) of shoulder, elbow, wrist."""
        return self.named.data.qvel[list(JOINTS)].copy()

    def tip_position(self) -> np.ndarray:
        """(x, z) of the hand, the end of link 3 where the dart is held."""
        return self.named.data.site_xpos["hand", ["x", "z"]].copy()

    def tip_velocity(self) -> np.ndarray:
        """(vx, vz) of the hand (from the site Jacobian and the current joint velocities)."""
        jac = np.zeros((3, self.model.nv))
        site_id = self.model.name2id("hand", "site")
        mujoco.mj_jacSite(self.model.ptr, self.data.ptr, jac, None, site_id)
        v = jac @ self.data.qvel
        return v[[0, 2]]

    def dart_position(self) -> np.ndarray:
        """(x, z) of the dart (held or flying)."""
        return self.named.data.qpos["dart"][[0, 2]].copy()

    def dart_held(self) -> bool:
        return self.data.userdata[_RELEASED] == 0

    def dart_hit(self) -> bool:
        """Whether the released dart has reached a wall, the ceiling or the floor."""
        return self.data.userdata[_HIT] == 1

    def hit_point(self) -> np.ndarray:
        """(x, z) where the dart hit; NaN while it has not."""
        if not self.dart_hit():
            return np.array([np.nan, np.nan])
        return self.data.userdata[[_HIT_X, _HIT_Z]].copy()

    def hit_surface(self) -> int:
        """Surface hit (LEFT_WALL, CEILING, RIGHT_WALL, FLOOR), or -1 while none."""
        return int(self.data.userdata[_SURFACE]) if self.dart_hit() else -1

    def release_time(self) -> float:
        """Simulated time (s) at which the dart was released; NaN while held."""
        return float(self.data.userdata[_RELEASE_TIME]) if not self.dart_held() else np.nan

    def distance_to_target(self, target) -> float:
        """Distance (m) from the hit point to `target`; NaN while the dart has not hit."""
        return float(np.linalg.norm(self.hit_point() - np.asarray(target, dtype=float)))

    def state(self) -> np.ndarray:
        """The paper's 7-D state: 3 angles, 3 angular velocities, dart held (1) or not (0)."""
        return np.concatenate(
            [self.joint_angles(), self.joint_velocities(), [1.0 if self.dart_held() else 0.0]]
        )

    def pd_gains(self) -> tuple[float, float]:
        """(kp, kv) of the joint-2 actuator, read from the model."""
        kp = float(self.named.model.actuator_gainprm["elbow_motor", 0])
        kv = float(-self.named.model.actuator_biasprm["elbow_motor", 2])
        return kp, kv

    # -- actions on the dart ------------------------------------------------------------------

    def hold_dart(self) -> None:
        """Places the (non-interacting) free dart at the hand, moving with it."""
        qpos = self.named.data.qpos["dart"]
        qpos[:3] = self.named.data.site_xpos["hand"]
        qpos[3:] = self.named.data.xquat["link3"]
        qvel = self.named.data.qvel["dart"]
        v = self.tip_velocity()
        qvel[:3] = [v[0], 0.0, v[1]]
        qvel[3:] = [0.0, -float(np.sum(self.joint_velocities())), 0.0]

    def release_dart(self) -> None:
        """Lets go of the dart at the current state (see the module docstring on the flight)."""
        self.hold_dart()
        dt = self.model.opt.timestep
        self.named.data.qvel["dart"][:3] -= 0.5 * dt * self.model.opt.gravity
        self.data.userdata[_RELEASED] = 1
        self.data.userdata[_RELEASE_TIME] = self.data.time
        self.data.userdata[[_PREV_X, _PREV_Z]] = self.dart_position()

    def track_dart(self) -> None:
        """After a step: keeps a held dart at the hand, or detects a flying dart's hit."""
        if self.dart_held():
            self.hold_dart()
            mujoco.mj_kinematics(self.model.ptr, self.data.ptr)
            return
        if self.dart_hit():
            return
        prev = self.data.userdata[[_PREV_X, _PREV_Z]].copy()
        now = self.dart_position()
        crossing = segment_exit(prev, now)
        if crossing is not None:
            point, surface, _ = crossing
            self.data.userdata[[_HIT_X, _HIT_Z]] = point
            self.data.userdata[_SURFACE] = surface
            self.data.userdata[_HIT] = 1
        self.data.userdata[[_PREV_X, _PREV_Z]] = now


class Throw(base.Task):
    """Throw the dart at a target on the walls or ceiling.

    Parameters
    ----------
    target : (x, z) or None
        The task parameter, in metres in the room's frame. None: drawn uniformly along the 10 m of
        target surface from `random` at every episode.
    random : int, np.random.RandomState or None
        The task's only source of randomness (dm_control convention).
    variant : str
        The domain variant (`dmc_dart.variants`): "default", or "reach" (the dart leaves the
        hand by the variant's release deadline whatever the release command says).
    """

    def __init__(self, target=None, random=None, variant=DEFAULT_VARIANT):
        self.variant = get_variant(variant)
        self._fixed_target = None if target is None else validate_target(target)
        self._target = self._fixed_target
        super().__init__(random=random)

    @property
    def target(self) -> np.ndarray | None:
        """The current episode's target (x, z)."""
        return None if self._target is None else self._target.copy()

    def initialize_episode(self, physics: Physics) -> None:
        if self._fixed_target is None:
            self._target = surface_point(self.random.uniform(0.0, SURFACE_LENGTH))
        else:
            self._target = self._fixed_target
        x, z = self._target
        on_wall = (
            abs(abs(x) - ROOM_HALF_WIDTH) <= SURFACE_TOLERANCE
            and z < ROOM_HEIGHT - SURFACE_TOLERANCE
        )
        # The disc's axis is its local z: normal to the wall (along x) or to the ceiling.
        quat = [np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0] if on_wall else [1.0, 0.0, 0.0, 0.0]
        physics.named.model.geom_pos["target"] = [x, 0.0, z]
        physics.named.model.geom_quat["target"] = quat
        # The arm hangs at rest (mj_resetData already zeroed qpos / qvel / userdata).
        mujoco.mj_kinematics(physics.model.ptr, physics.data.ptr)
        mujoco.mj_comPos(physics.model.ptr, physics.data.ptr)
        physics.hold_dart()
        super().initialize_episode(physics)

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        lo, hi = physics.named.model.jnt_range["elbow"]
        return specs.BoundedArray(
            shape=(3,),
            dtype=float,
            minimum=[lo, -100.0, 0.0],
            maximum=[hi, 100.0, 1.0],
            name="q_des,qd_des,release",
        )

    def before_step(self, action, physics: Physics) -> None:
        q_des, qd_des, release = np.asarray(action, dtype=float)
        kp, kv = physics.pd_gains()
        physics.set_control([q_des + (kv / kp) * qd_des])
        if (release >= 0.5 or self._past_deadline(physics)) and physics.dart_held():
            physics.release_dart()

    def _past_deadline(self, physics: Physics) -> bool:
        """Whether this step starts at or after the variant's release deadline."""
        dt = physics.model.opt.timestep
        deadline = release_deadline_step(self.variant, dt)
        return deadline is not None and round(physics.data.time / dt) >= deadline

    def after_step(self, physics: Physics) -> None:
        physics.track_dart()

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        obs = collections.OrderedDict()
        obs["state"] = physics.state()
        obs["target"] = self._target.copy()
        obs["dart"] = physics.dart_position()
        return obs

    def get_reward(self, physics: Physics) -> float:
        if not physics.dart_hit():
            return 0.0
        return float(geometry.reward(physics.distance_to_target(self._target)))

    def get_termination(self, physics: Physics):
        if physics.dart_hit():
            return 0.0
        return None
