"""A synthetic metrics.json of a study (3 seeds, the plain skill's curves at six sizes, two
claims), for the tests of `repro compare` and of README's generated results block."""

from __future__ import annotations

SIZES = (6, 9, 10, 15, 20, 24)


def curve(mean: float, half: float) -> dict:
    """The plain skill's curve: `mean` at every size of `SIZES`, interval `mean` +- `half`."""
    return {
        "plain": [
            {"n": n, "mean": mean, "ci_low": mean - half, "ci_high": mean + half} for n in SIZES
        ]
    }


def metrics(claims: bool = True) -> dict:
    """The headline curves, the count from scratch, the charts and, with `claims`, two claims
    judged consistent."""
    m = {
        "param_error": curve(0.6, 0.1),
        "motion_error": curve(0.05, 0.01),
        "distance_before_learning_m": curve(0.3, 0.1),
        "updates_to_threshold": curve(1.5, 0.5),
        "updates_from_scratch": {"mean": 22.0, "ci_low": 12.0, "ci_high": 32.0, "median": 11},
        "n_charts": {"per_seed": [2, 2, 3]},
        "seeds": [0, 1, 2],
    }
    if claims:
        m["claims"] = [
            {
                "id": "fig6_distance_24",
                "paper": 0.3,
                "ours": 0.25,
                "ci_low": 0.16,
                "ci_high": 0.34,
                "margin": 0.1,
                "verdict": "consistent",
            },
            {
                "id": "fig7_speed_up_20",
                "paper": 11.0,
                "ours": 16.0,
                "ci_low": 9.0,
                "ci_high": 30.0,
                "margin": 0.5,
                "verdict": "consistent",
            },
        ]
    return m
