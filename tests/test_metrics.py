"""The measures of a predicted policy beside the paper's relative error (repro.skill.metrics)."""

import numpy as np
import pytest

from repro.learning.dmp import DMP, default_policy
from repro.skill import metrics


@pytest.fixture(scope="module")
def dmp() -> DMP:
    return DMP()


def _policies(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    th = np.tile(default_policy(0.5, 1.0), (n, 1))
    th[:, 0] = rng.uniform(0.4, 0.6, n)
    th[:, 1] = rng.uniform(-3.0, 3.0, n)
    th[:, 2:] = rng.normal(0.0, 5.0, (n, 35))
    return th


def test_relative_and_absolute_error_hand_checked() -> None:
    truth = np.array([[3.0, 4.0]])
    pred = np.array([[3.0, 1.0]])
    assert metrics.relative_error(pred, truth)[0] == pytest.approx(3.0 / 5.0)
    assert metrics.absolute_error(pred, truth)[0] == pytest.approx(3.0)
    with pytest.raises(ValueError, match="zero vector"):
        metrics.relative_error(pred, np.zeros((1, 2)))


def test_group_parts_add_up_to_the_relative_error() -> None:
    truth, pred = _policies(6, 0), _policies(6, 1)
    parts = metrics.error_by_group(pred, truth)
    total = np.sqrt(sum(parts[g] ** 2 for g in metrics.GROUPS))
    np.testing.assert_allclose(total, metrics.relative_error(pred, truth))


def test_r_squared_is_one_for_the_truth_and_zero_for_the_mean(dmp) -> None:
    truth = _policies(8)
    mean = truth.mean(axis=0)
    exact = metrics.squared_errors(truth, truth, mean, dmp)
    at_mean = metrics.squared_errors(np.tile(mean, (8, 1)), truth, mean, dmp)
    for g in ("lambda", "g", "active_weights"):
        assert metrics.r_squared(exact[g]["pred"], exact[g]["mean"]) == pytest.approx(1.0)
        assert metrics.r_squared(at_mean[g]["pred"], at_mean[g]["mean"]) == pytest.approx(0.0)
    # the groups partition the squared error
    total = sum(exact[g]["mean"] for g in metrics.R2_GROUPS)
    np.testing.assert_allclose(total, np.sum((mean - truth) ** 2, axis=1))
    assert np.isnan(metrics.r_squared([0.0], [0.0]))


def test_motion_error_ignores_weights_that_act_after_release(dmp) -> None:
    truth = _policies(4)
    active = dmp.active_basis(truth, threshold=1e-9)
    pred = truth.copy()
    pred[:, 2:][~active] += 100.0  # change only weights never active before release
    np.testing.assert_allclose(metrics.motion_error(pred, truth, dmp), 0.0, atol=1e-9)
    assert np.all(metrics.relative_error(pred, truth) > 1.0)  # the paper's metric moves
    moved = truth.copy()
    moved[:, 1] *= 0.5  # a different goal is a different motion
    assert np.all(metrics.motion_error(moved, truth, dmp) > 0.05)


def test_release_errors_hand_checked() -> None:
    pos_err, vel_err = metrics.release_errors(
        [[0.0, 1.0]], [[3.0, 4.0]], [[0.0, 1.1]], [[3.0, 0.0]]
    )
    assert pos_err[0] == pytest.approx(0.1)
    assert vel_err[0] == pytest.approx(4.0 / 3.0)
