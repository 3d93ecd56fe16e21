"""The DMP policy (issue 2)."""

import numpy as np
import pytest

from repro.dmp import DMP, DMPConfig, default_policy, integrate, phase, release_steps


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
