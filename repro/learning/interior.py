"""A 2-D task space: target points in the room's interior that the dart must pass within the
threshold.

The paper's targets lie on the walls and ceiling, a 1-D curve; a target point anywhere in a 2-D
region of the room makes the task space truly 2-D. A throw's distance to such a target is the
closest approach of its flight (release to the hit, a parabola:
`dmc_dart.geometry.flight_distance`, closed form), its return ``exp(-10 d)`` as on the surface.
`InteriorEngine` is the fast engine with that distance, so `learn_task` learns interior targets
unchanged; `learn_targets` runs the paper's protocol (each task warm-started from the nearest
solved one) on given targets, surface or interior, and `learn_interior` on targets drawn
uniformly over `REGION`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import dmc_dart
from dmc_dart.geometry import BASE_POSITION, ROOM_HALF_WIDTH, ROOM_HEIGHT, flight_distance
from repro.core.config import RunConfig
from repro.learning.dmp import GOAL, default_policy
from repro.learning.engine import Engine, RolloutResult
from repro.learning.experiment import initial_policy, learn_task

MARGIN = 0.25
"""(m) how far the region keeps from the walls and the ceiling."""
MIN_RADIUS = 1.4
"""(m) how far from the arm's base the region starts: the arm reaches 1.2 m, so every target
must be reached by the dart's flight, not carried there by the hand."""
REGION = (
    f"the points of the room above the arm's base (z >= {BASE_POSITION[1]:g} m), at least "
    f"{MARGIN:g} m from the walls and the ceiling and at least {MIN_RADIUS:g} m from the base"
)
_ANCHOR = (0.0, ROOM_HEIGHT)  # any surface target: the engine's hits do not depend on it


def in_region(points) -> np.ndarray:
    """Whether each point (x, z) lies in `REGION`."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    x, z = p[:, 0], p[:, 1]
    r = np.hypot(x - BASE_POSITION[0], z - BASE_POSITION[1])
    return (
        (np.abs(x) <= ROOM_HALF_WIDTH - MARGIN)
        & (z >= BASE_POSITION[1])
        & (z <= ROOM_HEIGHT - MARGIN)
        & (r >= MIN_RADIUS)
    )


def interior_targets(rng: np.random.Generator, n: int) -> np.ndarray:
    """`n` targets drawn uniformly over `REGION` (rejection from its bounding box)."""
    lo = (-ROOM_HALF_WIDTH + MARGIN, BASE_POSITION[1])
    hi = (ROOM_HALF_WIDTH - MARGIN, ROOM_HEIGHT - MARGIN)
    out = np.empty((0, 2))
    while len(out) < n:
        p = rng.uniform(lo, hi, size=(2 * n, 2))
        out = np.concatenate([out, p[in_region(p)]])
    return out[:n]


class InteriorEngine(Engine):
    """The fast engine scoring a throw by its flight's closest approach to an interior target
    (module docstring); hits, release states and trajectories are the engine's own."""

    def simulate(
        self, thetas, target, *, trajectories: bool = False, traj_stride: int = 5
    ) -> RolloutResult:
        target = np.asarray(target, dtype=float)
        if target.shape != (2,) or not np.all(np.isfinite(target)):
            raise ValueError(f"an interior target is a finite pair (x, z), got {target!r}")
        result = super().simulate(
            thetas, _ANCHOR, trajectories=trajectories, traj_stride=traj_stride
        )
        d = flight_distance(target, result.release_pos, result.release_vel, result.flight_times)
        return dataclasses.replace(result, distances=d, returns=dmc_dart.reward(d))


def learn_targets(
    engine: Engine, config: RunConfig, targets, seeds, *, retry_scratch: bool = False
) -> dict:
    """The paper's protocol on given targets: each learned with PoWER (task i from
    ``default_rng(seeds[i])``) from the solution of the nearest solved target (the config's
    ``experiment.init``), as `repro run` does. With `retry_scratch`, a warm-started task left
    unsolved is learned once more from a default policy (a fresh PoWER run, then the task's
    outcome): that of the other throw family than the warm start's (``g = -sign(g_warm)
    |g0|``), the family that failed being the one that may not reach the target. Returns
    targets (n, 2), final policies (n, 37), solved (n,) and retried (n,)."""
    solved: list[tuple[int, np.ndarray, np.ndarray]] = []
    policies, ok, retried = [], [], []
    lambda0, g0 = config.policy.lambda0, abs(config.policy.g0)
    for i, target in enumerate(np.asarray(targets, dtype=float)):
        theta0, source = initial_policy(config.experiment.init, target, solved, config)
        outcome = learn_task(engine, target, theta0, config, np.random.default_rng(seeds[i]))
        again = retry_scratch and not outcome.solved and source >= 0
        if again:
            other = default_policy(lambda0, -g0 if theta0[GOAL] > 0 else g0)
            rng = np.random.default_rng([seeds[i], 1])
            outcome = learn_task(engine, target, other, config, rng)
        if outcome.solved:
            solved.append((i, target, outcome.final_policy))
        policies.append(outcome.final_policy)
        ok.append(outcome.solved)
        retried.append(again)
    return {
        "targets": np.asarray(targets, dtype=float),
        "policies": np.array(policies),
        "solved": np.array(ok),
        "retried": np.array(retried),
    }


def learn_interior(
    engine: InteriorEngine, config: RunConfig, seed: int, *, retry_scratch: bool = False
) -> dict:
    """`learn_targets` on ``experiment.n_tasks`` targets drawn uniformly over `REGION` for
    root seed `seed`."""
    n = config.experiment.n_tasks
    ss = np.random.SeedSequence(seed, spawn_key=(7,))
    target_ss, learner_ss = ss.spawn(2)
    targets = interior_targets(np.random.default_rng(target_ss), n)
    seeds = [int(c.generate_state(1, np.uint64)[0]) for c in learner_ss.spawn(n)]
    return learn_targets(engine, config, targets, seeds, retry_scratch=retry_scratch)
