"""Which throw family reaches which targets: the measurement behind the "reach" variant.

A throw family is the sign of the DMP goal g: a g > 0 swing drives joint 2 one way, a g < 0
swing the other. For a grid of targets along the surface and each family, PoWER (the run's
settings, batched over the grid) learns every target twice:

1. from the family's default policy (``g = +g0`` or ``-g0``, weights 0);
2. from the family's own solution of the nearest target solved in step 1 on the *other* side
   of the arm (the warm start a run would give it), so that a target missed from scratch gets
   the best chance the protocol offers.

A target counts as reached by a family when a rollout of that family (its own g's sign) lands
within the threshold. `reach_map` returns the table; `repro reach` prints it for several
release windows (`dmc_dart.variants`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import dmc_dart
from dmc_dart.variants import Variant
from repro.core.config import RunConfig
from repro.learning.dmp import GOAL, default_policy
from repro.learning.engine import Engine
from repro.learning.experiment import power_settings, sigma_vector
from repro.learning.power import Power

FAMILIES = (1, -1)
"""The sign of g of each family: g > 0 swings, g < 0 swings."""


@dataclass
class ReachMap:
    """Per target of the grid (angle order) and family: reached or not, and in how many
    updates (from whichever start reached it first)."""

    variant: Variant
    targets: np.ndarray
    """(n, 2) the grid's targets."""
    angles: np.ndarray
    """(n,) their angle around the arm (rad, `dmc_dart.target_angle`)."""
    reached: dict[int, np.ndarray]
    """family sign -> (n,) bool."""
    updates: dict[int, np.ndarray]
    """family sign -> (n,) updates used (-1 where not reached)."""

    def extent(self, family: int) -> tuple[float, float] | None:
        """(lowest, highest) angle the family reached, or None."""
        a = self.angles[self.reached[family]]
        return (float(a.min()), float(a.max())) if a.size else None

    def boundary(self) -> float | None:
        """The angle between the two families' reaches: the middle of the targets both reach
        (or, when no target is reached by both, of the gap between them); None unless the g > 0
        and g < 0 reaches lie on opposite sides."""
        plus, minus = self.extent(1), self.extent(-1)
        if plus is None or minus is None:
            return None
        if minus[0] < plus[0] and minus[1] < plus[1]:  # g < 0 on the left, g > 0 on the right
            return 0.5 * (plus[0] + minus[1])
        if plus[0] < minus[0] and plus[1] < minus[1]:
            return 0.5 * (minus[0] + plus[1])
        return None

    def rows(self) -> list[dict]:
        """One dict per target: target, angle, and per family reached and updates."""
        out = []
        for i in range(self.targets.shape[0]):
            row = {
                "x": float(self.targets[i, 0]),
                "z": float(self.targets[i, 1]),
                "angle_rad": float(self.angles[i]),
            }
            for f in FAMILIES:
                key = "g_pos" if f > 0 else "g_neg"
                row[key] = bool(self.reached[f][i])
                row[key + "_updates"] = int(self.updates[f][i])
            out.append(row)
        return out


def grid_targets(n: int) -> np.ndarray:
    """`n` targets evenly spaced along the 10 m of surface (cell centres)."""
    u = (np.arange(n) + 0.5) * dmc_dart.SURFACE_LENGTH / n
    return np.asarray(dmc_dart.surface_point(u))


def _learn_batch(engine: Engine, targets, theta0s, config: RunConfig, family: int, seed: int):
    """PoWER on every target at once (one `Engine.simulate` per update for the whole grid):
    per target, the update count at which a rollout of `family` first lands within the
    threshold (-1: never within ``experiment.max_updates``) and that rollout's policy."""
    exp = config.experiment
    n = len(targets)
    rngs = [np.random.default_rng([seed, i]) for i in range(n)]
    active = [i for i in range(n) if theta0s[i] is not None]
    learners = {
        i: Power(theta0s[i], sigma_vector(config), power_settings(config), rng=rngs[i],
                 weighting=engine.power_weighting)
        for i in active
    }  # fmt: skip
    solved_at = np.full(n, -1)
    solutions = np.zeros((n, len(sigma_vector(config))))
    for update in range(exp.max_updates + 1):
        if not active:
            break
        asks = [learners[i].ask() for i in active]
        policies = np.concatenate(asks)
        result = engine.simulate(policies, targets[active[0]])  # hits do not depend on it
        k = asks[0].shape[0]
        still = []
        for j, i in enumerate(active):
            rows = slice(j * k, (j + 1) * k)
            d = np.linalg.norm(result.hits[rows] - targets[i], axis=1)
            ok = (d <= exp.threshold) & (np.sign(policies[rows, GOAL]) == family)
            if ok.any():
                first = int(np.flatnonzero(ok)[0])
                solved_at[i], solutions[i] = update, policies[rows][first]
            elif update < exp.max_updates:
                learners[i].tell(policies[rows], dmc_dart.reward(d))
                still.append(i)
        active = still
    return solved_at, solutions


def reach_map(
    variant: Variant | str, config: RunConfig, n_targets: int = 20, seed: int = 0
) -> ReachMap:
    """Measures, for each family, which of `n_targets` grid targets PoWER reaches (module
    docstring), in domain variant `variant` with the run settings of `config`."""
    targets = grid_targets(n_targets)
    angles = np.asarray(dmc_dart.target_angle(targets))
    side = np.sign(targets[:, 0])
    reached, updates = {}, {}
    with Engine(nthread=0, variant=variant) as engine:
        for f in FAMILIES:
            theta0 = default_policy(config.policy.lambda0, f * abs(config.policy.g0))
            at, sol = _learn_batch(engine, targets, [theta0] * n_targets, config, f, seed)
            warm: list[np.ndarray | None] = []
            for i in range(n_targets):
                other = np.flatnonzero((at >= 0) & (side == -side[i]) & (side != 0))
                if at[i] >= 0 or other.size == 0:
                    warm.append(None)
                    continue
                j = other[np.argmin(np.linalg.norm(targets[other] - targets[i], axis=1))]
                warm.append(sol[j])
            at2, _ = _learn_batch(engine, targets, warm, config, f, seed + 1)
            reached[f] = (at >= 0) | (at2 >= 0)
            updates[f] = np.where(at >= 0, at, at2)
        name = engine.variant
    order = np.argsort(angles)
    return ReachMap(
        name,
        targets[order],
        angles[order],
        {f: v[order] for f, v in reached.items()},
        {f: v[order] for f, v in updates.items()},
    )
