"""Tests of repro.learning.power: the episodic PoWER update and its ask/tell learner."""

from __future__ import annotations

import numpy as np
import pytest

from repro.learning.power import Power, PowerSettings, power_update, select_best


def _learner(dim: int = 3, seed: int = 0, **settings: object) -> Power:
    return Power(
        np.zeros(dim),
        np.full(dim, 0.5),
        PowerSettings(**settings),  # type: ignore[arg-type]
        rng=np.random.default_rng(seed),
    )


# --- power_update ------------------------------------------------------------------------------


def test_power_update_hand_checked() -> None:
    theta = np.array([1.0, -1.0])
    samples = np.array([[2.0, -1.0], [1.0, 1.0], [4.0, 2.0]])
    returns = np.array([1.0, 3.0, 2.0])
    # n_best = 2 keeps rows 1 (R=3) and 2 (R=2); eps = [0, 2] and [3, 3] relative to theta:
    # theta + (3 * [0, 2] + 2 * [3, 3]) / 5 = [1 + 6/5, -1 + 12/5].
    expected = np.array([1.0 + 6.0 / 5.0, -1.0 + 12.0 / 5.0])
    np.testing.assert_allclose(power_update(theta, samples, returns, n_best=2), expected)
    # n_best = 3 uses all: theta + (1 * [1, 0] + 3 * [0, 2] + 2 * [3, 3]) / 6.
    expected_all = np.array([1.0 + 7.0 / 6.0, -1.0 + 12.0 / 6.0])
    np.testing.assert_allclose(power_update(theta, samples, returns, n_best=3), expected_all)
    # n_best larger than the history also uses all.
    np.testing.assert_allclose(power_update(theta, samples, returns, n_best=50), expected_all)
    # n_best = 1 jumps to the best sample.
    np.testing.assert_allclose(power_update(theta, samples, returns, n_best=1), samples[1])


def test_power_update_does_not_mutate_and_returns_new_array() -> None:
    theta = np.array([0.5, 0.5])
    samples = np.array([[1.0, 0.0], [0.0, 1.0]])
    returns = np.array([1.0, 2.0])
    copies = (theta.copy(), samples.copy(), returns.copy())
    new = power_update(theta, samples, returns, n_best=2)
    for before, after in zip(copies, (theta, samples, returns), strict=True):
        np.testing.assert_array_equal(before, after)
    assert new is not theta
    new[0] = 99.0
    assert theta[0] == 0.5


def test_power_update_all_zero_returns_keeps_theta() -> None:
    theta = np.array([1.0, 2.0, 3.0])
    samples = np.array([[9.0, 9.0, 9.0], [-9.0, 0.0, 4.0]])
    new = power_update(theta, samples, np.zeros(2), n_best=2)
    np.testing.assert_array_equal(new, theta)
    # Only the selected returns matter: the best one is 0 only if all are.
    new = power_update(theta, samples, np.array([0.0, 1e-300]), n_best=1)
    np.testing.assert_allclose(new, samples[1])


def test_power_update_scale_invariant_and_no_overflow() -> None:
    theta = np.zeros(2)
    samples = np.array([[1.0, 0.0], [0.0, 1.0]])
    small = power_update(theta, samples, np.array([1.0, 1.7]), n_best=2)
    # 1e308 + 1.7e308 overflows to inf in float64; the update must not.
    huge = power_update(theta, samples, np.array([1e308, 1.7e308]), n_best=2)
    np.testing.assert_allclose(small, [1.0 / 2.7, 1.7 / 2.7])
    np.testing.assert_allclose(huge, small)


def test_select_best_ties_favour_earlier() -> None:
    np.testing.assert_array_equal(select_best(np.array([1.0, 2.0, 2.0, 0.5]), 2), [1, 2])
    np.testing.assert_array_equal(select_best(np.array([2.0, 1.0, 2.0]), 1), [0])


@pytest.mark.parametrize(
    ("returns", "match"),
    [
        (np.array([1.0, -0.1]), "non-negative"),
        (np.array([np.nan, 1.0]), "NaN"),
        (np.array([np.inf, 1.0]), "finite"),
        (np.array([1.0, 1.0, 1.0]), "shape"),
    ],
)
def test_power_update_rejects_bad_returns(returns: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        power_update(np.zeros(2), np.ones((2, 2)), returns, n_best=2)


def test_power_update_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="samples"):
        power_update(np.zeros(2), np.ones((2, 3)), np.ones(2), n_best=1)
    with pytest.raises(ValueError, match="samples"):
        power_update(np.zeros(2), np.ones(2), np.ones(2), n_best=1)
    with pytest.raises(ValueError, match="samples"):
        power_update(np.zeros(2), np.ones((0, 2)), np.ones(0), n_best=1)
    with pytest.raises(ValueError, match="theta"):
        power_update(np.zeros((2, 1)), np.ones((2, 2)), np.ones(2), n_best=1)
    with pytest.raises(ValueError, match="n_best"):
        power_update(np.zeros(2), np.ones((2, 2)), np.ones(2), n_best=0)


# --- importance sampler over the whole history ---------------------------------------------------


def test_old_excellent_sample_keeps_pulling() -> None:
    learner = _learner(dim=2, seed=3, rollouts_per_update=3, n_best=2)
    batch1 = learner.ask()
    theta1 = learner.tell(batch1, np.array([0.0, 10.0, 1.0]))
    np.testing.assert_allclose(theta1, (10.0 * batch1[1] + 1.0 * batch1[2]) / 11.0)

    batch2 = learner.ask()
    np.testing.assert_array_equal(batch2[0], theta1)
    returns2 = np.array([2.0, 0.5, 0.5])
    theta2 = learner.tell(batch2, returns2)
    # The two best of the whole history: batch1 row 1 (R=10, an old sample, its eps measured
    # from the *current* theta1) and batch2 row 0 (R=2, eps = 0).
    expected = theta1 + (10.0 * (batch1[1] - theta1) + 2.0 * (batch2[0] - theta1)) / 12.0
    np.testing.assert_allclose(theta2, expected)
    # A last-batch-only sampler would have given something else.
    last_batch_only = power_update(theta1, batch2, returns2, n_best=2)
    assert np.linalg.norm(theta2 - last_batch_only) > 1e-3
    np.testing.assert_array_equal(learner.best_policies[0], batch1[1])
    np.testing.assert_array_equal(learner.best_returns, [10.0, 2.0])


def test_history_is_bounded_and_holds_best_of_all() -> None:
    learner = _learner(dim=4, seed=5, rollouts_per_update=7, n_best=5)
    rng = np.random.default_rng(99)
    seen_returns: list[np.ndarray] = []
    seen_policies: list[np.ndarray] = []
    for _ in range(30):
        policies = learner.ask()
        returns = rng.exponential(size=7)
        learner.tell(policies, returns)
        seen_returns.append(returns)
        seen_policies.append(policies)
        all_r = np.concatenate(seen_returns)
        # Best-so-far return is the running maximum of everything told.
        assert learner.best_returns[0] == all_r.max()
        np.testing.assert_array_equal(learner.best_returns, np.sort(all_r)[::-1][:5])
    assert learner.best_policies.shape == (5, 4)
    all_p = np.vstack(seen_policies)
    np.testing.assert_array_equal(learner.best_policies[0], all_p[np.argmax(all_r)])
    assert learner.n_updates == 30


# --- convergence on a synthetic problem with a known optimum -------------------------------------

_DIM = 6
_THETA_STAR = np.linspace(-1.0, 1.0, _DIM) * 4.0 / np.linalg.norm(np.linspace(-1.0, 1.0, _DIM))


def _synthetic_return(policies: np.ndarray) -> np.ndarray:
    return np.exp(-np.sum((policies - _THETA_STAR) ** 2, axis=1) / 8.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_power_converges_on_synthetic_problem(seed: int) -> None:
    # Measured over 200 seeds (D = 6, start distance 4, sigma 0.2, 20 rollouts, n_best 10):
    # 21-32 updates (median 24) to get within 5 % of the start distance; after 40 updates the
    # distance was at most 3.8 % of the start distance.
    learner = Power(
        np.zeros(_DIM), np.full(_DIM, 0.2), PowerSettings(), rng=np.random.default_rng(seed)
    )
    d0 = np.linalg.norm(learner.theta - _THETA_STAR)
    running_best = -np.inf
    for _ in range(40):
        policies = learner.ask()
        returns = _synthetic_return(policies)
        running_best = max(running_best, returns.max())
        learner.tell(policies, returns)
        assert learner.best_returns[0] == running_best
    d = np.linalg.norm(learner.theta - _THETA_STAR)
    assert d < 0.05 * d0
    r0 = _synthetic_return(np.zeros((1, _DIM)))[0]
    r_final = _synthetic_return(learner.theta[None, :])[0]
    assert r0 < 0.14
    assert r_final > 0.99


# --- determinism --------------------------------------------------------------------------------


def _trace(seed: int, n: int = 5) -> list[bytes]:
    learner = _learner(dim=4, seed=seed, rollouts_per_update=6, n_best=3)
    out = []
    for _ in range(n):
        policies = learner.ask()
        returns = np.exp(-np.sum((policies - 1.0) ** 2, axis=1))
        theta = learner.tell(policies, returns)
        out += [policies.tobytes(), theta.tobytes()]
    return out


def test_same_seed_same_result_bitwise() -> None:
    assert _trace(7) == _trace(7)


def test_different_seeds_differ() -> None:
    a, b = _trace(7), _trace(8)
    assert a[0] != b[0]
    assert a[-1] != b[-1]


# --- exploration --------------------------------------------------------------------------------


def test_include_mean_puts_theta_in_row_zero() -> None:
    learner = _learner(dim=3, seed=1, rollouts_per_update=5)
    for _ in range(3):
        theta = learner.theta
        policies = learner.ask()
        assert policies.shape == (5, 3)
        np.testing.assert_array_equal(policies[0], theta)
        assert not np.any(np.all(policies[1:] == theta, axis=1))
        learner.tell(policies, np.arange(5.0))
    assert not np.array_equal(learner.theta, np.zeros(3))


def test_without_include_mean_all_rows_explore() -> None:
    learner = _learner(dim=3, seed=1, rollouts_per_update=5, include_mean=False)
    policies = learner.ask()
    assert policies.shape == (5, 3)
    assert not np.any(np.all(policies == learner.theta, axis=1))


def test_exploration_has_per_parameter_sigma_and_zero_sigma_freezes() -> None:
    sigma = np.array([0.1, 1.0, 10.0, 0.0])
    theta0 = np.array([1.0, 2.0, 3.0, 4.0])
    learner = Power(
        theta0,
        sigma,
        PowerSettings(rollouts_per_update=4001, include_mean=True),
        rng=np.random.default_rng(2),
    )
    policies = learner.ask()
    eps = policies[1:] - theta0
    np.testing.assert_allclose(eps[:, :3].std(axis=0), sigma[:3], rtol=0.05)
    assert np.all(np.abs(eps[:, :3].mean(axis=0)) < 4 * sigma[:3] / np.sqrt(4000))
    theta1 = learner.tell(policies, np.random.default_rng(0).uniform(size=4001))
    assert theta1[3] == 4.0
    assert not np.array_equal(theta1[:3], theta0[:3])


# --- misuse -------------------------------------------------------------------------------------


def test_ask_twice_without_tell_raises() -> None:
    learner = _learner()
    learner.ask()
    with pytest.raises(RuntimeError, match="twice"):
        learner.ask()


def test_tell_without_ask_raises() -> None:
    with pytest.raises(RuntimeError, match="ask"):
        _learner().tell(np.zeros((20, 3)), np.ones(20))


@pytest.mark.parametrize("bad", [-1.0, np.nan, np.inf])
def test_tell_rejects_bad_returns_and_leaves_learner_usable(bad: float) -> None:
    learner = _learner(rollouts_per_update=4)
    policies = learner.ask()
    returns = np.array([1.0, bad, 0.5, 0.2])
    with pytest.raises(ValueError, match="returns"):
        learner.tell(policies, returns)
    assert learner.n_updates == 0
    np.testing.assert_array_equal(learner.theta, np.zeros(3))
    learner.tell(policies, np.abs(np.nan_to_num(returns, posinf=1.0)))
    assert learner.n_updates == 1


def test_tell_checks_policies_and_returns_shapes() -> None:
    learner = _learner(rollouts_per_update=4)
    policies = learner.ask()
    with pytest.raises(ValueError, match="shape"):
        learner.tell(policies[:3], np.ones(3))
    with pytest.raises(ValueError, match="shape"):
        learner.tell(policies[:, :2], np.ones(4))
    with pytest.raises(ValueError, match="returns"):
        learner.tell(policies, np.ones(3))
    changed = policies.copy()
    changed[2, 1] += 1e-9
    with pytest.raises(ValueError, match="differ"):
        learner.tell(changed, np.ones(4))
    # Mutating the asked array does not corrupt the learner's own copy.
    policies[0, 0] = 123.0
    with pytest.raises(ValueError, match="differ"):
        learner.tell(policies, np.ones(4))


@pytest.mark.parametrize(
    ("theta0", "sigma", "match"),
    [
        (np.zeros((2, 2)), np.ones((2, 2)), "theta0"),
        (np.zeros(0), np.ones(0), "theta0"),
        (np.array([0.0, np.nan]), np.ones(2), "theta0"),
        (np.zeros(3), np.ones(2), "sigma"),
        (np.zeros(2), np.array([1.0, -0.1]), "sigma"),
        (np.zeros(2), np.array([1.0, np.inf]), "sigma"),
    ],
)
def test_constructor_rejects_bad_vectors(theta0: np.ndarray, sigma: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Power(theta0, sigma, rng=np.random.default_rng(0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_best": 0}, "n_best"),
        ({"rollouts_per_update": 0}, "rollouts_per_update"),
        ({"rollouts_per_update": 2.5}, "rollouts_per_update"),
        ({"n_best": True}, "n_best"),
        ({"rollouts_per_update": 1, "include_mean": True}, "include_mean"),
    ],
)
def test_settings_rejects_bad_values(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PowerSettings(**kwargs)  # type: ignore[arg-type]


def test_constructor_requires_generator() -> None:
    with pytest.raises(TypeError, match="rng"):
        Power(np.zeros(2), np.ones(2), rng=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="settings"):
        Power(np.zeros(2), np.ones(2), {"n_best": 3}, rng=np.random.default_rng(0))  # type: ignore[arg-type]


def test_theta_property_is_a_copy() -> None:
    learner = _learner()
    theta = learner.theta
    theta[0] = 5.0
    assert learner.theta[0] == 0.0
    theta0 = np.array([1.0, 2.0])
    learner = Power(theta0, np.ones(2), rng=np.random.default_rng(0))
    theta0[0] = 7.0
    assert learner.theta[0] == 1.0


# --- the feature-weighted update ------------------------------------------------------------


def test_feature_update_with_identity_matrices_equals_the_identity_update() -> None:
    rng = np.random.default_rng(3)
    theta = rng.normal(size=4)
    samples = theta + rng.normal(size=(6, 4))
    returns = rng.uniform(0.1, 1.0, 6)
    eye = np.broadcast_to(np.eye(4), (6, 4, 4))
    np.testing.assert_allclose(
        power_update(theta, samples, returns, 4, eye), power_update(theta, samples, returns, 4)
    )


def test_feature_update_hand_checked_diagonal() -> None:
    # Two rollouts, two parameters; M_1 = diag(1, 0), M_2 = diag(3, 1), returns 1 and 1.
    # Parameter 0: (1*1*e10 + 1*3*e20) / (1*1 + 1*3); parameter 1: only rollout 2 counts.
    theta = np.array([0.0, 0.0])
    samples = np.array([[1.0, 5.0], [2.0, -1.0]])
    m = np.array([np.diag([1.0, 0.0]), np.diag([3.0, 1.0])])
    new = power_update(theta, samples, np.array([1.0, 1.0]), 2, m)
    np.testing.assert_allclose(new, [(1.0 + 6.0) / 4.0, -1.0])
    # The same given as diagonals (n, D).
    diag = power_update(theta, samples, np.array([1.0, 1.0]), 2, np.array([[1.0, 0.0], [3, 1]]))
    np.testing.assert_allclose(diag, new)


def test_diagonal_feature_update_is_a_bounded_average_per_parameter() -> None:
    rng = np.random.default_rng(2)
    theta = np.zeros(5)
    eps = rng.normal(size=(9, 5))
    m = rng.uniform(0.0, 1.0, (9, 5)) ** 6  # some nearly unreached parameters
    m[:, 4] = 0.0
    new = power_update(theta, theta + eps, rng.uniform(0.1, 1.0, 9), 9, m)
    assert new[4] == 0.0
    assert np.all(np.abs(new[:4]) <= np.abs(eps[:, :4]).max(axis=0) + 1e-12)


def test_feature_update_leaves_directions_no_rollout_reaches_unchanged() -> None:
    rng = np.random.default_rng(0)
    theta = np.array([0.5, 1.0, 7.0])
    samples = theta + rng.normal(size=(8, 3))
    m = np.zeros((8, 3, 3))
    m[:, 0, 0] = 1.0
    m[:, 1, 1] = rng.uniform(0.5, 2.0, 8)  # parameter 2 is never active
    new = power_update(theta, samples, rng.uniform(0.1, 1.0, 8), 8, m)
    assert new[2] == theta[2]
    assert not np.allclose(new[:2], theta[:2])


def test_feature_update_full_matrix_solves_the_weighted_normal_equations() -> None:
    rng = np.random.default_rng(5)
    d, n = 3, 7
    theta = rng.normal(size=d)
    samples = theta + rng.normal(size=(n, d))
    returns = rng.uniform(0.2, 1.0, n)
    a = rng.normal(size=(n, d, d))
    m = np.einsum("jik,jlk->jil", a, a)  # symmetric positive definite per rollout
    new = power_update(theta, samples, returns, n, m)
    lhs = np.einsum("j,jkl->kl", returns, m)
    rhs = np.einsum("j,jkl,jl->k", returns, m, samples - theta)
    np.testing.assert_allclose(lhs @ (new - theta), rhs, atol=1e-10)


def test_feature_update_rejects_bad_weights() -> None:
    with pytest.raises(ValueError, match="weights must have shape"):
        power_update(np.zeros(2), np.ones((2, 2)), np.ones(2), 2, np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match="weights must be finite"):
        power_update(np.zeros(2), np.ones((2, 2)), np.ones(2), 2, np.full((2, 2, 2), np.nan))


def test_learner_with_weighting_solves_a_quadratic_and_keeps_dead_parameters() -> None:
    target = np.array([1.0, -2.0, 0.5, 3.0])

    def weighting(policies: np.ndarray) -> np.ndarray:
        m = np.zeros((policies.shape[0], 4, 4))
        m[:, :3, :3] = np.eye(3)  # parameter 3 never reaches the "motion"
        return m

    learner = Power(np.zeros(4), np.full(4, 0.5), rng=np.random.default_rng(1), weighting=weighting)
    for _ in range(60):
        policies = learner.ask()
        returns = np.exp(-np.sum((policies[:, :3] - target[:3]) ** 2, axis=1))
        theta = learner.tell(policies, returns)
    assert np.linalg.norm(theta[:3] - target[:3]) < 0.2
    assert theta[3] == 0.0  # identity PoWER would let it random-walk


def test_learner_rejects_a_weighting_that_is_not_callable() -> None:
    with pytest.raises(TypeError, match="weighting"):
        Power(np.zeros(2), np.ones(2), rng=np.random.default_rng(0), weighting=3)  # type: ignore[arg-type]
