"""Fast batched rollouts of the dart domain: MuJoCo at C speed up to release, analytic flight.

A rollout of policy theta on target tau:

1. the DMP (closed form, whole batch at once) gives joint 2's desired angle q_d and velocity
   qd_d on the 2 ms grid, and the release step r (first step with phase s <= lambda);
2. the PD actuator's input sequence ``ctrl_i = q_d[i] + (kv / kp) qd_d[i]`` is open-loop (it
   depends on the policy only), so `mujoco.rollout` integrates each rollout in C, with the same
   MJCF (dmc_dart/dart.xml, less the non-interacting free dart), integrator and time step as the
   dm_control task, for exactly its own r steps (so a rollout's result does not depend on the
   rest of its batch), on `nthread` worker threads;
3. at step r the hand's position and velocity are the dart's release state; the drag-free
   flight to the first wall, ceiling or floor crossing is solved in closed form
   (`dmc_dart.ballistic_hit`).

This is the same physics as driving ``dmc_dart.load("throw")`` step by step with actions
``[q_d[i], qd_d[i], i >= r]`` (tests/test_engine.py checks the hit points agree), without the
per-step Python overhead and without simulating the flight.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

import dmc_dart
from dmc_dart import geometry
from dmc_dart.geometry import JOINTS
from dmc_dart.variants import DEFAULT_VARIANT, Variant, get_variant, release_deadline_step
from repro.learning.dmp import DMP, DMPConfig


@dataclass
class RolloutResult:
    """Outcome of a batch of B rollouts on one target (arrays with leading dimension B)."""

    hits: np.ndarray
    """(B, 2) where the dart hit, (x, z) in metres."""
    surfaces: np.ndarray
    """(B,) surface hit: 0 left wall, 1 ceiling, 2 right wall, 3 floor."""
    distances: np.ndarray
    """(B,) distance (m) from the hit point to the target."""
    returns: np.ndarray
    """(B,) episode return exp(-REWARD_SCALE * distance), in (0, 1]."""
    release_steps: np.ndarray
    """(B,) control step at which the dart was released."""
    release_times: np.ndarray
    """(B,) release time (s)."""
    release_pos: np.ndarray
    """(B, 2) dart position at release."""
    release_vel: np.ndarray
    """(B, 2) dart velocity at release."""
    flight_times: np.ndarray
    """(B,) time (s) from release to the hit."""
    joint_traj: list[np.ndarray] | None = None
    """Per rollout, the joint angles (T_b, 3), float32, from t = 0 to release, every `traj_dt`
    seconds (the release instant always included as the last row); None unless requested."""
    traj_dt: float = 0.0
    """Time between trajectory samples (s)."""


def fast_model() -> mujoco.MjModel:
    """dmc_dart's model without the free dart body, for simulating up to release.

    The free dart touches nothing and is not connected to the arm (see dart.xml: while held the
    task only keeps it at the hand, and the held dart's mass is a geom of link 3), so removing it
    leaves the arm's dynamics unchanged and saves its six degrees of freedom in every step.
    """
    xml, assets = dmc_dart.get_model_and_assets()
    spec = mujoco.MjSpec.from_string(xml, assets=assets)
    spec.delete(spec.body("dart"))
    return spec.compile()


def _arm_indices(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in JOINTS])
    vadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in JOINTS])
    return qadr, vadr


class Engine:
    """Batched simulator of throws (see the module docstring).

    Parameters
    ----------
    dmp_config : DMPConfig
        The movement primitive's settings.
    nthread : int or None
        Worker threads integrating the batch's rollouts (MuJoCo releases the GIL); 0 or 1 runs on
        the calling thread; None: min(2, cpu count).
    variant : str
        The domain variant (`dmc_dart.variants`), as the dm_control task's ``variant`` option:
        "reach" releases every dart by the variant's deadline.
    """

    def __init__(
        self,
        dmp_config: DMPConfig | None = None,
        nthread: int | None = None,
        variant: str | Variant = DEFAULT_VARIANT,
    ):
        self.variant = get_variant(variant)
        if nthread is None:
            nthread = min(2, os.cpu_count() or 1)
        self.dmp = DMP(dmp_config or DMPConfig())
        self.model = fast_model()
        if abs(self.model.opt.timestep - self.dmp.config.dt) > 1e-12:
            raise ValueError("the DMP's dt must equal the model's time step")
        self.nthread = nthread
        self._data = mujoco.MjData(self.model)
        # One single-threaded rollout runner per worker: each rollout is integrated for exactly
        # its own number of steps (up to its release), from the same initial state, so its
        # result does not depend on the other rollouts of the batch.
        n_workers = max(1, nthread)
        self._workers = [
            (mujoco.rollout.Rollout(nthread=0), [self.model], [mujoco.MjData(self.model)])
            for _ in range(n_workers)
        ]
        self._pool = ThreadPoolExecutor(n_workers) if n_workers > 1 else None
        mujoco.mj_resetData(self.model, self._data)
        mujoco.mj_forward(self.model, self._data)
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(self.model, self._spec)
        self._initial_state = np.empty((1, self._nstate))
        mujoco.mj_getState(self.model, self._data, self._initial_state[0], self._spec)
        self._empty_sensors = np.empty((1, self.dmp.config.max_steps, 0))
        self._qadr, self._vadr = _arm_indices(self.model)
        self._qoff = 1  # FULLPHYSICS state layout: time, qpos, qvel, ...
        self._voff = 1 + self.model.nq
        cols = self._qoff + self._qadr
        contiguous = np.array_equal(cols, np.arange(cols[0], cols[0] + cols.size))
        # the arm's angles in a state row: a slice (a view, no copy) when they are adjacent
        self._qcols = slice(int(cols[0]), int(cols[-1]) + 1) if contiguous else cols
        self._site = self.model.site("hand").id
        act = self.model.actuator("elbow_motor")
        kp, kv = float(act.gainprm[0]), float(-act.biasprm[2])
        self._kv_over_kp = kv / kp
        self._jac = np.zeros((3, self.model.nv))
        self.gravity = float(-self.model.opt.gravity[2])
        if self.gravity != geometry.GRAVITY:
            raise ValueError("the model's gravity differs from dmc_dart.geometry.GRAVITY")
        self._geometry = geometry.arm_geometry(self.model)
        self._check_kinematics()

    def _check_kinematics(self) -> None:
        rng = np.random.default_rng(0)
        q = rng.uniform(-2.5, 2.5, (8, 3))
        qd = rng.uniform(-20, 20, (8, 3))
        pos, vel = self.hand_state(q, qd)
        for b in range(q.shape[0]):
            p_ref, v_ref = self.mujoco_hand_state(q[b], qd[b])
            if not (
                np.allclose(pos[b], p_ref, atol=1e-9) and np.allclose(vel[b], v_ref, atol=1e-8)
            ):
                raise RuntimeError("closed-form hand kinematics disagree with the MJCF")

    def close(self) -> None:
        """Stops the rollout workers."""
        for runner, _, _ in self._workers:
            runner.close()
        if self._pool is not None:
            self._pool.shutdown()

    def _integrate(self, worker: int, ctrl: np.ndarray, r: np.ndarray, rows, states) -> None:
        runner, models, datas = self._workers[worker]
        for b in rows:
            n = int(r[b])
            if n == 0:
                continue
            runner.rollout(
                models,
                datas,
                self._initial_state,
                ctrl[b : b + 1, :n, None],
                nstep=n,
                skip_checks=True,
                state=states[b : b + 1, :n],
                sensordata=self._empty_sensors[:, :n],
            )

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def hand_state(self, qpos_arm: np.ndarray, qvel_arm: np.ndarray):
        """Hand positions (B, 2) and velocities (B, 2) from arm angles and velocities (B, 3).

        `dmc_dart.geometry.hand_state` on this model's base and link lengths; `__init__` checks
        it against MuJoCo's own kinematics (`mujoco_hand_state`), so a changed MJCF cannot
        silently break it.
        """
        return geometry.hand_state(qpos_arm, qvel_arm, self._geometry)

    def mujoco_hand_state(self, qpos_arm: np.ndarray, qvel_arm: np.ndarray):
        """Reference for `hand_state`: one state through mj_kinematics and mj_jacSite."""
        d = self._data
        d.qpos[:] = self.model.qpos0
        d.qvel[:] = 0.0
        d.qpos[self._qadr] = qpos_arm
        d.qvel[self._vadr] = qvel_arm
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_jacSite(self.model, d, self._jac, None, self._site)
        v = self._jac @ d.qvel
        return d.site_xpos[self._site][[0, 2]].copy(), v[[0, 2]]

    def _joint_samples(self, states: np.ndarray, r: np.ndarray, stride: int) -> list[np.ndarray]:
        """Per rollout, its joint angles at steps 0, stride, 2 stride, ... and at its release
        step r itself, float32 (T_b, 3) views of one array.

        The state after step k >= 1 is row k - 1 of the rollout's output (`states`); step 0 is
        the initial state. Gathered for the whole batch at once: one slice on the common grid
        of steps, then every rollout's prefix of it and its release row put in place.
        """
        qcols = self._qcols
        k = r // stride  # grid samples before (or at) release
        has_last = (r % stride) != 0
        counts = 1 + k + has_last
        starts = np.concatenate([[0], np.cumsum(counts)])
        out = np.empty((int(starts[-1]), 3), np.float32)
        out[starts[:-1]] = self._initial_state[0, qcols]
        grid = states[:, stride - 1 : int(k.max(initial=0)) * stride : stride][:, :, qcols]
        valid = np.arange(grid.shape[1]) < k[:, None]
        rows = (starts[:-1, None] + 1 + np.arange(grid.shape[1]))[valid]
        out[rows] = grid[valid]
        b = np.flatnonzero(has_last)
        out[starts[b] + 1 + k[b]] = states[b, r[b] - 1][:, qcols]
        bounds = starts.tolist()
        return [out[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]

    def release_steps(self, thetas) -> np.ndarray:
        """Release step of each policy: the DMP's (`DMP.release_steps`), brought forward to
        the variant's deadline when it has one."""
        r = self.dmp.release_steps(thetas)
        deadline = release_deadline_step(self.variant, self.dmp.config.dt)
        return r if deadline is None else np.minimum(r, deadline)

    def power_weighting(self, thetas, full: bool = False) -> np.ndarray:
        """PoWER's feature weighting (`DMP.power_weighting`) over the steps before each
        rollout's actual release (this engine's `release_steps`)."""
        return self.dmp.power_weighting(thetas, full, release=self.release_steps(thetas))

    def simulate(
        self, thetas, target, *, trajectories: bool = False, traj_stride: int = 5
    ) -> RolloutResult:
        """Throws every policy of the batch `thetas` (B, 37) at `target` (x, z).

        With ``trajectories=True`` the joint angles up to release are returned too, every
        `traj_stride` control steps.
        """
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        if thetas.ndim != 2 or thetas.shape[1] != 2 + self.dmp.config.n_basis:
            raise ValueError(f"policies must be (B, {2 + self.dmp.config.n_basis}) arrays")
        if not np.all(np.isfinite(thetas)):
            raise ValueError("policies must be finite")
        target = dmc_dart.validate_target(target)
        r = self.release_steps(thetas)
        n = thetas.shape[0]
        nstep = int(r.max())
        q_d, qd_d = self.dmp.trajectory(thetas, n_steps=nstep)
        ctrl = np.ascontiguousarray(q_d + self._kv_over_kp * qd_d)
        states = np.zeros((n, max(nstep, 1), self._nstate))
        if self._pool is None:
            self._integrate(0, ctrl, r, range(n), states)
        else:
            order = np.argsort(-r, kind="stable")  # longest first, dealt round-robin
            k = len(self._workers)
            jobs = [
                self._pool.submit(self._integrate, w, ctrl, r, order[w::k], states)
                for w in range(k)
            ]
            for job in jobs:
                job.result()
        last = np.where(r > 0, r - 1, 0)
        rows = np.where((r > 0)[:, None], states[np.arange(n), last], self._initial_state)
        qpos = rows[:, self._qoff + self._qadr]
        qvel = rows[:, self._voff + self._vadr]
        pos, vel = self.hand_state(qpos, qvel)
        hits, surfaces, flight = dmc_dart.ballistic_hit(pos, vel, self.gravity)
        distances = np.linalg.norm(hits - target, axis=1)
        result = RolloutResult(
            hits=hits,
            surfaces=surfaces.astype(np.int64),
            distances=distances,
            returns=geometry.reward(distances),
            release_steps=r,
            release_times=r * self.dmp.config.dt,
            release_pos=pos,
            release_vel=vel,
            flight_times=flight,
        )
        if trajectories:
            result.traj_dt = traj_stride * self.dmp.config.dt
            result.joint_traj = self._joint_samples(states, r, traj_stride)
        return result


def run_dm_control(
    theta, target, dmp_config: DMPConfig | None = None, env=None, variant: str = DEFAULT_VARIANT
):
    """Throws one policy by driving the dm_control Environment step by step (the slow path).

    The release command follows the DMP alone; a variant's deadline is the task's to apply.
    Returns (hit (x, z), surface, distance, episode return, number of env steps).
    """
    dmp = DMP(dmp_config or DMPConfig())
    q_d, qd_d = dmp.trajectory(theta)
    q_d, qd_d = q_d[0], qd_d[0]
    r = int(dmp.release_steps(theta)[0])
    if env is None:
        env = dmc_dart.load("throw", task_kwargs={"target": tuple(target), "variant": variant})
    timestep = env.reset()
    i = 0
    total = 0.0
    last = q_d.size - 1
    while not timestep.last():
        k = min(i, last)
        timestep = env.step([q_d[k], qd_d[k] if i <= last else 0.0, 1.0 if i >= r else 0.0])
        total += timestep.reward or 0.0
        i += 1
    physics = env.physics
    hit = physics.hit_point()
    return hit, physics.hit_surface(), float(np.linalg.norm(hit - target)), total, i
