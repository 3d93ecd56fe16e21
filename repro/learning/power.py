"""Episodic PoWER (Kober & Peters, 2008) as a pure ask/tell learner.

PoWER ("Policy learning by Weighting Exploration with the Returns") is the policy search method
of section 5 of da Silva, Konidaris & Barto (2012). This module implements the episodic variant
used there: the policy is a parameter vector ``theta`` of any dimension ``D`` (in this project
``D = 37``, ``theta = [lambda, g, w_1, ..., w_35]``), it is perturbed once per rollout and the
perturbation stays constant for the whole episode.

The update
----------
At iteration ``k`` the learner proposes rollouts ``theta_j = theta_k + eps_j`` with
``eps_j ~ N(0, diag(sigma**2))``, one exploration standard deviation per parameter. After the
rollouts have been run and scored with returns ``R_j >= 0`` the policy becomes

    theta_{k+1} = theta_k + (sum_j R_j M_j)^+ sum_j R_j M_j (theta_j - theta_k) ,

with ``M_j`` a per-rollout weighting matrix and ``^+`` the pseudo-inverse. The sums run over the
rollouts chosen by the importance sampler (below). If all of them have return 0 the policy is
unchanged. Two weightings are offered:

``"identity"`` (``M_j = I``)
    the return-weighted average of the sampled policies,
    ``theta_k + sum_j R_j eps_j / sum_j R_j``: the common black-box form of episodic PoWER.
``"feature"`` and ``"feature_full"`` (``M_j`` from a ``weighting`` function, the paper's form)
    the caller supplies ``weighting(policies)``, returning the matrices ``(n, D, D)`` or only
    their diagonals ``(n, D)``; for the dart DMP (`repro.learning.dmp.DMP.power_weighting`) it is
    the
    paper's ``W`` summed over the steps before the rollout's release, for the 35 weights, and
    1 for lambda and g. "feature" keeps the diagonal of that sum: each weight moves by the
    average of its own explorations, weighted by return and by how long its basis function was
    active, and a weight whose basis was never active does not move. "feature_full" keeps the
    whole matrix and inverts it with a pseudo-inverse: in a direction that the rollouts' bases
    barely reach (eigenvalue ``mu`` of ``sum_j R_j M_j``) the update is amplified by about
    ``1 / sqrt(mu)`` (measured on the dart policy: weights of barely active basis functions
    moved by 10^3-10^4 in five updates, against explorations of 20), which is why the diagonal
    is the default.

Relation to the formula in the paper
------------------------------------
The paper (section 5) writes the update as

    theta_{k+1} = theta_k + < sum_t W(s, t) Q(s, a, t) >_w^{-1} < sum_t W(s, t) eps_t Q(s, a, t) >_w

with ``W(s, t) = phi phi^T (phi^T Sigma phi)^{-1}`` and ``Q`` the return still to come after
time ``t``. Two facts of the episodic setting reduce it to the form above:

* the exploration is constant over the episode, ``eps_t = eps_j`` for every ``t`` of rollout
  ``j``, so ``eps_j`` leaves the time sum: ``sum_t W_t eps_j Q_t``;
* the reward is given once, at the end of the episode (here: where the dart lands), so
  ``Q_t = R_j`` for every ``t`` and both sums become ``M_j R_j`` and ``M_j eps_j R_j`` with
  ``M_j = sum_t W_t`` over the episode's steps.

If every episode had the same length and its features spanned every direction, ``M_j = M``
would be one invertible matrix and would cancel, leaving the identity form. In the dart domain
neither holds: an episode ends when the dart is released (at a step set by the rollout's own
lambda), and only the first few of the 35 basis functions are active before that. The identity
form then lets the weights of never-active basis functions random-walk with the exploration
(they change no throw, so no return ever pulls them back); the feature form leaves every
direction that no rollout's features reach exactly where it was (the pseudo-inverse's null
space), and weighs each rollout's exploration of a basis by how long that basis was active.
``Sigma`` enters ``W`` as the scalar ``phi^T Sigma phi = sigma_w^2 |phi|^2`` per step; a common
scalar of all rollouts cancels in the update, so only the ``1 / |phi_t|^2`` normalisation of each
step stays.

The importance sampler
----------------------
``< . >_w`` is an importance sampler chosen by the user. As in the paper ("discard sample
rollouts with very small importance weights; importance weights ... are proportional to the
relative performance of the rollout"), this module keeps the ``n_best`` highest-return rollouts
of the *whole* history, not only of the last batch, and weights each by its return. A rollout
from an older batch re-uses its stored parameter vector, so its exploration is measured against
the *current* policy: ``eps_j = theta_j - theta_k``. A very good old rollout therefore keeps
pulling the policy towards itself until better ones replace it. Only those ``n_best`` rollouts
are stored, so memory is bounded by ``n_best * D`` numbers whatever the number of updates. Ties
in the return are broken in favour of the older rollout (a stable sort), so the selection is
deterministic.

Why returns must be non-negative
--------------------------------
PoWER is an expectation-maximisation method: it maximises a lower bound on the log of the
expected return, which treats the return as an (improper) probability, and the update above is
a weighted *average* with weights ``R_j / sum R_j``. A negative return would turn the average
into an extrapolation (away from the bad sample, by an unbounded amount as ``sum R_j`` nears 0)
and the bound no longer holds. Use a non-negative reward, e.g. ``exp(-c * distance)``. This
module rejects negative and NaN returns with a ``ValueError`` rather than clipping them.

Example
-------
>>> import numpy as np
>>> target = np.array([1.0, -2.0, 0.5])
>>> learner = Power(np.zeros(3), np.full(3, 0.5), rng=np.random.default_rng(1))
>>> for _ in range(40):
...     policies = learner.ask()
...     returns = np.exp(-np.sum((policies - target) ** 2, axis=1))
...     theta = learner.tell(policies, returns)
>>> bool(np.linalg.norm(theta - target) < 0.2)
True

Design choices
--------------
* Pure algorithm: arrays in, arrays out, no I/O, no environment. The caller runs the rollouts.
* All randomness comes through the ``numpy.random.Generator`` passed as the keyword ``rng``;
  there is no hidden default seed. Same inputs and seed give bitwise-identical asks and thetas.
* ``ask``/``tell`` must alternate; ``tell`` checks that it receives exactly what ``ask`` proposed,
  so a mix-up between batches fails loudly instead of corrupting the policy.
* ``power_update`` is the update as a pure function, usable (and testable) without the class.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["PINV_RTOL", "Power", "PowerSettings", "power_update", "select_best"]


@dataclass(frozen=True)
class PowerSettings:
    """Settings of the PoWER learner (everything except the start policy and ``sigma``)."""

    rollouts_per_update: int = 20
    """Rollouts proposed by one ``ask()`` and consumed by one ``tell()``: a policy update is
    performed every this many rollouts (20 in the paper's section 6)."""

    n_best: int = 10
    """Size of the importance sampler: the update averages over the ``n_best`` highest-return
    rollouts of the whole history so far. Only these are kept in memory."""

    include_mean: bool = True
    """If True, row 0 of every ``ask()`` is the unperturbed current policy ``theta_k``
    (``eps = 0``), so every batch also evaluates the mean policy; the other rows are perturbed."""

    def __post_init__(self) -> None:
        for name in ("rollouts_per_update", "n_best"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ValueError(f"PowerSettings.{name} must be an integer, got {value!r}")
            if value < 1:
                raise ValueError(f"PowerSettings.{name} must be >= 1, got {value}")
        if not isinstance(self.include_mean, bool | np.bool_):
            raise ValueError(
                f"PowerSettings.include_mean must be a bool, got {self.include_mean!r}"
            )
        if self.include_mean and self.rollouts_per_update < 2:
            raise ValueError(
                "PowerSettings.include_mean needs rollouts_per_update >= 2 "
                "(otherwise no rollout explores)"
            )


def _check_returns(returns: np.ndarray, n: int) -> np.ndarray:
    """Return ``returns`` as a float64 (n,) array, or raise ValueError if it is not usable."""
    returns = np.asarray(returns, dtype=np.float64)
    if returns.shape != (n,):
        raise ValueError(f"returns must have shape ({n},), got {returns.shape}")
    if np.isnan(returns).any():
        bad = int(np.flatnonzero(np.isnan(returns))[0])
        raise ValueError(f"returns must not be NaN (PoWER weights rollouts by return), index {bad}")
    if not np.isfinite(returns).all():
        bad = int(np.flatnonzero(~np.isfinite(returns))[0])
        raise ValueError(f"returns must be finite, got {returns[bad]} at index {bad}")
    if (returns < 0).any():
        bad = int(np.argmin(returns))
        raise ValueError(
            f"returns must be non-negative (PoWER weights rollouts by return), "
            f"got {returns[bad]} at index {bad}"
        )
    return returns


def _check_vector(x: np.ndarray, name: str) -> np.ndarray:
    """Return ``x`` as a finite, non-empty float64 1-D array (a copy), or raise ValueError."""
    x = np.array(x, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} must be finite")
    return x


def select_best(returns: np.ndarray, n_best: int) -> np.ndarray:
    """Indices of the ``n_best`` highest returns, best first; ties favour the lower index.

    Parameters
    ----------
    returns : ndarray, shape (n,)
        Returns of ``n`` rollouts.
    n_best : int
        How many to keep; if ``n_best >= n`` all ``n`` indices are returned.

    Returns
    -------
    ndarray of int, shape (min(n, n_best),)
    """
    order = np.argsort(-np.asarray(returns, dtype=np.float64), kind="stable")
    return order[:n_best]


#: Relative cut-off of the pseudo-inverse in the feature-weighted update: directions of
#: ``sum_j R_j M_j`` whose eigenvalue is below this fraction of the largest are left unchanged.
PINV_RTOL = 1e-10


def power_update(
    theta: np.ndarray,
    samples: np.ndarray,
    returns: np.ndarray,
    n_best: int,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """One episodic PoWER update, as a pure function.

    Computes ``theta + (sum_j R_j M_j)^+ sum_j R_j M_j (samples_j - theta)`` over the ``n_best``
    highest-return samples (ties favour the earlier row); with ``weights=None`` (``M_j = I``)
    that is ``theta + sum_j R_j (samples_j - theta) / sum_j R_j``. Nothing is mutated.

    Parameters
    ----------
    theta : ndarray, shape (D,)
        Current policy ``theta_k``.
    samples : ndarray, shape (n, D)
        Parameter vectors of the rollouts in the history (any batch, old or new); their
        exploration is taken relative to the *current* ``theta``.
    returns : ndarray, shape (n,)
        Their returns; finite and non-negative.
    n_best : int
        Size of the importance sampler (>= 1).
    weights : ndarray, shape (n, D) or (n, D, D), optional
        Per-sample weighting matrices ``M_j`` (symmetric, positive semi-definite), or their
        diagonals (then each parameter is a weighted average of its own explorations);
        None: the identity. Directions that no selected sample's ``M_j`` reaches keep their
        value.

    Returns
    -------
    ndarray, shape (D,)
        The new policy ``theta_{k+1}``, a new array. Equal to ``theta`` if all selected returns
        are 0.

    Raises
    ------
    ValueError
        On bad shapes, non-finite values, negative or NaN returns, or ``n_best < 1``.
    """
    theta = _check_vector(theta, "theta")
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[0] == 0 or samples.shape[1] != theta.size:
        raise ValueError(f"samples must have shape (n >= 1, {theta.size}), got {samples.shape}")
    if not np.isfinite(samples).all():
        raise ValueError("samples must be finite")
    returns = _check_returns(returns, samples.shape[0])
    if isinstance(n_best, bool) or not isinstance(n_best, int | np.integer) or n_best < 1:
        raise ValueError(f"n_best must be an integer >= 1, got {n_best!r}")

    best = select_best(returns, int(n_best))
    r = returns[best]
    r_max = r[0]  # best first
    if r_max == 0.0:
        return theta  # already a fresh copy
    # Scale by the largest return first: same weights, but no overflow of the sum for huge
    # returns and no underflow trouble for tiny ones.
    w = r / r_max
    w = w / w.sum()
    eps = samples[best] - theta
    if weights is None:
        return theta + w @ eps
    m = np.asarray(weights, dtype=np.float64)
    n, dim = samples.shape
    if m.shape not in ((n, dim), (n, dim, dim)):
        raise ValueError(
            f"weights must have shape ({n}, {dim}) (diagonal) or ({n}, {dim}, {dim}), got {m.shape}"
        )
    if not np.isfinite(m).all():
        raise ValueError("weights must be finite")
    m = m[best]
    if m.ndim == 2:  # diagonal M_j: a weighted average per parameter, 0 where none reaches it
        a = w @ m
        b = np.einsum("j,jk,jk->k", w, m, eps)
        reached = a > PINV_RTOL * max(float(a.max()), 0.0)
        return theta + np.where(reached, b / np.where(reached, a, 1.0), 0.0)
    a = np.einsum("j,jkl->kl", w, m)
    b = np.einsum("j,jkl,jl->k", w, m, eps)
    return theta + np.linalg.pinv(a, rtol=PINV_RTOL, hermitian=True) @ b


class Power:
    """Ask/tell PoWER learner.

    Holds only the current policy ``theta``, the exploration ``sigma``, the random generator,
    the ``n_best`` best rollouts seen so far (the importance sampler's history) and the batch
    proposed by the last ``ask()``. Usage: repeat ``policies = ask()``, evaluate each row,
    ``tell(policies, returns)``.

    Parameters
    ----------
    theta0 : ndarray, shape (D,)
        Start policy; finite.
    sigma : ndarray, shape (D,)
        Per-parameter exploration standard deviation; finite and >= 0 (0 freezes a parameter).
    settings : PowerSettings, optional
        Batch size, importance sampler size and ``include_mean``; defaults to ``PowerSettings()``.
    rng : numpy.random.Generator
        Keyword-only and required: the only source of randomness (there is no hidden seed).
    weighting : callable, optional
        Keyword-only. ``weighting(policies (n, D)) -> (n, D, D) or (n, D)``: the matrices
        ``M_j`` (or their diagonals) of the feature-weighted update, a pure function of each
        rollout's parameters; None: the identity-weighted update.

    Raises
    ------
    ValueError
        On bad ``theta0``, ``sigma`` or ``settings``.
    TypeError
        If ``rng`` is not a ``numpy.random.Generator``.
    """

    def __init__(
        self,
        theta0: np.ndarray,
        sigma: np.ndarray,
        settings: PowerSettings | None = None,
        *,
        rng: np.random.Generator,
        weighting: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        theta = _check_vector(theta0, "theta0")
        sigma_arr = np.array(sigma, dtype=np.float64)
        if sigma_arr.shape != theta.shape:
            raise ValueError(f"sigma must have shape {theta.shape}, got {sigma_arr.shape}")
        if not np.isfinite(sigma_arr).all():
            raise ValueError("sigma must be finite")
        if (sigma_arr < 0).any():
            raise ValueError("sigma must be non-negative")
        if settings is None:
            settings = PowerSettings()
        if not isinstance(settings, PowerSettings):
            raise ValueError(f"settings must be a PowerSettings, got {type(settings).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._theta = theta
        self._sigma = sigma_arr
        self._settings = settings
        if weighting is not None and not callable(weighting):
            raise TypeError("weighting must be a callable or None")
        self._rng = rng
        self._weighting = weighting
        self._n_updates = 0
        dim = theta.size
        # The importance sampler's history: at most n_best rollouts, best first.
        self._best_policies = np.empty((0, dim), dtype=np.float64)
        self._best_returns = np.empty(0, dtype=np.float64)
        self._pending: np.ndarray | None = None

    @property
    def theta(self) -> np.ndarray:
        """Copy of the current policy ``theta_k``, shape (D,)."""
        return self._theta.copy()

    @property
    def sigma(self) -> np.ndarray:
        """Copy of the exploration standard deviations, shape (D,)."""
        return self._sigma.copy()

    @property
    def settings(self) -> PowerSettings:
        """The (immutable) settings."""
        return self._settings

    @property
    def n_updates(self) -> int:
        """Number of ``tell()`` calls (policy updates) so far."""
        return self._n_updates

    @property
    def best_policies(self) -> np.ndarray:
        """Copy of the importance sampler's history, best first, shape (<= n_best, D)."""
        return self._best_policies.copy()

    @property
    def best_returns(self) -> np.ndarray:
        """Returns of :attr:`best_policies`, best first, shape (<= n_best,)."""
        return self._best_returns.copy()

    def ask(self) -> np.ndarray:
        """Propose the next batch of policies to evaluate.

        Returns
        -------
        ndarray, shape (rollouts_per_update, D)
            ``theta_k + eps`` with ``eps ~ N(0, diag(sigma**2))`` per row; row 0 is ``theta_k``
            itself if ``include_mean``. A copy: changing it does not affect the learner.

        Raises
        ------
        RuntimeError
            If the previous ``ask()`` has not been answered by ``tell()``.
        """
        if self._pending is not None:
            raise RuntimeError("ask() called twice without tell(): evaluate and tell() first")
        n = self._settings.rollouts_per_update
        n_mean = 1 if self._settings.include_mean else 0
        eps = self._rng.standard_normal((n - n_mean, self._theta.size)) * self._sigma
        policies = np.vstack([np.tile(self._theta, (n_mean, 1)), self._theta + eps])
        self._pending = policies
        return policies.copy()

    def tell(self, policies: np.ndarray, returns: np.ndarray) -> np.ndarray:
        """Record the returns of the last asked batch and update the policy.

        Parameters
        ----------
        policies : ndarray, shape (rollouts_per_update, D)
            Exactly the array returned by the last ``ask()``.
        returns : ndarray, shape (rollouts_per_update,)
            Their returns; finite and non-negative.

        Returns
        -------
        ndarray, shape (D,)
            Copy of the new policy ``theta_{k+1}``.

        Raises
        ------
        RuntimeError
            If there was no ``ask()`` to answer.
        ValueError
            If ``policies`` differ from what ``ask()`` returned, or ``returns`` has the wrong
            length or contains negative, NaN or infinite values. The learner is unchanged and
            the batch stays pending, so a corrected ``tell()`` can follow.
        """
        if self._pending is None:
            raise RuntimeError("tell() called without a preceding ask()")
        policies = np.asarray(policies, dtype=np.float64)
        if policies.shape != self._pending.shape:
            raise ValueError(
                f"policies must have shape {self._pending.shape} (as returned by ask()), "
                f"got {policies.shape}"
            )
        if not np.array_equal(policies, self._pending):
            raise ValueError("policies differ from those returned by the last ask()")
        returns = _check_returns(returns, policies.shape[0])

        # History first, then the new batch: the stable sort then favours older rollouts on ties.
        all_policies = np.vstack([self._best_policies, self._pending])
        all_returns = np.concatenate([self._best_returns, returns])
        n_best = self._settings.n_best
        keep = select_best(all_returns, n_best)
        weights = None
        if self._weighting is not None:
            # Only the selected rows enter the update; the others get zero matrices.
            chosen = np.asarray(self._weighting(all_policies[keep]), dtype=np.float64)
            weights = np.zeros((all_policies.shape[0], *chosen.shape[1:]))
            weights[keep] = chosen
        self._theta = power_update(self._theta, all_policies, all_returns, n_best, weights)
        self._best_policies = all_policies[keep]
        self._best_returns = all_returns[keep]
        self._pending = None
        self._n_updates += 1
        return self._theta.copy()
