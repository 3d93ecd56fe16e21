"""metrics.json's ``censored`` (repro.study.censored, through `compute_metrics`, as `repro report`
computes it) and the report's sentence on it."""

from __future__ import annotations

import copy

import pytest

import dmc_dart
from repro.present import report_text
from repro.recording import read_recording
from repro.study import files
from repro.study.measures import updates_to_threshold
from repro.study.results import compute_metrics, load_evaluation


@pytest.fixture(scope="module")
def evaluation(smoke_study) -> dict:
    return load_evaluation(smoke_study["rec"], check_hashes=False)


def _stop(row: dict, task: int, cap: int) -> None:
    row["improved"][task] = False
    row["updates"][task] = cap


def test_the_smoke_study_lists_exactly_its_stopped_improvements(smoke_study) -> None:
    listed = smoke_study["metrics"]["censored"]
    ev = load_evaluation(smoke_study["rec"], check_hashes=False)
    stopped = sum(
        1
        for r in ev["results"] + ev.get("methods_results", [])
        for ok in r["improved"]
        if ok is False
    )
    assert listed["cap"] == smoke_study["config"].reproduce.improve_max_updates
    assert len(listed["tasks"]) == stopped


def test_each_stopped_improvement_is_described_from_the_recordings(smoke_study, evaluation) -> None:
    """A plain row and another method's row stopped on the same (seed, n, task): both are
    listed with the held-out target, its angle, the predicted hit, the scratch verdict read
    back from the scratch recording's rollouts, and whether the plain skill stopped too."""
    config = smoke_study["config"]
    cap = config.reproduce.improve_max_updates
    ev = copy.deepcopy(evaluation)
    for r in ev["results"] + ev.get("methods_results", []):
        r["improved"] = [True if ok is False else ok for ok in r["improved"]]
    plain = next(r for r in ev["results"] if r["variant"] == "plain")
    other = next(
        r
        for r in ev["methods_results"]
        if r["seed"] == plain["seed"] and r["n"] == plain["n"] and r["method"] != "creps"
    )
    _stop(plain, 1, cap)
    _stop(other, 1, cap)
    _stop(other, 0, cap)
    out = compute_metrics(ev, smoke_study["rec"])[0]["censored"]
    by_key = {(t["method"], t["task"]): t for t in out["tasks"]}
    assert set(by_key) == {("paper", 1), (other["method"], 1), (other["method"], 0)}

    seed = plain["seed"]
    test = read_recording(smoke_study["rec"] / files.test_name(seed))
    scratch = read_recording(smoke_study["rec"] / files.scratch_name(seed))
    for (method, task), entry in by_key.items():
        t = test.tasks[task]
        assert entry["seed"] == seed and entry["n"] == plain["n"] and entry["updates"] == cap
        assert entry["target"] == [t.target_x, t.target_z]
        assert entry["angle"] == pytest.approx(float(dmc_dart.target_angle(entry["target"])))
        row = plain if method == "paper" else other
        assert entry["hit"] == row["hit"][task]
        s = scratch.tasks[task]
        rows = slice(s.first_rollout, s.last_rollout + 1)
        _, ok = updates_to_threshold(
            scratch.rollouts.update[rows],
            scratch.rollouts.distances[rows],
            config.experiment.threshold,
            cap,
        )
        assert entry["scratch_solved"] is bool(ok)
    assert by_key[("paper", 1)]["plain_censored"] is None
    assert by_key[(other["method"], 1)]["plain_censored"] is True
    assert by_key[(other["method"], 0)]["plain_censored"] is False


def test_hit_surfaces_are_named_from_the_hit_point(smoke_study, evaluation) -> None:
    config = smoke_study["config"]
    ev = copy.deepcopy(evaluation)
    plain = next(r for r in ev["results"] if r["variant"] == "plain")
    for r in ev["results"] + ev.get("methods_results", []):
        r["improved"] = [True if ok is False else ok for ok in r["improved"]]
    points = {0: [0.3, 0.0], 1: [0.5, dmc_dart.ROOM_HEIGHT], 2: [-2.0, 1.0]}
    for task, hit in points.items():
        _stop(plain, task, config.reproduce.improve_max_updates)
        plain["hit"][task] = hit
    out = compute_metrics(ev, smoke_study["rec"])[0]["censored"]
    names = {t["task"]: t["hit_surface"] for t in out["tasks"]}
    assert names == {0: "floor", 1: "ceiling", 2: "left_wall"}


def test_the_report_counts_the_stopped_share_of_the_updates() -> None:
    """The sentence's numbers: count of stopped improvements at n, of how many, and their
    share of all the updates counted at n (the restricted mean's numerator)."""
    rows = [
        {"method": "paper_hindsight", "n": 10, "updates": [100, 2, 0, 4]},
        {"method": "paper_hindsight", "n": 10, "updates": [0, 1, 100, 3]},
        {"method": "paper_hindsight", "n": 5, "updates": [100, 100, 100, 100]},
    ]
    entry = {"hit_surface": "floor", "scratch_solved": False, "plain_censored": True}
    tasks = [
        {"method": "paper_hindsight", "n": 10, "seed": 3, "updates": 100, **entry},
        {"method": "paper_hindsight", "n": 10, "seed": 7, "updates": 100, **entry},
        {"method": "paper_hindsight", "n": 5, "seed": 3, "updates": 100, **entry},
    ]
    metrics = {"censored": {"cap": 100, "tasks": tasks}}
    st = report_text.stopped_improvements(metrics, {"methods_results": rows}, "paper_hindsight", 10)
    assert st["count"] == 2 and st["of"] == 8 and st["seeds"] == [3, 7]
    assert st["share"] == pytest.approx(200 / 210)
    assert st["all_floor"] and st["scratch_solved"] == 0 and st["plain_censored"] == 2
    assert report_text.stopped_improvements({}, {}, "paper_hindsight", 10) is None
