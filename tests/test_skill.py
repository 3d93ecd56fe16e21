"""Tests for repro.skill.estimator: the ParameterizedSkill meta-estimator and its safe file
format."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import skops.io as sio
from sklearn.base import clone
from sklearn.dummy import DummyRegressor
from sklearn.linear_model import LogisticRegression
from sklearn.neighbors import KNeighborsClassifier, KNeighborsRegressor
from sklearn.utils.estimator_checks import parametrize_with_checks

from repro.skill.estimator import (
    EXPECTED_FAILED_CHECKS,
    ParameterizedSkill,
    SkillFileError,
    load_skill,
    save_skill,
)
from tests.skill_problems import SIGMA, smooth_skill, surface


@pytest.fixture(scope="module")
def two_family_data() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.random.default_rng(0).uniform(0.0, 10.0, 60)
    return u, surface(u), smooth_skill(u)


# -- scikit-learn compliance --


@parametrize_with_checks(
    [
        ParameterizedSkill(),
        ParameterizedSkill(
            n_neighbors=3,
            scale="raw",
            task_scaling="none",
            classifier=KNeighborsClassifier(n_neighbors=1),
            regressor=KNeighborsRegressor(n_neighbors=1),
        ),
    ],
    expected_failed_checks=lambda est: EXPECTED_FAILED_CHECKS,
)
def test_sklearn_compatible(estimator: ParameterizedSkill, check: Callable) -> None:
    check(estimator)


def test_no_expected_failures_are_claimed() -> None:
    assert EXPECTED_FAILED_CHECKS == {}


# -- behaviour --


def test_two_families_two_charts_and_close_training_fit(two_family_data) -> None:
    u, tau, theta = two_family_data
    skill = ParameterizedSkill(group_scales=SIGMA).fit(tau, theta)
    assert skill.n_charts_ == 2 and skill.n_outputs_ == 37
    right = u >= 5
    right_chart = skill.chart_labels_[np.argmax(right)]
    assert np.array_equal(skill.chart_labels_ == right_chart, right)
    assert isinstance(skill.classifier_, LogisticRegression)
    np.testing.assert_array_equal(skill.predict_chart(tau), skill.chart_labels_)
    pred = skill.predict(tau)
    assert pred.shape == theta.shape and pred.dtype == np.float64
    rel = np.linalg.norm(pred - theta, axis=1) / np.linalg.norm(theta, axis=1)
    # SVR's epsilon-tube and C = 1 on standardized outputs regularize: a few % off, more at
    # the ends of a chart (measured: median 4.9 %, 90th percentile 5.6 %, max 20 %)
    assert np.median(rel) < 0.06 and np.percentile(rel, 90) < 0.08 and rel.max() < 0.25
    # every parameter is fitted relative to its own spread: lambda (std ~0.07) as well as w
    col_err = np.sqrt(np.mean((pred - theta) ** 2, axis=0)) / theta.std(axis=0)
    assert col_err.max() < 0.15


def test_one_chart_means_no_classifier() -> None:
    u = np.random.default_rng(1).uniform(0.0, 4.5, 30)
    skill = ParameterizedSkill(group_scales=SIGMA).fit(surface(u), smooth_skill(u))
    assert skill.n_charts_ == 1 and skill.classifier_ is None
    np.testing.assert_array_equal(skill.predict_chart(surface(u)), 0)


def test_swapped_sub_estimators_are_cloned_and_used(two_family_data) -> None:
    _, tau, theta = two_family_data
    clf, reg = KNeighborsClassifier(n_neighbors=1), KNeighborsRegressor(n_neighbors=1)
    skill = ParameterizedSkill(group_scales=SIGMA, classifier=clf, regressor=reg).fit(tau, theta)
    assert isinstance(skill.classifier_, KNeighborsClassifier) and skill.classifier_ is not clf
    assert all(isinstance(r, KNeighborsRegressor) and r is not reg for r in skill.regressors_)
    assert not hasattr(reg, "n_features_in_")  # the template itself stays unfitted
    # 1-NN reproduces every training policy exactly: proof that the swapped models were used
    np.testing.assert_array_equal(skill.predict(tau), theta)


def test_precomputed_charts_and_single_sample_chart() -> None:
    rng = np.random.default_rng(2)
    tau = rng.uniform(-1.0, 1.0, (21, 2))
    theta = np.c_[tau.sum(axis=1), tau[:, 0] ** 2]
    charts = np.where(tau[:, 0] > 0, 7, 3)
    lone = int(np.argmax(tau[:, 0]))
    charts[lone] = 11  # a chart with one single sample
    skill = ParameterizedSkill(classifier=KNeighborsClassifier(1)).fit(tau, theta, charts=charts)
    assert skill.chart_ids_.tolist() == [3, 7, 11]
    assert skill.constant_charts_.tolist() == [2]
    assert isinstance(skill.regressors_[2], DummyRegressor)
    np.testing.assert_array_equal(skill.predict(tau[[lone]]), theta[[lone]])
    assert skill.predict_chart(tau[[lone]]).tolist() == [2]
    with pytest.raises(ValueError, match="charts must be 21 integer labels"):
        ParameterizedSkill().fit(tau, theta, charts=charts[:-1])


def test_one_dimensional_target_gives_one_dimensional_prediction() -> None:
    tau = np.linspace(0.0, 1.0, 20)[:, None]
    skill = ParameterizedSkill().fit(tau, np.sin(3 * tau[:, 0]))
    assert skill.predict(tau).shape == (20,)


def test_task_standardization_makes_the_skill_unit_free(two_family_data) -> None:
    _, tau, theta = two_family_data
    metres = ParameterizedSkill(group_scales=SIGMA).fit(tau, theta).predict(tau)
    cm = ParameterizedSkill(group_scales=SIGMA).fit(100 * tau, theta).predict(100 * tau)
    np.testing.assert_allclose(cm, metres, rtol=1e-6, atol=1e-6)
    raw_cm = (
        ParameterizedSkill(group_scales=SIGMA, task_scaling="none")
        .fit(100 * tau, theta)
        .predict(100 * tau)
    )
    assert not np.allclose(raw_cm, metres, atol=1e-3)  # gamma is then in 1/cm^2


@pytest.mark.parametrize(
    "params, match",
    [
        ({"scale": "zscore"}, "unknown scale"),
        ({"task_scaling": "unit"}, "unknown task_scaling"),
        ({"n_neighbors": 0}, "n_neighbors"),
    ],
)
def test_bad_parameters_raise_value_error(params: dict, match: str) -> None:
    tau = np.random.default_rng(0).normal(size=(10, 2))
    with pytest.raises(ValueError, match=match):
        ParameterizedSkill(**params).fit(tau, tau)


# -- saving and loading --


@pytest.mark.parametrize("regressor", [None, KNeighborsRegressor(n_neighbors=2)])
def test_save_load_roundtrip_is_bitwise(tmp_path: Path, two_family_data, regressor) -> None:
    _, tau, theta = two_family_data
    skill = ParameterizedSkill(group_scales=SIGMA, regressor=regressor).fit(tau, theta)
    meta = {"recordings": ["runs/a.mcap"], "n_samples": 60, "charts": [0, 1], "gamma": 5.0}
    path = tmp_path / "skill.skops"
    save_skill(skill, path, meta)
    loaded, meta2 = load_skill(path)
    assert meta2 == meta
    queries = surface(np.linspace(0.0, 10.0, 101))
    a, b = skill.predict(queries), loaded.predict(queries)
    assert a.tobytes() == b.tobytes()
    assert loaded.get_params().keys() == skill.get_params().keys()


def _rewrite_schema(src: Path, dst: Path, edit: Callable[[dict], None]) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "schema.json":
                schema = json.loads(data)
                edit(schema)
                data = json.dumps(schema).encode()
            zout.writestr(item, data)


def _set_node(key: str, module: str, cls: str, loader: str | None = None) -> Callable[[dict], None]:
    def edit(schema: dict) -> None:
        node = schema["content"][key]
        node["__module__"], node["__class__"] = module, cls
        if loader:
            node["__loader__"] = loader

    return edit


@pytest.mark.parametrize(
    "edit, named",
    [
        (_set_node("skill", "os", "system"), "os.system"),
        (_set_node("skill", "builtins", "eval", "FunctionNode"), "builtins.eval"),
        # a JSON node whose class skops itself ignores: still refused by the schema scan
        (_set_node("metadata_json", "builtins", "eval"), "builtins.eval"),
        (_set_node("metadata_json", "os", "system", "TypeNode"), "os.system"),
    ],
)
def test_tampered_file_is_refused(tmp_path: Path, edit, named: str) -> None:
    tau = np.linspace(0.0, 1.0, 12)[:, None]
    good = tmp_path / "good.skops"
    save_skill(ParameterizedSkill().fit(tau, np.c_[tau, tau**2]), good, {})
    bad = tmp_path / "bad.skops"
    _rewrite_schema(good, bad, edit)
    with pytest.raises(SkillFileError, match="refusing untrusted types") as info:
        load_skill(bad)
    assert named in str(info.value) and "\n" not in str(info.value)


def test_non_skill_files_are_refused(tmp_path: Path) -> None:
    noise = tmp_path / "noise.skops"
    noise.write_bytes(np.random.default_rng(0).bytes(2048))
    with pytest.raises(SkillFileError, match="not a skill file"):
        load_skill(noise)
    other = tmp_path / "other.skops"
    sio.dump({"format": "something else", "x": 1}, other)
    with pytest.raises(SkillFileError, match="not a repro.parameterized-skill file"):
        load_skill(other)
    with pytest.raises(SkillFileError, match="no such skill file"):
        load_skill(tmp_path / "missing.skops")
    assert issubclass(SkillFileError, ValueError)


def test_save_rejects_bad_input(tmp_path: Path) -> None:
    tau = np.linspace(0.0, 1.0, 12)[:, None]
    skill = ParameterizedSkill().fit(tau, tau[:, 0])
    with pytest.raises(ValueError, match="JSON"):
        save_skill(skill, tmp_path / "s.skops", {"x": object()})
    with pytest.raises(ValueError, match="ParameterizedSkill"):
        save_skill(clone(LogisticRegression()), tmp_path / "s.skops", {})  # type: ignore[arg-type]


def test_fixed_task_lengths_set_the_kernel_width_in_task_units(two_family_data) -> None:
    _, tau, theta = two_family_data
    fixed = ParameterizedSkill(
        group_scales=SIGMA, task_scaling="fixed", task_lengths=(4.0, 3.0)
    ).fit(tau, theta)
    np.testing.assert_array_equal(fixed.task_scale_, [4.0, 3.0])
    # The same as dividing the inputs by the lengths and using raw inputs.
    raw = ParameterizedSkill(group_scales=SIGMA, task_scaling="none").fit(tau / [4.0, 3.0], theta)
    np.testing.assert_allclose(fixed.predict(tau), raw.predict(tau / [4.0, 3.0]), atol=1e-9)
    # Unlike "standardize", the scaling does not depend on which tasks are in the training set.
    half = ParameterizedSkill(
        group_scales=SIGMA, task_scaling="fixed", task_lengths=(4.0, 3.0)
    ).fit(tau[:20], theta[:20])
    np.testing.assert_array_equal(half.task_scale_, fixed.task_scale_)
    with pytest.raises(ValueError, match="task_lengths"):
        ParameterizedSkill(task_scaling="fixed").fit(tau, theta)
    with pytest.raises(ValueError, match="task_lengths"):
        ParameterizedSkill(task_scaling="fixed", task_lengths=(4.0, -1.0)).fit(tau, theta)
