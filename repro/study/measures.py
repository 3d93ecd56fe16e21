"""The study's measures (pure functions): landing distances, updates to the threshold, the
t interval of a mean (kept for callers that ask for it), a curve over the training-set sizes
(with the bootstrap interval of `repro.study.statistics`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from repro.skill.metrics import r_squared
from repro.study.statistics import bootstrap_mean

__all__ = ["curve", "landing_distances", "t_interval", "updates_to_threshold"]


# ----------------------------------------------------------------------------------------------
# Metric functions (pure)


def landing_distances(hits, targets) -> np.ndarray:
    """Distance (m) between where each dart landed and its own target (figure 6).

    Parameters
    ----------
    hits, targets : array of shape (n, 2)
        Hit points and targets, (x, z) in metres, row by row.
    """
    h = np.atleast_2d(np.asarray(hits, dtype=float))
    t = np.atleast_2d(np.asarray(targets, dtype=float))
    if h.shape != t.shape or h.shape[1] != 2:
        raise ValueError(f"hits {h.shape} and targets {t.shape} must both be (n, 2)")
    return np.linalg.norm(h - t, axis=1)


def updates_to_threshold(updates, distances, threshold: float, cap: int) -> tuple[int, bool]:
    """PoWER updates performed before the first batch holding a rollout within `threshold`.

    This is the figure 7 count, as `repro.learning.experiment.learn_task` counts it: batch ``k`` is
    executed after ``k`` policy updates, so a success in batch 0 (the starting policy's own batch)
    needs 0 updates.

    Parameters
    ----------
    updates : (R,) int array
        Batch (update) index of each rollout of one task.
    distances : (R,) float array
        Distance (m) of each rollout's hit to the target.
    threshold : float
        Success radius (m).
    cap : int
        Value returned when no rollout succeeded (learning stopped after `cap` updates).

    Returns
    -------
    (count, solved)
    """
    u = np.asarray(updates)
    d = np.asarray(distances, dtype=float)
    if u.shape != d.shape:
        raise ValueError("updates and distances must have the same length")
    ok = d <= threshold
    if not np.any(ok):
        return int(cap), False
    return int(u[ok].min()), True


def t_interval(values, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided Student-t confidence interval of the mean over `values` (seeds).

    NaN values are ignored. With fewer than two values the interval is undefined: (mean, nan,
    nan); with none, all three are nan.
    """
    from scipy import stats

    v = np.asarray(list(values), dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    m = float(v.mean())
    if v.size < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return m, m - half, m + half


def curve(per_seed: Mapping[int, Sequence[float]]) -> list[dict[str, float | None]]:
    """Curve points {n, mean, ci_low, ci_high} from per-seed values at each training-set size n:
    the mean over seeds and its percentile-bootstrap interval over seeds
    (`repro.study.statistics.bootstrap_mean`; within the range of the values, so a non-negative
    measure keeps a non-negative interval)."""
    out = []
    for n in sorted(per_seed):
        m, lo, hi = bootstrap_mean(per_seed[n])
        out.append(
            {
                "n": int(n),
                "mean": json_number(m),
                "ci_low": json_number(lo),
                "ci_high": json_number(hi),
            }
        )
    return out


def json_number(x) -> float | None:
    """A float for JSON, None for NaN/inf/None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def field_mean(field: str, row: dict) -> float:
    """Mean over the held-out tasks of one evaluation row's per-task `field` (None left out)."""
    return _nanmean(row[field])


def group_part_mean(group: str, row: dict) -> float:
    """Mean over the held-out tasks of one group's part of the relative error."""
    return _nanmean([None if d is None else d[group] for d in row["param_error_by_group"]])


def r2_of_row(group: str, row: dict) -> float:
    """R^2 of one parameter group over the held-out tasks of one evaluation row."""

    pairs = [d[group] for d in row["sq_error_by_group"] if d is not None]
    if not pairs:
        return math.nan
    return r_squared([a for a, _ in pairs], [b for _, b in pairs])


def _nanmean(values) -> float:
    v = np.asarray([np.nan if x is None else x for x in values], dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def nearest_point(curve_points: list[dict], n: int) -> tuple[dict | None, int | None]:
    """The curve point at n, or the nearest measured size (and which)."""
    if not curve_points:
        return None, None
    best = min(curve_points, key=lambda p: (abs(p["n"] - n), p["n"]))
    return best, best["n"]
