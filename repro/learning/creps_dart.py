"""Contextual REPS (`repro.learning.creps`) on the dart domain: one policy for every target.

Where the paper learns one PoWER policy per target and generalises afterwards, C-REPS learns
the map target -> policy directly: ``theta ~ N(a + A phi(tau), Sigma)`` over the 37 DMP
parameters, trained on rollouts whose targets are drawn afresh, one per rollout, from the
training task distribution (uniform in arc length along left wall, ceiling and right wall, as
`repro.learning.selection.task_targets` draws them).

Context features (:func:`rbf_features`)
    ``phi(tau)``: ``n_centres`` Gaussian radial basis functions of the target's arc length
    ``u`` in [0, 10] m along the surface (`dmc_dart.surface_coordinate`), centres equally
    spaced from 0 to 10 m, width (standard deviation) the spacing; the learner adds the
    constant (the offset ``a``). Arc length rather than (x, z): the good throw changes
    non-linearly and non-monotonically along the surface (the arm swings left for the left
    wall, right for the right wall), which a linear function of (x, z) cannot follow, and
    RBFs of ``u`` let each stretch of the surface have its own local linear map. The same
    features (with a constant) serve as the baseline ``V(tau)``. Limitation: the policy is one
    Gaussian, so along the surface its mean must switch continuously from one swing direction
    (g > 0) to the other (g < 0); in between it passes through throws that barely swing, and
    targets on that stretch (on the left wall or the left of the ceiling, where depends on the
    run) can be missed by metres. A mixture of policies would be needed there.

Return (``reward``)
    REPS weights samples by ``exp(R / eta)`` and is not invariant to a non-linear transform of
    ``R``. ``"neg_distance"`` (the default): ``R = -REWARD_SCALE * d`` (the log of PoWER's
    return ``exp(-10 d)``), which keeps ranking bad throws (a dart on the floor 3 m away is
    worse than one 1 m away). ``"exp"``: PoWER's ``exp(-10 d)`` itself, under which every
    throw metres away has a return of about 0 and REPS sees no signal.

Start policy
    PoWER's default policy (`repro.learning.dmp.default_policy` with ``lambda0``, ``g0``) for
    every target (``A = 0``), ``Sigma = diag(widths**2)`` with widths for lambda, g and the 35
    weights. The widths are wider than PoWER's exploration (``power.sigma_*``): C-REPS has to
    find throws to both walls from one distribution, and its covariance only shrinks.

The fast engine (`repro.learning.engine.Engine`) throws a batch of policies independently of
the target (a hit point does not depend on it), so one call throws a batch with a different
target per row and the distances are taken afterwards (:func:`throw`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

import dmc_dart
from repro.learning.creps import Creps, CrepsSettings, LinearGaussianPolicy, UpdateInfo
from repro.learning.dmp import GOAL, LAMBDA, WEIGHTS, default_policy

__all__ = [
    "REWARDS",
    "DartCrepsConfig",
    "DartCrepsResult",
    "initial_policy",
    "make_learner",
    "rbf_features",
    "returns_of",
    "run_creps_dart",
    "throw",
]

REWARDS = ("neg_distance", "exp")


def rbf_features(targets, n_centres: int = 10) -> np.ndarray:
    """(N, n_centres) Gaussian RBFs of the targets' arc length (module docstring)."""
    u = np.atleast_1d(dmc_dart.surface_coordinate(np.asarray(targets, dtype=float)))
    centres = np.linspace(0.0, dmc_dart.SURFACE_LENGTH, n_centres)
    width = dmc_dart.SURFACE_LENGTH / max(n_centres - 1, 1)
    return np.exp(-0.5 * ((u[:, None] - centres) / width) ** 2)


@dataclass(frozen=True)
class DartCrepsConfig:
    """Settings of C-REPS on the dart domain."""

    epsilon: float = 0.5
    """KL bound per update (nats)."""
    rollouts_per_update: int = 400
    """Rollouts (each with its own target) per update. The weighted regression fits
    37 x (1 + n_centres) coefficients from an effective sample of about a third of these;
    small batches let the covariance collapse onto a poorly fitted mean."""
    widths: tuple[float, float, float] = (0.1, 2.0, 20.0)
    """Initial standard deviations of lambda, g and each DMP weight."""
    lambda0: float = 0.5
    """Start policy's release phase (`repro.core.config.PolicyConfig.lambda0`)."""
    g0: float = 1.0
    """Start policy's goal (rad) (`repro.core.config.PolicyConfig.g0`)."""
    reward: str = "neg_distance"
    """"neg_distance" (R = -10 d) or "exp" (R = exp(-10 d)); module docstring."""
    n_centres: int = 10
    """RBFs of the arc length in the context features."""

    def __post_init__(self) -> None:
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        if self.rollouts_per_update < 2 or self.n_centres < 1:
            raise ValueError("rollouts_per_update must be >= 2 and n_centres >= 1")
        if len(self.widths) != 3 or min(self.widths) <= 0:
            raise ValueError("widths must be three positive numbers (lambda, g, w)")


def returns_of(distances: np.ndarray, reward: str) -> np.ndarray:
    """The C-REPS return of landing ``distances`` metres from the targets."""
    d = np.asarray(distances, dtype=float)
    if reward == "neg_distance":
        return -dmc_dart.REWARD_SCALE * d
    if reward == "exp":
        return np.asarray(dmc_dart.reward(d))
    raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")


def initial_policy(config: DartCrepsConfig) -> LinearGaussianPolicy:
    """PoWER's default policy for every target, ``Sigma = diag(widths**2)``."""
    a0 = default_policy(config.lambda0, config.g0)
    widths = np.empty(a0.size)
    widths[LAMBDA], widths[GOAL], widths[WEIGHTS] = config.widths
    return LinearGaussianPolicy.initial(a0, widths, config.n_centres)


def make_learner(config: DartCrepsConfig, rng: np.random.Generator) -> Creps:
    """A C-REPS learner with the RBF features and the start policy of ``config``."""

    def features(targets: np.ndarray) -> np.ndarray:
        return rbf_features(targets, config.n_centres)

    return Creps(initial_policy(config), features, settings=CrepsSettings(config.epsilon), rng=rng)


def throw(engine, thetas: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Distances (N,) of policy ``thetas[i]`` thrown at ``targets[i]`` (one engine batch)."""
    targets = np.asarray(targets, dtype=float)
    result = engine.simulate(thetas, targets[0])
    return np.linalg.norm(result.hits - targets, axis=1)


def sample_targets(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` targets uniform in arc length along the surface (the training distribution)."""
    return np.asarray(dmc_dart.surface_point(rng.uniform(0.0, dmc_dart.SURFACE_LENGTH, n)))


@dataclass
class DartCrepsResult:
    """A run: held-out distances of the mean policy at each checkpoint, and the updates."""

    checkpoints: dict[int, np.ndarray] = field(default_factory=dict)
    """Rollouts so far -> distances (m) of the mean prediction on the held-out targets
    (0: the start policy)."""
    predictions: dict[int, np.ndarray] = field(default_factory=dict)
    """Rollouts so far -> the mean prediction (K, D) on the held-out targets (the policies
    whose distances `checkpoints` holds)."""
    updates: list[UpdateInfo] = field(default_factory=list)
    learner: Creps | None = None


def run_creps_dart(
    engine,
    n_rollouts: int,
    eval_targets: np.ndarray,
    config: DartCrepsConfig | None = None,
    seed: int = 0,
    checkpoints: tuple[int, ...] = (),
    on_batch=None,
) -> DartCrepsResult:
    """Train C-REPS for ``n_rollouts`` rollouts and evaluate its mean on ``eval_targets``.

    Training targets are drawn one per rollout from the training distribution. The mean
    prediction is evaluated before learning, at each of ``checkpoints`` (rollout counts: the
    batch before one is shortened so that an update ends exactly there) and at the end.
    ``seed`` seeds both the policy's exploration and the training targets (independent
    streams). ``on_batch(targets, thetas, sim, distances, returns, learner)``, if given, sees
    every batch after its update (to record it): ``sim`` the engine's result of the batch (its
    hits and surfaces), ``learner.policy`` the updated policy, ``learner.history[-1]`` the
    update's `UpdateInfo`. It only reads: the run is the same with or without it.

    The run's linear algebra uses one BLAS thread: a batch of hundreds of rollouts is large
    enough for OpenBLAS to split its products over threads, which changes their rounding (by
    about 1e-10), so without the limit a run's policies and recording would depend on the
    thread count of the process it runs in (a Ray worker has one, a driver several).
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _run(engine, n_rollouts, eval_targets, config, seed, checkpoints, on_batch)


def _run(engine, n_rollouts, eval_targets, config, seed, checkpoints, on_batch):
    """`run_creps_dart`'s loop, under its thread limit."""
    config = DartCrepsConfig() if config is None else config
    learner_ss, target_ss = np.random.SeedSequence(seed).spawn(2)
    learner = make_learner(config, np.random.default_rng(learner_ss))
    target_rng = np.random.default_rng(target_ss)
    eval_targets = np.asarray(eval_targets, dtype=float)
    result = DartCrepsResult(learner=learner)

    def evaluate(done: int) -> None:
        mean = learner.mean(eval_targets)
        result.predictions[done] = mean
        result.checkpoints[done] = throw(engine, mean, eval_targets)

    evaluate(0)
    pending = sorted({c for c in checkpoints if 0 < c < n_rollouts})
    done = 0
    while done < n_rollouts:
        end = pending[0] if pending else n_rollouts
        n = min(config.rollouts_per_update, end - done)
        if n < 2:  # a batch of one sample cannot be weighted: the policy stays as it is
            if pending:
                evaluate(pending.pop(0))
                continue
            break
        targets = sample_targets(target_rng, n)
        thetas = learner.ask(targets)
        sim = engine.simulate(thetas, targets[0])  # as `throw`, keeping the hits
        distances = np.linalg.norm(sim.hits - targets, axis=1)
        returns = returns_of(distances, config.reward)
        info = learner.tell(thetas, returns)
        result.updates.append(info)
        if on_batch is not None:
            on_batch(targets, thetas, sim, distances, returns, learner)
        done += n
        while pending and pending[0] <= done:
            pending.pop(0)
            evaluate(done)
    evaluate(done)
    return result
