"""The paper's figures 2-7 as PNG and SVG files, drawn with matplotlib (no display, no OpenGL).

Every function takes plain arrays (or the curve dicts of ``metrics.json``) and a path, draws one
figure and writes it; none reads recordings or computes a metric (`repro.study.reproduce` does
both),
so a figure shows exactly the numbers the report states. Figures are built with
`matplotlib.figure.Figure` directly, not `pyplot`: no global state, no GUI back-end, safe to call
from any process.

Conventions: curves are ``[{"n", "mean", "ci_low", "ci_high"}, ...]`` (None where undefined);
the mean is a line with markers, the 95 % interval a translucent band (clipped at zero: every
measure is non-negative), the paper's reported values black crosses whose legend entry says
they are the values reported in the paper's text, with the values; figure 7's from-scratch
baseline a dashed line, its interval a grey bar right of the curves (cut at the top of the axes,
its end written there: a band across the plot would fill it), both in the legend. The y axis
fits the lines, not the widest band. Legends sit below the axes so that they never cover a
line, their long labels wrapped so that they fit the figure.

Every figure is written twice, ``NAME.png`` (150 dpi, about 1200 px wide for one panel) and
``NAME.svg`` (vector, for a paper), with fonts of 11-13 pt (`STYLE`). Each drawing function
also returns its `matplotlib.figure.Figure`, so tests can check what it drew.
"""

from __future__ import annotations

import functools
import os
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from repro.core.safeio import atomic_output
from repro.learning.dmp import PARAM_NAMES

__all__ = [
    "ArmThrow",
    "Baseline",
    "PaperMarks",
    "PolicyPoints",
    "curve_figure",
    "learning_curves_figure",
    "policy_vs_angle_figure",
    "isomap_figure",
    "arm_motion_figure",
    "DEFAULT_PARAMS",
]

ROOM = (-2.0, 2.0, 0.0, 3.0)  # (metres) x_min, x_max, z_min, z_max of the dart room.
DPI = 150
FORMATS = ("png", "svg")
"""Every figure is written in each of these formats (same name, these suffixes)."""
STYLE = {
    "font.size": 11,
    "axes.titlesize": 12,
    "axes.labelsize": 11,
    "xtick.labelsize": 10,
    "ytick.labelsize": 10,
    "legend.fontsize": 10,
    "figure.titlesize": 13,
    "svg.fonttype": "none",  # text stays text in the SVG
    "svg.hashsalt": "repro",  # the same figure gives the same SVG bytes
}
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
DEFAULT_PARAMS = (0, 1, 6, 16, 26, 36)
"""Policy parameters shown in figure 2: lambda, g and the weights w_5, w_15, w_25, w_35."""


def _param_name(j: int) -> str:
    return {0: "lambda (release phase)", 1: "g (goal, rad)"}.get(j, PARAM_NAMES[j])


F = TypeVar("F", bound=Callable)


def _styled(draw: F) -> F:
    """Draws under `STYLE` (matplotlib reads its rcParams when each text is created)."""

    @functools.wraps(draw)
    def wrapper(*args, **kwargs):
        with mpl.rc_context(STYLE):
            return draw(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def figure_files(path: str | os.PathLike) -> list[Path]:
    """The files a figure named `path` is written to: one per `FORMATS` entry."""
    p = Path(path)
    return [p.with_suffix("." + ext) for ext in FORMATS]


def _save(fig: Figure, path: str | os.PathLike) -> Figure:
    """Writes `fig` in every format at `DPI`, each file atomically (never a half-written
    figure) and the SVG with no date, so the same figure gives the same bytes.

    The layout is computed once, by the first save; the others keep it. Matplotlib's
    constrained layout measures every tick label again on each save, and it draws a figure
    that has any layout engine once more before each save, even the placeholder engine that
    ``set_layout_engine("none")`` leaves: removing the engine (None) spares both, and the
    files are the same."""
    for i, file in enumerate(figure_files(path)):
        if i == 1:  # None, unlike "none", leaves no engine, unless the rc sets a default one
            rc: dict = {"figure.autolayout": False, "figure.constrained_layout.use": False}
            with mpl.rc_context(rc):
                fig.set_layout_engine(None)
        with atomic_output(file, force=True) as tmp:
            fig.savefig(tmp, dpi=DPI, format=file.suffix[1:], metadata=_metadata(file.suffix))
    return fig


def save_figure(fig: Figure, path: str | os.PathLike, dpi: float) -> None:
    """Writes `fig` as PNG and SVG (`figure_files`) at `dpi`, each file atomically and the SVG
    with `STYLE`'s fixed hash salt and no date, so the same figure gives the same bytes: for
    the figures drawn outside `STYLE` (the comparisons'). Each format is laid out anew."""
    svg: dict = {k: v for k, v in STYLE.items() if k.startswith("svg.")}
    for file in figure_files(path):
        with atomic_output(file, force=True) as tmp, mpl.rc_context(svg):
            fig.savefig(tmp, format=file.suffix[1:], dpi=dpi, metadata=_metadata(file.suffix))


def _metadata(suffix: str) -> dict:
    # no creation date: the same figure gives the same file
    return {"Date": None} if suffix == ".svg" else {}


def paper_label(points: Sequence[tuple[float, float]], unit: str = "", digits: int = 0) -> str:
    """'paper, reported in text: 6% at n = 6, 3% at n = 15' for the reference crosses."""
    values = ", ".join(f"{v:.{digits}f}{unit} at n = {n:g}" for n, v in points)
    return f"paper, reported in text: {values}" if values else "paper, reported in text"


@dataclass(frozen=True)
class PaperMarks:
    """The paper's reported values on a curve figure (`curve_figure`), already scaled."""

    points: Sequence[tuple[float, float]] = ()
    """(n, value) reference marks, drawn as black crosses."""
    unit: str = ""
    """Unit of the values in the marks' legend text (e.g. "%", " cm")."""
    label: str | None = None
    """Legend text of the marks; default `paper_label(points, unit)`."""
    baseline: float | None = None
    """The paper's value for the baseline (a dotted line)."""


@dataclass(frozen=True)
class Baseline:
    """A level the curves of a `curve_figure` are compared with (e.g. learning from scratch)."""

    point: dict
    """``{mean, ci_low, ci_high}``, unscaled."""
    label: str = "baseline"


@dataclass(frozen=True)
class PolicyPoints:
    """Policies against the target angle, each with its chart (`policy_vs_angle_figure`)."""

    angles: np.ndarray
    """(n,) target angles (rad)."""
    policies: np.ndarray
    """(n, D) policies."""
    labels: np.ndarray
    """(n,) the chart of each."""


def _series(points: Sequence[dict], scale: float):
    n = np.array([p["n"] for p in points], dtype=float)

    def col(key):
        return np.array([np.nan if p[key] is None else p[key] * scale for p in points], dtype=float)

    return n, col("mean"), col("ci_low"), col("ci_high")


#: Longest legend line (characters) before a label wraps, so that two columns (the second the
#: longer) fit an 8-inch figure at the legend's 10 pt.
LEGEND_WRAP = 66


def _wrapped(text: str) -> str:
    return "\n".join(textwrap.wrap(text, LEGEND_WRAP)) if len(text) > LEGEND_WRAP else text


def _legend_below(fig: Figure, handles: list, ncols: int = 2) -> None:
    """The legend under the axes (never over a line or a band), long labels wrapped so that
    it stays inside the figure."""
    labels = [_wrapped(h.get_label()) for h in handles]
    fig.legend(handles, labels, loc="outside lower center", ncols=ncols, frameon=False)


@_styled
def curve_figure(
    path: str | os.PathLike,
    curves: dict[str, Sequence[dict]],
    *,
    ylabel: str,
    title: str,
    scale: float = 1.0,
    paper: PaperMarks = PaperMarks(),
    baseline: Baseline | None = None,
    dashed: Sequence[str] = (),
    band_alpha: float = 0.2,
) -> Figure:
    """Figures 5-7: metric against the number of training tasks, several curves with bands.

    Parameters
    ----------
    path : path of the PNG (the SVG goes beside it).
    curves : label -> curve points {n, mean, ci_low, ci_high}.
    ylabel, title : axis label and title.
    scale : factor applied to every value (e.g. 100 for % or cm).
    paper : the paper's reported values (`PaperMarks`): crosses, and a dotted line for its
        baseline.
    baseline : drawn as a dashed horizontal line (`Baseline`); its interval is a grey bar
        right of the curves (not a band across the plot, which a wide interval would fill), cut
        at the top of the axes with its upper end written there.
    dashed : labels of curves drawn dashed (e.g. one that often lies on another).
    band_alpha : opacity of the curves' bands.
    """
    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    handles: list = []
    for (label, pts), color in zip(curves.items(), COLORS, strict=False):
        n, m, lo, hi = _series(pts, scale)
        style = "o--" if label in dashed else "o-"
        (line,) = ax.plot(n, m, style, color=color, label=label, ms=5, lw=2)
        handles.append(line)
        ok = np.isfinite(lo) & np.isfinite(hi)
        if ok.any():
            lo_c = np.maximum(lo[ok], 0.0)
            ax.fill_between(n[ok], lo_c, hi[ok], color=color, alpha=band_alpha, lw=0)
    if any(np.isfinite(_series(pts, scale)[2]).any() for pts in curves.values()):
        handles.append(Patch(color="0.5", alpha=0.3, label="95% interval over seeds"))
    base = None
    if baseline is not None and baseline.point.get("mean") is not None:
        base = baseline
        base_line = ax.axhline(
            baseline.point["mean"] * scale, color="0.25", ls="--", lw=1.8, label=baseline.label
        )
        handles.append(base_line)
    if paper.baseline is not None:
        handles.append(
            ax.axhline(
                paper.baseline,
                color="k",
                ls=":",
                lw=1.8,
                label=f"from scratch, paper, reported in text: {paper.baseline:g}",
            )
        )
    if paper.points:
        px, py = zip(*paper.points, strict=True)
        text = paper.label if paper.label is not None else _paper_text(paper.points, paper.unit)
        (marks,) = ax.plot(px, py, "kx", ms=11, mew=2.5, label=text, zorder=5)
        handles.append(marks)
    ax.set_xlabel("number of training tasks n")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    _set_ylim(ax, curves, scale)
    if base is not None and base.point.get("ci_low") is not None:
        bar = _baseline_bar(ax, curves, base.point, scale, f"{base.label}, 95% interval")
        handles.insert(handles.index(base_line) + 1, bar)
    ax.grid(alpha=0.3)
    _legend_below(fig, handles)
    return _save(fig, path)


@_styled
def learning_curves_figure(
    path: str | os.PathLike,
    curves: dict[str, Sequence[dict]],
    *,
    threshold: float,
    cap: int,
    title: str,
    scale: float = 100.0,
    unit: str = "cm",
) -> Figure:
    """PoWER learning one held-out task: the mean policy's distance after each update (top, log
    scale) and the share of runs still learning (bottom), one line per starting point.

    Parameters
    ----------
    path : path of the PNG (the SVG goes beside it).
    curves : label -> points {update, mean, ci_low, ci_high, still_learning} (metrics.json's
        ``learning_curves``); the band is the interval over seeds where one is defined.
    threshold : the success radius (m), a dotted horizontal line.
    cap : the learning's cap on updates; a curve whose runs reach it unsolved ends in an open
        circle, labelled with the share stopped there (right-censored).
    title : the figure's title.
    scale, unit : factor applied to distances and their unit (default cm).
    """
    fig = Figure(figsize=(8.8, 6.8), layout="constrained")
    ax, share = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1.2))
    handles: list = []
    banded = False
    n_censored = 0
    for (label, pts), color in zip(curves.items(), COLORS, strict=False):
        if not pts:
            continue
        k = np.array([p["update"] for p in pts], dtype=float)
        m, lo, hi = (
            np.array([np.nan if p[c] is None else p[c] * scale for p in pts], dtype=float)
            for c in ("mean", "ci_low", "ci_high")
        )
        (line,) = ax.plot(k, m, "-", color=color, lw=2, label=label)
        handles.append(line)
        ok = np.isfinite(lo) & np.isfinite(hi) & (hi > 0)
        if ok.any():
            banded = True
            ax.fill_between(k[ok], np.maximum(lo[ok], 1e-3), hi[ok], color=color, alpha=0.2, lw=0)
        left = np.array([p["still_learning"] for p in pts], dtype=float)
        share.step(k, 100 * left, where="post", color=color, lw=2)
        if k[-1] >= cap and left[-1] > 0:
            _censored_end(ax, share, (k[-1], m[-1], 100 * left[-1]), color, n_censored)
            n_censored += 1
    if banded:
        handles.append(Patch(color="0.5", alpha=0.3, label="95% interval over seeds"))
    handles.append(
        ax.axhline(
            threshold * scale,
            color="k",
            ls=":",
            lw=1.5,
            label=f"threshold {threshold * scale:g} {unit}",
        )
    )
    handles.append(_censored_handle())
    ax.set_yscale("log")
    ax.set_ylabel(f"mean policy's distance ({unit})")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    share.set_ylim(0, 105)
    share.set_ylabel("still learning (%)")
    share.set_xlabel("PoWER updates")
    share.grid(alpha=0.3)
    _legend_below(fig, handles)
    return _save(fig, path)


def _censored_handle() -> Line2D:
    """Figure 7b's legend entry for the open circles of `_censored_end`."""
    return Line2D(
        [],
        [],
        ls="",
        marker="o",
        mfc="white",
        mec="0.3",
        mew=2,
        ms=8,
        label="cap reached, runs unsolved (right-censored)",
    )


def _censored_end(ax, share, end: tuple[float, float, float], color, row: int = 0) -> None:
    """Figure 7b's open circles where a curve ends at the cap with runs unsolved, and the
    share stopped there. `end`: (update, distance, share in %); `row`: how many labels are
    already written (each further one a line higher, so that they do not overlap)."""
    k, m, left = end
    ax.plot(k, m, "o", mfc="white", mec=color, mew=2, ms=8, zorder=5)
    share.plot(k, left, "o", mfc="white", mec=color, mew=2, ms=8)
    share.annotate(
        f"{left:.0f}% stopped at the cap",
        (k, left),
        xytext=(-10, 6 + 13 * row),
        textcoords="offset points",
        ha="right",
        color=color,
    )


def _set_ylim(ax, curves: dict[str, Sequence[dict]], scale: float) -> None:
    """From 0 to room for every line drawn so far (means, baselines, paper marks); the
    curves' bands may be cut at twice that."""
    ys = [np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()]
    top = max((float(np.nanmax(y)) for y in ys if np.isfinite(y).any()), default=1.0)
    highs = [_series(pts, scale)[3] for pts in curves.values()]
    band = max((float(np.nanmax(h)) for h in highs if np.isfinite(h).any()), default=0.0)
    ax.set_ylim(0, max(1.15 * top, min(band, 2.0 * top)))


def _baseline_bar(ax, curves: dict[str, Sequence[dict]], baseline: dict, scale: float, label: str):
    """The baseline's 95% interval as a vertical grey bar right of the curves, cut at the top
    of the axes (its upper end then written beside an arrow); returns its legend handle."""
    ns = [float(p["n"]) for pts in curves.values() for p in pts] or [0.0, 1.0]
    x0, x1 = min(ns), max(ns)
    pad = 0.04 * max(x1 - x0, 1.0)
    ax.set_xlim(x0 - pad, x1 + 3.5 * pad)
    x = x1 + 2.2 * pad
    lo, hi = max(0.0, baseline["ci_low"] * scale), baseline["ci_high"] * scale
    y_top = ax.get_ylim()[1]
    (bar,) = ax.plot(
        [x, x],
        [lo, min(hi, y_top)],
        color="0.55",
        lw=9,
        alpha=0.6,
        solid_capstyle="butt",
        label=label,
    )
    if hi > y_top:  # an arrow at the cut, the interval's real upper end left of it
        ax.plot([x], [y_top], "^", color="0.3", ms=7, clip_on=False)
        ax.text(
            x - 0.9 * pad,
            0.985 * y_top,
            f"to {hi:.3g}",
            ha="right",
            va="top",
            fontsize=9,
            color="0.25",
            bbox={"fc": "white", "ec": "none", "alpha": 0.85, "pad": 1.5},
        )
    return bar


def _paper_text(points: Sequence[tuple[float, float]], unit: str) -> str:
    digits = 0 if all(float(v).is_integer() for _, v in points) else 1
    return paper_label(points, unit, digits)


@_styled
def policy_vs_angle_figure(
    path: str | os.PathLike,
    *,
    solved: PolicyPoints,
    skill: PolicyPoints,
    boundaries: Sequence[float] = (),
    title: str = "",
    params: Sequence[int] = DEFAULT_PARAMS,
) -> Figure:
    """Figure 2: selected policy parameters against the target angle, coloured by chart.

    Parameters
    ----------
    solved : the solved training tasks' policies and their chart (`PolicyPoints`).
    skill : the skill's prediction along the surface (angle, policy, the chart its classifier
        picks), drawn as lines broken where the chart changes, each segment in its chart's
        colour (``gid`` ``skill-chart-<c>``).
    boundaries : angles where the skill's classifier switches chart (dashed verticals).
    params : indices of the parameters to show (one panel each).
    """
    angles, policies, labels = solved.angles, solved.policies, solved.labels
    curve_angles, curve_policies, curve_labels = skill.angles, skill.policies, skill.labels
    params = [j for j in params if j < policies.shape[1]]
    cols = 3
    rows = max(1, int(np.ceil(len(params) / cols)))
    fig = Figure(figsize=(5.0 * cols, 3.8 * rows + 0.9), layout="constrained")
    order = np.argsort(curve_angles)
    ca, cp, cl = curve_angles[order], curve_policies[order], curve_labels[order]
    breaks = np.flatnonzero(cl[1:] != cl[:-1]) + 1
    segments = np.split(np.arange(ca.size), breaks)
    handles: dict[str, Any] = {}
    for k, j in enumerate(params):
        ax = fig.add_subplot(rows, cols, k + 1)
        for c in np.unique(labels):
            m = labels == c
            handles[f"chart {int(c)}: solved training tasks"] = ax.scatter(
                angles[m], policies[m, j], s=18, color=chart_color(c), zorder=3
            )
        for seg in segments:
            if seg.size:
                c = int(cl[seg[0]])
                (line,) = ax.plot(ca[seg], cp[seg, j], color=chart_color(c), lw=2.2, zorder=2)
                line.set_gid(f"skill-chart-{c}")
                handles[f"skill's prediction, classifier picks chart {c}"] = line
        for b in boundaries:
            handles["classifier switches chart"] = ax.axvline(b, color="k", ls="--", lw=1.2)
        handles["pi/2: target straight above the arm"] = ax.axvline(
            np.pi / 2, color="0.45", ls=":", lw=1.2
        )
        # named above the axes, where no point, curve or boundary can cross it (the title
        # sits on the left; the curve spans the whole surface, so pi/2 is near the middle)
        ax.text(
            np.pi / 2,
            1.01,
            "pi/2",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=9,
            color="0.3",
        )
        ax.set_title(_param_name(j), loc="left")
        ax.set_xlabel("target angle (rad)")
        ax.grid(alpha=0.25)
    names = sorted(handles, key=_legend_rank)
    fig.legend(
        [handles[t] for t in names], names, loc="outside lower center", ncols=3, frameon=False
    )
    fig.suptitle(title)
    return _save(fig, path)


def _legend_rank(label: str) -> tuple[int, str]:
    """Figure 2's legend order: the tasks, then the predictions, each by chart; then the lines."""
    kinds = ("chart ", "skill's ")
    return next((i for i, k in enumerate(kinds) if label.startswith(k)), len(kinds)), label


def chart_color(chart) -> str:
    """The colour of chart `chart` in every figure (points and the skill's line alike)."""
    return COLORS[int(chart) % len(COLORS)]


@_styled
def isomap_figure(
    path: str | os.PathLike,
    *,
    embedding: np.ndarray | None,
    arc_length: np.ndarray,
    residual_variance: np.ndarray,
    intrinsic_dim: int | None,
    title: str = "",
    note: str = "",
) -> Figure:
    """Figure 3: a chart's 2-D ISOMAP embedding coloured by arc length, and its residuals.

    Parameters
    ----------
    embedding : (m, 2) ISOMAP coordinates of the chart's policies, or None (not embeddable).
    arc_length : (m,) arc length u (m) of each policy's target along the target surface (0 at
        the foot of the left wall, 3 and 7 at the ceiling's corners, 10 at the foot of the
        right wall): it varies along any chart, where the height is 3 m for every ceiling task.
    residual_variance : (max_dim,) residual variance for d = 1..max_dim (NaN when undefined).
    intrinsic_dim : the elbow-rule dimension (marked), or None.
    """
    # wspace: the colour bar's label well apart from the residual plot's y label
    fig = Figure(figsize=(12.0, 5.0), layout=ConstrainedLayoutEngine(wspace=0.07))
    ax = fig.add_subplot(1, 2, 1)
    if embedding is not None and embedding.shape[1] >= 2:
        sc = ax.scatter(
            embedding[:, 0], embedding[:, 1], c=arc_length, cmap="viridis", s=30, vmin=0, vmax=10
        )
        bar = fig.colorbar(sc, ax=ax, label="target's arc length u (m)")
        bar.set_ticks([0, 3, 5, 7, 10])
        bar.set_ticklabels(["0 floor, left", "3 corner", "5 centre", "7 corner", "10 floor, right"])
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
            wrap=True,
        )
    ax.set_title("2-D embedding of the chart's policies")
    ax2 = fig.add_subplot(1, 2, 2)
    rv = np.asarray(residual_variance, dtype=float)
    d = np.arange(1, rv.size + 1)
    if np.isfinite(rv).any():
        ax2.plot(d, rv, "o-", lw=2)
        if intrinsic_dim is not None:
            ax2.plot(
                [intrinsic_dim],
                [rv[intrinsic_dim - 1]],
                "r*",
                ms=16,
                label=f"intrinsic dimension {intrinsic_dim}",
            )
            ax2.legend()
    else:
        ax2.text(0.5, 0.5, "undefined", ha="center", va="center", transform=ax2.transAxes)
    ax2.set_xlabel("embedding dimension d")
    ax2.set_ylabel("residual variance 1 - R^2")
    ax2.set_xticks(d)
    ax2.set_ylim(bottom=0)
    ax2.grid(alpha=0.3)
    ax2.set_title("ISOMAP residual variance")
    fig.suptitle(title)
    return _save(fig, path)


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
    """The room's walls and ceiling (dark) and floor (light), with axes in metres."""
    x0, x1, z0, z1 = ROOM
    ax.plot([x0, x0, x1, x1], [z0, z1, z1, z0], color="0.4", lw=2)
    ax.plot([x0, x1], [z0, z0], color="0.75", lw=2)
    ax.set_xlim(x0 - 0.15, x1 + 0.15)
    ax.set_ylim(z0 - 0.15, z1 + 0.15)
    ax.set_aspect("equal")
    ax.set_xticks(np.arange(x0, x1 + 0.01, 1.0))
    ax.set_yticks(np.arange(z0, z1 + 0.01, 1.0))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.grid(alpha=0.2)


def _strobe(
    ax, throw: ArmThrow, n_poses: int, dark: float, light: float, cmap=None, ls: str = "-"
) -> None:
    T = throw.arm.shape[0]
    idx = np.unique(np.linspace(0, T - 1, min(n_poses, T)).round().astype(int))
    for i, t in enumerate(idx):
        f = (i + 1) / len(idx)
        color = str(light - (light - dark) * f) if cmap is None else cmap(0.25 + 0.6 * f)
        ax.plot(throw.arm[t, :, 0], throw.arm[t, :, 1], ls, color=color, lw=1.5)


@_styled
def arm_motion_figure(
    path: str | os.PathLike,
    panels: Sequence[tuple[str, ArmThrow, ArmThrow | None]],
    n_poses: int = 12,
) -> Figure:
    """Figure 4: the arm's motion (stroboscopic, darker = later) and the dart's flight.

    Parameters
    ----------
    panels : (title, throw, optional second throw) per panel; the second throw (e.g. the
        predicted policy's, before learning) is drawn whole in orange, dashed and on top of the
        first (so that it stays visible where the two coincide, as when the prediction needed
        no update): its arm motion (stroboscopic), its hand path and its flight.
    n_poses : arm poses drawn per throw.
    """
    import matplotlib

    oranges = matplotlib.colormaps["Oranges"]
    fig = Figure(figsize=(5.2 * len(panels), 5.4), layout="constrained")
    for k, (title, throw, other) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        _room(ax)
        _strobe(ax, throw, n_poses, dark=0.1, light=0.8)
        ax.plot(throw.arm[:, 3, 0], throw.arm[:, 3, 1], color="tab:blue", lw=1.2, alpha=0.8)
        ax.plot(throw.arm[-1, :, 0], throw.arm[-1, :, 1], "o-", color="k", lw=2.5, ms=4)
        ax.plot(throw.flight[:, 0], throw.flight[:, 1], color="tab:red", lw=1.6)
        ax.plot(*throw.target, "o", mfc="none", mec="tab:green", ms=14, mew=2.5)
        ax.plot(*throw.hit, "x", color="tab:red", ms=9, mew=2)
        text = f"thrown: {100 * throw.distance:.1f} cm off"
        if other is not None:  # on top, dashed: the thrown motion shows through the gaps
            _strobe(ax, other, n_poses, 0.0, 0.0, cmap=oranges, ls="--")
            ax.plot(other.arm[:, 3, 0], other.arm[:, 3, 1], color="tab:orange", lw=1.4, ls=":")
            ax.plot(other.flight[:, 0], other.flight[:, 1], "--", color="tab:orange", lw=2.0)
            ax.plot(*other.hit, "+", color="tab:orange", ms=13, mew=2.2)
            text = f"predicted: {100 * other.distance:.1f} cm off\n" + text
        ax.text(0.06, 0.07, text, transform=ax.transAxes, fontsize=10, va="bottom")
        ax.set_title(title)
    handles = [
        Line2D([], [], color="0.45", lw=1.5, label="arm poses to release (darker = later)"),
        Line2D([], [], color="k", marker="o", ms=4, lw=2.5, label="arm at release"),
        Line2D([], [], color="tab:blue", lw=1.2, label="hand path"),
        Line2D([], [], color="tab:red", lw=1.6, label="dart's flight"),
        Line2D([], [], color="tab:red", marker="x", ls="none", ms=9, mew=2, label="hit"),
        Line2D(
            [],
            [],
            color="tab:green",
            marker="o",
            mfc="none",
            ls="none",
            ms=12,
            mew=2.5,
            label="target",
        ),
    ]
    if any(other is not None for _, _, other in panels):
        handles += [
            Line2D(
                [], [], color=oranges(0.6), lw=1.5, ls="--", label="predicted policy: arm poses"
            ),
            Line2D(
                [],
                [],
                color="tab:orange",
                lw=2.0,
                ls="--",
                marker="+",
                ms=11,
                mew=2.2,
                label="predicted: flight, hit",
            ),
        ]
    fig.legend(handles=handles, loc="outside lower center", ncols=4, frameon=False)
    fig.suptitle("Figure 4: recorded arm motion up to release, and the dart's flight")
    return _save(fig, path)
