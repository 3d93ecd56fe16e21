"""repro.learning.selection: active task selection on synthetic performance surfaces, and in a
run."""

from __future__ import annotations

import numpy as np
import pytest

import dmc_dart
from repro.core.config import ConfigError, load_config
from repro.learning.selection import (
    ActiveSelector,
    PerformanceModel,
    lognormal_excess,
    task_grid,
    task_targets,
)


def _surface_distance(targets) -> np.ndarray:
    """Synthetic performance: the skill lands 2 m off right of the arm (x > 0), 10 cm left of it."""
    t = np.asarray(targets).reshape(-1, 2)
    return np.where(t[:, 0] > 0.0, 2.0, 0.1)


def _run_selector(seed: int, n_steps: int, n_initial: int = 6):
    pool, _ = task_targets(seed, 200)
    sel = ActiveSelector(np.asarray(pool), threshold=0.05, n_initial=n_initial)
    picks = []
    for _ in range(n_steps):
        idx, rule, value = sel.choose()
        picks.append((idx, rule, value))
        sel.take(idx, float(_surface_distance(sel.candidates[idx])[0]))
    return sel, picks


def test_lognormal_excess_matches_monte_carlo() -> None:
    rng = np.random.default_rng(0)
    for mu, s in ((np.log(0.5), 0.8), (np.log(0.04), 0.3), (0.3, 1.2)):
        d = np.exp(rng.normal(mu, s, 400_000))
        mc = np.maximum(d - 0.05, 0).mean()
        assert lognormal_excess(np.array([mu]), np.array([s]), 0.05)[0] == pytest.approx(
            mc, rel=0.02, abs=1e-4
        )
    assert lognormal_excess(np.array([np.log(0.2)]), np.array([0.0]), 0.05)[0] == pytest.approx(
        0.15
    )


def test_active_selection_picks_the_worst_region_first() -> None:
    # Six uniform tasks; those right of the arm measured 2 m, the others 10 cm. Whenever the bad
    # half was seen but is not already mostly covered (1 to 3 of the 6 tasks in it), the first
    # actively chosen task lies in it. (With 4-5 of 6 there, the unexplored good half is the
    # larger uncovered gap and may be chosen first; with none, nothing says where it is bad.)
    tested = 0
    for seed in range(10):
        sel, picks = _run_selector(seed=seed, n_steps=7, n_initial=6)
        assert all(rule == "uniform" for _, rule, _ in picks[:6])
        n_bad = sum(o.before > 1 for o in sel.observations[:6])
        if not 1 <= n_bad <= 3:
            continue
        tested += 1
        idx, rule, value = picks[6]
        assert rule == "active" and value > 0
        assert _surface_distance(sel.candidates[idx])[0] > 1, (seed, sel.candidates[idx])
    assert tested >= 5
    # the model agrees: predicted distance right of the arm is far above the left's
    sel, _ = _run_selector(seed=4, n_steps=6, n_initial=6)
    model = PerformanceModel().fit(sel.observations)
    grid = task_grid()
    mu, _ = model.predict(grid, 6)
    assert np.exp(mu[grid[:, 0] > 1.0]).mean() > 3 * np.exp(mu[grid[:, 0] < -1.0]).mean()


def test_same_seed_same_order_and_no_task_twice() -> None:
    _, a = _run_selector(seed=5, n_steps=12, n_initial=2)
    _, b = _run_selector(seed=5, n_steps=12, n_initial=2)
    assert [p[0] for p in a] == [p[0] for p in b]
    np.testing.assert_allclose([p[2] for p in a[2:]], [p[2] for p in b[2:]])
    assert len({p[0] for p in a}) == 12
    _, c = _run_selector(seed=6, n_steps=12, n_initial=2)
    assert [p[0] for p in c] != [p[0] for p in a]


def test_uniform_surface_spreads_tasks_over_the_surface() -> None:
    pool, _ = task_targets(0, 200)
    sel = ActiveSelector(np.asarray(pool), threshold=0.05, n_initial=1)
    for _ in range(10):
        idx, _, _ = sel.choose()
        sel.take(idx, 0.5)
    u = np.sort(dmc_dart.surface_coordinate(sel.candidates[sel.chosen]))
    assert np.diff(np.r_[0.0, u, dmc_dart.SURFACE_LENGTH]).max() < 2.5  # no 2.5 m gap left


def test_active_run_records_the_order_deterministically(tmp_path) -> None:
    from repro.recording import read_recording
    from repro.runs.run import run_experiment

    cfg = load_config(
        "smoke",
        ("experiment.selection=active", "experiment.n_tasks=5", "experiment.active_candidates=40"),
    )
    a = tmp_path / "a.mcap"
    b = tmp_path / "b.mcap"
    run_experiment(cfg, 1, a)
    run_experiment(cfg, 1, b)
    ra, rb = read_recording(a), read_recording(b)
    ua = [t.target_u for t in ra.tasks]
    assert ua == [t.target_u for t in rb.tasks]
    pool, _ = task_targets(1, 40)
    pool_u = dmc_dart.surface_coordinate(pool)
    assert ua[0] == pytest.approx(pool_u[0])  # the first task: uniform order
    assert all(np.min(np.abs(pool_u - u)) < 1e-9 for u in ua)  # every task from the pool
    assert len(set(np.round(ua, 9))) == 5
    uniform = read_recording(
        run_experiment(load_config("smoke", ("experiment.n_tasks=5",)), 1, tmp_path / "u.mcap")[
            "path"
        ]
    )
    assert [t.target_u for t in uniform.tasks] == pytest.approx(list(pool_u[:5]))


def test_selection_config_is_checked() -> None:
    with pytest.raises(ConfigError, match="experiment.selection"):
        load_config("smoke", ("experiment.selection=greedy",))
    with pytest.raises(ConfigError, match="active_candidates"):
        load_config("smoke", ("experiment.selection=active", "experiment.active_candidates=2"))


def test_tasks_to_30cm_and_the_paired_saving_hand_checked() -> None:
    from repro.study.comparisons import _paired, _tasks_to

    def row(seed, n, d):
        return {"seed": seed, "n": n, "distance_m": d}

    rows = [
        row(0, 2, [0.9, 0.5]),
        row(0, 4, [0.2, 0.3]),  # mean 0.25: reached at n = 4
        row(0, 6, [0.3, 0.3]),  # still within: the first n that reaches it counts
        row(1, 2, [0.6, 0.6]),
        row(1, 4, [0.4, 0.4]),
        row(1, 6, [0.3, 0.1]),  # mean 0.2: reached at n = 6
    ]
    t = _tasks_to(rows, [0, 1], [2, 4, 6])
    assert t["per_seed"] == [4, 6] and t["mean"] == pytest.approx(5.0)
    # mean over seeds: n = 4: (0.25 + 0.4) / 2 = 0.325 > 0.3; n = 6: (0.3 + 0.2) / 2 = 0.25
    assert t["n_for_mean_curve"] == 6
    never = _tasks_to([row(0, 2, [0.9])], [0], [2])
    assert never["per_seed"] == [None] and never["mean"] is None
    assert never["n_for_mean_curve"] is None
    p = _paired([10, 8, None], [6, 8, 4])
    assert p["per_seed"] == [4, 0, None] and p["mean"] == pytest.approx(2.0) and p["seeds"] == 2
