"""Chart discovery: how many disjoint policy manifolds does the training set K hold?

The paper (Section 5) runs ISOMAP on the learned policies theta to find ``D``, the number of
disjoint lower-dimensional surfaces ("charts") on which they lie, which chart each policy belongs
to, and each chart's intrinsic dimension. This module does the same with plain array functions,
in four explicit steps:

1. **Representation** (:func:`policy_features`). A neighbour graph depends entirely on the
   distance used. In the dart domain ``theta = [lambda, g, w_1..w_35]`` mixes a release phase in
   (0, 1], a goal angle in radians and 35 DMP weights of magnitude up to tens that carry a lot of
   PoWER exploration noise. In the raw vector the weights dominate by magnitude *and* by count,
   and a kNN graph was measured to be one single component, although the left and right throw
   families separate cleanly in (lambda, g). The default, ``scale="groups"``,
   therefore divides each parameter group (lambda / g / weights) by its PoWER exploration
   standard deviation, which the caller must give (``group_scales``: the run's own, read from
   its config by `repro.skill.fitting.chart_scales`; there is no default, because the widths
   differ between configs and a wrong one changes the charts found): one unit is then one
   typical exploration step in every group, so noise is comparable across groups. Each group
   is further divided by the square root of its number of columns (``group_weights="equal"``),
   so that its expected squared-distance contribution does not grow with its size: lambda, g
   and the 35 weights get an equal say.
   ``"standardize"`` (z-score per column) and ``"raw"`` are offered for comparison. Measured on
   real recordings (`make reproduce`, the 60 final policies of a seed learned from scratch,
   seeds 0 and 1): ``"groups"`` finds the two throw families (g > 0 right, g < 0 left) as 2
   charts for every k in 3, 5, 8, 12; ``"standardize"`` and ``"raw"`` find 1 chart for every k.
2. **Counting charts** (:func:`count_charts`). scikit-learn's ``Isomap`` silently joins a
   disconnected neighbour graph, so the components are counted here explicitly: a symmetric
   (union) kNN graph, ``scipy.sparse.csgraph.connected_components``, labels ordered so that
   chart 0 is the largest (ties: the component holding the smallest sample index first).
   :func:`chart_sweep` repeats this over several ``n_neighbors`` to show whether the count is
   stable.
3. **Small components** (:func:`attach_small_charts`). In a symmetric kNN graph every point has
   at least ``k`` neighbours inside its own component, so every component has at least ``k + 1``
   members; a threshold of ``max(3, k)`` would never fire. A component is called *stray* when it
   has fewer than ``min_chart_size`` members (default ``k + 2``: a component of exactly ``k + 1``
   points is one isolated neighbourhood, a clique with no geometry of its own, which ISOMAP with
   the same ``k`` cannot embed). Stray points are attached to the chart of their nearest
   (Euclidean, in feature space) point belonging to a large chart, and reported. If no component
   is large, the largest component is treated as the only chart.
4. **Geometry per chart** (:func:`residual_variance`, :func:`intrinsic_dimension`,
   :func:`embed_chart`). ISOMAP is run on one connected chart at a time (only its own members,
   stray points excluded because they are not connected to it). The residual variance
   ``1 - R^2(geodesic distances, embedding distances)`` for d = 1..max_dim (Tenenbaum et al.,
   2000) gives the intrinsic dimension by an elbow rule: the smallest ``d`` for which adding one
   more dimension lowers the residual variance by less than ``min_gain`` (default 0.05, an
   absolute amount of variance). Charts too small for ISOMAP get ``None``/NaN and a reason.

:func:`analyze_charts` runs all four steps and returns a frozen :class:`ChartAnalysis`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist, squareform
from sklearn.manifold import Isomap
from sklearn.neighbors import kneighbors_graph
from threadpoolctl import threadpool_limits

# scikit-learn's OpenMP runtime (its kNN queries) gets one thread in every process that imports
# the skill code (the estimator imports this module), before any of it runs. repro parallelises
# by processes, one job a core, and the kNN graphs are of a few hundred points; and GNU OpenMP
# is not fork-safe once it has run a team of threads, while the worker pools fork the driver
# (`repro.jobs.executors.worker_context` checks this setting). Results do not depend on it:
# each row of a kNN query is computed by one thread either way.
threadpool_limits(limits=1, user_api="openmp")

__all__ = [
    "DART_GROUPS",
    "DEFAULT_N_NEIGHBORS",
    "DEFAULT_MIN_GAIN",
    "StrayComponent",
    "ChartGeometry",
    "ChartAnalysis",
    "policy_features",
    "count_charts",
    "default_min_chart_size",
    "attach_small_charts",
    "chart_sweep",
    "residual_variance",
    "intrinsic_dimension",
    "embed_chart",
    "analyze_charts",
]

#: Column ranges ``(start, stop)`` (half-open) of the dart policy ``[lambda, g, w_1..w_35]``.
DART_GROUPS: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (2, 37))
#: Default number of neighbours of the kNN graph (the paper does not give one; 5 suits the
#: 20-60 policies of the paper's experiments, see :func:`chart_sweep` to check stability).
DEFAULT_N_NEIGHBORS = 5
#: Default elbow threshold of :func:`intrinsic_dimension` (absolute residual variance).
DEFAULT_MIN_GAIN = 0.05

Scale = Literal["groups", "standardize", "raw"]
GroupWeights = Literal["equal"] | Sequence[float] | None


def _as_2d_float(name: str, a: Any) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array (n_samples, n_dims), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _check_groups(groups: Sequence[Sequence[int]], n_dims: int) -> list[tuple[int, int]]:
    """Validate that ``groups`` are half-open ranges partitioning ``range(n_dims)``."""
    ranges = []
    for grp in groups:
        if len(grp) != 2:
            raise ValueError(f"each group must be a (start, stop) pair, got {grp!r}")
        start, stop = int(grp[0]), int(grp[1])
        if not 0 <= start < stop <= n_dims:
            raise ValueError(
                f"group ({start}, {stop}) is not a non-empty range inside 0..{n_dims} "
                f"(the policies have {n_dims} dimensions)"
            )
        ranges.append((start, stop))
    covered = np.zeros(n_dims, dtype=int)
    for start, stop in ranges:
        covered[start:stop] += 1
    if not np.all(covered == 1):
        raise ValueError(
            f"groups {ranges} must cover each of the {n_dims} policy dimensions exactly once"
        )
    return ranges


def _check_scales(group_scales: Sequence[float] | None, n_groups: int) -> np.ndarray:
    """The group scales as an array: ``n_groups`` positive numbers, required (no default)."""
    if group_scales is None:
        raise ValueError(
            "scale='groups' needs group_scales: one exploration width per policy group (the "
            "run's, repro.skill.fitting.chart_scales)"
        )
    scales = np.asarray(group_scales, dtype=float)
    if scales.shape != (n_groups,) or not np.all(scales > 0):
        raise ValueError(
            f"group_scales must hold {n_groups} positive numbers, got {list(group_scales)}"
        )
    return scales


def policy_features(
    thetas: Any,
    scale: Scale = "groups",
    *,
    groups: Sequence[Sequence[int]] = DART_GROUPS,
    group_scales: Sequence[float] | None = None,
    group_weights: GroupWeights = "equal",
) -> np.ndarray:
    """Map policies to the space in which the neighbour graph measures distances.

    Parameters
    ----------
    thetas : array of shape (n_samples, n_dims)
        Policy parameter vectors, one a row.
    scale : {"groups", "standardize", "raw"}, default "groups"
        ``"groups"``: each column group ``groups[j]`` is divided by ``group_scales[j]`` and then
        multiplied by its group weight (see ``group_weights``). With the dart layout
        ``[lambda | g | w_1..w_35]`` and the run's PoWER exploration standard deviations as
        scales, one unit is one typical exploration step in every group.
        ``"standardize"``: z-score each column (constant columns are only centred).
        ``"raw"``: the vectors unchanged.
    groups : sequence of (start, stop), default :data:`DART_GROUPS`
        Half-open column ranges; they must cover every column exactly once. Only for "groups".
    group_scales : sequence of float
        One positive scale per group, e.g. the run's exploration widths
        (`repro.skill.fitting.chart_scales`). Required for "groups" (None: ValueError);
        ignored otherwise.
    group_weights : "equal", sequence of float or None, default "equal"
        ``"equal"``: weight ``1 / sqrt(group size)``, so that each group's expected contribution
        to a squared distance is independent of its number of columns (lambda, g and the 35
        weights then have an equal say); ``None``: weight 1 (large groups dominate by count);
        a sequence: one non-negative weight per group (0 drops a group). Only for "groups".

    Returns
    -------
    features : array of shape (n_samples, n_dims)
        The scaled policies (same column order as ``thetas``).

    Raises
    ------
    ValueError
        If the array is not 2-D and finite, ``scale`` is unknown, the groups do not fit, or
        "groups" is asked for without ``group_scales``.
    """
    x = _as_2d_float("thetas", thetas)
    if scale == "raw":
        return x.copy()
    if scale == "standardize":
        std = x.std(axis=0)
        std[std == 0.0] = 1.0
        return (x - x.mean(axis=0)) / std
    if scale != "groups":
        raise ValueError(f"unknown scale {scale!r}; expected 'groups', 'standardize' or 'raw'")
    ranges = _check_groups(groups, x.shape[1])
    scales = _check_scales(group_scales, len(ranges))
    if isinstance(group_weights, str):
        if group_weights != "equal":
            raise ValueError(f"unknown group_weights {group_weights!r}; expected 'equal'")
        weights = np.array([1.0 / math.sqrt(stop - start) for start, stop in ranges])
    elif group_weights is None:
        weights = np.ones(len(ranges))
    else:
        weights = np.asarray(group_weights, dtype=float)
        if weights.shape != (len(ranges),) or not np.all(weights >= 0):
            raise ValueError(
                f"group_weights must hold {len(ranges)} non-negative numbers, got "
                f"{list(group_weights)}"
            )
    out = np.empty_like(x)
    for (start, stop), s, w in zip(ranges, scales, weights, strict=True):
        out[:, start:stop] = x[:, start:stop] * (w / s)
    return out


def _ordered_labels(raw: np.ndarray) -> np.ndarray:
    """Relabel components: 0 = largest, ties broken by the smallest member index."""
    n_comp = int(raw.max()) + 1 if raw.size else 0
    sizes = np.bincount(raw, minlength=n_comp)
    first = np.full(n_comp, raw.size, dtype=int)
    np.minimum.at(first, raw, np.arange(raw.size))
    order = sorted(range(n_comp), key=lambda c: (-sizes[c], first[c]))
    remap = np.empty(n_comp, dtype=int)
    remap[order] = np.arange(n_comp)
    return remap[raw]


def _knn_graph(features: np.ndarray, n_neighbors: int) -> csr_matrix:
    """Symmetric (union) kNN connectivity graph; ``n_neighbors`` clipped to ``n - 1``."""
    k = min(n_neighbors, features.shape[0] - 1)
    graph = kneighbors_graph(features, k, mode="connectivity", include_self=False)
    return csr_matrix(graph.maximum(graph.T))


def _check_k(n_neighbors: int) -> int:
    if isinstance(n_neighbors, bool) or int(n_neighbors) != n_neighbors or n_neighbors < 1:
        raise ValueError(f"n_neighbors must be a positive integer, got {n_neighbors!r}")
    return int(n_neighbors)


def count_charts(features: Any, n_neighbors: int = DEFAULT_N_NEIGHBORS) -> tuple[int, np.ndarray]:
    """Count the connected components of the symmetric kNN graph of ``features``.

    Parameters
    ----------
    features : array of shape (n_samples, n_dims)
        Points, e.g. from :func:`policy_features`.
    n_neighbors : int, default :data:`DEFAULT_N_NEIGHBORS`
        Neighbours per point. An edge joins i and j when either is among the other's
        ``n_neighbors`` nearest (union graph). With ``n_samples <= n_neighbors`` it is clipped
        to ``n_samples - 1`` (the graph is then complete: one component).

    Returns
    -------
    n_charts : int
        Number of connected components.
    labels : int array of shape (n_samples,)
        Component of each point; 0 is the largest, ties broken by the smallest member index.
    """
    x = _as_2d_float("features", features)
    k = _check_k(n_neighbors)
    n = x.shape[0]
    if n == 0:
        raise ValueError("features is empty: at least one point is needed")
    if n == 1:
        return 1, np.zeros(1, dtype=int)
    n_comp, raw = connected_components(_knn_graph(x, k), directed=False)
    return int(n_comp), _ordered_labels(np.asarray(raw, dtype=int))


def default_min_chart_size(n_neighbors: int) -> int:
    """Default smallest chart: ``n_neighbors + 2`` (see the module docstring)."""
    return _check_k(n_neighbors) + 2


@dataclass(frozen=True)
class StrayComponent:
    """A kNN component too small to be a chart, and where its points were attached.

    Attributes
    ----------
    members : tuple of int
        Sample indices of the component.
    attached_to : int
        Chart (final label) that received them: the chart of the nearest large-chart point.
    distance : float
        Smallest feature-space distance from the component to that chart.
    """

    members: tuple[int, ...]
    attached_to: int
    distance: float


def attach_small_charts(
    features: Any, labels: Any, min_chart_size: int
) -> tuple[np.ndarray, tuple[StrayComponent, ...]]:
    """Attach components smaller than ``min_chart_size`` to their nearest large chart.

    Parameters
    ----------
    features : array of shape (n_samples, n_dims)
        The points the components were computed on.
    labels : int array of shape (n_samples,)
        Component labels as returned by :func:`count_charts`.
    min_chart_size : int
        Components with fewer members are stray. If no component is that large, the largest
        one (label 0) is kept as the only chart.

    Returns
    -------
    chart_labels : int array of shape (n_samples,)
        Final chart of each point, relabelled 0..D-1 (0 the largest, ties by smallest index).
    strays : tuple of StrayComponent
        One entry per stray component (``attached_to`` uses the final labels).
    """
    x = _as_2d_float("features", features)
    lab = np.asarray(labels)
    if lab.shape != (x.shape[0],) or not np.issubdtype(lab.dtype, np.integer) or lab.min() < 0:
        raise ValueError("labels must be non-negative integers, one per feature row")
    if min_chart_size < 1:
        raise ValueError(f"min_chart_size must be at least 1, got {min_chart_size}")
    lab = _ordered_labels(lab.astype(int))
    sizes = np.bincount(lab)
    large = np.flatnonzero(sizes >= min_chart_size)
    if large.size == 0:
        large = np.array([0])
    in_large = np.isin(lab, large)
    out = lab.copy()
    pending = []
    dist = squareform(pdist(x)) if not np.all(in_large) else None
    for comp in np.flatnonzero(~np.isin(np.arange(sizes.size), large)):
        members = np.flatnonzero(lab == comp)
        assert dist is not None
        sub = dist[np.ix_(members, np.flatnonzero(in_large))]
        i, j = np.unravel_index(int(np.argmin(sub)), sub.shape)
        target = int(lab[np.flatnonzero(in_large)[j]])
        out[members] = target
        pending.append((tuple(int(m) for m in members), target, float(sub[i, j])))
    final = _ordered_labels(out)
    # Map old large-chart labels to the final ones for the report.
    remap = {int(o): int(f) for o, f in zip(out, final, strict=True)}
    strays = tuple(StrayComponent(m, remap[t], d) for m, t, d in pending)
    return final, strays


def chart_sweep(
    features: Any, neighbor_counts: Sequence[int]
) -> list[tuple[int, int, tuple[int, ...]]]:
    """Count kNN components for several neighbour counts, to judge stability.

    Parameters
    ----------
    features : array of shape (n_samples, n_dims)
        Points, e.g. from :func:`policy_features`.
    neighbor_counts : sequence of int
        The values of ``n_neighbors`` to try.

    Returns
    -------
    list of (k, n_charts, sizes)
        For each ``k``: the number of components and their sizes, largest first (raw
        components, before :func:`attach_small_charts`).
    """
    out = []
    for k in neighbor_counts:
        n_charts, labels = count_charts(features, k)
        out.append((int(k), n_charts, tuple(int(s) for s in np.bincount(labels))))
    return out


def _too_small_reason(n: int, n_neighbors: int, n_components: int) -> str:
    need = max(n_neighbors + 2, n_components + 2)
    if n < need:
        return (
            f"chart has {n} points; ISOMAP with n_neighbors={n_neighbors} and "
            f"{n_components} components needs at least {need}"
        )
    return ""


def _fit_isomap(x: np.ndarray, n_neighbors: int, n_components: int) -> tuple[Isomap | None, str]:
    reason = _too_small_reason(x.shape[0], n_neighbors, n_components)
    if reason:
        return None, reason
    n_comp, _ = connected_components(_knn_graph(x, n_neighbors), directed=False)
    if n_comp != 1:
        return None, (
            f"the chart's kNN graph (n_neighbors={n_neighbors}) has {n_comp} components; "
            "ISOMAP needs one connected chart (count charts first)"
        )
    iso = Isomap(n_neighbors=n_neighbors, n_components=n_components, eigen_solver="dense")
    iso.fit(x)
    return iso, ""


def residual_variance(
    chart_features: Any, n_neighbors: int = DEFAULT_N_NEIGHBORS, max_dim: int = 5
) -> tuple[np.ndarray, str]:
    """ISOMAP residual variance ``1 - R^2`` for embedding dimensions 1..max_dim.

    ``R`` is the linear correlation between the geodesic distances of the chart (shortest paths
    in its kNN graph, ``Isomap.dist_matrix_``) and the Euclidean distances of the d-dimensional
    embedding, over all pairs (Tenenbaum, de Silva & Langford, 2000). ISOMAP is fitted once with
    ``max_dim`` components; its first ``d`` coordinates are the d-dimensional embedding (the
    eigenvectors are sorted by eigenvalue).

    Parameters
    ----------
    chart_features : array of shape (n_samples, n_dims)
        Points of ONE chart (connected in its own kNN graph).
    n_neighbors : int
        ISOMAP neighbours.
    max_dim : int, default 5
        Largest embedding dimension tried.

    Returns
    -------
    residuals : array of shape (max_dim,)
        ``residuals[d - 1]`` for d = 1..max_dim; all NaN when ISOMAP cannot run.
    reason : str
        Empty on success, otherwise why the residuals are NaN (too few points, or the chart is
        not connected).
    """
    x = _as_2d_float("chart_features", chart_features)
    k = _check_k(n_neighbors)
    if max_dim < 1:
        raise ValueError(f"max_dim must be at least 1, got {max_dim}")
    iso, reason = _fit_isomap(x, k, max_dim)
    if iso is None:
        return np.full(max_dim, np.nan), reason
    iu = np.triu_indices(x.shape[0], k=1)
    geodesic = iso.dist_matrix_[iu]
    emb = iso.embedding_
    res = np.empty(max_dim)
    for d in range(1, max_dim + 1):
        euclid = pdist(emb[:, :d])
        if np.std(euclid) == 0.0 or np.std(geodesic) == 0.0:
            res[d - 1] = np.nan
            continue
        r = np.corrcoef(geodesic, euclid)[0, 1]
        res[d - 1] = 1.0 - r * r
    if np.any(np.isnan(res)):
        return np.full(max_dim, np.nan), "all points of the chart coincide"
    return res, ""


def intrinsic_dimension(residuals: Any, min_gain: float = DEFAULT_MIN_GAIN) -> int:
    """Intrinsic dimension from an ISOMAP residual-variance curve (elbow rule).

    The answer is the smallest ``d`` such that going to ``d + 1`` dimensions lowers the residual
    variance by less than ``min_gain`` (an absolute amount of variance, default 0.05): beyond the
    elbow, extra dimensions only fit noise. If every step gains at least ``min_gain``, the curve
    has no elbow within the range and ``len(residuals)`` is returned (read it as "at least").
    On smooth 1-, 2- and 3-D manifolds lifted non-linearly into 37-D with noise, the curve
    dropped by 0.17 or more per dimension up to the true one and by at most 0.015 after it
    (tests/test_charts.py checks 1-D and 2-D). Caveat: a strongly elongated 2-D chart (aspect
    ratio ~0.3) already has a small residual at d = 1 and reads as 1-D; the rule measures the
    dimensions that carry distance variance, not the topological dimension.

    Parameters
    ----------
    residuals : array of shape (max_dim,)
        ``residuals[d - 1]`` = residual variance of the d-dimensional embedding.
    min_gain : float, default :data:`DEFAULT_MIN_GAIN`
        Smallest drop that justifies another dimension.

    Returns
    -------
    int
        Estimated dimension, in 1..len(residuals).
    """
    r = np.asarray(residuals, dtype=float)
    if r.ndim != 1 or r.size == 0:
        raise ValueError("residuals must be a non-empty 1-D array")
    if not np.all(np.isfinite(r)):
        raise ValueError("residuals contain NaN (ISOMAP could not run on this chart)")
    if min_gain <= 0:
        raise ValueError(f"min_gain must be positive, got {min_gain}")
    for d in range(1, r.size):
        if r[d - 1] - r[d] < min_gain:
            return d
    return int(r.size)


def embed_chart(
    chart_features: Any, n_neighbors: int = DEFAULT_N_NEIGHBORS, n_components: int = 2
) -> tuple[np.ndarray | None, str]:
    """ISOMAP embedding of one chart.

    Parameters
    ----------
    chart_features : array of shape (n_samples, n_dims)
        Points of ONE connected chart.
    n_neighbors : int
        ISOMAP neighbours.
    n_components : int, default 2
        Embedding dimension.

    Returns
    -------
    embedding : array of shape (n_samples, n_components) or None
        None when the chart is too small (fewer than ``max(n_neighbors, n_components) + 2``
        points) or not connected.
    reason : str
        Empty on success, otherwise why there is no embedding.
    """
    x = _as_2d_float("chart_features", chart_features)
    k = _check_k(n_neighbors)
    if n_components < 1:
        raise ValueError(f"n_components must be at least 1, got {n_components}")
    iso, reason = _fit_isomap(x, k, n_components)
    if iso is None:
        return None, reason
    return np.asarray(iso.embedding_, dtype=float), ""


@dataclass(frozen=True, eq=False)
class ChartGeometry:
    """ISOMAP results for one chart.

    Attributes
    ----------
    chart : int
        Chart label.
    members : int array
        Indices (into the analysed policies) of the chart's core component, i.e. without the
        stray points attached to it; ISOMAP ran on exactly these points.
    residual_variance : float array of shape (max_dim,)
        :func:`residual_variance` of the core (NaN if it could not run).
    intrinsic_dim : int or None
        :func:`intrinsic_dimension` (None if the residuals are NaN).
    embedding : float array of shape (len(members), n_components) or None
        :func:`embed_chart` of the core.
    note : str
        Empty, or why ISOMAP could not run.
    """

    chart: int
    members: np.ndarray
    residual_variance: np.ndarray
    intrinsic_dim: int | None
    embedding: np.ndarray | None
    note: str


@dataclass(frozen=True, eq=False)
class ChartAnalysis:
    """Everything :func:`analyze_charts` found.

    Attributes
    ----------
    n_neighbors, scale, min_chart_size, min_gain : settings used.
    n_components : int
        Raw connected components of the kNN graph.
    component_labels : int array of shape (n_samples,)
        Raw component of each policy (0 = largest).
    n_charts : int
        Charts after attaching stray components (the paper's ``D``).
    labels : int array of shape (n_samples,)
        Final chart of each policy (0 = largest).
    sizes : tuple of int
        Final chart sizes, by label.
    strays : tuple of StrayComponent
        Components that were too small, and where they went.
    charts : tuple of ChartGeometry
        ISOMAP results per chart, by label.
    """

    n_neighbors: int
    scale: str
    min_chart_size: int
    min_gain: float
    n_components: int
    component_labels: np.ndarray
    n_charts: int
    labels: np.ndarray
    sizes: tuple[int, ...]
    strays: tuple[StrayComponent, ...]
    charts: tuple[ChartGeometry, ...]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able summary (lists and plain numbers; NaN becomes None)."""

        def clean(a: np.ndarray | None) -> list[Any] | None:
            if a is None:
                return None
            return [None if isinstance(v, float) and math.isnan(v) else v for v in a.tolist()]

        return {
            "n_neighbors": self.n_neighbors,
            "scale": self.scale,
            "min_chart_size": self.min_chart_size,
            "min_gain": self.min_gain,
            "n_components": self.n_components,
            "component_labels": self.component_labels.tolist(),
            "n_charts": self.n_charts,
            "labels": self.labels.tolist(),
            "sizes": list(self.sizes),
            "strays": [
                {"members": list(s.members), "attached_to": s.attached_to, "distance": s.distance}
                for s in self.strays
            ],
            "charts": [
                {
                    "chart": c.chart,
                    "members": c.members.tolist(),
                    "residual_variance": clean(c.residual_variance),
                    "intrinsic_dim": c.intrinsic_dim,
                    "embedding": None if c.embedding is None else c.embedding.tolist(),
                    "note": c.note,
                }
                for c in self.charts
            ],
        }


def analyze_charts(
    thetas: Any,
    n_neighbors: int = DEFAULT_N_NEIGHBORS,
    scale: Scale = "groups",
    *,
    groups: Sequence[Sequence[int]] = DART_GROUPS,
    group_scales: Sequence[float] | None = None,
    group_weights: GroupWeights = "equal",
    min_chart_size: int | None = None,
    max_dim: int = 5,
    n_components: int = 2,
    min_gain: float = DEFAULT_MIN_GAIN,
) -> ChartAnalysis:
    """Find the charts of a set of policies and describe each one with ISOMAP.

    Parameters
    ----------
    thetas : array of shape (n_samples, n_dims)
        Policies.
    n_neighbors : int, default :data:`DEFAULT_N_NEIGHBORS`
        kNN graph and ISOMAP neighbours.
    scale, groups, group_scales, group_weights
        Representation, see :func:`policy_features` (``group_scales`` is required for
        "groups", the default).
    min_chart_size : int or None, default None
        Smallest chart; None means :func:`default_min_chart_size` (``n_neighbors + 2``).
    max_dim : int, default 5
        Largest dimension for the residual-variance curve (clipped per chart to its size - 2).
    n_components : int, default 2
        Dimension of the stored embeddings (the paper's Figure 3 is 2-D).
    min_gain : float, default :data:`DEFAULT_MIN_GAIN`
        Elbow threshold of :func:`intrinsic_dimension`.

    Returns
    -------
    ChartAnalysis
    """
    feats = policy_features(
        thetas, scale, groups=groups, group_scales=group_scales, group_weights=group_weights
    )
    k = _check_k(n_neighbors)
    mcs = default_min_chart_size(k) if min_chart_size is None else int(min_chart_size)
    n_comp, comp = count_charts(feats, k)
    labels, strays = attach_small_charts(feats, comp, mcs)
    stray_idx = {i for s in strays for i in s.members}
    geoms = []
    for c in range(int(labels.max()) + 1):
        members = np.array(
            [i for i in np.flatnonzero(labels == c) if int(i) not in stray_idx], dtype=int
        )
        sub = feats[members]
        dim_cap = max(1, min(max_dim, members.size - 2))
        res, note = residual_variance(sub, k, dim_cap)
        if dim_cap < max_dim:
            res = np.concatenate([res, np.full(max_dim - dim_cap, np.nan)])
        dim = None if note else intrinsic_dimension(res[:dim_cap], min_gain)
        emb, emb_note = embed_chart(sub, k, n_components)
        geoms.append(ChartGeometry(c, members, res, dim, emb, note or emb_note))
    return ChartAnalysis(
        n_neighbors=k,
        scale=scale,
        min_chart_size=mcs,
        min_gain=float(min_gain),
        n_components=n_comp,
        component_labels=comp,
        n_charts=int(labels.max()) + 1,
        labels=labels,
        sizes=tuple(int(s) for s in np.bincount(labels)),
        strays=strays,
        charts=tuple(geoms),
    )
