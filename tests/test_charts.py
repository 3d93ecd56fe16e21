"""Tests for repro.skill.charts: representation, chart counting, stray components, ISOMAP
geometry."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import spearmanr

from repro.skill.charts import (
    analyze_charts,
    attach_small_charts,
    chart_sweep,
    count_charts,
    default_min_chart_size,
    embed_chart,
    intrinsic_dimension,
    policy_features,
    residual_variance,
)

#: Exploration widths of the (lambda, g, weights) groups that `dart_like_policies` is noisy on.
SIGMA = (0.05, 1.0, 20.0)
_FREQ = np.random.default_rng(1).uniform(0.5, 2.0, 35)
_PHASE = np.random.default_rng(2).uniform(0.0, 6.0, 35)


def dart_like_policies(u: np.ndarray, rng: np.random.Generator, w_noise: float) -> np.ndarray:
    """37-D dart-like policies along the target surface (arc length u in [0, 10] m).

    Left targets (u < 5) use g > 0 and right targets g < 0 (two throw families split by the sign
    of g, as the learned charts are: README, Results, "charts"); the 35
    weights are the same smooth function of u for both families plus exploration noise of
    standard deviation ``w_noise``, so the families differ only in (lambda, g).
    """
    left = u < 5
    lam = 0.4 + 0.1 * np.sin(0.5 * u) + 0.01 * rng.normal(size=u.size)
    g = np.where(left, 1.0, -1.0) * (1.2 + 0.3 * np.cos(0.4 * u)) + 0.05 * rng.normal(size=u.size)
    w = 15.0 * np.sin(0.3 * u[:, None] * _FREQ + _PHASE)
    w = w + w_noise * rng.normal(size=w.shape)
    return np.c_[lam, g, w]


def lifted_manifold(z: np.ndarray, rng: np.random.Generator, noise: float) -> np.ndarray:
    """A smooth non-linear embedding of latent points ``z`` into 37-D, plus Gaussian noise."""
    a = rng.normal(size=(z.shape[1], 37))
    b = rng.normal(size=(z.shape[1], 37))
    phase = rng.uniform(0.0, 6.0, 37)
    x = np.sin(z @ a + phase) + 0.5 * np.cos(z @ b)
    return x + noise * rng.normal(size=x.shape)


# -- representation --


def test_groups_scaling_divides_each_group_by_sigma_and_sqrt_size() -> None:
    theta = np.arange(2 * 37, dtype=float).reshape(2, 37)
    f = policy_features(theta, group_scales=(0.02, 0.35, 5.0))  # dart groups, equal weights
    np.testing.assert_allclose(f[:, 0], theta[:, 0] / 0.02)
    np.testing.assert_allclose(f[:, 1], theta[:, 1] / 0.35)
    np.testing.assert_allclose(f[:, 2:], theta[:, 2:] / (5.0 * np.sqrt(35)))
    unweighted = policy_features(theta, "groups", group_scales=SIGMA, group_weights=None)
    np.testing.assert_allclose(unweighted[:, 2:], theta[:, 2:] / 20.0)
    custom = policy_features(theta, group_scales=SIGMA, group_weights=[1.0, 1.0, 0.0])
    assert np.all(custom[:, 2:] == 0.0)


def test_groups_scaling_has_no_default_widths() -> None:
    theta = np.zeros((3, 37))
    for call in (policy_features, analyze_charts):
        with pytest.raises(ValueError, match="needs group_scales"):
            call(theta)
    assert policy_features(theta, "raw").shape == (3, 37)  # only "groups" needs them


def test_standardize_and_raw() -> None:
    rng = np.random.default_rng(0)
    x = np.c_[rng.normal(3.0, 7.0, 50), np.full(50, 2.0), rng.normal(size=50)]
    z = policy_features(x, "standardize")
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z.std(axis=0), [1.0, 0.0, 1.0], atol=1e-12)
    raw = policy_features(x, "raw")
    np.testing.assert_array_equal(raw, x)
    assert raw is not x


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"scale": "zscore"}, "unknown scale"),
        ({"groups": ((0, 1), (1, 36))}, "exactly once"),
        ({"groups": ((0, 1), (1, 2), (2, 40))}, "not a non-empty range"),
        ({"group_scales": (1.0, 0.0, 1.0)}, "positive"),
        ({"group_weights": (1.0, 1.0)}, "non-negative"),
        ({"group_weights": "balanced"}, "group_weights"),
    ],
)
def test_policy_features_rejects_bad_options(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        policy_features(np.zeros((4, 37)), **{"group_scales": SIGMA, **kwargs})


def test_policy_features_rejects_bad_arrays() -> None:
    with pytest.raises(ValueError, match="2-D"):
        policy_features(np.zeros(37))
    bad = np.zeros((3, 37))
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        policy_features(bad)


# -- counting charts --


def test_groups_separate_the_two_throw_families_where_raw_does_not() -> None:
    """As in learned runs: noisy weights hide the (lambda, g) split from raw/standardize."""
    rng = np.random.default_rng(0)
    u = rng.uniform(0.0, 10.0, 60)
    theta = dart_like_policies(u, rng, w_noise=15.0)
    feats = policy_features(theta, "groups", group_scales=SIGMA)
    for k, n_charts, sizes in chart_sweep(feats, [4, 5, 6, 8]):
        assert n_charts == 2, (k, sizes)
    n_charts, labels = count_charts(feats, 5)
    right = u >= 5
    assert n_charts == 2
    assert np.array_equal(labels == labels[np.argmax(right)], right)
    for scale in ("raw", "standardize"):
        assert count_charts(policy_features(theta, scale), 5)[0] == 1


def test_two_separated_manifolds_give_two_charts_with_correct_labels() -> None:
    rng = np.random.default_rng(3)
    tau = rng.uniform(0.0, 1.0, (80, 2))
    upper = tau[:, 1] > 0.5
    theta = lifted_manifold(tau, rng, noise=0.02) + 10.0 * upper[:, None]
    n_charts, labels = count_charts(policy_features(theta, "standardize"), 6)
    assert n_charts == 2
    # chart 0 is the larger half
    larger = upper if upper.sum() > (~upper).sum() else ~upper
    assert np.array_equal(labels == 0, larger)


def test_one_manifold_gives_one_chart() -> None:
    rng = np.random.default_rng(4)
    u = rng.uniform(0.0, 5.0, 40)  # left family only
    theta = dart_like_policies(u, rng, w_noise=15.0)
    analysis = analyze_charts(theta, group_scales=SIGMA)
    assert analysis.n_charts == 1
    assert np.all(analysis.labels == 0)
    assert analysis.strays == ()


def test_labels_are_ordered_by_size_then_first_index() -> None:
    rng = np.random.default_rng(5)
    sizes = [10, 20, 20]
    centres = [0.0, 100.0, 200.0]
    pts = np.concatenate([c + rng.normal(size=(s, 3)) for c, s in zip(centres, sizes, strict=True)])
    n_charts, labels = count_charts(pts, 4)
    assert n_charts == 3
    np.testing.assert_array_equal(labels[:10], 2)  # smallest cluster last
    np.testing.assert_array_equal(labels[10:30], 0)  # tie: the one holding index 10 first
    np.testing.assert_array_equal(labels[30:], 1)


def test_count_charts_tiny_inputs() -> None:
    assert count_charts(np.zeros((1, 3)), 5)[0] == 1
    n, labels = count_charts(np.array([[0.0], [100.0], [200.0]]), 5)  # k clipped to 2
    assert n == 1 and np.all(labels == 0)
    with pytest.raises(ValueError, match="n_neighbors"):
        count_charts(np.zeros((4, 2)), 0)
    with pytest.raises(ValueError, match="empty"):
        count_charts(np.zeros((0, 2)), 3)


def test_chart_sweep_reports_sizes_largest_first() -> None:
    pts = np.r_[np.linspace(0, 1, 30)[:, None], 50 + np.linspace(0, 1, 12)[:, None]]
    sweep = chart_sweep(pts, [3, 50])
    assert sweep[0] == (3, 2, (30, 12))
    assert sweep[1] == (50, 1, (42,))


# -- stray components --


def test_every_component_has_at_least_k_plus_one_points() -> None:
    """Why the default min_chart_size is k + 2: smaller thresholds could never fire."""
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(40, 3)) * rng.choice([1.0, 30.0], size=(40, 1))
    for k in (2, 3, 5):
        _, labels = count_charts(pts, k)
        assert np.bincount(labels).min() >= k + 1
    assert default_min_chart_size(5) == 7


def test_stray_component_is_attached_to_the_nearest_chart() -> None:
    rng = np.random.default_rng(7)
    tau = rng.uniform(0.0, 1.0, (60, 1))
    a = lifted_manifold(tau, rng, noise=0.01)
    b = a[:40] + 20.0  # a second chart, far away
    stray = a[0] + 8.0 + 0.01 * rng.normal(size=(6, 37))  # 6 points nearer chart a than b
    pts = np.r_[a, b, stray]
    k = 5
    n_comp, comp = count_charts(pts, k)
    assert n_comp == 3 and np.bincount(comp).tolist() == [60, 40, 6]
    labels, strays = attach_small_charts(pts, comp, default_min_chart_size(k))
    assert labels.max() + 1 == 2
    assert len(strays) == 1
    assert strays[0].members == tuple(range(100, 106))
    assert strays[0].attached_to == 0
    np.testing.assert_array_equal(labels[100:], 0)
    assert strays[0].distance > 1.0

    analysis = analyze_charts(pts, k, "raw")
    assert (analysis.n_components, analysis.n_charts, analysis.sizes) == (3, 2, (66, 40))
    # ISOMAP ran on the core of chart 0 only (the stray points are not connected to it)
    assert analysis.charts[0].members.tolist() == list(range(60))
    assert analysis.charts[0].intrinsic_dim == 1
    json.dumps(analysis.to_dict())  # the report is JSON-able


def test_attach_keeps_the_largest_when_all_components_are_small() -> None:
    pts = np.r_[np.zeros((4, 2)), np.full((3, 2), 50.0)]
    _, comp = count_charts(pts + np.arange(7)[:, None] * 1e-3, 2)
    labels, strays = attach_small_charts(pts, comp, 10)
    assert np.all(labels == 0)
    assert [s.members for s in strays] == [(4, 5, 6)]


def test_attach_rejects_bad_labels() -> None:
    with pytest.raises(ValueError, match="labels"):
        attach_small_charts(np.zeros((3, 2)), np.array([0.0, 1.0, 1.0]), 2)


# -- ISOMAP geometry --


@pytest.mark.parametrize("latent_dim", [1, 2])
def test_intrinsic_dimension_of_noisy_manifolds(latent_dim: int) -> None:
    rng = np.random.default_rng(10 + latent_dim)
    z = rng.uniform(0.0, 1.0, (80, latent_dim))
    x = lifted_manifold(z, rng, noise=0.05)
    res, reason = residual_variance(x, 7, 5)
    assert reason == ""
    assert res.shape == (5,)
    assert np.all(np.diff(res) <= 0.01)  # non-increasing up to noise
    assert intrinsic_dimension(res) == latent_dim


def test_intrinsic_dimension_rule() -> None:
    assert intrinsic_dimension([0.4, 0.02, 0.015]) == 2
    assert intrinsic_dimension([0.01, 0.005]) == 1
    assert intrinsic_dimension([0.6, 0.3, 0.1]) == 3  # no elbow: "at least 3"
    with pytest.raises(ValueError, match="NaN"):
        intrinsic_dimension([np.nan, np.nan])


def test_embedding_of_a_curve_follows_its_parameter() -> None:
    rng = np.random.default_rng(12)
    t = np.sort(rng.uniform(0.0, 1.0, 50))[:, None]
    emb, reason = embed_chart(lifted_manifold(t, rng, noise=0.01), 6, n_components=2)
    assert reason == "" and emb is not None and emb.shape == (50, 2)
    assert abs(spearmanr(emb[:, 0], t[:, 0]).statistic) > 0.98


@pytest.mark.parametrize("n_points", [1, 2, 6])
def test_charts_too_small_for_isomap_are_reported_not_crashed(n_points: int) -> None:
    x = np.random.default_rng(0).normal(size=(n_points, 37))
    emb, reason = embed_chart(x, 5)
    assert emb is None and "needs at least 7" in reason
    res, reason = residual_variance(x, 5, 3)
    assert np.all(np.isnan(res)) and res.shape == (3,) and reason


def test_disconnected_chart_is_refused_by_isomap_helpers() -> None:
    x = np.r_[np.linspace(0, 1, 10)[:, None], 100 + np.linspace(0, 1, 10)[:, None]]
    emb, reason = embed_chart(x, 3)
    assert emb is None and "2 components" in reason


def test_analyze_charts_on_dart_like_data() -> None:
    rng = np.random.default_rng(0)
    u = rng.uniform(0.0, 10.0, 60)
    analysis = analyze_charts(dart_like_policies(u, rng, w_noise=15.0), group_scales=SIGMA)
    assert analysis.n_charts == 2 and sum(analysis.sizes) == 60
    for chart in analysis.charts:
        assert chart.embedding is not None and chart.embedding.shape == (chart.members.size, 2)
        assert chart.residual_variance.shape == (5,)
        assert chart.intrinsic_dim == 1  # the targets (and policies) vary along a 1-D surface
    summary = analysis.to_dict()
    assert json.loads(json.dumps(summary))["n_charts"] == 2
