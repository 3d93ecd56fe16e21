"""Known skill problems shared by the estimator's and the methods' tests (tests/test_skill.py,
tests/test_methods.py): targets along the dart room's walls and a smooth two-family skill."""

from __future__ import annotations

import numpy as np

#: Exploration widths of the (lambda, g, weights) groups the charts of `smooth_skill` are found
#: with (its weights span tens, as PoWER's explored ones did).
SIGMA = (0.05, 1.0, 20.0)


def surface(u: np.ndarray) -> np.ndarray:
    """Target (x, z) in metres at arc length u in [0, 10] along left wall, ceiling, right wall."""
    x = np.where(u < 3, -2.0, np.where(u < 7, u - 5.0, 2.0))
    z = np.where(u < 3, u, np.where(u < 7, 3.0, 10.0 - u))
    return np.c_[x, z]


def smooth_skill(u: np.ndarray) -> np.ndarray:
    """A smooth 37-D two-family skill: g > 0 for left targets (u < 5), g < 0 for right ones."""
    left = u < 5
    lam = 0.4 + 0.1 * np.sin(0.5 * u)
    g = np.where(left, 1.0, -1.0) * (1.2 + 0.3 * np.cos(0.4 * u))
    freq = np.linspace(0.5, 2.0, 35)
    w = 15.0 * np.sin(0.3 * u[:, None] * freq + freq)
    return np.c_[lam, g, w]
