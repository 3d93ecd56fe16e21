"""Dynamic Movement Primitives for joint 2 of the dart arm (paper, section 5).

The DMP generates the desired trajectory of the actuated joint::

    kappa v' = K (g - x) - Q v + (g - x0) f(s)
    kappa x' = v
    kappa s' = -alpha s                      (so s(t) = exp(-alpha t / kappa))
    f(s)     = sum_i w_i psi_i(s) / sum_i psi_i(s),   psi_i(s) = exp(-h_i (s - c_i)^2)

with x the desired angle of joint 2 (rad), x0 its start (the hanging pose, 0) and g the goal.
The policy is the 37-D vector ``theta = [lambda, g, w_1 .. w_35]``: lambda is the phase at which
the dart is released (the first control step with s <= lambda), g the goal, w the weights.

Discretisation: the equations are integrated with the physics time step dt (2 ms) by
semi-implicit Euler (v first, then x with the new v), the phase in closed form. The desired
velocity handed to the PD tracker is x' = v / kappa. The desired angle is clipped inside the
joint range (and its velocity zeroed where clipped): otherwise g drifts far past the range.

Batches in closed form: with x0 = 0 the DMP is a linear system driven by the inputs
``g K`` and ``g w_i phi_i(s(t))`` (phi_i the normalised basis functions), so the trajectory is
``x(t) = g A(t) + sum_i (g w_i) B_i(t)``, where A and B_i are the responses to unit inputs,
integrated once with the same Euler scheme. A batch of policies is then one small matrix
product; it agrees with step-by-step integration (`integrate`) to about 1e-13 rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BASIS = 35
N_PARAMS = N_BASIS + 2  # lambda, g, w_1..w_35
LAMBDA, GOAL = 0, 1
WEIGHTS = slice(2, N_PARAMS)
PARAM_NAMES: tuple[str, ...] = ("lambda", "g", *(f"w_{i}" for i in range(1, N_BASIS + 1)))
"""Names of the policy parameters, in theta's order: the one list every module uses."""


def param_index(name: str) -> int:
    """Column of a policy parameter in theta: "lambda" 0, "g" 1, "w_1".."w_35" (also written
    "w1" or "w01") 2..36; ValueError naming the accepted names otherwise."""
    if name in ("lambda", "g"):
        return PARAM_NAMES.index(name)
    digits = name[1:].lstrip("_")
    if name.startswith("w") and digits.isdigit() and 1 <= int(digits) <= N_BASIS:
        return 1 + int(digits)
    raise ValueError(
        f"unknown policy parameter {name!r}; expected 'lambda', 'g' or 'w_1'..'w_{N_BASIS}'"
    )


ACTIVE_THRESHOLD = 0.01
"""A basis function counts as active before release when its normalised activation phi_i
reaches this value at some control step before the release (`DMP.active_basis`)."""


@dataclass(frozen=True)
class DMPConfig:
    """Settings of the movement primitive (defaults: the domain design documented in README.md)."""

    kappa: float = 1.0
    """Temporal scaling factor (s)."""
    alpha: float = 4.0
    """Phase decay rate: s(t) = exp(-alpha t / kappa); s(1 s) = 0.018."""
    K: float = 100.0
    """Spring constant; with Q = 20 the system is critically damped (Q^2 = 4 K)."""
    Q: float = 20.0
    """Damping term."""
    n_basis: int = N_BASIS
    """Number of Gaussian basis functions; centres c_i = exp(-alpha linspace(0, 1, n))."""
    dt: float = 0.002
    """Integration step (s), equal to the physics time step."""
    max_steps: int = 1000
    """Longest movement (steps): a dart still held at 2 s is released then."""
    x0: float = 0.0
    """Start angle of joint 2 (rad): the hanging pose. Must be 0 for the closed form."""
    q_limit: float = 2.5
    """|desired angle| is clipped to this (rad), 0.1 rad inside the joint's +-2.6 range."""

    def __post_init__(self):
        if self.x0 != 0.0:
            raise ValueError("the closed-form DMP needs x0 = 0 (the hanging pose)")
        if self.n_basis < 1 or self.max_steps < 1 or self.dt <= 0 or self.kappa <= 0:
            raise ValueError("DMPConfig needs n_basis >= 1, max_steps >= 1, dt > 0, kappa > 0")


def centres_and_widths(config: DMPConfig) -> tuple[np.ndarray, np.ndarray]:
    """Basis centres c_i (in phase) and widths h_i = 1 / (c_{i+1} - c_i)^2."""
    c = np.exp(-config.alpha * np.linspace(0.0, 1.0, config.n_basis))
    gaps = np.abs(np.diff(c))
    gaps = np.append(gaps, gaps[-1]) if gaps.size else np.array([1.0])
    return c, 1.0 / gaps**2


def phase(config: DMPConfig) -> np.ndarray:
    """Phase s at the control steps t_i = i dt, i = 0 .. max_steps."""
    t = np.arange(config.max_steps + 1) * config.dt
    return np.exp(-config.alpha * t / config.kappa)


def normalised_basis(s: np.ndarray, config: DMPConfig) -> np.ndarray:
    """phi_i(s) = psi_i(s) / sum_j psi_j(s), shape (len(s), n_basis)."""
    c, h = centres_and_widths(config)
    psi = np.exp(-h * (np.asarray(s)[:, None] - c) ** 2)
    return psi / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300)


def release_steps(lambdas, config: DMPConfig) -> np.ndarray:
    """First control step i with s(t_i) <= lambda (max_steps if the phase never gets there)."""
    s = phase(config)
    lam = np.asarray(lambdas, dtype=float)
    # s is decreasing; count the steps with s > lambda.
    return np.minimum(np.searchsorted(-s, -lam, side="left"), config.max_steps).astype(np.int64)


def integrate(theta, config: DMPConfig = DMPConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Reference step-by-step integration of one policy: desired angle and velocity.

    Returns arrays of length max_steps + 1 (values at t_0 .. t_max), clipped to the joint range.
    """
    theta = np.asarray(theta, dtype=float)
    g, w = theta[GOAL], theta[WEIGHTS]
    s = phase(config)
    f = normalised_basis(s, config) @ w
    x, v = config.x0, 0.0
    xs = np.empty(s.size)
    vs = np.empty(s.size)
    k = config.dt / config.kappa
    for i in range(s.size):
        xs[i], vs[i] = x, v / config.kappa
        v = v + k * (config.K * (g - x) - config.Q * v + (g - config.x0) * f[i])
        x = x + k * v
    return _clip(xs[None], vs[None], config)


def _clip(x: np.ndarray, xd: np.ndarray, config: DMPConfig) -> tuple[np.ndarray, np.ndarray]:
    clipped = np.abs(x) > config.q_limit
    return np.clip(x, -config.q_limit, config.q_limit), np.where(clipped, 0.0, xd)


class DMP:
    """Batched DMP in closed form (see the module docstring).

    ``DMP(config).trajectory(thetas)`` gives the desired angle and velocity of joint 2 for a
    batch of policies, shapes (B, max_steps + 1).
    """

    def __init__(self, config: DMPConfig = DMPConfig()):
        self.config = config
        s = phase(config)
        self.phase = s
        phi = normalised_basis(s, config)
        n = s.size
        # Responses to unit inputs u(t): constant K (the goal term) and phi_i(s(t)).
        inputs = np.concatenate([np.full((n, 1), config.K), phi], axis=1)  # (n, 1 + n_basis)
        x = np.zeros(inputs.shape[1])
        v = np.zeros(inputs.shape[1])
        xs = np.empty((n, inputs.shape[1]))
        vs = np.empty((n, inputs.shape[1]))
        k = config.dt / config.kappa
        for i in range(n):
            xs[i], vs[i] = x, v / config.kappa
            v = v + k * (inputs[i] - config.K * x - config.Q * v)
            x = x + k * v
        self._x_resp = np.ascontiguousarray(xs.T)  # (1 + n_basis, n)
        self._v_resp = np.ascontiguousarray(vs.T)

    def trajectory(
        self, thetas, n_steps: int | None = None, *, clip: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Desired angle and velocity, each (B, n_steps + 1), clipped to the joint range.

        `n_steps` (default max_steps) limits the result to the steps t_0 .. t_{n_steps}.
        ``clip=False``: the DMP's own trajectory, before the clip (what a policy asks for, for
        comparing policies whose clipped trajectories coincide).
        """
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        n = (
            self.config.max_steps + 1
            if n_steps is None
            else min(n_steps, self.config.max_steps) + 1
        )
        g = thetas[:, GOAL]
        coeff = np.concatenate([g[:, None], g[:, None] * thetas[:, WEIGHTS]], axis=1)
        # einsum without BLAS: each row is computed the same way whatever the batch size,
        # so a policy's trajectory does not depend on what else is in its batch.
        x = np.einsum("bk,kt->bt", coeff, self._x_resp[:, :n])
        xd = np.einsum("bk,kt->bt", coeff, self._v_resp[:, :n])
        return _clip(x, xd, self.config) if clip else (x, xd)

    def release_steps(self, thetas) -> np.ndarray:
        """Release step of each policy in the batch."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        return release_steps(thetas[:, LAMBDA], self.config)

    def _basis_sums(self) -> tuple[np.ndarray, np.ndarray]:
        """Per release step r: sum_{t<r} phi_t phi_t^T / |phi_t|^2 and max_{t<r} phi_t."""
        if not hasattr(self, "_cum_w"):
            phi = normalised_basis(self.phase, self.config)  # (max_steps + 1, n_basis)
            norm2 = np.maximum(np.einsum("ti,ti->t", phi, phi), 1e-300)
            outer = np.einsum("ti,tj->tij", phi, phi) / norm2[:, None, None]
            nb = self.config.n_basis
            self._cum_w = np.concatenate([np.zeros((1, nb, nb)), np.cumsum(outer, axis=0)])
            self._cum_max = np.concatenate([np.zeros((1, nb)), np.maximum.accumulate(phi, axis=0)])
        return self._cum_w, self._cum_max

    def power_weighting(self, thetas, full: bool = False, release=None) -> np.ndarray:
        """PoWER's matrices M_j of the paper's feature-weighted update: (B, 37, 37) if `full`,
        else their diagonals (B, 37) (`repro.learning.power` says why the diagonal is the default).

        For the weights: ``sum_t W_t`` with ``W_t = phi_t phi_t^T / (phi_t^T phi_t)`` over the
        control steps before the rollout's release (the paper's ``W(s, t)`` with
        ``Sigma = sigma_w^2 I``; the common factor ``1 / sigma_w^2`` cancels in the update and is
        left out). For lambda and g, which are not feature weights: 1 on the diagonal. The
        matrix is block-diagonal, so the three groups are updated independently. `release`:
        the rollouts' release steps when something else than lambda brought them forward (a
        domain variant's release deadline); default the DMP's own.
        """
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        cum_w, _ = self._basis_sums()
        r = self.release_steps(thetas) if release is None else np.asarray(release)
        if not full:
            out = np.ones(thetas.shape)
            out[:, WEIGHTS] = np.einsum("bii->bi", cum_w[r])
            return out
        out = np.zeros((thetas.shape[0], thetas.shape[1], thetas.shape[1]))
        out[:, LAMBDA, LAMBDA] = 1.0
        out[:, GOAL, GOAL] = 1.0
        out[:, WEIGHTS, WEIGHTS] = cum_w[r]
        return out

    def active_basis(self, thetas, threshold: float = ACTIVE_THRESHOLD) -> np.ndarray:
        """(B, n_basis) bool: basis i reaches ``phi_i >= threshold`` before the release.

        A weight whose basis is not active before its policy's release changes nothing the
        arm does (the dart has left the hand when that basis switches on).
        """
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        _, cum_max = self._basis_sums()
        return cum_max[self.release_steps(thetas)] >= threshold


def default_policy(lam: float = 0.5, goal: float = 1.0) -> np.ndarray:
    """The start policy: release at phase `lam`, goal `goal`, all weights 0."""
    theta = np.zeros(N_PARAMS)
    theta[LAMBDA], theta[GOAL] = lam, goal
    return theta
