"""The parameterized skill Theta: task parameters -> policy parameters (paper, Sections 3 and 5).

:class:`ParameterizedSkill` is a scikit-learn meta-estimator implementing the paper's Equation 3,
``Theta(tau) = [Phi_{chi(tau),1}(tau), ..., Phi_{chi(tau),N}(tau)]``:

1. **Charts.** The training policies ``Y`` are split into charts (disjoint policy manifolds) with
   :mod:`repro.skill.charts`: a symmetric kNN graph on :func:`repro.skill.charts.policy_features`
   of ``Y``,
   its connected components, components smaller than ``min_chart_size`` attached to their
   nearest chart. Precomputed labels can be given instead: ``fit(X, Y, charts=labels)``.
2. **Classifier chi**: task parameters -> chart. Default: the paper's "simple linear
   classifier", ``LogisticRegression(C=100)``: the paper observed a linear separation, so little
   regularisation is wanted (on 60 targets split left/right of the arm, C = 100 classified
   99.7 % of training and 99.2 % of new targets correctly, C = 1 99.2 % and 98.8 %, mean of 20
   draws). With a single chart none is fitted and :meth:`~ParameterizedSkill.predict_chart`
   returns 0.
3. **Regressors Phi**: one model per chart, trained on that chart's tasks only. Default: the
   paper's SVR with a Gaussian kernel of inverse width ``gamma = 5.0``, "exactly one SVR per
   policy parameter" (``MultiOutputRegressor(SVR(kernel="rbf", gamma=5.0))``).

Scaling decisions (the paper gives only ``gamma``):

* **Outputs.** SVR's ``epsilon`` (0.1) and ``C`` (1.0) are absolute, while the dart policy mixes
  lambda ~ 0.5 (epsilon would swallow all its variation) and weights ~ 20 (epsilon negligible,
  and C = 1 caps each support vector's influence far below the signal). The default regressor
  is therefore wrapped in ``TransformedTargetRegressor(transformer=StandardScaler())``: each
  policy parameter is z-scored within its chart before its SVR and mapped back afterwards, so
  epsilon = 0.1 and C = 1 mean "a tenth of / one standard deviation of that parameter". On a
  smooth synthetic 37-D skill this cut the training RMS error of lambda from 0.66 to 0.06 of its
  standard deviation, and of the weights from 0.21 to 0.07.
* **Inputs.** With ``task_scaling="fixed"`` every task parameter is divided by a fixed length
  ``task_lengths`` (the same for every training set); the dart study uses the room's width and
  height (4 m, 3 m: `repro.skill.fitting.make_skill`), so gamma = 5 is a kernel of length scale
  ``1/sqrt(2 gamma)`` = 0.32 room units, 1.3 m along x and 0.95 m along z, wide enough to
  interpolate between 10 training targets about 1 m apart. With ``task_scaling="standardize"``
  (the estimator's generic default) the task parameters are z-scored
  once, over the whole training set, before both the classifier and the regressors (and before
  user-supplied ones). For targets spread over the dart room's walls and ceiling the standard
  deviations are about 1.7 m (x) and 1.0 m (z), so gamma = 5 in standardized units keeps the
  paper's kernel width in metres within a factor 1.7 (length scale ``1/sqrt(2 gamma)`` ~ 0.3
  std, i.e. about 0.5 m along x and 0.3 m along z), while staying meaningful for any other task
  space. ``task_scaling="none"`` uses the raw task parameters (gamma in 1/m^2 for the dart room).
  On a synthetic two-family dart-like skill with noisy weights, standardized inputs were
  slightly better on new targets (mean relative policy error 0.147 vs 0.161 with 60 training
  targets, 0.268 vs 0.294 with 24; 10 draws); this should be re-measured on real PoWER data.

Edge cases:

* A chart with a single training sample cannot train a regressor meaningfully; its model is a
  ``DummyRegressor`` predicting that sample's policy (recorded in ``constant_charts_``).
* ``n_neighbors`` larger than ``n_samples - 1`` is clipped (``n_neighbors_``).
* ``Y`` may be 1-D (one policy parameter); predictions then are 1-D too.

scikit-learn estimator checks: it passes ``parametrize_with_checks`` with no expected failure
and no score-lowering tag (:data:`EXPECTED_FAILED_CHECKS` is empty). Two checks are skipped by
scikit-learn itself in this environment (array API: ``SCIPY_ARRAY_API`` unset; pandas input:
pandas not installed).

Saving: :func:`save_skill` / :func:`load_skill` use skops (no plain pickle). Loading first lists
the file's types and refuses, with :class:`SkillFileError`, any type outside an explicit
allow-list (:func:`trusted_skill_types`: this module's class and scikit-learn's neighbour-tree
classes, plus what skops already trusts: scikit-learn estimators, numpy, builtin containers);
it also scans every type named anywhere in the file's schema, so an edited schema naming
``builtins.eval`` or ``os.system`` is refused even where skops' loader would ignore the name.
It never trusts a file wholesale.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin, clone
from sklearn.compose import TransformedTargetRegressor
from sklearn.dummy import DummyRegressor
from sklearn.linear_model import LogisticRegression
from sklearn.multioutput import MultiOutputRegressor
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from sklearn.utils import Tags
from sklearn.utils.validation import check_is_fitted, validate_data

from repro.skill.charts import (
    DART_GROUPS,
    DEFAULT_N_NEIGHBORS,
    attach_small_charts,
    count_charts,
    default_min_chart_size,
    policy_features,
)

__all__ = [
    "ParameterizedSkill",
    "SkillFileError",
    "save_skill",
    "load_skill",
    "EXPECTED_FAILED_CHECKS",
    "SKILL_FILE_FORMAT",
    "trusted_skill_types",
]

#: Estimator checks ParameterizedSkill is known to fail, with the reason (for
#: ``parametrize_with_checks(..., expected_failed_checks=...)``). Empty: every check passes.
EXPECTED_FAILED_CHECKS: dict[str, str] = {}

#: Marker stored in every skill file.
SKILL_FILE_FORMAT = "repro.parameterized-skill"
_FORMAT_VERSION = 1


class ParameterizedSkill(RegressorMixin, BaseEstimator):
    """Parameterized skill: charts of policies, a chart classifier, per-chart regressors.

    Parameters
    ----------
    n_neighbors : int, default 5
        Neighbours of the kNN graph used to find charts (clipped to ``n_samples - 1``).
    min_chart_size : int or None, default None
        kNN components with fewer members are attached to the nearest chart; None means
        ``n_neighbors_ + 2`` (see :mod:`repro.skill.charts`).
    scale : {"auto", "groups", "standardize", "raw"}, default "auto"
        Policy representation for the kNN graph (:func:`repro.skill.charts.policy_features`).
        "auto": "groups" if ``groups`` is given or the policies have the 37-D dart layout,
        otherwise "standardize".
    groups : sequence of (start, stop) or None, default None
        Column groups for "groups"; None means the dart layout ``[lambda | g | w_1..w_35]``.
    group_scales : sequence of float or None, default None
        Per-group scales for "groups": the run's PoWER exploration widths
        (`repro.skill.fitting.chart_scales`). Needed only to find charts with "groups" (fit
        without ``charts=``); None there is a ValueError, not a guess.
    group_weights : "equal", sequence of float or None, default "equal"
        Per-group weights for "groups" (see :func:`repro.skill.charts.policy_features`).
    task_scaling : {"standardize", "fixed", "none"}, default "standardize"
        Task parameters before the classifier and the regressors: z-scored over the whole
        training set, divided by ``task_lengths``, or unchanged.
    task_lengths : sequence of float or None, default None
        One positive length per task parameter, for ``task_scaling="fixed"``.
    classifier : classifier or None, default None
        Template for chi (cloned); None means ``LogisticRegression(C=100, max_iter=1000)``.
    regressor : regressor or None, default None
        Template for each chart's Phi (cloned per chart); it receives the (scaled) task
        parameters and a 2-D target ``(n_chart_samples, N)``. None means
        ``TransformedTargetRegressor(MultiOutputRegressor(SVR(kernel="rbf", gamma=svr_gamma,
        C=svr_C, epsilon=svr_epsilon)), transformer=StandardScaler())``.
    svr_gamma, svr_C, svr_epsilon : float, default 5.0, 1.0, 0.1
        Settings of the default SVRs (ignored when ``regressor`` is given). gamma = 5.0 is the
        paper's; C and epsilon are scikit-learn's defaults, acting on standardized outputs.
    charting : {"knn", "none"}, default "knn"
        "knn": find the charts (step 1) unless ``charts=`` is given; "none": one chart for all
        tasks, no classifier (the baselines of :mod:`repro.skill.methods`; ``charts=`` is ignored).

    Attributes
    ----------
    n_features_in_ : int
        Number of task parameters.
    n_outputs_ : int
        Number of policy parameters N.
    n_neighbors_ : int
        kNN neighbours actually used.
    n_charts_ : int
        Number of charts D.
    chart_labels_ : int array of shape (n_samples,)
        Chart of each training sample (0..D-1).
    chart_ids_ : array of shape (n_charts_,)
        Original label of each chart when ``charts=`` was passed to fit, else ``arange(D)``.
    chart_sizes_ : int array of shape (n_charts_,)
        Training samples per chart.
    n_components_ : int
        Raw kNN components before attaching small ones (equals ``n_charts_`` with ``charts=``).
    stray_indices_ : int array
        Training samples that were in a too-small component and were attached to a chart.
    task_mean_, task_scale_ : float arrays of shape (n_features_in_,)
        Task-parameter scaling: ``(X - task_mean_) / task_scale_`` (zeros and
        ``task_lengths`` with "fixed", zeros and ones with "none").
    classifier_ : classifier or None
        Fitted chi; None when there is one chart.
    regressors_ : list of regressors
        Fitted Phi of each chart.
    constant_charts_ : int array
        Charts whose model is a constant (single training sample).
    """

    def __init__(
        self,
        *,
        n_neighbors: int = DEFAULT_N_NEIGHBORS,
        min_chart_size: int | None = None,
        scale: Literal["auto", "groups", "standardize", "raw"] = "auto",
        groups: Sequence[Sequence[int]] | None = None,
        group_scales: Sequence[float] | None = None,
        group_weights: Literal["equal"] | Sequence[float] | None = "equal",
        task_scaling: Literal["standardize", "fixed", "none"] = "standardize",
        task_lengths: Sequence[float] | None = None,
        classifier: Any = None,
        regressor: Any = None,
        svr_gamma: float = 5.0,
        svr_C: float = 1.0,
        svr_epsilon: float = 0.1,
        charting: Literal["knn", "none"] = "knn",
    ) -> None:
        self.n_neighbors = n_neighbors
        self.min_chart_size = min_chart_size
        self.scale = scale
        self.groups = groups
        self.group_scales = group_scales
        self.group_weights = group_weights
        self.task_scaling = task_scaling
        self.task_lengths = task_lengths
        self.classifier = classifier
        self.regressor = regressor
        self.svr_gamma = svr_gamma
        self.svr_C = svr_C
        self.svr_epsilon = svr_epsilon
        self.charting = charting

    def __sklearn_tags__(self) -> Tags:
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        return tags

    # -- construction of the default sub-estimators ------------------------------------------

    def _default_classifier(self) -> Any:
        return LogisticRegression(C=100.0, max_iter=1000)

    def _default_regressor(self) -> Any:
        svr = SVR(kernel="rbf", gamma=self.svr_gamma, C=self.svr_C, epsilon=self.svr_epsilon)
        return TransformedTargetRegressor(
            regressor=MultiOutputRegressor(svr), transformer=StandardScaler()
        )

    def _policy_features(self, Y: np.ndarray) -> np.ndarray:
        scale = self.scale
        groups = DART_GROUPS if self.groups is None else self.groups
        if scale == "auto":
            layout = sum(int(b) - int(a) for a, b in groups)
            scale = "groups" if self.groups is not None or Y.shape[1] == layout else "standardize"
        if scale not in ("groups", "standardize", "raw"):
            raise ValueError(
                f"unknown scale {self.scale!r}; expected 'auto', 'groups', 'standardize' or 'raw'"
            )
        return policy_features(
            Y,
            scale,
            groups=groups,
            group_scales=self.group_scales,
            group_weights=self.group_weights,
        )

    # -- fitting ---------------------------------------------------------------------------

    def fit(self, X: Any, y: Any, charts: Any = None) -> ParameterizedSkill:
        """Fit charts, the chart classifier and the per-chart regressors.

        Parameters
        ----------
        X : array of shape (n_samples, n_task_dims)
            Task parameters tau.
        y : array of shape (n_samples, N) or (n_samples,)
            Policy parameters theta solving each task.
        charts : int array of shape (n_samples,) or None, default None
            Precomputed chart labels (any integers, e.g. ``ChartAnalysis.labels``); None
            means find the charts from ``y`` (see the class docstring).

        Returns
        -------
        self
        """
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True)
        X = np.asarray(X, dtype=float)
        Y = np.asarray(y, dtype=float)
        self._y_was_1d = Y.ndim == 1
        Y = Y.reshape(Y.shape[0], -1)
        n = X.shape[0]
        self.n_outputs_ = Y.shape[1]
        lengths = self._check_settings(X)
        self.n_neighbors_ = max(1, min(int(self.n_neighbors), n - 1))
        if self.charting not in ("knn", "none"):
            raise ValueError(f"unknown charting {self.charting!r}; expected 'knn' or 'none'")
        if self.charting == "none":
            charts = np.zeros(n, dtype=np.int64)
        self._fit_charts(Y, charts)  # step 1
        Xs = self._fit_task_scaling(X, lengths)
        with self._inner_checks_done():
            self._fit_classifier(Xs)  # step 2
            self._fit_regressors(Xs, Y)  # step 3
        return self

    def _inner_checks_done(self):
        """The sub-estimators skip checks already made: finiteness (this estimator's own
        `validate_data` refused a non-finite X or y) and, for the default classifier and
        regressor, which this class builds from its validated settings, their parameters.
        The fitted models are the same; the fit of a paper-size skill is about a fifth
        faster (most of its time is scikit-learn's per-call checks around 37 small SVR fits
        a chart, not the SVR fits)."""
        import sklearn

        ours = self.classifier is None and self.regressor is None
        return sklearn.config_context(assume_finite=True, skip_parameter_validation=ours)

    def _check_settings(self, X: np.ndarray) -> np.ndarray | None:
        """Refuses a bad n_neighbors, task_scaling or task_lengths (ValueError); returns the
        task lengths as an array with ``task_scaling="fixed"``, else None."""
        if isinstance(self.n_neighbors, bool) or int(self.n_neighbors) != self.n_neighbors:
            raise ValueError(f"n_neighbors must be a positive integer, got {self.n_neighbors!r}")
        if self.n_neighbors < 1:
            raise ValueError(f"n_neighbors must be a positive integer, got {self.n_neighbors!r}")
        if self.task_scaling not in ("standardize", "fixed", "none"):
            raise ValueError(
                f"unknown task_scaling {self.task_scaling!r}; expected 'standardize', 'fixed' "
                "or 'none'"
            )
        if self.task_scaling != "fixed":
            return None
        lengths = np.asarray([] if self.task_lengths is None else self.task_lengths, dtype=float)
        if lengths.shape != (X.shape[1],) or not np.all(np.isfinite(lengths) & (lengths > 0)):
            raise ValueError(
                f"task_scaling='fixed' needs task_lengths: {X.shape[1]} positive lengths, "
                f"got {self.task_lengths!r}"
            )
        return lengths

    def _fit_charts(self, Y: np.ndarray, charts: Any) -> None:
        """Step 1: the chart of every training sample, found from the policies ``Y`` (kNN
        components, small ones attached) or taken from the given labels ``charts``."""
        n = Y.shape[0]
        if charts is None:
            feats = self._policy_features(Y)
            self.n_components_, components = count_charts(feats, self.n_neighbors_)
            mcs = (
                default_min_chart_size(self.n_neighbors_)
                if self.min_chart_size is None
                else int(self.min_chart_size)
            )
            labels, strays = attach_small_charts(feats, components, mcs)
            self.stray_indices_ = np.array(
                sorted(i for s in strays for i in s.members), dtype=np.int64
            )
            self.chart_ids_ = np.arange(int(labels.max()) + 1)
        else:
            given = np.asarray(charts)
            if given.shape != (n,) or not np.issubdtype(given.dtype, np.integer):
                raise ValueError(f"charts must be {n} integer labels, one per sample")
            self.chart_ids_, labels = np.unique(given, return_inverse=True)
            self.n_components_ = int(self.chart_ids_.size)
            self.stray_indices_ = np.array([], dtype=np.int64)
        self.chart_labels_ = np.asarray(labels, dtype=np.int64)
        self.n_charts_ = int(self.chart_ids_.size)
        self.chart_sizes_ = np.bincount(self.chart_labels_, minlength=self.n_charts_)

    def _fit_task_scaling(self, X: np.ndarray, lengths: np.ndarray | None) -> np.ndarray:
        """The task scaling shared by the classifier and the regressors (``task_mean_``,
        ``task_scale_``); returns the scaled training tasks."""
        if self.task_scaling == "standardize":
            self.task_mean_ = X.mean(axis=0)
            std = X.std(axis=0)
            self.task_scale_ = np.where(std > 0, std, 1.0)
        elif lengths is not None:  # task_scaling "fixed": `_check_settings` gave its lengths
            self.task_mean_ = np.zeros(X.shape[1])
            self.task_scale_ = lengths
        else:
            self.task_mean_ = np.zeros(X.shape[1])
            self.task_scale_ = np.ones(X.shape[1])
        return (X - self.task_mean_) / self.task_scale_

    def _fit_classifier(self, Xs: np.ndarray) -> None:
        """Step 2: the classifier chi from scaled tasks to charts (none for a single chart)."""
        if self.n_charts_ > 1:
            template = self._default_classifier() if self.classifier is None else self.classifier
            self.classifier_ = clone(template).fit(Xs, self.chart_labels_)
        else:
            self.classifier_ = None

    def _fit_regressors(self, Xs: np.ndarray, Y: np.ndarray) -> None:
        """Step 3: one regressor Phi per chart, trained on that chart's tasks only (a constant
        for a chart of one sample: ``constant_charts_``)."""
        template = self._default_regressor() if self.regressor is None else self.regressor
        self.regressors_ = []
        constant = []
        for c in range(self.n_charts_):
            rows = self.chart_labels_ == c
            if rows.sum() < 2:
                model = DummyRegressor(strategy="mean").fit(Xs[rows], Y[rows])
                constant.append(c)
            else:
                model = clone(template).fit(Xs[rows], Y[rows])
            self.regressors_.append(model)
        self.constant_charts_ = np.array(constant, dtype=np.int64)

    # -- prediction ------------------------------------------------------------------------

    def _scaled(self, X: Any) -> np.ndarray:
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return (np.asarray(X, dtype=float) - self.task_mean_) / self.task_scale_

    def _chart_of(self, Xs: np.ndarray) -> np.ndarray:
        if self.classifier_ is None:
            return np.zeros(Xs.shape[0], dtype=np.int64)
        return np.asarray(self.classifier_.predict(Xs), dtype=np.int64)

    def predict_chart(self, X: Any) -> np.ndarray:
        """Chart chi(tau) of each task.

        Parameters
        ----------
        X : array of shape (n_samples, n_task_dims)
            Task parameters.

        Returns
        -------
        int array of shape (n_samples,)
            Chart index in 0..n_charts_-1 (``chart_ids_`` maps it to a user-given label).
        """
        return self._chart_of(self._scaled(X))

    def predict(self, X: Any) -> np.ndarray:
        """Policy parameters Theta(tau) for each task.

        Parameters
        ----------
        X : array of shape (n_samples, n_task_dims)
            Task parameters.

        Returns
        -------
        array of shape (n_samples, N), or (n_samples,) if fitted with a 1-D ``y``
            The regressor of the predicted chart applied to each task.
        """
        Xs = self._scaled(X)
        out = np.empty((Xs.shape[0], self.n_outputs_), dtype=np.float64)
        with self._inner_checks_done():  # Xs is finite: `_scaled` validated X
            chart = self._chart_of(Xs)
            for c in np.unique(chart):
                rows = chart == c
                pred = np.asarray(self.regressors_[int(c)].predict(Xs[rows]), dtype=np.float64)
                out[rows] = pred.reshape(int(rows.sum()), self.n_outputs_)
        return out.ravel() if self._y_was_1d else out


# -- saving and loading ------------------------------------------------------------------------


class SkillFileError(ValueError):
    """A file is not a valid, trusted skill file."""


def _type_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def trusted_skill_types() -> frozenset[str]:
    """Type names a skill file may contain beyond what skops trusts by default.

    skops already trusts scikit-learn estimators, numpy dtypes/arrays/ufuncs and builtin
    containers and primitives. A fitted :class:`ParameterizedSkill` adds the class itself, the
    Gaussian-process kernels of the "gp" method (`repro.skill.methods`), and
    neighbour-based sub-estimators (e.g. ``KNeighborsRegressor``) add scikit-learn's tree and
    distance-metric classes; this allow-list is computed from those known classes (the
    Python-callback metric ``PyFuncDistance*`` excluded). Anything else that
    :func:`skops.io.get_untrusted_types` reports in a file (``builtins.eval``, ``os.system``, a
    foreign class...) is refused.
    """
    from sklearn.gaussian_process import kernels
    from sklearn.metrics import _dist_metrics
    from sklearn.neighbors import BallTree, KDTree

    names = {_type_name(ParameterizedSkill), _type_name(KDTree), _type_name(BallTree)}
    # the kernels of the "gp" skill method (repro.skill.methods): plain parameter holders
    names |= {
        _type_name(k)
        for k in (kernels.ConstantKernel, kernels.Product, kernels.RBF, kernels.Sum)
        + (kernels.WhiteKernel,)
    }
    for attr in dir(_dist_metrics):
        obj = getattr(_dist_metrics, attr)
        if (
            isinstance(obj, type)
            and issubclass(obj, (_dist_metrics.DistanceMetric32, _dist_metrics.DistanceMetric64))
            and not attr.startswith("PyFunc")
        ):
            names.add(_type_name(obj))
    return frozenset(names)


#: Builtin types a skill file's schema may name (plain data only; never functions).
_BUILTIN_DATA_TYPES = frozenset(
    f"builtins.{t}"
    for t in ("dict", "list", "tuple", "set", "str", "int", "float", "bool", "complex", "bytes")
) | {"builtins.NoneType"}


def _schema_type_names(node: Any) -> set[str]:
    """All ``module.class`` names referenced anywhere in a skops schema."""
    found: set[str] = set()
    stack = [node]
    while stack:
        cur = stack.pop()
        if isinstance(cur, dict):
            if "__module__" in cur or "__class__" in cur:
                found.add(f"{cur.get('__module__')}.{cur.get('__class__')}")
            stack.extend(cur.values())
        elif isinstance(cur, list):
            stack.extend(cur)
    return found


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:300]


def save_skill(skill: ParameterizedSkill, path: str | Path, metadata: dict[str, Any]) -> None:
    """Save a fitted skill and its metadata to a skops file.

    Parameters
    ----------
    skill : ParameterizedSkill
        A fitted skill.
    path : str or Path
        Destination file (conventionally ``*.skops``); overwritten if present.
    metadata : dict
        JSON-able description stored beside the skill (training recordings, number of
        samples, charts, configuration...).

    Raises
    ------
    ValueError
        If the skill is not a fitted ParameterizedSkill or the metadata is not JSON-able.
    """
    if not isinstance(skill, ParameterizedSkill):
        raise ValueError(f"expected a ParameterizedSkill, got {type(skill).__name__}")
    check_is_fitted(skill)
    try:
        meta_json = json.dumps(metadata, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metadata is not JSON-able: {_one_line(exc)}") from exc
    payload = {
        "format": SKILL_FILE_FORMAT,
        "format_version": _FORMAT_VERSION,
        "skill": skill,
        "metadata_json": meta_json,
    }
    import skops.io as sio  # here, not at import: skops costs most processes ~1 s for nothing

    sio.dump(payload, Path(path), compression=zipfile.ZIP_DEFLATED)


def load_skill(
    path: str | Path, extra_trusted: Sequence[str] = ()
) -> tuple[ParameterizedSkill, dict[str, Any]]:
    """Load a skill saved by :func:`save_skill`, refusing untrusted content.

    Parameters
    ----------
    path : str or Path
        A file written by :func:`save_skill`.
    extra_trusted : sequence of str, default ()
        Further fully qualified type names to accept (for sub-estimators holding types outside
        :func:`trusted_skill_types`); name only types you know to be safe.

    Returns
    -------
    skill : ParameterizedSkill
        The fitted skill (predictions are bitwise identical to the saved one's).
    metadata : dict
        The metadata given to :func:`save_skill`.

    Raises
    ------
    SkillFileError
        If the file is missing, not a skops file, contains a type outside
        :func:`trusted_skill_types` and skops' defaults, or is not a skill file of this format.
    """
    p = Path(path)
    if not p.is_file():
        raise SkillFileError(f"{p}: no such skill file")
    import skops.io as sio

    allowed = trusted_skill_types() | set(extra_trusted)
    try:
        untrusted = sio.get_untrusted_types(file=p)
        with zipfile.ZipFile(p) as zf:
            referenced = _schema_type_names(json.loads(zf.read("schema.json")))
    except Exception as exc:  # skops/zipfile/json raise many kinds of errors on foreign files
        raise SkillFileError(f"{p}: not a skill file ({_one_line(exc)})") from exc
    # 1) what skops itself would refuse; 2) every type named anywhere in the schema, even in
    # nodes whose loader ignores it (defence in depth against an edited schema).
    refused = set(untrusted) - allowed
    refused |= {
        name
        for name in referenced
        if name not in allowed
        and name not in _BUILTIN_DATA_TYPES
        and name.split(".", 1)[0] not in ("numpy", "scipy", "sklearn")
    }
    if refused:
        raise SkillFileError(
            f"{p}: refusing untrusted types in skill file: {', '.join(sorted(refused))}"
        )
    try:
        payload = sio.load(p, trusted=list(untrusted))
    except Exception as exc:
        raise SkillFileError(f"{p}: corrupt skill file ({_one_line(exc)})") from exc
    if (
        not isinstance(payload, dict)
        or payload.get("format") != SKILL_FILE_FORMAT
        or not isinstance(payload.get("skill"), ParameterizedSkill)
        or not isinstance(payload.get("metadata_json"), str)
    ):
        raise SkillFileError(f"{p}: not a {SKILL_FILE_FORMAT} file")
    if payload.get("format_version") != _FORMAT_VERSION:
        raise SkillFileError(
            f"{p}: skill file format version {payload.get('format_version')!r} is not supported "
            f"(expected {_FORMAT_VERSION})"
        )
    try:
        metadata = json.loads(payload["metadata_json"])
    except ValueError as exc:
        raise SkillFileError(f"{p}: skill metadata is not valid JSON ({_one_line(exc)})") from exc
    if not isinstance(metadata, dict):
        raise SkillFileError(f"{p}: skill metadata is not a JSON object")
    _check_usable(payload["skill"], p)
    return payload["skill"], metadata


def _check_usable(skill: ParameterizedSkill, p: Path) -> None:
    """Refuses a loaded skill whose fitted parts were edited out: it must predict finite
    policies and charts for tasks around its training tasks, with every chart's regressor."""
    try:
        check_is_fitted(skill)
        X = skill.task_mean_[None, :] + np.linspace(-2.0, 2.0, 9)[:, None] * skill.task_scale_
        ok = np.isfinite(skill.predict(X)).all() and np.isfinite(skill.predict_chart(X)).all()
        Xs = skill._scaled(X)
        for model in skill.regressors_:
            ok = ok and np.isfinite(np.asarray(model.predict(Xs), dtype=float)).all()
    except Exception as exc:
        raise SkillFileError(f"{p}: skill file is incomplete or edited ({_one_line(exc)})") from exc
    if not ok:
        raise SkillFileError(f"{p}: skill file is edited (it predicts non-finite policies)")
