"""Which task to practise next: the paper's uniform order, or active selection.

``experiment.selection = "uniform"`` (the paper's, the default) learns the targets in the order
they were drawn uniformly along the walls and ceiling (`task_targets`).

``experiment.selection = "active"`` follows the idea of the authors' sequel, da Silva, Konidaris
& Barto, "Active Learning of Parameterized Skills" (ICML 2014): keep a Bayesian model of how
well the skill performs over the task space, and practise next the task expected to improve that
performance the most over the whole task distribution. The sequel builds a Gaussian-process
model of skill performance with a spatiotemporal kernel (performance changes as the skill
learns) and derives an analytic expected-improvement criterion. This module is our own
construction of that idea for the dart domain (we did not reimplement the sequel's equations),
and it differs where said below.

The model (:class:`PerformanceModel`)
    Every learned task i gives one observation: where the policy it started from landed, the
    distance before learning d_i (m; under the protocol's "nearest" rule, the performance of
    the skill the run has at that moment on that target). A Gaussian process is fitted to
    y_i = ln d_i over inputs (x / 4 m, z / 3 m, i / 10): kernel
    ``C * RBF(length scales for x, z and time) + White``, outputs normalised, hyperparameters
    by maximum marginal likelihood (fixed at their initial values while fewer than 3 tasks are
    known). The time input is the sequel's spatiotemporal idea in its simplest form: old
    observations describe an older, worse skill; predictions are made at the current time
    t = (tasks learned) / 10. Posterior mean mu(tau) and standard deviation s(tau) of ln D.

The criterion (:func:`expected_improvement`)
    Practising a candidate c brings its distance to the threshold delta (5 cm) and, through the
    skill's generalisation, helps tasks near it in proportion to
    rho(g, c) = exp(-5 |g - c|^2) on room-scaled targets: the kernel of the paper's SVRs
    (gamma = 5), i.e. how far one training task reaches in the skill's prediction. (Using the
    performance GP's own fitted length scale instead was tried: on a flat surface it shrinks to
    its lower bound and the picks then cluster.) The expected improvement over the task
    distribution is

        EI(c) = (1/G) sum_g rho(g, c) * u(g) * E[(D(g) - delta)^+]

    over G = 101 points g equally spaced along the 10 m of surface (the uniform task
    distribution), with D(g) log-normal with parameters mu(g), s(g), so that, in closed form,
    E[(D - delta)^+] = exp(mu + s^2/2) Phi((mu + s^2 - ln delta)/s) - delta Phi((mu - ln delta)/s);
    u(g) = prod_i (1 - rho(g, tau_i)) is the part of g not yet covered by the tasks already
    learned (each of which is now solved, which the before-learning observations do not say).
    The next task is the candidate with the largest EI among ``experiment.active_candidates``
    targets (the first ones of the same uniform stream, never one already learned); the first
    ``experiment.active_initial`` tasks are taken in uniform order. Ties go to the lowest
    candidate index, so the same seed gives the same order.

Where this differs from the sequel: (1) the performance measured is the landing distance of the
warm-start policy, not a return; (2) the improvement a practised task brings elsewhere is
modelled by the GP's own spatial correlation and a coverage factor u, not derived from a
model of the skill's update; (3) the candidates are a finite uniform pool and the task
distribution a uniform grid; (4) the time kernel is a plain RBF on the task index.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

import dmc_dart
from repro.core.config import SPLITS

__all__ = [
    "Observation",
    "PerformanceModel",
    "expected_improvement",
    "ActiveSelector",
    "TaskOrder",
    "lognormal_excess",
]

#: Room scaling of the task inputs (the skill's own, `repro.skill.fitting.task_settings`).
TASK_LENGTHS = (2 * dmc_dart.ROOM_HALF_WIDTH, dmc_dart.ROOM_HEIGHT)
#: Tasks per unit of the time input.
TIME_UNIT = 10.0
#: Points of the task distribution (equally spaced arc lengths along the surface).
GRID_SIZE = 101
#: Transfer of a practised task to others: the paper's SVR kernel exp(-5 |d|^2) (room units).
TRANSFER_GAMMA = 5.0
#: Distances are floored here before the logarithm (m).
MIN_DISTANCE = 1e-3


@dataclass(frozen=True)
class Observation:
    """One learned task: its target, when it was learned and how far its start policy landed."""

    target: tuple[float, float]
    time: int
    before: float
    """Distance before learning (m): where the task's initial policy landed."""


def lognormal_excess(mu: np.ndarray, s: np.ndarray, delta: float) -> np.ndarray:
    """E[(D - delta)^+] for ln D ~ N(mu, s^2), elementwise (s = 0: the plain excess)."""
    from scipy.stats import norm

    mu = np.asarray(mu, dtype=float)
    s = np.asarray(s, dtype=float)
    ld = math.log(delta)
    out = np.maximum(np.exp(mu) - delta, 0.0)
    pos = s > 1e-12
    if np.any(pos):
        m, v = mu[pos], s[pos]
        out[pos] = np.exp(m + v * v / 2) * norm.cdf((m + v * v - ld) / v) - delta * norm.cdf(
            (m - ld) / v
        )
    return np.maximum(out, 0.0)


def _scaled(targets) -> np.ndarray:
    return np.asarray(targets, dtype=float).reshape(-1, 2) / np.asarray(TASK_LENGTHS)


class PerformanceModel:
    """GP of ln(distance before learning) over (scaled task, time); see the module docstring."""

    def __init__(self) -> None:
        self.gp = None
        self.space_length = np.array([0.3, 0.3])

    def fit(self, observations: list[Observation]) -> PerformanceModel:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        X = np.array(
            [[*_scaled(o.target)[0], o.time / TIME_UNIT] for o in observations], dtype=float
        )
        y = np.log(np.maximum([o.before for o in observations], MIN_DISTANCE))
        kernel = ConstantKernel(1.0, (1e-2, 1e2)) * RBF(
            [0.3, 0.3, 2.0], [(0.05, 2.0), (0.05, 2.0), (0.2, 100.0)]
        ) + WhiteKernel(0.1, (1e-3, 1.0))
        gp = GaussianProcessRegressor(
            kernel=kernel,
            normalize_y=len(observations) >= 2,
            optimizer="fmin_l_bfgs_b" if len(observations) >= 3 else None,
            random_state=0,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=ConvergenceWarning)
            gp.fit(X, y)
        self.gp = gp
        rbf = gp.kernel_.k1.k2
        self.space_length = np.asarray(rbf.length_scale, dtype=float)[:2]
        return self

    def predict(self, targets, time: int) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation of ln D at `targets` and `time`."""
        assert self.gp is not None
        Xs = _scaled(targets)
        X = np.c_[Xs, np.full(Xs.shape[0], time / TIME_UNIT)]
        mu, s = self.gp.predict(X, return_std=True)
        return np.asarray(mu, dtype=float), np.asarray(s, dtype=float)

    def correlation(self, a, b) -> np.ndarray:
        """rho(a_i, b_j) = exp(-gamma |a_i - b_j|^2) on room-scaled targets, gamma = 5: how far
        a practised task carries, the paper's SVR kernel (`TRANSFER_GAMMA`), (len(a), len(b))."""
        A, B = _scaled(a), _scaled(b)
        d2 = ((A[:, None, :] - B[None, :, :]) ** 2).sum(axis=-1)
        return np.exp(-TRANSFER_GAMMA * d2)


def task_grid(size: int = GRID_SIZE) -> np.ndarray:
    """The task distribution: `size` targets equally spaced along the surface."""
    return np.asarray(dmc_dart.surface_point(np.linspace(0.0, dmc_dart.SURFACE_LENGTH, size)))


def expected_improvement(
    model: PerformanceModel,
    candidates: np.ndarray,
    learned: np.ndarray,
    time: int,
    threshold: float,
    grid: np.ndarray | None = None,
) -> np.ndarray:
    """EI(c) of every candidate (see the module docstring), in metres of mean distance."""
    grid = task_grid() if grid is None else grid
    mu, s = model.predict(grid, time)
    excess = lognormal_excess(mu, s, threshold)
    if len(learned):
        cover = np.prod(1.0 - model.correlation(grid, learned), axis=1)
    else:
        cover = np.ones(grid.shape[0])
    rho = model.correlation(grid, candidates)  # (G, M)
    return (rho * (cover * excess)[:, None]).mean(axis=0)


@dataclass
class ActiveSelector:
    """Picks the next task among `candidates` from the observations so far."""

    candidates: np.ndarray
    threshold: float
    n_initial: int = 1
    grid: np.ndarray = field(default_factory=task_grid)
    observations: list[Observation] = field(default_factory=list)
    chosen: list[int] = field(default_factory=list)

    def choose(self) -> tuple[int, str, float]:
        """(candidate index, rule that chose it, its acquisition value: NaN for uniform)."""
        t = len(self.chosen)
        taken = set(self.chosen)
        if t < self.n_initial or not self.observations:
            idx = next(i for i in range(len(self.candidates)) if i not in taken)
            return idx, "uniform", float("nan")
        model = PerformanceModel().fit(self.observations)
        learned = self.candidates[self.chosen]
        ei = expected_improvement(model, self.candidates, learned, t, self.threshold, self.grid)
        ei[list(taken)] = -np.inf
        idx = int(np.argmax(ei))  # first maximum: lowest index on ties
        return idx, "active", float(ei[idx])

    def take(self, idx: int, before: float) -> None:
        """Records that candidate `idx` was learned and its distance before learning."""
        target = self.candidates[idx]
        self.observations.append(
            Observation((float(target[0]), float(target[1])), len(self.chosen), float(before))
        )
        self.chosen.append(int(idx))


def task_targets(root_seed: int, n_tasks: int, split: str = "train"):
    """Targets (n, 2) drawn uniformly along the surface, and each task's PoWER seed."""
    ss = np.random.SeedSequence(root_seed, spawn_key=(SPLITS.index(split),))
    target_ss, learner_ss = ss.spawn(2)
    u = np.random.default_rng(target_ss).uniform(0.0, dmc_dart.SURFACE_LENGTH, n_tasks)
    seeds = [int(c.generate_state(1, np.uint64)[0]) for c in learner_ss.spawn(n_tasks)]
    return dmc_dart.surface_point(u), seeds


class TaskOrder:
    """The run's task order for `repro.runs.run.run_experiment` (uniform or active).

    ``next(task_id)`` gives (target, rule, acquisition value); after the task is learned,
    ``learned(task_id, target, before)`` with its distance before learning (active only needs
    it; `before_distance` computes it). Each task's PoWER seed stays the task id's.
    """

    def __init__(self, config, root_seed: int) -> None:
        exp = config.experiment
        self.active = exp.selection == "active"
        self.targets, self.seeds = task_targets(root_seed, exp.n_tasks, exp.split)
        self.selector: ActiveSelector | None = None
        self._pending: int | None = None
        if self.active:
            pool, _ = task_targets(root_seed, exp.active_candidates, exp.split)
            self.selector = ActiveSelector(
                np.asarray(pool), exp.threshold, n_initial=exp.active_initial
            )

    def next(self, task_id: int) -> tuple[np.ndarray, str, float]:
        if self.selector is None:
            return self.targets[task_id], "uniform", float("nan")
        idx, rule, value = self.selector.choose()
        self._pending = idx
        return self.selector.candidates[idx], rule, value

    def learned(self, target, before: float | None) -> None:
        """After a task: for active selection, the distance before learning `before` (m)."""
        if self.selector is None:
            return
        idx = self._pending
        if idx is None:  # a resumed run: find the candidate by its target
            d = np.linalg.norm(self.selector.candidates - np.asarray(target), axis=1)
            idx = int(np.argmin(d))
        self._pending = None
        self.selector.take(idx, float(before if before is not None else np.nan))


def before_distance(engine, theta0, target) -> float:
    """Where the policy `theta0` lands from `target` (m): the distance before learning."""
    return float(engine.simulate(np.asarray(theta0, dtype=float)[None, :], target).distances[0])
