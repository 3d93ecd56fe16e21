"""Contextual REPS (Kupcsik, Deisenroth, Peters & Neumann, AAAI 2013) as a pure ask/tell learner.

Contextual Relative Entropy Policy Search learns an *upper-level policy*: a distribution over
the low-level policy parameters ``theta`` (in this project the 37 DMP parameters) that depends
on the context ``s`` (here the target). It is linear-Gaussian in context features:

    pi(theta | s) = N(theta | a + A phi(s), Sigma),

``a`` (D,), ``A`` (D, F), ``Sigma`` (D, D), with ``phi(s)`` (F,) features of the context chosen
by the caller (a function of a batch of contexts, see ``features`` below). One C-REPS update
turns a batch of samples ``(s_i, theta_i, R_i)``, ``i = 1..N``, with ``theta_i ~ pi(. | s_i)``
and ``s_i`` from the context distribution, into a new policy in two steps.

1. The weights (the REPS dual)
------------------------------
REPS looks for the sample distribution ``p`` that maximises the expected return while staying
within a KL bound ``epsilon`` of the distribution ``q`` the samples came from, and that keeps
the context distribution (matching the mean of baseline features ``psi(s)``). On the samples:

    max_p sum_i p_i R_i   s.t.   sum_i p_i log(p_i / q_i) <= epsilon,
                                 sum_i p_i psi(s_i) = mean_i psi(s_i),   sum_i p_i = 1,

with ``q_i = 1 / N``. Its Lagrangian dual, in the temperature ``eta > 0`` and the coefficients
``v`` of a context-dependent baseline ``V(s) = v^T psi(s)``, is

    g(eta, v) = eta epsilon + v^T mean_i psi(s_i)
                + eta log mean_i exp((R_i - v^T psi(s_i)) / eta),

convex; it is minimised with SciPy's L-BFGS-B (``eta`` bounded below, analytic gradient). For
numerical stability the largest advantage ``m = max_i (R_i - V(s_i))`` is taken out of the
log-sum-exp: ``eta log mean exp(A_i / eta) = m + eta log mean exp((A_i - m) / eta)``. With
``w_i = exp((A_i - m) / eta) / sum_j exp((A_j - m) / eta)`` the gradient is

    dg/dv   = mean_i psi(s_i) - sum_i w_i psi(s_i),
    dg/deta = epsilon + log mean_i exp((A_i - m) / eta) - sum_i w_i (A_i - m) / eta .

The weights are ``d_i = exp((R_i - V(s_i)) / eta)``, normalised ``p_i = d_i / sum_j d_j``. The
baseline subtracts what a context is worth on average, so a sample is weighted by how much
better it did than other samples *of similar contexts*, not by how easy its context is. The
returns are divided by their standard deviation before the dual is solved (the problem is
invariant to a positive scale of ``R``, with ``eta`` scaled alike) and ``eta`` is reported in
the units of ``R``. At the optimum the bound is active: the weights' sample KL
``sum_i p_i log(p_i / q_i) = sum_i p_i log(N p_i)`` equals ``epsilon`` up to the optimiser's
tolerance. If it exceeds ``epsilon`` by more than ``KL_TOLERANCE`` (relative), ``eta`` alone is
raised by bisection (``v`` fixed) until it does not: the KL of the weights falls monotonically
as ``eta`` grows. Every update reports the achieved KL (:class:`UpdateInfo`).

2. The new policy (weighted maximum likelihood)
-----------------------------------------------
With ``X_i = [1, phi(s_i)]``, ``[a, A]`` is the weighted ridge regression of ``theta`` on ``X``
(``P = diag(p)``, the intercept not penalised):

    [a, A]^T = (X^T P X + ridge I')^{-1} X^T P Theta,

and ``Sigma`` is the weighted covariance of the residuals ``r_i = theta_i - a - A phi(s_i)``,
with the effective-sample-size correction (unbiased for reliability weights):

    Sigma = sum_i p_i r_i r_i^T / (1 - sum_i p_i^2) + jitter diag(Sigma_0),

the last term a small ridge relative to the initial covariance's diagonal that keeps
``Sigma`` positive definite when ``N`` is not much larger than ``D`` or the weights are
concentrated (``jitter`` in :class:`CrepsSettings`; a relative ridge, because the parameters
have very different scales: lambda ~ 0.1, the weights ~ 10).

Interface
---------
``ask(contexts)`` draws one ``theta`` per context from the current policy (the caller chooses
the contexts, normally i.i.d. from the task distribution: C-REPS assumes the samples' contexts
come from it); after the rollouts ``tell(thetas, returns)`` performs the update and returns an
:class:`UpdateInfo` (eta, achieved KL, effective sample size). ``mean(contexts)`` is the policy's
deterministic prediction ``a + A phi(s)``. The returns may have any sign (REPS weights by
``exp(R / eta)``), but REPS is not invariant to a non-linear transform of ``R``: the transform
is the caller's choice (see `repro.learning.creps_dart`).

Example
-------
>>> import numpy as np
>>> def feats(s):
...     return np.asarray(s, dtype=float).reshape(-1, 1)
>>> policy = LinearGaussianPolicy.initial(np.zeros(1), np.ones(1), n_features=1)
>>> learner = Creps(policy, feats, rng=np.random.default_rng(0))
>>> data = np.random.default_rng(1)
>>> for _ in range(30):
...     s = data.uniform(-1, 1, 50)
...     thetas = learner.ask(s)
...     info = learner.tell(thetas, -((thetas[:, 0] - 2 * s) ** 2))
>>> bool(abs(learner.policy.A[0, 0] - 2) < 0.2)
True

Design choices
--------------
* Pure algorithm: arrays in, arrays out, no I/O, no environment; the caller runs the rollouts.
* All randomness comes through the ``numpy.random.Generator`` passed as ``rng``; same inputs
  and seed give bitwise-identical asks and policies.
* ``ask``/``tell`` alternate and ``tell`` checks it receives exactly what ``ask`` proposed.
* Each update uses the last batch only (the samples of the current policy, as the KL bound
  relative to ``q_i = 1 / N`` assumes); ``creps_update`` is that update as a pure function.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

__all__ = [
    "KL_TOLERANCE",
    "Creps",
    "CrepsSettings",
    "LinearGaussianPolicy",
    "UpdateInfo",
    "creps_update",
    "sample_kl",
    "solve_dual",
    "weighted_ml",
]

#: Relative excess of the achieved KL over epsilon that triggers raising eta by bisection.
KL_TOLERANCE = 1e-3
_ETA_MIN = 1e-8  # in units of std(R)
_ETA_MAX = 1e8

Features = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class CrepsSettings:
    """Settings of the C-REPS learner (everything except the start policy and the features)."""

    epsilon: float = 0.5
    """KL bound of one update between the reweighted and the sampling distribution (nats)."""
    ridge: float = 1e-6
    """Ridge of the weighted regression of theta on [1, phi(s)] (the intercept is not
    penalised), relative to the weights normalised to sum 1."""
    jitter: float = 1e-6
    """Added to Sigma after each update: ``jitter * diag(Sigma_0)``, keeps it positive definite."""
    min_samples: int = 2
    """Smallest batch ``ask`` accepts."""

    def __post_init__(self) -> None:
        for name in ("epsilon", "ridge", "jitter"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not np.isfinite(value) or value < 0:
                raise ValueError(
                    f"CrepsSettings.{name} must be a finite number >= 0, got {value!r}"
                )
        if self.epsilon <= 0:
            raise ValueError(f"CrepsSettings.epsilon must be > 0, got {self.epsilon}")
        if isinstance(self.min_samples, bool) or not isinstance(self.min_samples, int):
            raise ValueError(f"CrepsSettings.min_samples must be an int, got {self.min_samples!r}")
        if self.min_samples < 2:
            raise ValueError(f"CrepsSettings.min_samples must be >= 2, got {self.min_samples}")


@dataclass(frozen=True)
class LinearGaussianPolicy:
    """The upper-level policy ``theta ~ N(a + A phi(s), cov)``."""

    a: np.ndarray
    """(D,) offset."""
    A: np.ndarray
    """(D, F) gain on the context features."""
    cov: np.ndarray
    """(D, D) covariance Sigma, symmetric positive definite."""

    def __post_init__(self) -> None:
        # Own read-only float copies: a policy is a value, nobody can change it in place.
        for name in ("a", "A", "cov"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        d = self.a.shape[0] if self.a.ndim == 1 else -1
        if d < 1 or self.A.ndim != 2 or self.A.shape[0] != d or self.cov.shape != (d, d):
            raise ValueError(
                f"policy needs a (D,), A (D, F), cov (D, D); got {self.a.shape}, "
                f"{self.A.shape}, {self.cov.shape}"
            )
        if not (np.isfinite(self.a).all() and np.isfinite(self.A).all()):
            raise ValueError("policy a and A must be finite")
        if not np.isfinite(self.cov).all():
            raise ValueError("policy cov must be finite")

    @classmethod
    def initial(cls, a0: np.ndarray, widths: np.ndarray, n_features: int) -> LinearGaussianPolicy:
        """The same mean ``a0`` for every context (``A = 0``), ``cov = diag(widths**2)``."""
        a = np.array(a0, dtype=np.float64)
        w = np.array(widths, dtype=np.float64)
        if a.ndim != 1 or w.shape != a.shape:
            raise ValueError(f"a0 and widths must be (D,) arrays, got {a.shape} and {w.shape}")
        if not np.isfinite(w).all() or (w <= 0).any():
            raise ValueError("widths must be finite and > 0")
        if isinstance(n_features, bool) or not isinstance(n_features, int) or n_features < 0:
            raise ValueError(f"n_features must be an int >= 0, got {n_features!r}")
        return cls(a, np.zeros((a.size, n_features)), np.diag(w**2))

    @property
    def dim(self) -> int:
        """D, the number of policy parameters."""
        return int(self.a.size)

    @property
    def n_features(self) -> int:
        """F, the number of context features."""
        return int(self.A.shape[1])

    def mean(self, phi: np.ndarray) -> np.ndarray:
        """``a + A phi`` for features ``phi`` (N, F): (N, D)."""
        return self.a + phi @ self.A.T


@dataclass(frozen=True)
class UpdateInfo:
    """What one C-REPS update did."""

    eta: float
    """The dual's temperature, in the units of the returns."""
    kl: float
    """Achieved sample KL ``sum_i p_i log(N p_i)`` of the weights (<= epsilon)."""
    ess: float
    """Effective sample size ``1 / sum_i p_i^2`` of the weights."""
    context_residual: float
    """``max |sum_i p_i psi(s_i) - mean psi|``: how well the context constraint holds."""
    dual_success: bool
    """Whether L-BFGS-B reported convergence."""


def sample_kl(p: np.ndarray) -> float:
    """``sum_i p_i log(p_i / q_i)`` with ``q_i = 1 / N``, for normalised weights ``p`` (N,)."""
    p = np.asarray(p, dtype=np.float64)
    nz = p > 0
    return float(np.sum(p[nz] * np.log(p.size * p[nz])))


def _weights(adv: np.ndarray, eta: float) -> np.ndarray:
    z = np.exp((adv - adv.max()) / eta)
    return z / z.sum()


def _dual(x: np.ndarray, r: np.ndarray, psi: np.ndarray, psi_bar: np.ndarray, eps: float):
    eta, v = x[0], x[1:]
    adv = r - psi @ v
    m = adv.max()
    z = np.exp((adv - m) / eta)
    mean_z = z.mean()
    w = z / z.sum()
    log_mean = np.log(mean_z)
    g = eta * eps + v @ psi_bar + m + eta * log_mean
    grad_eta = eps + log_mean - w @ (adv - m) / eta
    grad_v = psi_bar - w @ psi
    return g, np.concatenate([[grad_eta], grad_v])


def solve_dual(
    returns: np.ndarray, psi: np.ndarray, epsilon: float
) -> tuple[float, np.ndarray, np.ndarray, bool]:
    """Minimise the C-REPS dual (module docstring) over ``eta > 0`` and ``v``.

    Parameters
    ----------
    returns : (N,) finite returns.
    psi : (N, K) baseline features of the samples' contexts (include a constant column).
    epsilon : KL bound (> 0).

    Returns
    -------
    eta (units of the returns), v (K,) the baseline's coefficients for the centred returns
    ``R - mean(R)`` (units of the returns), the normalised weights p (N,)
    with ``sample_kl(p) <= epsilon * (1 + KL_TOLERANCE)``, and whether L-BFGS-B converged.
    """
    r = np.asarray(returns, dtype=np.float64)
    scale = float(r.std())
    n, k = psi.shape
    if scale == 0.0 or not np.isfinite(scale):
        return float("inf"), np.zeros(k), np.full(n, 1.0 / n), True
    r_s = (r - r.mean()) / scale
    psi_bar = psi.mean(axis=0)
    x0 = np.concatenate([[1.0], np.zeros(k)])
    bounds = [(_ETA_MIN, _ETA_MAX)] + [(None, None)] * k
    res = minimize(
        _dual,
        x0,
        args=(r_s, psi, psi_bar, epsilon),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": 1000, "ftol": 1e-12, "gtol": 1e-9},
    )
    eta, v = float(res.x[0]), res.x[1:]
    adv = r_s - psi @ v
    p = _weights(adv, eta)
    if sample_kl(p) > epsilon * (1.0 + KL_TOLERANCE):
        lo, hi = eta, eta
        while sample_kl(_weights(adv, hi)) > epsilon and hi < _ETA_MAX:
            hi *= 2.0
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if sample_kl(_weights(adv, mid)) > epsilon else (lo, mid)
        eta = hi
        p = _weights(adv, eta)
    return eta * scale, v * scale, p, bool(res.success)


def weighted_ml(
    phi: np.ndarray,
    thetas: np.ndarray,
    p: np.ndarray,
    ridge: float,
    cov_floor: np.ndarray,
) -> LinearGaussianPolicy:
    """Weighted ML fit of ``N(a + A phi, Sigma)`` to ``thetas`` with weights ``p`` (sum 1).

    ``cov_floor`` (D, D) is added to the weighted residual covariance (module docstring).
    """
    n, f = phi.shape
    x = np.hstack([np.ones((n, 1)), phi])
    xtpx = x.T @ (p[:, None] * x)
    pen = np.full(f + 1, ridge)
    pen[0] = 0.0
    beta = np.linalg.solve(xtpx + np.diag(pen), x.T @ (p[:, None] * thetas))  # (F + 1, D)
    a, gain = beta[0], beta[1:].T
    resid = thetas - x @ beta
    denom = max(1.0 - float(p @ p), 1e-12)
    cov = (resid.T @ (p[:, None] * resid)) / denom
    cov = 0.5 * (cov + cov.T) + cov_floor
    return LinearGaussianPolicy(a, gain, cov)


def creps_update(
    policy: LinearGaussianPolicy,
    phi: np.ndarray,
    psi: np.ndarray,
    thetas: np.ndarray,
    returns: np.ndarray,
    settings: CrepsSettings,
    cov_floor: np.ndarray,
) -> tuple[LinearGaussianPolicy, UpdateInfo]:
    """One C-REPS update as a pure function: the dual's weights, then the weighted ML step.

    ``phi`` (N, F) are the policy features of the samples' contexts, ``psi`` (N, K) the baseline
    features (a constant column included), ``thetas`` (N, D) the sampled parameters and
    ``returns`` (N,) their returns. ``policy`` only fixes the shapes; the new policy depends on
    the samples alone.
    """
    if phi.shape != (thetas.shape[0], policy.n_features) or thetas.shape[1] != policy.dim:
        raise ValueError("phi, thetas and the policy's shapes do not agree")
    eta, _, p, ok = solve_dual(returns, psi, settings.epsilon)
    new = weighted_ml(phi, thetas, p, settings.ridge, cov_floor)
    residual = float(np.abs(p @ psi - psi.mean(axis=0)).max())
    info = UpdateInfo(eta, sample_kl(p), float(1.0 / (p @ p)), residual, ok)
    return new, info


def _features(fn: Features, contexts: np.ndarray, n: int, name: str) -> np.ndarray:
    out = np.asarray(fn(contexts), dtype=np.float64)
    if out.ndim != 2 or out.shape[0] != n or not np.isfinite(out).all():
        raise ValueError(
            f"{name} must map {n} contexts to a finite ({n}, K) array, got {out.shape}"
        )
    return out


class Creps:
    """Ask/tell contextual REPS learner (see the module docstring).

    Parameters
    ----------
    policy0 : LinearGaussianPolicy
        Start policy (e.g. ``LinearGaussianPolicy.initial``).
    features : callable
        ``features(contexts (N, ...)) -> (N, F)``: the policy's context features phi(s), a pure
        function; F must equal ``policy0.n_features``.
    baseline_features : callable, optional
        ``psi(s)`` of the baseline ``V(s) = v^T [1, psi(s)]`` (a constant is prepended); None:
        the same as ``features``.
    settings : CrepsSettings, optional
    rng : numpy.random.Generator
        Keyword-only, required: the only source of randomness.
    """

    def __init__(
        self,
        policy0: LinearGaussianPolicy,
        features: Features,
        baseline_features: Features | None = None,
        settings: CrepsSettings | None = None,
        *,
        rng: np.random.Generator,
    ) -> None:
        if not isinstance(policy0, LinearGaussianPolicy):
            raise ValueError(
                f"policy0 must be a LinearGaussianPolicy, got {type(policy0).__name__}"
            )
        if not callable(features) or (
            baseline_features is not None and not callable(baseline_features)
        ):
            raise TypeError("features and baseline_features must be callables")
        settings = CrepsSettings() if settings is None else settings
        if not isinstance(settings, CrepsSettings):
            raise ValueError(f"settings must be a CrepsSettings, got {type(settings).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        np.linalg.cholesky(policy0.cov)  # raises LinAlgError if not positive definite
        self._policy = policy0
        self._features = features
        self._baseline = baseline_features or features
        self._settings = settings
        self._rng = rng
        self._cov_floor = settings.jitter * np.diag(np.diag(policy0.cov))
        self._pending: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._history: list[UpdateInfo] = []

    @property
    def policy(self) -> LinearGaussianPolicy:
        """The current upper-level policy (immutable)."""
        return self._policy

    @property
    def settings(self) -> CrepsSettings:
        return self._settings

    @property
    def history(self) -> list[UpdateInfo]:
        """One :class:`UpdateInfo` per ``tell`` so far (a copy of the list)."""
        return list(self._history)

    @property
    def n_updates(self) -> int:
        return len(self._history)

    def mean(self, contexts) -> np.ndarray:
        """The policy's prediction ``a + A phi(s)`` for each context: (N, D)."""
        contexts = np.asarray(contexts, dtype=np.float64)
        phi = _features(self._features, contexts, len(contexts), "features")
        self._check_phi(phi)
        return self._policy.mean(phi)

    def _check_phi(self, phi: np.ndarray) -> None:
        if phi.shape[1] != self._policy.n_features:
            raise ValueError(
                f"features give {phi.shape[1]} columns, the policy has "
                f"{self._policy.n_features} (A is {self._policy.A.shape})"
            )

    def ask(self, contexts) -> np.ndarray:
        """Draw ``theta_i ~ N(a + A phi(s_i), Sigma)`` for each context: (N, D), a copy.

        Raises RuntimeError if the last ask was not told; ValueError on fewer than
        ``settings.min_samples`` contexts or features of the wrong shape.
        """
        if self._pending is not None:
            raise RuntimeError("ask() called twice without tell(): evaluate and tell() first")
        contexts = np.asarray(contexts, dtype=np.float64)
        n = len(contexts) if contexts.ndim else 0
        if n < self._settings.min_samples:
            raise ValueError(f"ask() needs at least {self._settings.min_samples} contexts, got {n}")
        phi = _features(self._features, contexts, n, "features")
        self._check_phi(phi)
        psi = _features(self._baseline, contexts, n, "baseline_features")
        psi = np.hstack([np.ones((n, 1)), psi])
        chol = np.linalg.cholesky(self._policy.cov)
        noise = self._rng.standard_normal((n, self._policy.dim)) @ chol.T
        thetas = self._policy.mean(phi) + noise
        self._pending = (phi, psi, thetas)
        return thetas.copy()

    def tell(self, thetas, returns) -> UpdateInfo:
        """Update the policy from the returns of the last asked batch.

        Raises RuntimeError without a pending ask; ValueError (the learner unchanged, the
        batch still pending) if ``thetas`` differ from what ``ask`` returned or ``returns`` is
        not a finite (N,) array.
        """
        if self._pending is None:
            raise RuntimeError("tell() called without a preceding ask()")
        phi, psi, asked = self._pending
        thetas = np.asarray(thetas, dtype=np.float64)
        if thetas.shape != asked.shape or not np.array_equal(thetas, asked):
            raise ValueError("thetas differ from those returned by the last ask()")
        returns = np.asarray(returns, dtype=np.float64)
        if returns.shape != (asked.shape[0],):
            raise ValueError(f"returns must have shape ({asked.shape[0]},), got {returns.shape}")
        if not np.isfinite(returns).all():
            raise ValueError("returns must be finite")
        new, info = creps_update(
            self._policy, phi, psi, asked, returns, self._settings, self._cov_floor
        )
        self._policy = new
        self._pending = None
        self._history.append(info)
        return info
