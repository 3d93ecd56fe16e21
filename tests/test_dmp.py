"""The DMP policy (issue 2)."""

import numpy as np
import pytest

from repro.learning.dmp import DMP, DMPConfig, default_policy, integrate, phase, release_steps


def _random_policies(n, seed=0):
    rng = np.random.default_rng(seed)
    th = np.tile(default_policy(), (n, 1))
    th[:, 0] = rng.uniform(0.05, 0.95, n)
    th[:, 1] = rng.uniform(-2.0, 2.0, n)
    th[:, 2:] = rng.normal(0, 30, (n, 35))
    return th


def test_zero_weights_converge_to_goal():
    for g in (-1.5, 0.7, 2.0):
        x, xd = integrate(default_policy(0.5, g))
        assert abs(x[0, -1] - g) < 1e-5 and abs(xd[0, -1]) < 1e-4
        assert x[0, 0] == 0.0  # starts at the hanging pose


def test_release_happens_at_phase_lambda():
    cfg = DMPConfig()
    s = phase(cfg)
    for lam in (0.9, 0.5, 0.2, 0.05):
        r = int(release_steps([lam], cfg)[0])
        assert s[r] <= lam < s[r - 1]
    assert release_steps([1.0], cfg)[0] == 0  # lambda >= 1: at once
    assert release_steps([0.0], cfg)[0] == cfg.max_steps  # never reached: at the last step


def test_batched_equals_single_and_step_by_step():
    dmp = DMP()
    th = _random_policies(8)
    x, xd = dmp.trajectory(th)
    for i in range(th.shape[0]):
        xs, xds = dmp.trajectory(th[i])
        np.testing.assert_array_equal(xs[0], x[i])  # batch composition does not matter
        np.testing.assert_array_equal(xds[0], xd[i])
        xr, xdr = integrate(th[i])  # closed form = step-by-step integration
        np.testing.assert_allclose(x[i], xr[0], atol=1e-11)
        np.testing.assert_allclose(xd[i], xdr[0], atol=1e-10)


def test_desired_angle_is_clipped_inside_joint_range():
    th = default_policy(0.5, 6.0)
    x, xd = DMP().trajectory(th)
    assert np.max(np.abs(x)) <= 2.5
    assert np.all(xd[np.abs(x) >= 2.5] == 0.0)


def test_truncated_trajectory_is_a_prefix():
    dmp = DMP()
    th = _random_policies(3)
    x, _ = dmp.trajectory(th)
    x50, _ = dmp.trajectory(th, n_steps=50)
    np.testing.assert_array_equal(x50, x[:, :51])


def test_config_refuses_nonzero_start():
    with pytest.raises(ValueError, match="x0"):
        DMPConfig(x0=0.3)


def test_power_weighting_sums_the_papers_w_over_the_steps_before_release() -> None:
    from repro.learning.dmp import DMP, DMPConfig, default_policy, normalised_basis, phase

    cfg = DMPConfig()
    dmp = DMP(cfg)
    thetas = np.array([default_policy(0.5), default_policy(0.8)])
    m = dmp.power_weighting(thetas, full=True)
    np.testing.assert_allclose(dmp.power_weighting(thetas), np.einsum("bii->bi", m))
    r = dmp.release_steps(thetas)
    phi = normalised_basis(phase(cfg), cfg)
    for j in range(2):
        expected = sum(np.outer(p, p) / (p @ p) for p in phi[: r[j]])
        np.testing.assert_allclose(m[j, 2:, 2:], expected, atol=1e-12)
        assert m[j, 0, 0] == 1.0 and m[j, 1, 1] == 1.0
        assert np.all(m[j, :2, 2:] == 0.0) and m[j, 0, 1] == 0.0
    # An earlier release (larger lambda) activates fewer basis functions.
    active = dmp.active_basis(thetas)
    assert 0 < active[1].sum() < active[0].sum() < 35
    assert np.all(np.diag(m[1, 2:, 2:])[~active[1]] < 0.01 * r[1])


def test_feature_weighted_power_keeps_never_active_weights_at_their_start() -> None:
    from repro.core.config import load_config
    from repro.learning.dmp import DMP
    from repro.learning.engine import Engine
    from repro.learning.experiment import learn_task

    engine = Engine(nthread=0)
    target = (2.0, 1.0)
    theta0 = np.zeros(37)
    theta0[:2] = 0.5, 1.0
    theta0[2:] = 3.0
    for update, frozen in (("feature", True), ("identity", False)):
        cfg = load_config("paper", (f"power.update={update}", "experiment.max_updates=5"))
        out = learn_task(engine, target, theta0, cfg, np.random.default_rng(0))
        inactive = ~DMP().active_basis(np.array(out.thetas), threshold=1e-12).any(axis=0)
        assert inactive.sum() > 10
        last = out.thetas[-1][2:]
        assert np.all(last[inactive] == 3.0) == frozen
        assert np.all(np.abs(last - 3.0) < 200.0)  # bounded by the explorations


def test_param_names_and_index_are_one_helper():
    from repro.learning.dmp import N_PARAMS, PARAM_NAMES, param_index

    assert len(PARAM_NAMES) == N_PARAMS and PARAM_NAMES[:3] == ("lambda", "g", "w_1")
    assert [param_index(n) for n in PARAM_NAMES] == list(range(N_PARAMS))
    assert param_index("w1") == param_index("w01") == param_index("w_1") == 2
    for bad in ("w0", "w_36", "x", "w"):
        with pytest.raises(ValueError, match="unknown policy parameter"):
            param_index(bad)
