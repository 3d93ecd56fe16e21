"""Contextual REPS (repro.learning.creps) and its dart driver (repro.learning.creps_dart)."""

from __future__ import annotations

import numpy as np
import pytest

import dmc_dart
from repro.learning.creps import (
    KL_TOLERANCE,
    Creps,
    CrepsSettings,
    LinearGaussianPolicy,
    sample_kl,
    solve_dual,
    weighted_ml,
)
from repro.learning.creps_dart import (
    DartCrepsConfig,
    initial_policy,
    rbf_features,
    returns_of,
    run_creps_dart,
)
from repro.learning.dmp import default_policy
from repro.learning.engine import Engine

# --- the known-answer problem: a linear-Gaussian contextual bandit ------------------------------

A_STAR = np.array([1.0, -2.0])
GAIN_STAR = np.array([[0.5], [1.5]])


def _linear(s: np.ndarray) -> np.ndarray:
    return np.asarray(s, dtype=float).reshape(-1, 1)


def _quadratic(s: np.ndarray) -> np.ndarray:
    s = _linear(s)
    return np.hstack([s, s**2])


def _bandit_return(s: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    return -np.sum((thetas - (A_STAR + s[:, None] * GAIN_STAR.T)) ** 2, axis=1)


def _bandit(seed: int, n_updates: int = 60, epsilon: float = 0.5, batch: int = 40):
    policy = LinearGaussianPolicy.initial(np.zeros(2), np.full(2, 2.0), n_features=1)
    # The value of a context under a linear-Gaussian policy is quadratic in s: baseline [s, s^2].
    learner = Creps(
        policy, _linear, _quadratic, CrepsSettings(epsilon), rng=np.random.default_rng(seed)
    )
    contexts = np.random.default_rng(1000 + seed)
    for _ in range(n_updates):
        s = contexts.uniform(-1.0, 1.0, batch)
        thetas = learner.ask(s)
        learner.tell(thetas, _bandit_return(s, thetas))
    return learner


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bandit_mean_reaches_the_known_optimum(seed: int) -> None:
    # Measured (seeds 0-2, 60 updates of 40): |a - a*| and |A - A*| below 2e-3, the policy's
    # standard deviations shrunk from 2 to about 2.5e-3.
    learner = _bandit(seed)
    pol = learner.policy
    np.testing.assert_allclose(pol.a, A_STAR, atol=0.02)
    np.testing.assert_allclose(pol.A, GAIN_STAR, atol=0.02)
    assert np.sqrt(np.diag(pol.cov)).max() < 0.05


@pytest.mark.parametrize("epsilon", [0.1, 0.5, 1.0])
def test_every_update_respects_the_kl_bound_and_the_context_constraint(epsilon: float) -> None:
    learner = _bandit(0, n_updates=25, epsilon=epsilon)
    kls = np.array([u.kl for u in learner.history])
    assert len(kls) == 25
    assert kls.max() <= epsilon * (1.0 + KL_TOLERANCE)
    # The bound is active: REPS moves as far as it may.
    assert kls.min() > 0.95 * epsilon
    assert max(u.context_residual for u in learner.history) < 1e-3
    assert all(u.ess < 40 for u in learner.history)


def test_reported_kl_is_the_sample_kl_of_the_dual_weights() -> None:
    rng = np.random.default_rng(4)
    s = rng.uniform(-1, 1, 30)
    psi = np.hstack([np.ones((30, 1)), _quadratic(s)])
    returns = -((rng.normal(size=30) - s) ** 2)
    eta, _, p, ok = solve_dual(returns, psi, 0.3)
    assert ok and eta > 0
    np.testing.assert_allclose(p.sum(), 1.0)
    assert sample_kl(p) == pytest.approx(0.3, rel=1e-2)
    # The weights are exp(A / eta): the baseline is matched (weighted mean psi = mean psi).
    np.testing.assert_allclose(p @ psi, psi.mean(axis=0), atol=1e-4)
    # Scaling the returns scales eta and leaves the weights unchanged.
    eta2, _, p2, _ = solve_dual(7.0 * returns, psi, 0.3)
    assert eta2 == pytest.approx(7.0 * eta, rel=1e-4)
    np.testing.assert_allclose(p2, p, atol=1e-6)


@pytest.mark.parametrize("scale", [1e-8, 1.0, 1e8])
@pytest.mark.parametrize("seed", range(5))
def test_the_kl_bound_holds_for_any_return_scale_and_outliers(seed: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 200))
    psi = np.hstack([np.ones((n, 1)), rng.normal(size=(n, int(rng.integers(0, 4))))])
    returns = scale * rng.standard_cauchy(n)  # heavy tails: a few huge advantages
    for epsilon in (0.05, 0.5, 2.0):
        _, _, p, _ = solve_dual(returns, psi, epsilon)
        assert np.isfinite(p).all()
        assert sample_kl(p) <= epsilon * (1.0 + KL_TOLERANCE)


def test_policy_is_an_immutable_value() -> None:
    learner = _bandit(0, n_updates=1)
    with pytest.raises(ValueError, match="read-only"):
        learner.policy.a[0] = 5.0
    a0 = np.zeros(2)
    policy = LinearGaussianPolicy.initial(a0, np.ones(2), n_features=1)
    a0[0] = 3.0
    assert policy.a[0] == 0.0


def test_equal_returns_give_uniform_weights_and_no_kl() -> None:
    psi = np.ones((5, 1))
    eta, _, p, _ = solve_dual(np.full(5, -3.0), psi, 0.5)
    assert eta == np.inf
    np.testing.assert_array_equal(p, np.full(5, 0.2))
    assert sample_kl(p) == 0.0


def test_weighted_ml_recovers_an_exact_linear_map_and_its_covariance() -> None:
    rng = np.random.default_rng(2)
    phi = rng.normal(size=(400, 3))
    a, gain = np.array([1.0, 2.0]), rng.normal(size=(2, 3))
    thetas = a + phi @ gain.T + rng.normal(size=(400, 2)) * [0.1, 0.3]
    p = np.full(400, 1 / 400)
    fit = weighted_ml(phi, thetas, p, ridge=0.0, cov_floor=np.zeros((2, 2)))
    np.testing.assert_allclose(fit.a, a, atol=0.05)
    np.testing.assert_allclose(fit.A, gain, atol=0.05)
    np.testing.assert_allclose(np.sqrt(np.diag(fit.cov)), [0.1, 0.3], rtol=0.15)
    # Zero weight on half the samples: the fit uses only the others.
    p2 = np.where(np.arange(400) < 200, 1 / 200, 0.0)
    only = weighted_ml(phi[:200], thetas[:200], np.full(200, 1 / 200), 0.0, np.zeros((2, 2)))
    half = weighted_ml(phi, thetas, p2, 0.0, np.zeros((2, 2)))
    np.testing.assert_allclose(half.a, only.a)
    np.testing.assert_allclose(half.cov, only.cov)


# --- determinism, shapes, misuse -----------------------------------------------------------------


def _trace(seed: int) -> list[bytes]:
    learner = _bandit(seed, n_updates=4)
    pol = learner.policy
    return [pol.a.tobytes(), pol.A.tobytes(), pol.cov.tobytes()]


def test_same_seed_same_result_bitwise_and_seeds_differ() -> None:
    assert _trace(3) == _trace(3)
    assert _trace(3) != _trace(4)


def test_ask_and_mean_shapes() -> None:
    learner = _bandit(0, n_updates=0)
    thetas = learner.ask(np.linspace(-1, 1, 7))
    assert thetas.shape == (7, 2)
    assert learner.mean(np.zeros(3)).shape == (3, 2)
    info = learner.tell(thetas, np.arange(7.0))
    assert info.kl <= 0.5 * (1 + KL_TOLERANCE)
    assert learner.n_updates == 1


def test_misuse_raises_one_clear_error_and_leaves_the_learner_usable() -> None:
    learner = _bandit(0, n_updates=0)
    with pytest.raises(RuntimeError, match="ask"):
        learner.tell(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="at least 2 contexts"):
        learner.ask(np.zeros(1))
    s = np.linspace(-1, 1, 5)
    thetas = learner.ask(s)
    with pytest.raises(RuntimeError, match="twice"):
        learner.ask(s)
    with pytest.raises(ValueError, match="returns must have shape"):
        learner.tell(thetas, np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        learner.tell(thetas, np.array([0.0, np.nan, 0, 0, 0]))
    changed = thetas.copy()
    changed[0, 0] += 1e-9
    with pytest.raises(ValueError, match="differ"):
        learner.tell(changed, np.zeros(5))
    assert learner.n_updates == 0
    learner.tell(thetas, -np.arange(5.0))
    assert learner.n_updates == 1


def test_constructor_and_settings_reject_bad_input() -> None:
    policy = LinearGaussianPolicy.initial(np.zeros(2), np.ones(2), n_features=1)
    with pytest.raises(TypeError, match="rng"):
        Creps(policy, _linear, rng=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="epsilon"):
        CrepsSettings(epsilon=0.0)
    with pytest.raises(ValueError, match="widths"):
        LinearGaussianPolicy.initial(np.zeros(2), np.array([1.0, 0.0]), 1)
    learner = Creps(policy, _quadratic, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="features give 2 columns"):
        learner.ask(np.zeros(4))


# --- the dart domain -----------------------------------------------------------------------------


def test_rbf_features_follow_the_arc_length() -> None:
    u = np.array([0.0, 2.5, 5.0, 10.0])
    phi = rbf_features(dmc_dart.surface_point(u), n_centres=5)
    assert phi.shape == (4, 5)
    np.testing.assert_array_equal(np.argmax(phi, axis=1), [0, 1, 2, 4])
    np.testing.assert_allclose(phi[np.arange(4), [0, 1, 2, 4]], 1.0)


def test_returns_and_start_policy() -> None:
    d = np.array([0.0, 0.5, 3.0])
    np.testing.assert_allclose(returns_of(d, "neg_distance"), [0.0, -5.0, -30.0])
    np.testing.assert_allclose(returns_of(d, "exp"), np.exp(-10 * d))
    with pytest.raises(ValueError, match="reward"):
        DartCrepsConfig(reward="log")
    pol = initial_policy(DartCrepsConfig(lambda0=0.4, g0=0.8))
    np.testing.assert_array_equal(pol.a, default_policy(0.4, 0.8))
    assert not pol.A.any()
    np.testing.assert_allclose(np.sqrt(np.diag(pol.cov))[:3], [0.1, 2.0, 20.0])


def test_creps_on_the_dart_domain_improves_on_the_start_policy(engine) -> None:
    # Measured with seeds 0-5: the median distance on these 20 targets fell from 3.04 m to
    # 0.56-2.19 m (at most 0.72 of the start's) after 1000 rollouts in batches of 100.
    targets = dmc_dart.surface_point(np.linspace(0.5, 9.5, 20))
    config = DartCrepsConfig(rollouts_per_update=100)
    result = run_creps_dart(engine, 1000, targets, config, seed=0, checkpoints=(500,))
    before, after = result.checkpoints[0], result.checkpoints[1000]
    assert sorted(result.checkpoints) == [0, 500, 1000]
    assert len(result.updates) == 10
    assert max(u.kl for u in result.updates) <= 0.5 * (1 + KL_TOLERANCE)
    assert np.median(after) < 0.8 * np.median(before)
    # Same seed, same run.
    again = run_creps_dart(engine, 200, targets, config, seed=0)
    first = run_creps_dart(engine, 200, targets, config, seed=0)
    np.testing.assert_array_equal(again.checkpoints[200], first.checkpoints[200])


@pytest.fixture(scope="module")
def engine():
    with Engine(nthread=0) as e:
        yield e


def test_a_run_does_not_depend_on_the_callers_blas_threads(engine) -> None:
    """A Ray worker runs with one BLAS thread, a driver with several: at 400 rollouts a batch,
    OpenBLAS splits the update's products over its threads, which changes their rounding, so
    the run must be the same bit for bit whatever its caller's limit is."""
    from threadpoolctl import threadpool_limits

    targets = np.array([[2.0, 1.0], [0.0, 3.0]])
    config = DartCrepsConfig(rollouts_per_update=400)
    runs = []
    for threads in (2, 1):
        with threadpool_limits(limits=threads, user_api="blas"):
            runs.append(run_creps_dart(engine, 800, targets, config, seed=3).learner.policy)
    for name in ("a", "A", "cov"):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))


# --- C-REPS in `repro reproduce` (repro.study.creps_eval) ---------------------------------------


def test_checkpoints_end_an_update_exactly_at_each_budget(engine) -> None:
    """The batch before a checkpoint is shortened, so the policy read at a budget has seen
    exactly that many rollouts (and no more): a run stopped at the budget predicts the same."""
    targets = np.array([[-2.0, 1.5], [0.0, 3.0], [2.0, 1.0]])
    config = DartCrepsConfig(rollouts_per_update=40)
    long = run_creps_dart(engine, 150, targets, config, seed=3, checkpoints=(70,))
    short = run_creps_dart(engine, 70, targets, config, seed=3)
    assert sorted(long.checkpoints) == [0, 70, 150]
    np.testing.assert_array_equal(long.predictions[70], short.predictions[70])
    assert not np.array_equal(long.predictions[70], long.predictions[150])


def test_study_gives_creps_the_rollouts_powers_training_spent(smoke_study) -> None:
    """Equal budgets: at every n C-REPS is measured at, its training rollouts are those PoWER
    spent on the seed's first n training tasks (read from the recording), and the paper's
    skill is charged the same; the paired test against the paper's skill is in ``tests``."""
    from repro.recording.reader import read_recording
    from repro.study.files import train_name

    metrics, rec = smoke_study["metrics"], smoke_study["rec"]
    creps, paper = metrics["methods"]["creps"], metrics["methods"]["paper"]
    measured = [p["n"] for p in creps["rollouts"] if p["mean"] is not None]
    assert measured == [2, 4]
    expected = {}
    for n in measured:
        per_seed = []
        for s in metrics["seeds"]:
            tasks = read_recording(rec / train_name(s), load_rollouts=False).tasks
            per_seed.append(sum(t.rollouts_used for t in tasks[:n]))
        expected[n] = float(np.mean(per_seed))
    for curve in (creps["rollouts"], paper["rollouts"]):
        got = {p["n"]: p["mean"] for p in curve if p["n"] in expected}
        assert got == pytest.approx(expected)
    for p in creps["total_rollouts"]:
        if p["n"] in expected:
            assert p["mean"] >= expected[p["n"]]
    beyond = creps["beyond_budget"]
    assert [b["rollouts"] for b in beyond] == [1000]
    assert beyond[0]["distance_before_learning_m"]["mean"] > 0
    tests = [t for t in metrics["tests"] if (t["a"], t["b"]) == ("paper", "creps")]
    assert sorted({t["n"] for t in tests}) == measured and all(t["pairs"] > 0 for t in tests)
    out = smoke_study["out"]
    assert (out / "rollouts_figure.png").is_file()
    assert (
        "### Solve then regress, or learn the context directly?" in (out / "REPORT.md").read_text()
    )


def _pt(n: int, mean: float) -> dict:
    return {"n": n, "mean": mean, "ci_low": mean - 0.1, "ci_high": mean + 0.1}


def _test(a: str, n: int, verdict: str) -> dict:
    return {
        "a": a,
        "b": "creps",
        "measure": "distance_before_learning_m",
        "n": n,
        "mean_diff": 0.5,
        "ci_low": 0.2,
        "ci_high": 0.8,
        "p_holm": 0.01,
        "verdict": verdict,
    }


def _methods() -> dict:
    entry = {
        "distance_before_learning_m": [_pt(2, 1.0), _pt(10, 0.3)],
        "updates_to_threshold": [_pt(2, 3.0), _pt(10, 1.0)],
        "rollouts": [_pt(2, 300.0), _pt(10, 900.0)],
    }
    creps = {**entry, "distance_before_learning_m": [_pt(2, 2.0), _pt(10, 1.5)]}
    return {"paper": entry, "creps": creps}


@pytest.mark.parametrize(
    ("verdicts", "answer"),
    [
        (("b higher", "b higher"), "regress"),
        (("b lower", "b lower"), "direct"),
        (("b higher", "undecided"), "mixed"),
    ],
)
def test_report_answers_from_the_paired_test_at_every_budget(verdicts, answer) -> None:
    from repro.present.method_report import creps_context

    tests = [_test("paper", n, v) for n, v in zip((2, 10), verdicts, strict=True)]
    ctx = creps_context(_methods(), tests)
    assert ctx is not None and ctx["answer"] == answer
    assert ctx["farther_n"] == [
        n for n, v in zip((2, 10), verdicts, strict=True) if v == "b higher"
    ]
    assert [r["rollouts"] for r in ctx["rows"]] == ["300", "900"]
    assert creps_context({"paper": _methods()["paper"]}, tests) is None


def test_rollouts_figure_draws_one_line_per_method_on_log_axes(tmp_path) -> None:
    from repro.present.comparison_report import rollout_series, rollouts_figure

    methods = _methods()
    methods["creps"]["beyond_budget"] = [
        {"rollouts": 4000, "distance_before_learning_m": _pt(0, 0.8) | {"n": None}}
    ]
    series = rollout_series(methods)
    assert [p[0] for p in series["creps"]] == [300.0, 900.0, 4000.0]
    assert [p[4] for p in series["creps"]] == [False, False, True]
    assert rollouts_figure(methods, tmp_path) == ["rollouts_figure.png"]
    assert (tmp_path / "rollouts_figure.png").is_file() and (
        tmp_path / "rollouts_figure.svg"
    ).is_file()
    assert rollouts_figure({"paper": {"distance_before_learning_m": []}}, tmp_path / "x") == []
