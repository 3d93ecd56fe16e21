"""metrics.json keys that other parts of the study may add: a clipped motion error in the
evaluation rows becomes its own curve, a recorded calibration is described by the report."""

from __future__ import annotations

from repro.present.report_text import _calibration
from repro.skill.metrics import GROUPS, R2_GROUPS
from repro.study.results import _policy_curves, _Rows


def _row(seed, n, variant, clipped=None):
    k = 2
    row = {
        "seed": seed,
        "n": n,
        "variant": variant,
        "n_charts": 1,
        "n_samples": n,
        "param_error": [0.5, 0.4],
        "param_error_rollout": [0.6, 0.5],
        "param_error_abs": [3.0, 2.0],
        "param_error_by_group": [{g: 0.1 for g in GROUPS}] * k,
        "sq_error_by_group": [{g: (1.0 + seed, 2.0 + n) for g in R2_GROUPS}] * k,
        "motion_error": [0.08, 0.06],
        "release_pos_error_m": [0.1, 0.2],
        "release_vel_error": [0.1, 0.2],
        "distance_m": [0.3, 0.5],
        "updates": [1, 100],
        "improved": [True, False],
    }
    if clipped is not None:
        row["motion_error_clipped"] = clipped
    return row


def _table(clipped):
    rows = [_row(s, n, v, clipped) for s in (0, 1) for n in (2, 4) for v in ("plain", "reuse")]
    return _Rows.of({"results": rows, "variants": ["plain", "reuse"]})


def test_a_clipped_motion_error_becomes_its_own_curve():
    metrics, _ = _policy_curves(_table([0.02, 0.0]))
    points = metrics["motion_error_clipped"]["plain"]
    assert [p["n"] for p in points] == [2, 4] and points[0]["mean"] == 0.01
    assert metrics["motion_error"]["plain"][0]["mean"] == 0.07
    assert "motion_error_clipped" not in _policy_curves(_table(None))[0]


def test_the_calibrations_seeds_are_checked_against_the_reported_ones():
    cal = {"param": "power.sigma_g", "value": 0.35, "seeds": [100, 101], "target": 22}
    assert _calibration(cal, [0, 1, 2])["disjoint"] is True
    assert _calibration({**cal, "seeds": [1, 7]}, [0, 1, 2])["disjoint"] is False
    assert _calibration(None, [0]) is None
