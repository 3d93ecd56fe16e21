"""`repro predict`: JSON keys, many targets in one call, and the numpy-only fast path that
must predict exactly what the skops skill predicts (issue 13)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

import dmc_dart
from repro.cli import main
from repro.learning.dmp import PARAM_NAMES
from repro.skill.estimator import ParameterizedSkill
from repro.skill.predictor import CompiledSkill, compile_skill, compiled_path, load_for_prediction


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


@pytest.fixture(scope="module")
def skill_file(smoke_skill):
    """The shared smoke skill (tests/conftest.py: `repro fit` of the 6-task smoke run)."""
    assert compiled_path(smoke_skill).is_file()
    return smoke_skill


def _synthetic(n_charts, seed=0):
    """Targets along the surface, a different smooth policy family per chart, and one chart
    with a single sample (a constant model)."""
    rng = np.random.default_rng(seed)
    u = np.sort(rng.uniform(0, 10, 40))
    X = dmc_dart.surface_point(u)
    labels = np.minimum((u / 10 * n_charts).astype(int), n_charts - 1)
    Y = np.stack([np.sin(u * (k + 1) / 3) * (1 + labels) for k in range(37)], axis=1)
    Y += rng.normal(0, 0.01, Y.shape)
    X = np.vstack([X, [[2.0, 0.1]]])
    Y = np.vstack([Y, rng.normal(size=(1, 37))])
    labels = np.append(labels, n_charts)  # the lone sample is its own chart
    return X, Y, labels


@pytest.mark.parametrize("n_charts,scaling", [(1, "standardize"), (2, "fixed"), (3, "none")])
def test_compiled_predictor_equals_the_skill(n_charts, scaling):
    X, Y, labels = _synthetic(n_charts)
    kw = {"task_lengths": [4.0, 3.0]} if scaling == "fixed" else {}
    skill = ParameterizedSkill(task_scaling=scaling, **kw).fit(X, Y, charts=labels)
    arrays = compile_skill(skill)
    assert arrays is not None
    fast = CompiledSkill(arrays)
    queries = dmc_dart.surface_point(np.linspace(0, 10, 101))
    np.testing.assert_array_equal(fast.predict_chart(queries), skill.predict_chart(queries))
    np.testing.assert_allclose(fast.predict(queries), skill.predict(queries), rtol=0, atol=1e-9)
    assert skill.n_charts_ == n_charts + 1 and len(skill.constant_charts_) == 1


def test_non_default_sub_estimators_are_not_compiled():
    from sklearn.linear_model import Ridge

    X, Y, labels = _synthetic(2)
    skill = ParameterizedSkill(regressor=Ridge()).fit(X, Y, charts=labels)
    assert compile_skill(skill) is None


def test_json_keys_and_values(runner, skill_file):
    result = runner.invoke(main, ["predict", str(skill_file), "--target", "2", "1.5", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert out["target"] == [2.0, 1.5]
    assert list(out["policy"]) == list(PARAM_NAMES) == out["parameter_names"]
    assert out["parameter_names"][:3] == ["lambda", "g", "w_1"] and len(out["policy"]) == 37
    assert {"target", "hit", "distance", "lambda", "g", "w_i"} <= set(out["units"])
    assert out["threshold"] == 0.05
    assert out["within_threshold"] == (out["distance"] <= 0.05)
    hit, tgt = np.array(out["hit"]), np.array(out["target"])
    assert out["distance"] == pytest.approx(float(np.linalg.norm(hit - tgt)))
    assert out["surface"] in dmc_dart.SURFACE_NAMES
    # the predicted policy is the skill's, thrown by the engine
    skill, fast = load_for_prediction(skill_file)
    assert fast
    np.testing.assert_allclose(list(out["policy"].values()), skill.predict([[2.0, 1.5]])[0])
    # a larger threshold turns a miss into a hit
    loose = runner.invoke(
        main, ["predict", str(skill_file), "--target", "2", "1.5", "--json", "--threshold", "9"]
    )
    assert json.loads(loose.output)["within_threshold"] is True


def test_many_targets_in_one_call(runner, skill_file, tmp_path):
    targets = [(2.0, 1.5), (-2.0, 0.5), (0.3, 3.0), (2.0, 2.9)]
    singles = []
    for x, z in targets:
        r = runner.invoke(main, ["predict", str(skill_file), "--target", str(x), str(z), "--json"])
        singles.append(json.loads(r.output))
    args = [a for x, z in targets[:2] for a in ("--target", str(x), str(z))]
    f = tmp_path / "targets.txt"
    f.write_text("# x z\n0.3 3.0\n2.0, 2.9   # a comment\n\n")
    result = runner.invoke(main, ["predict", str(skill_file), *args, "--targets", str(f), "--json"])
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.output.splitlines()]
    assert [r["target"] for r in rows] == [list(t) for t in targets]
    for many, one in zip(rows, singles, strict=True):
        assert many["policy"] == pytest.approx(one["policy"])
        assert many["hit"] == pytest.approx(one["hit"], abs=1e-12)
        assert many["within_threshold"] == one["within_threshold"]
    text = runner.invoke(main, ["predict", str(skill_file), *args])
    assert text.exit_code == 0 and text.output.count("thrown:") == 2


@pytest.mark.parametrize(
    "args,pattern",
    [
        (["--target", "0", "0"], "not on a target"),
        ([], "give a target"),
        (["--targets", "nofile.txt"], "no such targets file"),
        (["--target", "2", "1", "--threshold", "0"], "--threshold"),
    ],
)
def test_bad_targets_are_one_line(runner, skill_file, args, pattern):
    result = runner.invoke(main, ["predict", str(skill_file), *args])
    lines = [x for x in result.output.splitlines() if x]
    assert result.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error:"), lines
    assert pattern in result.output


def test_bad_line_in_targets_file(runner, skill_file, tmp_path):
    f = tmp_path / "bad.txt"
    f.write_text("2 1\nleft wall\n")
    result = runner.invoke(main, ["predict", str(skill_file), "--targets", str(f)])
    assert result.exit_code == 2 and "line 2" in result.output


def test_stale_compiled_file_is_not_used(skill_file, tmp_path):
    import shutil

    copy = tmp_path / "skill.skops"
    shutil.copyfile(skill_file, copy)
    shutil.copyfile(compiled_path(skill_file), compiled_path(copy))
    assert load_for_prediction(copy)[1] is True
    with open(copy, "ab") as f:  # other bytes now (zip tolerates trailing bytes): new hash
        f.write(b"\0")
    skill, fast = load_for_prediction(copy)
    assert fast is False and isinstance(skill, ParameterizedSkill)  # loaded through skops
    compiled, _ = load_for_prediction(skill_file)
    q = [[2.0, 1.5], [-2.0, 1.0]]
    np.testing.assert_allclose(compiled.predict(q), skill.predict(q), rtol=0, atol=1e-9)


@pytest.mark.integration
def test_fast_path_imports_neither_scikit_learn_nor_dm_control(skill_file):
    code = (
        "import sys\n"
        "from repro.cli import main\n"
        f"main(['predict', {str(skill_file)!r}, '--target', '2', '1.5', '--json'],"
        " standalone_mode=False)\n"
        "print('sklearn' in sys.modules, 'dm_control' in sys.modules, 'skops' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False False False"
