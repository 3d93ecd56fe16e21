"""The paper's reported numbers (da Silva, Konidaris & Barto, ICML 2012, section 6): one table.

Everything that sets our results beside the paper's (metrics.json, the figures' reference
points, REPORT.md, the ablation and sweep tables) reads them from here.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PAPER", "REUSE_QUOTES", "paper_headline"]

PAPER: dict[str, Any] = {
    "param_error": [(6, 0.06), (15, 0.03)],
    "distance_before_learning_m": [(10, 0.70), (24, 0.30)],
    "updates_to_threshold": [(9, 4.0), (20, 2.0)],
    "updates_from_scratch": 22.0,
    "n_charts": 2,
    "intrinsic_dimension": 2,
}
"""The paper's values, from its text: (n, value) points of figures 5 (relative error of the
predicted policy parameters), 6 (landing distance before learning, metres) and 7 (PoWER updates
to the 5 cm threshold), the updates needed from scratch, the number of charts and the intrinsic
dimension of the policy manifold."""


REUSE_QUOTES: dict[str, str] = {
    "paper_reuse": (
        "at each policy update during learning they provide us with a new sample which can be "
        "used for further train the parameterized skill"
    ),
    "paper_hindsight": (
        "samples collected while estimating one policy could be used to generalize it to "
        "different tasks"
    ),
}
"""The sentences of the paper's section 8 (future work) that each way of reusing PoWER's
trajectory follows, quoted verbatim (the paper's "for further train" included): the mean policy
of every update (``paper_reuse``), and every executed rollout relabelled with where its dart
landed (``paper_hindsight``, the off-policy reading)."""


def paper_headline() -> dict[str, Any]:
    """The paper's values under the headline keys of `repro.study.ablation.headline` (None: the
    paper
    reports no such number, e.g. a motion error or a median)."""
    (n1, e1), (n2, e2) = PAPER["param_error"]
    (m1, d1), (m2, d2) = PAPER["distance_before_learning_m"]
    (k1, u1), (k2, u2) = PAPER["updates_to_threshold"]
    return {
        f"param_error_{n1}": e1,
        f"param_error_{n2}": e2,
        f"motion_error_{n1}": None,
        f"motion_error_{n2}": None,
        f"distance_{m1}_m": d1,
        f"distance_{m2}_m": d2,
        f"updates_{k1}": u1,
        f"updates_{k2}": u2,
        "updates_from_scratch_mean": PAPER["updates_from_scratch"],
        "updates_from_scratch_median": None,
        "n_charts_per_seed": [PAPER["n_charts"]],
    }
