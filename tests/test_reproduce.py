"""`repro reproduce` / `repro report` (repro.study.reproduce, repro.present.figures).

A smoke reproduction (configs/smoke.toml: 5 training tasks, 3 held-out tasks, sizes [2, 3, 4],
2 seeds, 2 worker processes: `smoke_study` of tests/conftest.py) runs once per session; the
tests check its files, that the report's metrics come again from the saved files alone, and
the metric functions on hand-checked cases. A one-seed study is the session's `demo_study`.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import repro.present.report as rp_report
import repro.study.creps_eval as creps_eval
import repro.study.files as rp_files
import repro.study.jobs as rp_jobs
import repro.study.measures as rp_measures
import repro.study.results as rp_results
from repro.core.config import load_config
from repro.present.report import report as write_report
from repro.skill.metrics import relative_error
from repro.study import reproduce as rp

SEEDS = 2


@pytest.fixture(scope="module")
def smoke(smoke_study):
    """The shared smoke study (tests/conftest.py: 2 seeds, process pool, report and figures)."""
    return smoke_study


# -- end to end --------------------------------------------------------------------------------


def test_every_file_is_written(smoke):
    out, rec = smoke["out"], smoke["rec"]
    for name in rp_report.FIGURES.values():
        assert (out / name).stat().st_size > 5000, name
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        svg = (out / name).with_suffix(".svg")  # every figure also as SVG
        assert svg.stat().st_size > 5000 and "<svg" in svg.read_text()[:2000], svg
    for rule in ("previous", "scratch"):
        assert (out / f"fig2_policy_vs_angle_{rule}.png").is_file()
        assert (out / f"fig2_policy_vs_angle_{rule}.svg").is_file()
    assert (out / "metrics.json").is_file()
    text = (out / "REPORT.md").read_text()
    assert "| claim | paper | ours [95%] | margin | rule | verdict |" in text
    for name in rp_report.FIGURES.values():
        assert f"]({name})" in text
    for s in range(SEEDS):
        for name in (
            rp_files.train_name(s),
            rp_files.train_name(s, "scratch"),
            rp_files.train_name(s, "previous"),
            rp_files.test_name(s),
            rp_files.scratch_name(s),
        ):
            assert (rec / name).is_file(), name
    assert (
        rec / rp_files.predicted_name(0, 4)
    ).is_file()  # figure 4c: n = 5 is not run, 4 is nearest
    assert (rec / rp_files.EVALUATION_FILE).is_file()


def _check_curve(points, sizes, lo, hi):
    assert [p["n"] for p in points] == sizes
    for p in points:
        assert set(p) == {"n", "mean", "ci_low", "ci_high"}
        vals = [p["mean"], p["ci_low"], p["ci_high"]]
        assert all(isinstance(v, float) and math.isfinite(v) for v in vals)
        assert p["ci_low"] <= p["mean"] <= p["ci_high"]
        assert lo <= p["mean"] <= hi


def test_metrics_are_finite_and_in_range(smoke):
    m = json.loads((smoke["out"] / "metrics.json").read_text())
    assert m == smoke["metrics"]
    cfg = smoke["config"]
    sizes = cfg.reproduce.train_sizes
    for variant in rp_jobs.VARIANTS:
        _check_curve(m["param_error"][variant], sizes, 0.0, 5.0)
        _check_curve(m["distance_before_learning_m"][variant], sizes, 0.0, 5.0)  # room diagonal
        _check_curve(
            m["updates_to_threshold"][variant], sizes, 0.0, cfg.reproduce.improve_max_updates
        )
    sc = m["updates_from_scratch"]
    assert sc["ci_low"] <= sc["mean"] <= sc["ci_high"]
    assert 0 <= sc["mean"] <= cfg.experiment.max_updates
    assert m["seeds"] == [0, 1]
    assert len(m["n_charts"]["per_seed"]) == SEEDS
    assert all(isinstance(k, int) and k >= 1 for k in m["n_charts"]["per_seed"])
    assert set(m["chart_structure"]) == {"nearest", "previous", "scratch"}
    for stage in ("startup", "train", "test", "evaluate", "train_active", "evaluate_beyond"):
        t = m["elapsed_s"][stage]
        assert t["wall_s"] > 0 and t["cpu_s"] > 0
        assert t["cpu_per_wall"] == pytest.approx(t["cpu_s"] / t["wall_s"], abs=0.02)
    logged = [line.split()[0] for line in smoke["log"][1:10]]
    # a line as each stage's last job ends: the stages overlap, so only the ends are fixed
    assert logged[0] == "startup" and logged[-2:] == ["report", "total"]
    assert sorted(logged[1:-2]) == sorted(
        [
            "train",
            "test",
            "evaluate",
            "train_active",  # beyond the paper (comparisons): the actively chosen runs...
            "evaluate_beyond",  # ...and the other methods' and active selection's evaluations
            "evaluate_creps",  # ...and C-REPS, one job per seed
        ]
    )


def test_curves_are_the_seed_means_of_the_evaluation_file(smoke):
    ev = json.loads((smoke["rec"] / rp_files.EVALUATION_FILE).read_text())
    m = smoke["metrics"]
    for variant in rp_jobs.VARIANTS:
        for point in m["distance_before_learning_m"][variant]:
            rows = [r for r in ev["results"] if r["variant"] == variant and r["n"] == point["n"]]
            assert len(rows) == SEEDS
            assert point["mean"] == pytest.approx(np.mean([np.mean(r["distance_m"]) for r in rows]))
    # plain and reuse meet the same held-out tasks: identical hit lists would be a coincidence,
    # identical sizes and seeds are the contract
    keys = {(r["seed"], r["n"]) for r in ev["results"] if r["variant"] == "plain"}
    assert keys == {(r["seed"], r["n"]) for r in ev["results"] if r["variant"] == "reuse"}


def test_report_computes_the_same_metrics_from_the_saved_files(smoke):
    """What `repro report` writes to metrics.json, from the recordings and evaluation.json
    alone, is what the study wrote (the whole report drawn again, byte for byte, is
    tests/test_experience.py's redraw as printed)."""
    evaluation = rp_results.load_evaluation(smoke["rec"])
    metrics, _ = rp_results.compute_metrics(evaluation, smoke["rec"])
    assert json.loads(json.dumps(metrics)) == smoke["metrics"]
    assert json.loads((smoke["out"] / "metrics.json").read_text()) == smoke["metrics"]


def test_a_report_with_no_reach_report_beside_it_says_how_to_make_one(smoke):
    # the study's own report: nothing beside it (a report beside a reach report links to it:
    # tests/test_experience.py's demo)
    assert not (smoke["out"].parent / "reach").exists()
    text = (smoke["out"] / "REPORT.md").read_text()
    assert "`make reach` writes reports/reach/REPORT.md" in text
    assert "](../reach/REPORT.md)" not in text


def test_report_refuses_changed_or_missing_recordings(smoke, tmp_path):
    import shutil

    copy = tmp_path / "rec"
    shutil.copytree(smoke["rec"], copy)
    victim = copy / rp_files.scratch_name(1)
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    with pytest.raises(rp_jobs.ReproduceError, match="changed since"):
        rp_report.report(copy, tmp_path / "out")
    victim.unlink()
    with pytest.raises(rp_jobs.ReproduceError, match="missing"):
        rp_report.report(copy, tmp_path / "out")
    with pytest.raises(rp_jobs.ReproduceError, match="no evaluation.json"):
        rp_report.report(tmp_path / "empty", tmp_path / "out")


def test_reproduce_refuses_to_overwrite_without_force(smoke, tmp_path):
    def options(**changes):
        kw = {"out_dir": tmp_path, "recordings_dir": tmp_path / "r", "quiet": True}
        return rp.StudyOptions(**(kw | changes), report=write_report)

    with pytest.raises(rp_jobs.ReproduceError, match="--force"):
        rp.reproduce(load_config("smoke"), options(seeds=1, recordings_dir=smoke["rec"]))
    with pytest.raises(rp_jobs.ReproduceError, match="seeds"):
        rp.reproduce(load_config("smoke"), options(seeds=0))
    with pytest.raises(rp_jobs.ReproduceError, match="workers"):
        rp.reproduce(load_config("smoke"), options(seeds=1, workers=0))


@pytest.mark.integration
def test_one_seed_has_no_intervals_and_still_a_report(demo_study):
    """With one seed (the demo study of tests/conftest.py) the intervals are undefined (None)
    and the report is drawn. (A study in this process on the inline executor is
    tests/test_sweep.py's `test_a_cell_equals_repro_reproduce_of_the_same_config`.)"""
    assert demo_study["returncode"] == 0, demo_study["stderr"][-2000:]
    m = json.loads((demo_study["out"] / "metrics.json").read_text())  # valid JSON (no NaN)
    point = m["param_error"]["plain"][0]
    assert point["n"] == 2 and point["mean"] is not None
    assert point["ci_low"] is None and point["ci_high"] is None
    assert m["seeds"] == [0]
    assert (demo_study["rec"] / rp_files.predicted_name(0, 2)).is_file()
    assert (demo_study["out"] / "REPORT.md").is_file()


def test_predicted_recording_matches_the_evaluation(smoke):
    """Figure 4c's recording is the same learning the evaluation counted."""
    ev = json.loads((smoke["rec"] / rp_files.EVALUATION_FILE).read_text())
    fig4 = ev["figure4"]
    row = next(
        r
        for r in ev["results"]
        if r["seed"] == fig4["seed"] and r["variant"] == "plain" and r["n"] == fig4["n"]
    )
    rec = rp_jobs.read_cached(smoke["rec"] / fig4["recording"], trajectories=True)
    cfg = smoke["config"]
    counts = [
        rp_measures.updates_to_threshold(
            rec.rollouts.update[t.first_rollout : t.last_rollout + 1],
            rec.rollouts.distances[t.first_rollout : t.last_rollout + 1],
            cfg.experiment.threshold,
            cfg.reproduce.improve_max_updates,
        )[0]
        for t in rec.tasks
    ]
    assert counts == row["updates"]
    first = [rec.rollouts.distances[t.first_rollout] for t in rec.tasks]
    assert np.allclose(first, row["distance_m"])


# -- metric functions ------------------------------------------------------------------------


def test_relative_error_hand_checked():
    assert relative_error([0.0, 4.0], [3.0, 4.0]) == pytest.approx([0.6])
    out = relative_error([[1.0, 0.0], [2.0, 2.0]], [[1.0, 0.0], [1.0, 1.0]])
    assert out == pytest.approx([0.0, 1.0])
    with pytest.raises(ValueError, match="shape"):
        relative_error([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="zero"):
        relative_error([1.0, 2.0], [0.0, 0.0])


def test_landing_distances_hand_checked():
    d = rp_measures.landing_distances([[-2.0, 1.0], [0.5, 3.0]], [[-2.0, 1.3], [-0.5, 3.0]])
    assert d == pytest.approx([0.3, 1.0])
    with pytest.raises(ValueError):
        rp_measures.landing_distances([[0.0, 0.0]], [[0.0, 0.0], [1.0, 1.0]])


def test_updates_to_threshold_hand_checked():
    updates = [0, 0, 1, 1, 2, 2]
    assert rp_measures.updates_to_threshold(updates, [0.3, 0.2, 0.1, 0.04, 0.01, 0.5], 0.05, 9) == (
        1,
        True,
    )
    assert rp_measures.updates_to_threshold(updates, [0.05, 1, 1, 1, 1, 1], 0.05, 9) == (0, True)
    assert rp_measures.updates_to_threshold(updates, [1.0] * 6, 0.05, 9) == (9, False)


def test_updates_to_threshold_counts_like_learn_task():
    from repro.learning.engine import Engine
    from repro.learning.experiment import learn_task

    cfg = load_config("smoke")
    engine = Engine(nthread=0)
    target = np.array([2.0, 1.2])
    seen_u, seen_d = [], []

    def on_batch(update, theta_k, policies, result, best):
        seen_u.extend([update] * len(policies))
        seen_d.extend(result.distances.tolist())

    theta0 = np.zeros(37)
    theta0[:2] = [cfg.policy.lambda0, cfg.policy.g0]
    outcome = learn_task(engine, target, theta0, cfg, np.random.default_rng(7), on_batch=on_batch)
    count, solved = rp_measures.updates_to_threshold(
        seen_u, seen_d, cfg.experiment.threshold, cfg.experiment.max_updates
    )
    assert (count, solved) == (outcome.updates_used, outcome.solved)
    engine.close()


def test_t_interval_hand_checked():
    m, lo, hi = rp_measures.t_interval([1.0, 2.0, 3.0])
    half = 4.302652729911275 / math.sqrt(3)  # t(0.975, 2) * sd 1 / sqrt(3)
    assert (m, lo, hi) == pytest.approx((2.0, 2.0 - half, 2.0 + half))
    m, lo, hi = rp_measures.t_interval([5.0, 5.0, float("nan")])
    assert (m, lo, hi) == (5.0, 5.0, 5.0)
    m, lo, hi = rp_measures.t_interval([4.0])
    assert m == 4.0 and math.isnan(lo) and math.isnan(hi)
    assert all(math.isnan(v) for v in rp_measures.t_interval([]))


def test_curve_points():
    pts = rp_measures.curve({3: [1.0, 3.0], 2: [2.0]})
    assert [p["n"] for p in pts] == [2, 3]
    assert pts[0] == {"n": 2, "mean": 2.0, "ci_low": None, "ci_high": None}
    assert pts[1]["mean"] == 2.0 and pts[1]["ci_low"] < 2.0 < pts[1]["ci_high"]


def test_arm_points_forward_kinematics():
    import dmc_dart

    xml, _ = dmc_dart.get_model_and_assets()
    pts = rp_report.arm_points(xml, [[0.0, 0.0, 0.0], [np.pi / 2, 0.0, 0.0], [0.0, np.pi / 2, 0.0]])
    # hanging: shoulder (0, 1.5), elbow 0.5 below, wrist 0.9 below, hand 1.2 below
    assert pts[0] == pytest.approx(np.array([[0, 1.5], [0, 1.0], [0, 0.6], [0, 0.3]]), abs=1e-9)
    # q1 = pi/2: the whole arm points along (sin, -cos) = (1, 0)
    assert pts[1, 3] == pytest.approx([1.2, 1.5], abs=1e-9)
    # q2 = pi/2: links 2 and 3 point along +x from the elbow
    assert pts[2, 3] == pytest.approx([0.7, 1.0], abs=1e-9)


def test_arm_points_end_at_the_recorded_release_position(smoke):
    rec = rp_jobs.read_cached(smoke["rec"] / rp_files.train_name(0), trajectories=True)
    xml = rec.attachments["dart.xml"].decode()
    for i in (0, len(rec.rollouts) // 2, len(rec.rollouts) - 1):
        hand = rp_report.arm_points(xml, rec.rollouts.joint_traj(i))[-1, 3]
        assert hand == pytest.approx(rec.rollouts.release_pos[i], abs=1e-4)  # float32 angles


def test_chart_structure_reports_the_split(smoke):
    rec = rp_jobs.read_cached(smoke["rec"] / rp_files.train_name(0, "scratch"))
    s = rp_results.chart_structure(rec)
    n_tasks = smoke["config"].experiment.n_tasks
    assert s["tasks"] == n_tasks and s["solved"] <= n_tasks
    assert s["n_charts"] == len(s["charts"]) == len(s["sizes"])
    assert sum(s["sizes"]) == s["solved"]
    assert len(s["boundaries"]) >= s["n_charts"] - 1
    for b in s["boundaries"]:
        assert 0 <= b["u"] <= 10 and b["from_chart"] != b["to_chart"]


def test_measures_beside_figure_5_are_in_range_and_consistent(smoke):
    m = smoke["metrics"]
    sizes = smoke["config"].reproduce.train_sizes
    ev = json.loads((smoke["rec"] / rp_files.EVALUATION_FILE).read_text())
    for variant in rp_jobs.VARIANTS:
        _check_curve(m["motion_error"][variant], sizes, 0.0, 5.0)
        _check_curve(m["param_error_abs"][variant], sizes, 0.0, 1e4)
        _check_curve(m["release_state"]["position_m"][variant], sizes, 0.0, 3.0)
        for group in ("lambda", "g", "weights"):
            _check_curve(m["param_error_by_group"][group][variant], sizes, 0.0, 5.0)
        for group in ("lambda", "g", "active_weights", "inactive_weights"):
            for p in m["param_r2_by_group"][group][variant]:
                assert p["mean"] is None or p["mean"] <= 1.0
    # each task's group parts add up (in squares) to its relative error
    for row in ev["results"]:
        for rel, parts in zip(row["param_error"], row["param_error_by_group"], strict=True):
            if rel is not None:
                assert math.sqrt(sum(v**2 for v in parts.values())) == pytest.approx(rel)
    sc = m["updates_from_scratch"]
    assert sc["n"] == SEEDS * smoke["config"].reproduce.n_test_tasks
    assert (
        0 <= sc["censored"] <= sc["n"]
        and sc["cap"] == smoke["config"].reproduce.improve_max_updates
    )
    assert 0 <= sc["median"] <= sc["cap"]
    text = (smoke["out"] / "REPORT.md").read_text()
    assert "## Calibrations (settings the paper does not give)" in text
    assert "motion error: desired joint trajectory to release" in text


def test_ablation_headline_and_table(smoke, tmp_path):
    from repro.study import ablation

    h = ablation.headline(smoke["metrics"])
    assert set(h) == set(ablation.HEADLINE_KEYS)
    # the smoke sizes are 2, 3, 4: the paper's n are not among them
    assert h["param_error_6"] is None
    assert (
        h["updates_from_scratch_mean"]["mean"] == smoke["metrics"]["updates_from_scratch"]["mean"]
    )
    assert h["n_charts_per_seed"] == smoke["metrics"]["n_charts"]["per_seed"]
    doc = {
        "base_config": "smoke",
        "seeds": [0, 1],
        "paper": {"name": "paper", "headline": ablation.PAPER_HEADLINE},
        "steps": [{"name": "a step", "overrides": ["power.sigma_w=1.0"], "headline": h}],
    }
    from repro.present.summaries import ablation_markdown

    text = ablation_markdown(doc)
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert len(rows) == 3 and rows[1].startswith("| paper |") and "`power.sigma_w=1.0`" in rows[2]


def test_ablation_steps_resolve_against_the_paper_config():
    from repro.core.config import load_config
    from repro.study import ablation

    paper = load_config("paper")
    resolved = ablation._resolve(paper, ("power.sigma_g=SCALE:2", "power.update=identity"))
    assert resolved == (f"power.sigma_g={paper.power.sigma_g * 2!r}", "power.update=identity")
    names = [name for name, _ in ablation.STEPS]
    assert names[0] == "previous design" and len(set(names)) == len(names)
    for _, overrides in ablation.STEPS:  # every step is a valid config
        load_config("paper", ablation._resolve(paper, overrides))
    assert dict(ablation.STEPS)["+ calibrated exploration (paper config)"] == ()


def test_the_paper_numbers_are_one_table(monkeypatch):
    from repro.study import paper

    head = paper.paper_headline()
    assert head["param_error_6"] == 0.06 and head["distance_24_m"] == 0.30
    assert head["updates_from_scratch_mean"] == paper.PAPER["updates_from_scratch"] == 22.0
    monkeypatch.setitem(paper.PAPER, "param_error", [(6, 0.5), (15, 0.25)])
    assert paper.paper_headline()["param_error_15"] == 0.25  # derived, not retyped


# -- beyond the paper: skill methods side by side, uniform vs active selection ---------------


def test_methods_side_by_side_on_the_same_tasks(smoke):
    m = smoke["metrics"]
    sizes = smoke["config"].reproduce.train_sizes
    assert list(m["methods"]) == list(smoke["config"].reproduce.methods)
    creps_sizes = creps_eval.creps_sizes(smoke["config"])
    for name, entry in m["methods"].items():
        measured = creps_sizes if name == "creps" else sizes  # C-REPS: at its budgets only
        for key in ("distance_before_learning_m", "updates_to_threshold"):
            assert [p["n"] for p in entry[key]] == sizes, name
            _check_curve([p for p in entry[key] if p["n"] in measured], measured, 0.0, 10.0)
            assert all(p["mean"] is None for p in entry[key] if p["n"] not in measured)
        assert [p["n"] for p in entry["param_error"]] == sizes, name
    # the paper's entries are the study's own curves, not a re-evaluation
    for key in ("param_error", "distance_before_learning_m", "updates_to_threshold"):
        assert m["methods"]["paper"][key] == m[key]["plain"]
        assert m["methods"]["paper_reuse"][key] == m[key]["reuse"]
    for key, entries in m["methods_best"].items():
        assert [e["n"] for e in entries] == sizes, key
        assert all(e["best"] in (*m["methods"], "no difference") for e in entries)
    ev = json.loads((smoke["rec"] / rp_files.EVALUATION_FILE).read_text())
    rows = ev["methods_results"]
    skills = {"paper_hindsight", "nearest_neighbour", "one_chart", "gp", "linear"}
    assert {r["method"] for r in rows} == {*skills, "creps"}
    assert len(rows) == len(skills) * SEEDS * len(sizes) + SEEDS * len(creps_sizes)
    assert all(r["n_charts"] == 1 for r in rows if r["method"] in ("one_chart", "linear"))
    text = (smoke["out"] / "REPORT.md").read_text()
    assert "## Skill methods side by side" in text and "| GP per chart |" in text
    for f in ("methods_figure5.png", "methods_figure6.png", "methods_figure7.png"):
        assert (smoke["out"] / f).read_bytes()[:4] == b"\x89PNG"


def test_uniform_vs_active_selection(smoke):
    from repro.recording import read_recording

    m = smoke["metrics"]
    sel = m["selection"]
    assert set(sel) == {"uniform", "active"}
    assert sel["uniform"]["distance_before_learning_m"] == m["distance_before_learning_m"]["plain"]
    assert sel["uniform"]["updates_to_threshold"] == m["updates_to_threshold"]["plain"]
    sizes = smoke["config"].reproduce.train_sizes
    for name in ("uniform", "active"):
        _check_curve(sel[name]["distance_before_learning_m"], sizes, 0.0, 10.0)
        t = sel[name]["tasks_to_30cm"]
        assert len(t["per_seed"]) == SEEDS
        assert all(v is None or v in sizes for v in t["per_seed"])
        assert (t["mean"] is None) == (None in t["per_seed"])
    saved = m["selection_tasks_saved"]
    assert len(saved["per_seed"]) == SEEDS
    for d, u, a in zip(
        saved["per_seed"],
        sel["uniform"]["tasks_to_30cm"]["per_seed"],
        sel["active"]["tasks_to_30cm"]["per_seed"],
        strict=True,
    ):
        assert d == (None if None in (u, a) else u - a)
    active = read_recording(smoke["rec"] / rp_files.train_name(0, "active"))
    rules = [t.selection_rule for t in active.tasks]
    assert rules[0] == "uniform" and set(rules[1:]) == {"active"}
    assert math.isnan(active.tasks[0].acquisition)
    assert all(t.acquisition > 0 for t in active.tasks[1:])
    uniform = read_recording(smoke["rec"] / rp_files.train_name(0))
    assert {t.selection_rule for t in uniform.tasks} == {"uniform"}
    text = (smoke["out"] / "REPORT.md").read_text()
    assert "## Uniform vs active task selection" in text
    assert (smoke["out"] / "selection_figure.png").read_bytes()[:4] == b"\x89PNG"
