"""Names, sizes and colours every part of the view shares (no Rerun here).

The timeline names, the ``animate`` choices and the default parameters are public (re-exported
by `repro.present.view`); the rest are the drawing constants and the small helpers that turn a
task, a chart or a parameter into a colour, a name or a plot range.
"""

from __future__ import annotations

from typing import Any

import numpy as np

TIMELINE_ROLLOUT = "rollout"
TIMELINE_UPDATE = "update"
TIMELINE_TASK = "task"
TIMELINE_REPLAY = "replay_time"

ANIMATE_CHOICES = ("default", "final", "all", "none")
DEFAULT_PARAMS = ("lambda", "g", "w01", "w12", "w24", "w35")
"""Policy parameters plotted by default: the release phase, the goal and four DMP weights."""

APPLICATION_ID = "repro"

FPS = 50.0  # (frames per simulated second) of the replay film
HOLD = 0.4  # (seconds) the last frame of a throw stays this long before the next one
HAND_PATH_POINTS = 12  # samples of the hand's path in a still
FLIGHT_POINTS = 16  # samples of a flight parabola
COMET_POINTS = 6  # frames of the hand's recent path drawn during the swing
PARAM_HEIGHT = 2.2  # (display units) height of a parameter plot; its x span is ~4.4 rad

ROOM_COLOR = (140, 140, 140)  # mid grey: its labels read on the dark and the light theme
FLOOR_COLOR = (110, 110, 110)
ARM_COLOR = (205, 145, 85)
HAND_COLOR = (215, 170, 110)  # the hand path, visible on white as on black
MISS_COLOR = (230, 30, 150)  # target-to-hit error segments: magenta, unlike walls or targets
CROSS = 0.07  # (m) half-size of the cross drawn at a hit
DART_COLOR = (235, 40, 40)
GRID_COLOR = (90, 90, 90)
UNSOLVED_COLOR = (140, 140, 140)
CHART_COLORS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
)


def param_name(index: int) -> str:
    """The name of policy parameter ``index``: lambda, g, w01..w35."""
    return "lambda" if index == 0 else "g" if index == 1 else f"w{index - 1:02d}"


def task_name(k: int) -> str:
    """The entity name of the k-th task (task_000, task_001, ...)."""
    return f"task_{k:03d}"


def turbo(x: np.ndarray) -> np.ndarray:
    """RGB (uint8) of the turbo colour map at x in [0, 1] (clipped to 0.05..0.95)."""
    from matplotlib import colormaps

    rgba = colormaps["turbo"](0.05 + 0.9 * np.clip(np.asarray(x, dtype=float), 0.0, 1.0))
    return np.round(np.asarray(rgba)[..., :3] * 255).astype(np.uint8)


def chart_color(c: int) -> tuple[int, int, int]:
    """The categorical colour of chart ``c`` (0 blue, 1 orange, 2 green, ...)."""
    return CHART_COLORS[int(c) % len(CHART_COLORS)]


def translucent(color: tuple[int, int, int]) -> tuple[int, int, int, int]:
    """``color`` made translucent (alpha 90)."""
    return (color[0], color[1], color[2], 90)


def shade(color: tuple[int, int, int]) -> tuple[int, int, int]:
    """``color`` halfway to mid grey, opaque: a background shade that reads the same on the
    dark and the light theme (the viewer darkens a translucent point rather than blending it
    with the background, so `translucent`'s alpha shades turn near-black on a light one)."""
    return (
        (color[0] + 128) // 2,
        (color[1] + 128) // 2,
        (color[2] + 128) // 2,
    )


def plot_range(
    values: Any, *, floor: float | None = None, quantile: float = 1.0
) -> tuple[float, float]:
    """A padded (lo, hi) plot range for ``values`` (``floor`` fixes the lower end)."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (0.0, 1.0)
    lo = float(v.min()) if floor is None else floor
    hi = float(np.quantile(v, quantile))
    pad = 0.05 * (hi - lo) if hi > lo else 0.5
    return (lo - (pad if floor is None else 0.0), hi + pad)
