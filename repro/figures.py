"""The paper's figures 2-7 as PNG files, drawn with matplotlib (no display, no OpenGL).

Every function takes plain arrays (or the curve dicts of ``metrics.json``) and a path, draws one
figure and writes it; none reads recordings or computes a metric (`repro.reproduce` does both),
so a figure shows exactly the numbers the report states. Figures are built with
`matplotlib.figure.Figure` directly, not `pyplot`: no global state, no GUI back-end, safe to call
from any process.

Conventions: curves are ``[{"n", "mean", "ci_low", "ci_high"}, ...]`` (None where undefined);
the mean is a line with markers, the 95 % interval a translucent band, the paper's reported
values black crosses; figure 7's from-scratch baseline a dashed line with its band.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from repro.dmp import PARAM_NAMES

__all__ = [
    "ArmThrow",
    "curve_figure",
    "policy_vs_angle_figure",
    "isomap_figure",
    "arm_motion_figure",
    "DEFAULT_PARAMS",
]

ROOM = (-2.0, 2.0, 0.0, 3.0)  # (metres) x_min, x_max, z_min, z_max of the dart room.
DPI = 110
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
DEFAULT_PARAMS = (0, 1, 6, 16, 26, 36)
"""Policy parameters shown in figure 2: lambda, g and the weights w_5, w_15, w_25, w_35."""


def _param_name(j: int) -> str:
    return {0: "lambda (release phase)", 1: "g (goal, rad)"}.get(j, PARAM_NAMES[j])


def _save(fig: Figure, path: str | os.PathLike) -> None:
    from repro.safeio import atomic_output

    with atomic_output(path, force=True) as tmp:  # never a half-written figure
        fig.savefig(tmp, dpi=DPI, format=os.path.splitext(path)[1][1:] or "png")


def _series(points: Sequence[dict], scale: float):
    n = np.array([p["n"] for p in points], dtype=float)

    def col(key):
        return np.array([np.nan if p[key] is None else p[key] * scale for p in points], dtype=float)

    return n, col("mean"), col("ci_low"), col("ci_high")


def curve_figure(
    path: str | os.PathLike,
    curves: dict[str, Sequence[dict]],
    *,
    ylabel: str,
    title: str,
    scale: float = 1.0,
    paper: Sequence[tuple[float, float]] = (),
    baseline: dict | None = None,
    baseline_label: str = "",
    paper_baseline: float | None = None,
    paper_label: str = "paper (text)",
) -> None:
    """Figures 5-7: metric against the number of training tasks, several curves with bands.

    Parameters
    ----------
    path : path of the PNG.
    curves : label -> curve points {n, mean, ci_low, ci_high}.
    ylabel, title : axis label and title.
    scale : factor applied to every value (e.g. 100 for % or cm).
    paper : (n, value) reference marks (already scaled).
    baseline : {mean, ci_low, ci_high} drawn as a dashed horizontal line with its band.
    paper_baseline : the paper's value for the baseline (dotted line).
    """
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    for (label, pts), color in zip(curves.items(), COLORS, strict=False):
        n, m, lo, hi = _series(pts, scale)
        ax.plot(n, m, "o-", color=color, label=label, ms=4)
        ok = np.isfinite(lo) & np.isfinite(hi)
        if ok.any():
            ax.fill_between(n[ok], lo[ok], hi[ok], color=color, alpha=0.2, lw=0)
    if baseline is not None and baseline.get("mean") is not None:
        m = baseline["mean"] * scale
        ax.axhline(m, color="0.3", ls="--", label=baseline_label or "baseline")
        if baseline.get("ci_low") is not None:
            ax.axhspan(
                baseline["ci_low"] * scale, baseline["ci_high"] * scale, color="0.5", alpha=0.12
            )
    if paper_baseline is not None:
        ax.axhline(paper_baseline, color="k", ls=":", label="from scratch (paper)")
    if paper:
        px, py = zip(*paper, strict=True)
        ax.plot(px, py, "kx", ms=9, mew=2, label=paper_label)
    ax.set_xlabel("number of training tasks n")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    # Room for every line (means, baselines, paper marks); bands may be cut at twice that.
    ys = [np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()]
    top = max((float(np.nanmax(y)) for y in ys if np.isfinite(y).any()), default=1.0)
    highs = [_series(pts, scale)[3] for pts in curves.values()]
    band = max((float(np.nanmax(h)) for h in highs if np.isfinite(h).any()), default=0.0)
    ax.set_ylim(0, max(1.15 * top, min(band, 2.0 * top)))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    _save(fig, path)


def policy_vs_angle_figure(
    path: str | os.PathLike,
    *,
    angles: np.ndarray,
    policies: np.ndarray,
    labels: np.ndarray,
    curve_angles: np.ndarray,
    curve_policies: np.ndarray,
    curve_labels: np.ndarray,
    boundaries: Sequence[float] = (),
    title: str = "",
    params: Sequence[int] = DEFAULT_PARAMS,
) -> None:
    """Figure 2: selected policy parameters against the target angle, coloured by chart.

    Parameters
    ----------
    angles : (n,) target angle of each training policy (rad).
    policies : (n, D) training policies; labels : (n,) their chart.
    curve_angles, curve_policies, curve_labels : the skill's prediction along the surface
        (angle, policy, predicted chart), drawn as lines broken where the chart changes.
    boundaries : angles where the skill's classifier switches chart (dashed verticals).
    params : indices of the parameters to show (one panel each).
    """
    params = [j for j in params if j < policies.shape[1]]
    cols = 3
    rows = max(1, int(np.ceil(len(params) / cols)))
    fig = Figure(figsize=(4.0 * cols, 3.0 * rows), layout="constrained")
    order = np.argsort(curve_angles)
    ca, cp, cl = curve_angles[order], curve_policies[order], curve_labels[order]
    breaks = np.flatnonzero(cl[1:] != cl[:-1]) + 1
    segments = np.split(np.arange(ca.size), breaks)
    for k, j in enumerate(params):
        ax = fig.add_subplot(rows, cols, k + 1)
        for c in np.unique(labels):
            m = labels == c
            ax.scatter(
                angles[m],
                policies[m, j],
                s=14,
                color=COLORS[int(c) % len(COLORS)],
                label=f"chart {int(c)}",
                zorder=3,
            )
        for seg in segments:
            if seg.size:
                ax.plot(ca[seg], cp[seg, j], color="red", lw=1.4, zorder=2)
        for b in boundaries:
            ax.axvline(b, color="k", ls="--", lw=1)
        ax.axvline(np.pi / 2, color="0.6", ls=":", lw=1)
        ax.set_title(_param_name(j), fontsize=9)
        ax.set_xlabel("target angle (rad; pi/2 = above the arm)", fontsize=8)
        ax.tick_params(labelsize=7)
        if k == 0:
            ax.legend(fontsize=7)
    fig.suptitle(title + "\nred: fitted skill; dashed: chart boundary", fontsize=10)
    _save(fig, path)


def isomap_figure(
    path: str | os.PathLike,
    *,
    embedding: np.ndarray | None,
    heights: np.ndarray,
    residual_variance: np.ndarray,
    intrinsic_dim: int | None,
    title: str = "",
    note: str = "",
) -> None:
    """Figure 3: a chart's 2-D ISOMAP embedding coloured by target height, and its residuals.

    Parameters
    ----------
    embedding : (m, 2) ISOMAP coordinates of the chart's policies, or None (not embeddable).
    heights : (m,) target height z of each policy's task (lighter = higher, as in the paper).
    residual_variance : (max_dim,) residual variance for d = 1..max_dim (NaN when undefined).
    intrinsic_dim : the elbow-rule dimension (marked), or None.
    """
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    if embedding is not None and embedding.shape[1] >= 2:
        sc = ax.scatter(embedding[:, 0], embedding[:, 1], c=heights, cmap="viridis", s=22)
        fig.colorbar(sc, ax=ax, label="target height z (m)")
        ax.set_xlabel("ISOMAP 1")
        ax.set_ylabel("ISOMAP 2")
    else:
        ax.text(
            0.5,
            0.5,
            "no embedding:\n" + (note or "chart too small"),
            ha="center",
            va="center",
            transform=ax.transAxes,
            fontsize=9,
            wrap=True,
        )
    ax.set_title("2-D embedding of the chart's policies", fontsize=10)
    ax2 = fig.add_subplot(1, 2, 2)
    rv = np.asarray(residual_variance, dtype=float)
    d = np.arange(1, rv.size + 1)
    if np.isfinite(rv).any():
        ax2.plot(d, rv, "o-")
        if intrinsic_dim is not None:
            ax2.plot(
                [intrinsic_dim],
                [rv[intrinsic_dim - 1]],
                "r*",
                ms=14,
                label=f"intrinsic dimension {intrinsic_dim}",
            )
            ax2.legend(fontsize=8)
    else:
        ax2.text(0.5, 0.5, "undefined", ha="center", va="center", transform=ax2.transAxes)
    ax2.set_xlabel("embedding dimension d")
    ax2.set_ylabel("residual variance 1 - R^2")
    ax2.set_xticks(d)
    ax2.set_ylim(bottom=0)
    ax2.grid(alpha=0.3)
    ax2.set_title("ISOMAP residual variance", fontsize=10)
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


@dataclass
class ArmThrow:
    """One recorded throw, ready to draw."""

    arm: np.ndarray
    """(T, 4, 2) shoulder, elbow, wrist and hand positions (x, z) from t = 0 to release."""
    flight: np.ndarray
    """(M, 2) the dart's flight from release to the hit."""
    target: np.ndarray
    """(2,) the target."""
    hit: np.ndarray
    """(2,) where the dart hit."""
    distance: float
    """Distance (m) from hit to target."""
    update: int
    """Batch (update index) of the rollout within its task."""


def _room(ax) -> None:
    x0, x1, z0, z1 = ROOM
    ax.plot([x0, x0, x1, x1], [z0, z1, z1, z0], color="0.4", lw=2)
    ax.plot([x0, x1], [z0, z0], color="0.75", lw=2)
    ax.set_xlim(x0 - 0.1, x1 + 0.1)
    ax.set_ylim(z0 - 0.1, z1 + 0.1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def arm_motion_figure(
    path: str | os.PathLike,
    panels: Sequence[tuple[str, ArmThrow, ArmThrow | None]],
    n_poses: int = 12,
) -> None:
    """Figure 4: the arm's motion (stroboscopic, darker = later) and the dart's flight.

    Parameters
    ----------
    panels : (title, throw, optional second throw) per panel; the second throw's flight is
        drawn dashed (e.g. the predicted policy's, before learning).
    n_poses : arm poses drawn per throw.
    """
    fig = Figure(figsize=(4.2 * len(panels), 3.6), layout="constrained")
    for k, (title, throw, other) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        _room(ax)
        T = throw.arm.shape[0]
        idx = np.unique(np.linspace(0, T - 1, min(n_poses, T)).round().astype(int))
        for i, t in enumerate(idx):
            shade = 0.85 - 0.75 * (i + 1) / len(idx)
            ax.plot(throw.arm[t, :, 0], throw.arm[t, :, 1], "-", color=str(shade), lw=1.5)
        ax.plot(throw.arm[:, 3, 0], throw.arm[:, 3, 1], color="tab:blue", lw=0.8, alpha=0.7)
        ax.plot(throw.arm[-1, :, 0], throw.arm[-1, :, 1], "o-", color="k", lw=2.5, ms=3)
        if other is not None:
            ax.plot(
                other.flight[:, 0],
                other.flight[:, 1],
                "--",
                color="tab:orange",
                lw=1.2,
                label=f"predicted: {100 * other.distance:.0f} cm off",
            )
            ax.plot(*other.hit, "x", color="tab:orange", ms=7)
        ax.plot(
            throw.flight[:, 0],
            throw.flight[:, 1],
            color="tab:red",
            lw=1.2,
            label=f"thrown: {100 * throw.distance:.1f} cm off",
        )
        ax.plot(*throw.target, "o", mfc="none", mec="tab:green", ms=12, mew=2)
        ax.plot(*throw.hit, "x", color="tab:red", ms=7)
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, loc="lower center")
    fig.suptitle("Figure 4: recorded arm motion up to release, and the dart's flight", fontsize=10)
    _save(fig, path)
