"""repro.skill.methods: the skill methods compared with the paper's, on problems with known
answers."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from click.testing import CliRunner
from sklearn.utils.estimator_checks import parametrize_with_checks

from repro.cli import main
from repro.core.config import ConfigError, load_config
from repro.skill.estimator import load_skill, save_skill
from repro.skill.methods import METHOD_NAMES, check_method, make_method, predict_std
from repro.study.method_eval import best_at_each_n
from tests.skill_problems import SIGMA, smooth_skill, surface


def _linear_problem(n: int, seed: int = 0):
    """A smooth (linear) map from targets in the room to 3 policy parameters: `n` targets drawn
    from a generator of their own, so that a test's data does not depend on the tests that ran
    before it in the same process."""
    rng = np.random.default_rng(seed)
    X = np.c_[rng.uniform(-2, 2, n), rng.uniform(0, 3, n)]
    A = np.array([[0.5, -1.0, 2.0], [1.5, 0.3, -0.7]])
    return X, X @ A + np.array([0.2, -0.1, 1.0]), A


# Every method is a `ParameterizedSkill`: they differ in their sub-estimators (scikit-learn's
# own, checked by scikit-learn) and in whether they find charts. tests/test_skill.py checks the
# class with charts (paper, paper_reuse, gp: gp adds a regressor and group scales); the code
# path left, no charts (nearest_neighbour, one_chart, linear), is checked here once.
@parametrize_with_checks(
    [  # the dart room's fixed task lengths fit 2 task parameters only: generic scaling here
        make_method("one_chart").set_params(task_scaling="standardize", task_lengths=None)
    ],
)
def test_methods_are_sklearn_regressors(estimator, check: Callable) -> None:
    check(estimator)


def test_every_method_is_the_checked_class_with_or_without_charts() -> None:
    """What makes one check without charts enough: every method is a `ParameterizedSkill`,
    with charts (checked in tests/test_skill.py) or without (checked above)."""
    from repro.skill.estimator import ParameterizedSkill

    for m in METHOD_NAMES:
        est = make_method(m)
        assert type(est) is ParameterizedSkill and est.charting in ("knn", "none"), m


def test_linear_recovers_a_linear_map_and_the_others_approach_it() -> None:
    X, Y, A = _linear_problem(40)
    Xt, Yt, _ = _linear_problem(20, seed=1)
    err = {}
    for m in ("linear", "gp", "one_chart", "nearest_neighbour"):
        pred = make_method(m).fit(X, Y).predict(Xt)
        err[m] = float(np.sqrt(np.mean((pred - Yt) ** 2)))
    assert err["linear"] < 1e-2
    assert err["gp"] < 0.05
    # SVR's epsilon-tube (a tenth of a standard deviation) and C = 1 smooth it a little
    assert err["one_chart"] < 0.35 * Yt.std()
    assert err["nearest_neighbour"] > err["gp"]  # a step function of the nearest target


def test_nearest_neighbour_returns_the_nearest_training_solution_in_metres() -> None:
    X, Y, _ = _linear_problem(15)
    Xt = np.c_[
        np.random.default_rng(2).uniform(-2, 2, 30), np.random.default_rng(3).uniform(0, 3, 30)
    ]
    pred = make_method("nearest_neighbour").fit(X, Y).predict(Xt)
    nearest = np.argmin(np.linalg.norm(Xt[:, None, :] - X[None, :, :], axis=-1), axis=1)
    np.testing.assert_array_equal(pred, Y[nearest])


def test_two_charts_chart_methods_keep_the_families_apart() -> None:
    u = np.random.default_rng(0).uniform(0.0, 10.0, 60)
    tau, theta = surface(u), smooth_skill(u)
    ut = np.r_[np.linspace(3.6, 4.7, 6), np.linspace(5.3, 6.4, 6)]  # near the family boundary
    truth = smooth_skill(ut)
    g_err = {}
    for m in ("paper", "gp", "one_chart", "linear"):
        skill = make_method(m).set_params(group_scales=SIGMA).fit(tau, theta)
        pred = skill.predict(surface(ut))
        g_err[m] = float(np.abs(pred[:, 1] - truth[:, 1]).mean())
        if m in ("paper", "gp"):
            assert skill.n_charts_ == 2
            assert np.all(np.sign(pred[:, 1]) == np.sign(truth[:, 1]))  # the right family
        else:
            assert skill.n_charts_ == 1 and skill.classifier_ is None
    # one regressor over both families blurs g (+1.2 / -1.2) across the boundary
    assert g_err["gp"] < 0.1 and g_err["paper"] < 0.3
    assert g_err["one_chart"] > 2 * g_err["paper"]
    assert g_err["linear"] > 2 * g_err["paper"]


def test_gp_gives_a_predictive_uncertainty_growing_away_from_data() -> None:
    X, Y, _ = _linear_problem(30)
    skill = make_method("gp").fit(X, Y)
    near = predict_std(skill, X[:5])
    far = predict_std(skill, np.array([[8.0, 9.0], [-9.0, -6.0]]))
    assert near.shape == (5, 3) and np.all(near >= 0)
    assert far.min() > 10 * near.max()
    with pytest.raises(ValueError, match="gp"):
        predict_std(make_method("linear").fit(X, Y), X)


def test_every_method_saves_and_loads_with_identical_predictions(tmp_path) -> None:
    X, Y, _ = _linear_problem(20)
    for m in METHOD_NAMES:
        skill = make_method(m).fit(X, Y)
        save_skill(skill, tmp_path / f"{m}.skops", {"method": m})
        back, meta = load_skill(tmp_path / f"{m}.skops")
        assert meta == {"method": m}
        np.testing.assert_array_equal(back.predict(X), skill.predict(X))


def test_registry_rejects_unknown_names_in_one_line() -> None:
    with pytest.raises(ValueError, match="unknown skill method 'svm'.*known: paper"):
        check_method("svm")
    with pytest.raises(ConfigError, match="reproduce.methods") as info:
        load_config("smoke", ('reproduce.methods=["paper", "svm"]',))
    assert "\n" not in str(info.value)
    cfg = load_config("smoke", ('reproduce.methods=["gp", "paper"]',))
    assert cfg.reproduce.methods == ["gp", "paper"]


@pytest.fixture(scope="module")
def smoke_mcap(smoke_recording):
    return smoke_recording  # shared (tests/conftest.py): read-only


def test_fit_method_cli(smoke_mcap, tmp_path) -> None:
    runner = CliRunner()
    bad = runner.invoke(
        main, ["fit", str(smoke_mcap), "--method", "svm", "--out", str(tmp_path / "s.skops")]
    )
    assert bad.exit_code == 2
    lines = [ln for ln in bad.output.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("error:") and "svm" in lines[0]
    assert not (tmp_path / "s.skops").exists()
    out = tmp_path / "gp.skops"
    ok = runner.invoke(main, ["fit", str(smoke_mcap), "--method", "gp", "--out", str(out)])
    assert ok.exit_code == 0, ok.output
    assert "method: gp" in ok.output
    pred = runner.invoke(main, ["predict", str(out), "--target", "1.0", "3.0", "--json"])
    assert pred.exit_code == 0, pred.output


def test_best_method_only_where_intervals_separate() -> None:
    def pts(mean, lo, hi):
        return [{"n": 5, "mean": mean, "ci_low": lo, "ci_high": hi}]

    apart = {"a": {"k": pts(1.0, 0.8, 1.2)}, "b": {"k": pts(2.0, 1.5, 2.5)}}
    overlap = {"a": {"k": pts(1.0, 0.8, 1.6)}, "b": {"k": pts(2.0, 1.5, 2.5)}}
    assert best_at_each_n(apart, "k")[0]["best"] == "a"
    assert best_at_each_n(overlap, "k")[0]["best"] == "no difference"
    assert best_at_each_n(overlap, "k")[0]["lowest_mean"] == "a"


def test_each_paper_method_reuses_its_own_source():
    """paper_reuse takes the study's reuse source (PoWER's mean policies), paper_hindsight every
    executed rollout (hindsight relabelling), with its own cap; the others reuse nothing."""
    from repro.study.method_eval import method_reuse

    config = load_config("paper", ("reproduce.hindsight_max_per_task=7",))
    reuse = method_reuse(config, "paper_reuse")
    assert (reuse.source, reuse.max_per_task) == ("updates", 20)
    hindsight = method_reuse(config, "paper_hindsight")
    assert (hindsight.source, hindsight.max_per_task) == ("rollouts", 7) and hindsight.solved_only
    assert all(method_reuse(config, m) is None for m in METHOD_NAMES if not m.startswith("paper_"))
