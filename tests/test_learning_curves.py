"""Tests of the PoWER learning curves: `repro.study.results.learning_curve` on hand-made
recordings (censoring as documented), figure 7b, and the Rerun view's per-task series."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from repro.present import figures
from repro.study.results import learning_curve

THRESHOLD = 0.05


def _recording(tasks: list[list[list[float]]]):
    """A recording-like object: each task a list of batches, each batch its rollouts' distances
    (row 0 the mean policy's throw)."""
    task_id, update, index, dist, records = [], [], [], [], []
    for t, batches in enumerate(tasks):
        first = len(dist)
        for k, batch in enumerate(batches):
            for i, d in enumerate(batch):
                task_id.append(t)
                update.append(k)
                index.append(i)
                dist.append(d)
        records.append(SimpleNamespace(first_rollout=first, last_rollout=len(dist) - 1))
    table = SimpleNamespace(
        task_id=np.array(task_id),
        update=np.array(update),
        index=np.array(index),
        distances=np.array(dist, dtype=float),
    )
    return SimpleNamespace(tasks=records, rollouts=table)


def _solved_at_2():
    # mean throw 1.0, 0.5, 0.2 (a noisy rollout of batch 2 reaches 0.03): solved after 2 updates
    return [[1.0, 0.9, 1.2], [0.5, 0.6, 0.4], [0.2, 0.03, 0.3]]


def _censored():
    # never within the threshold: stopped at the cap of 3 updates
    return [[2.0, 2.1, 1.9], [1.8, 1.7, 1.9], [1.6, 1.5, 1.7], [1.4, 1.3, 1.5]]


def test_mean_policy_distance_and_carry_forward():
    curve = learning_curve([_recording([_solved_at_2(), _censored()])], THRESHOLD)
    assert [p["update"] for p in curve] == [0, 1, 2, 3]
    # solved task: 1.0, 0.5, then its solution's 0.03 carried to update 3
    # censored task: its mean policy's own throws 2.0, 1.8, 1.6, 1.4
    expected = [(1.0 + 2.0) / 2, (0.5 + 1.8) / 2, (0.03 + 1.6) / 2, (0.03 + 1.4) / 2]
    assert [p["mean"] for p in curve] == pytest.approx(expected)
    assert [p["still_learning"] for p in curve] == [1.0, 1.0, 0.5, 0.5]


def test_median_without_the_mean_in_the_batch():
    curve = learning_curve([_recording([_censored()])], THRESHOLD, mean_in_batch=False)
    assert [p["mean"] for p in curve] == pytest.approx([2.0, 1.8, 1.6, 1.4])
    curve = learning_curve([_recording([[[1.0, 0.2, 0.3]]])], THRESHOLD, mean_in_batch=False)
    assert curve[0]["mean"] == pytest.approx(0.3)


def test_solved_in_the_first_batch():
    curve = learning_curve([_recording([[[0.04, 0.3]], _censored()])], THRESHOLD)
    assert curve[0]["still_learning"] == 0.5
    assert curve[-1]["mean"] == pytest.approx((0.04 + 1.4) / 2)


def test_mean_over_seeds_with_interval():
    seeds = [_recording([_censored()]), _recording([_solved_at_2()])]
    curve = learning_curve(seeds, THRESHOLD)
    last = curve[-1]
    assert last["mean"] == pytest.approx((1.4 + 0.03) / 2)
    assert 0.03 <= last["ci_low"] <= last["mean"] <= last["ci_high"] <= 1.4
    one = learning_curve([_recording([_censored()])], THRESHOLD)
    assert one[0]["ci_low"] is None and one[0]["ci_high"] is None  # one seed: no interval
    assert learning_curve([], THRESHOLD) == []


def test_figure_marks_censored_runs(tmp_path):
    censored = learning_curve([_recording([_solved_at_2(), _censored()])], THRESHOLD)
    solved = learning_curve([_recording([_solved_at_2()])], THRESHOLD)
    fig = figures.learning_curves_figure(
        tmp_path / "f.png",
        {"from scratch": censored, "from the prediction": solved},
        threshold=THRESHOLD,
        cap=3,
        title="t",
    )
    assert (tmp_path / "f.png").is_file() and (tmp_path / "f.svg").is_file()
    top, share = fig.axes
    texts = [t.get_text() for t in share.texts]
    assert texts == ["50% stopped at the cap"]
    assert top.get_yscale() == "log"
    ys = {line.get_label(): line.get_ydata() for line in top.get_lines()}
    assert list(ys["from scratch"]) == pytest.approx([100 * p["mean"] for p in censored])
