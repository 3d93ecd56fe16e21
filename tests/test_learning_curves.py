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


def test_two_censored_curves_label_their_share_apart(tmp_path):
    censored = learning_curve([_recording([_solved_at_2(), _censored()])], THRESHOLD)
    fig = figures.learning_curves_figure(
        tmp_path / "f.png", {"a": censored, "b": censored}, threshold=THRESHOLD, cap=3, title="t"
    )
    _, share = fig.axes
    offsets = [t.xyann for t in share.texts]
    assert len(offsets) == 2 and offsets[0][1] != offsets[1][1]


def test_study_records_the_curves_from_every_seed_at_the_chosen_sizes(smoke_study):
    """reproduce.learning_curve_sizes among the study's sizes (smoke: n = 2) are recorded for
    every seed, and the curve from the prediction there is the mean over all of them."""
    from repro.recording import read_recording
    from repro.study.files import predicted_name

    metrics, rec = smoke_study["metrics"], smoke_study["rec"]
    config = smoke_study["config"]
    sizes = sorted(set(config.reproduce.learning_curve_sizes) & set(config.reproduce.train_sizes))
    assert sizes == [2]
    for s in metrics["seeds"]:
        assert (rec / predicted_name(s, 2)).is_file()
    assert sorted(metrics["learning_curves"]) == ["prediction n=2", "scratch"]
    recs = [read_recording(rec / predicted_name(s, 2)) for s in metrics["seeds"]]
    expected = learning_curve(recs, config.experiment.threshold)
    assert metrics["learning_curves"]["prediction n=2"] == expected


@pytest.fixture(scope="module")
def small_view(tmp_path_factory):
    """A 4-task run from scratch, its recording and its view's entities and file."""
    from repro.core.config import load_config
    from repro.present.view import read_rrd, write_view
    from repro.recording import read_recording
    from repro.runs.run import run_experiment

    folder = tmp_path_factory.mktemp("learning")
    config = load_config("smoke", ("experiment.n_tasks=4", "experiment.init=scratch"))
    run_experiment(config, 0, folder / "run.mcap", quiet=True)
    rec = read_recording(folder / "run.mcap")
    summary = write_view(rec, folder / "run.rrd", animate="none")
    return rec, read_rrd(summary.path), summary.path


def _rows(path, entity: str, component: str) -> dict[int, list]:
    """Task id -> the component's value of the entity's row at that task."""
    from rerun.chunk import RrdReader

    out = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        tasks = batch.column("task").cast("int64").to_pylist()
        for task, value in zip(tasks, batch.column(component).to_pylist(), strict=True):
            out[task] = value
    return out


def test_view_shows_each_tasks_learning_at_its_id(small_view):
    rec, ents, path = small_view
    for name in ("distance_rollouts", "return_rollouts", "distance_updates", "return_updates"):
        ent = ents[f"/learning/{name}"]
        assert ent.rows == len(rec.tasks)
        assert sorted(ent.times["task"]) == [t.task_id for t in rec.tasks]
        assert sorted(ent.times["rollout"]) == [t.first_rollout for t in rec.tasks]
    for name in ("frames", "labels", "threshold"):
        assert ents[f"/learning/{name}"].static_rows > 0
    points = _rows(path, "/learning/distance_rollouts", "Points2D:positions")
    for t in rec.tasks:
        n = t.last_rollout + 1 - t.first_rollout
        xy = np.array(points[t.task_id])
        assert len(xy) == n
        assert np.all(np.diff(xy[:, 0]) > 0)  # against the rollout index within the task
        d = rec.rollouts.distances[t.first_rollout : t.last_rollout + 1]
        order = np.argsort(d)
        assert np.all(np.diff(xy[order, 1]) >= -1e-6)  # a farther throw is drawn higher
    updates = _rows(path, "/learning/distance_updates", "Points2D:positions")
    for t in rec.tasks:
        assert len(updates[t.task_id]) == sum(1 for u in rec.updates if u.task_id == t.task_id)
    labels = _rows(path, "/learning/axes", "Points2D:labels")
    assert any(f"task {rec.tasks[0].task_id} at the cursor" in x for x in labels[0])
