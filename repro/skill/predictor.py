"""A fitted skill's prediction in numpy alone, for a fast `repro predict`.

Loading a skill file (skops) imports scikit-learn, scipy and skops, several seconds on a small
machine, for a computation that takes under a millisecond: a linear classifier and a few
Gaussian-kernel sums. `compile_skill` extracts the numbers of a fitted `ParameterizedSkill`
with the default sub-estimators (task scaling, `LogisticRegression`, per-chart
`TransformedTargetRegressor(MultiOutputRegressor(SVR(kernel="rbf")), StandardScaler())`,
`DummyRegressor` for one-sample charts) into plain arrays; `CompiledSkill` evaluates them:

* chart: ``argmax(Xs @ coef.T + intercept)`` (binary: ``Xs @ coef[0] + intercept[0] > 0``);
* policy parameter j of chart c: ``sum_i a_ij exp(-gamma |Xs - sv_ij|^2) + b_j``, then
  ``* y_scale_j + y_mean_j`` (the output scaler's inverse).

`repro fit` writes them next to the skill, ``SKILL.predict.npz`` (numpy's format, read with
``allow_pickle=False``), with the SHA-256 of the skill file; `load_for_prediction` uses it only
when that hash matches the skill file, and otherwise loads the skill through skops. The tests
check that both give the same charts and policies (to 1e-9).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from repro.learning.dmp import PARAM_NAMES
from repro.learning.engine import Engine

__all__ = [
    "CompiledSkill",
    "compile_skill",
    "compiled_path",
    "load_for_prediction",
    "predict_targets",
    "read_targets",
    "save_compiled",
]

FORMAT = "repro.compiled-skill/1"


def compiled_path(skill_path: str | Path) -> Path:
    """Where `repro fit` puts the compiled predictor of a skill file."""
    p = Path(skill_path)
    return p.with_name(p.name + ".predict.npz")


@dataclass
class _Chart:
    sv: np.ndarray  # (M, d) every support vector of every output of the chart
    weights: np.ndarray  # (M, N) dual coefficient of each support vector, in its output's column
    intercept: np.ndarray  # (N,)
    gamma: float
    y_mean: np.ndarray  # (N,)
    y_scale: np.ndarray  # (N,)
    constant: np.ndarray | None = None  # (N,) for a one-sample chart


class CompiledSkill:
    """`predict` and `predict_chart` of a fitted skill, from arrays (see the module)."""

    def __init__(self, arrays: dict[str, np.ndarray]):
        if str(arrays.get("format")) != FORMAT:
            raise ValueError("not a compiled skill")
        self.arrays = arrays
        self.task_mean = arrays["task_mean"]
        self.task_scale = arrays["task_scale"]
        self.n_outputs = int(arrays["n_outputs"])
        self.n_charts = int(arrays["n_charts"])
        self.coef = arrays.get("clf_coef")
        self.clf_intercept = arrays.get("clf_intercept")
        self.clf_classes = arrays.get("clf_classes")
        self.charts = []
        for c in range(self.n_charts):
            k = f"chart{c}_"
            if f"{k}constant" in arrays:
                self.charts.append(
                    _Chart(
                        np.zeros((0, 0)),
                        np.zeros((0, 0)),
                        np.zeros(0),
                        0.0,
                        np.zeros(0),
                        np.zeros(0),
                        constant=arrays[f"{k}constant"],
                    )
                )
            else:
                self.charts.append(
                    _Chart(
                        sv=arrays[f"{k}sv"],
                        weights=arrays[f"{k}weights"],
                        intercept=arrays[f"{k}intercept"],
                        gamma=float(arrays[f"{k}gamma"]),
                        y_mean=arrays[f"{k}y_mean"],
                        y_scale=arrays[f"{k}y_scale"],
                    )
                )

    def _scaled(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        return (X - self.task_mean) / self.task_scale

    def _chart_of(self, Xs: np.ndarray) -> np.ndarray:
        if self.coef is None or self.n_charts == 1:
            return np.zeros(Xs.shape[0], dtype=np.int64)
        assert self.clf_intercept is not None and self.clf_classes is not None
        scores = Xs @ self.coef.T + self.clf_intercept
        if scores.shape[1] == 1:
            idx = (scores[:, 0] > 0).astype(np.int64)
        else:
            idx = np.argmax(scores, axis=1)
        return np.asarray(self.clf_classes[idx], dtype=np.int64)

    def predict_chart(self, X) -> np.ndarray:
        return self._chart_of(self._scaled(X))

    def predict(self, X) -> np.ndarray:
        Xs = self._scaled(X)
        chart = self._chart_of(Xs)
        out = np.empty((Xs.shape[0], self.n_outputs))
        for c in np.unique(chart):
            rows = chart == c
            ch = self.charts[int(c)]
            if ch.constant is not None:
                out[rows] = ch.constant
                continue
            x = Xs[rows]
            d2 = ((x[:, None, :] - ch.sv[None, :, :]) ** 2).sum(axis=2)
            z = np.exp(-ch.gamma * d2) @ ch.weights + ch.intercept
            out[rows] = z * ch.y_scale + ch.y_mean
        return out


def compile_skill(skill: Any) -> dict[str, np.ndarray] | None:
    """The arrays of a fitted `ParameterizedSkill`, or None when its sub-estimators are not
    the default ones (then only the skops file can predict)."""
    from sklearn.compose import TransformedTargetRegressor
    from sklearn.dummy import DummyRegressor
    from sklearn.linear_model import LogisticRegression
    from sklearn.multioutput import MultiOutputRegressor
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVR

    if getattr(skill, "_y_was_1d", False):
        return None
    n_out = int(skill.n_outputs_)
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT),
        "task_mean": np.asarray(skill.task_mean_, dtype=float),
        "task_scale": np.asarray(skill.task_scale_, dtype=float),
        "n_outputs": np.array(n_out),
        "n_charts": np.array(int(skill.n_charts_)),
    }
    clf = skill.classifier_
    if clf is not None:
        if type(clf) is not LogisticRegression:
            return None
        arrays["clf_coef"] = np.asarray(clf.coef_, dtype=float)
        arrays["clf_intercept"] = np.asarray(clf.intercept_, dtype=float)
        arrays["clf_classes"] = np.asarray(clf.classes_, dtype=np.int64)
    for c, model in enumerate(skill.regressors_):
        k = f"chart{c}_"
        if type(model) is DummyRegressor:
            arrays[f"{k}constant"] = np.asarray(model.constant_, dtype=float).reshape(n_out)
            continue
        if type(model) is not TransformedTargetRegressor:
            return None
        inner, scaler = model.regressor_, model.transformer_
        if type(inner) is not MultiOutputRegressor or type(scaler) is not StandardScaler:
            return None
        svrs = inner.estimators_
        if len(svrs) != n_out or any(type(s) is not SVR or s.kernel != "rbf" for s in svrs):
            return None
        gammas = {float(s._gamma) for s in svrs}
        if len(gammas) != 1:
            return None
        sv = [np.asarray(s.support_vectors_, dtype=float) for s in svrs]
        weights = np.zeros((sum(len(v) for v in sv), n_out))
        row = 0
        for j, s in enumerate(svrs):
            m = len(sv[j])
            weights[row : row + m, j] = np.asarray(s.dual_coef_, dtype=float).reshape(m)
            row += m
        arrays[f"{k}sv"] = np.concatenate(sv, axis=0)
        arrays[f"{k}weights"] = weights
        arrays[f"{k}intercept"] = np.array([float(s.intercept_[0]) for s in svrs])
        arrays[f"{k}gamma"] = np.array(gammas.pop())
        arrays[f"{k}y_mean"] = (
            np.zeros(n_out) if scaler.mean_ is None else np.asarray(scaler.mean_, dtype=float)
        )
        arrays[f"{k}y_scale"] = (
            np.ones(n_out) if scaler.scale_ is None else np.asarray(scaler.scale_, dtype=float)
        )
    return arrays


def _sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def save_compiled(skill: Any, skill_path: str | Path) -> Path | None:
    """Write ``SKILL.predict.npz`` next to an already saved skill file (None: not compilable;
    a stale file from an earlier skill is removed)."""
    out = compiled_path(skill_path)
    arrays = compile_skill(skill)
    if arrays is None:
        out.unlink(missing_ok=True)
        return None
    arrays["skill_sha256"] = np.array(_sha256(skill_path))
    tmp = out.with_name(out.name + ".tmp.npz")
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    tmp.replace(out)
    return out


def load_for_prediction(skill_path: str | Path) -> tuple[Any, bool]:
    """(predictor, fast): the compiled predictor when it belongs to this skill file, else the
    skill loaded through skops (`repro.skill.estimator.load_skill`, with its safety checks)."""
    p = Path(skill_path)
    npz = compiled_path(p)
    if p.is_file() and npz.is_file():
        try:
            with np.load(npz, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
            if str(arrays.get("skill_sha256")) == _sha256(p):
                return CompiledSkill(arrays), True
        except (OSError, ValueError, KeyError):
            pass  # unreadable or foreign: fall back to the skill file itself

    from repro.skill.estimator import load_skill  # lazy: scikit-learn, only without the .npz

    skill, _ = load_skill(p)
    return skill, False


def predict_targets(
    skill_path: str | Path, targets, *, threshold: float = 0.05
) -> tuple[list[dict[str, Any]], bool]:
    """Predict, throw (simulated, `repro.learning.engine.Engine`) and score the policy of each
    target.

    Returns one dict per target (what ``repro predict --json`` prints: target, chart, policy
    keyed by parameter name, parameter names and units, hit, surface, distance, threshold,
    within_threshold) and whether the compiled predictor was used. ValueError (one line) for a
    target off the walls and ceiling.
    """

    tgts = np.array([dmc_dart.validate_target(t) for t in targets])
    if tgts.size == 0:
        raise ValueError("no target given")
    predictor, fast = load_for_prediction(skill_path)
    policies = np.asarray(predictor.predict(tgts), dtype=float).reshape(len(tgts), -1)
    charts = np.asarray(predictor.predict_chart(tgts), dtype=np.int64)
    with Engine(nthread=0) as engine:
        result = engine.simulate(policies, tgts[0])  # the flight does not depend on the target
    distances = np.linalg.norm(result.hits - tgts, axis=1)
    names = list(PARAM_NAMES)
    out = []
    for i, t in enumerate(tgts):
        out.append(
            {
                "target": [float(t[0]), float(t[1])],
                "target_u": float(dmc_dart.surface_coordinate(t)),
                "chart": int(charts[i]),
                "policy": dict(zip(names, map(float, policies[i]), strict=True)),
                "parameter_names": names,
                "units": dict(UNITS),
                "hit": [float(result.hits[i, 0]), float(result.hits[i, 1])],
                "surface": dmc_dart.SURFACE_NAMES[int(result.surfaces[i])],
                "distance": float(distances[i]),
                "threshold": float(threshold),
                "within_threshold": bool(distances[i] <= threshold),
            }
        )
    return out, fast


UNITS = {
    "target": "m (x, z)",
    "target_u": "m (arc length along left wall, ceiling, right wall)",
    "hit": "m (x, z)",
    "distance": "m",
    "threshold": "m",
    "lambda": "1 (the DMP phase at release; the phase runs from 1 down to 0)",
    "g": "rad (the DMP goal angle of joint 2)",
    "w_i": "1 (forcing-term weights w_1..w_35; the forcing term is (g - x0) f(s))",
}


def read_targets(path: str) -> list[tuple[float, float]]:
    """Targets from a text file (or '-' for stdin): 'X Z' or 'X,Z' a line, '#' comments."""
    import sys

    if path == "-":
        text = sys.stdin.read()
    else:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"no such targets file: {path}")
        text = p.read_text()
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        cells = line.replace(",", " ").split()
        try:
            if len(cells) != 2:
                raise ValueError
            out.append((float(cells[0]), float(cells[1])))
        except ValueError:
            raise ValueError(f"{path}, line {n}: expected 'X Z', got {line!r}") from None
    return out
