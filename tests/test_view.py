"""Tests of repro.present.view: the Rerun recordings `repro view` writes, read back and checked."""

from __future__ import annotations

import glob
import os
import shutil
import urllib.request
import warnings

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader

import dmc_dart
from repro.core.config import load_config
from repro.present.view import (
    ViewWarning,
    arm_geometry,
    flight_path,
    forward_kinematics,
    param_index,
    read_rrd,
    rerun_executable,
    rrd_digest,
    screenshot,
    select_animated,
    serve_web,
    write_view,
)
from repro.recording import RecordingError, read_recording
from repro.runs.run import run_experiment
from repro.skill.analysis import analyze_run, solved_charts
from repro.skill.estimator import ParameterizedSkill, save_skill
from repro.skill.fitting import chart_scales, recording_config

SWEEP = 8  # skill sweep targets in these tests (the default is 40)


@pytest.fixture(scope="module")
def run_path(tmp_path_factory):
    """A small real run: 8 tasks learned from the default policy (both throw families)."""
    path = tmp_path_factory.mktemp("view") / "run.mcap"
    config = load_config("smoke", ("experiment.n_tasks=8", "experiment.init=scratch"))
    run_experiment(config, 0, path, quiet=True)
    return path


@pytest.fixture(scope="module")
def rec(run_path):
    return read_recording(run_path)


@pytest.fixture(scope="module")
def skill_path(rec, tmp_path_factory):
    solved = [t for t in rec.tasks if t.solved]
    X = np.array([[t.target_x, t.target_z] for t in solved])
    Y = np.array([t.final_policy for t in solved])
    path = tmp_path_factory.mktemp("skill") / "skill.skops"
    skill = ParameterizedSkill(group_scales=chart_scales(recording_config([rec])))
    save_skill(skill.fit(X, Y), path, metadata={})
    return path


@pytest.fixture(scope="module")
def full_view(rec, skill_path, tmp_path_factory):
    """The view with a skill and every rollout of task 1 animated, and its entities."""
    out = tmp_path_factory.mktemp("rrd") / "full.rrd"
    _, charts, sweep = analyze_run(rec, skill_path, sweep=SWEEP)
    summary = write_view(rec, out, charts=charts, skill_sweep=sweep, task=1)
    return summary, read_rrd(out)


def _scalars(path, entity: str) -> np.ndarray:
    """The Scalars values of one entity, in time order of its first timeline."""
    values, times = [], []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        values += [v[0] for v in batch.column("Scalars:scalars").to_pylist()]
        times += batch.column(chunk.timeline_names[0]).cast("int64").to_pylist()
    return np.array(values)[np.argsort(times, kind="stable")]


# -- pure helpers -------------------------------------------------------------------------------


def test_forward_kinematics_matches_mujoco():
    model = mujoco.MjModel.from_xml_string(dmc_dart.get_model_and_assets()[0])
    data = mujoco.MjData(model)
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in ("shoulder", "elbow", "wrist")]
    rng = np.random.default_rng(0)
    q = rng.uniform(-3.0, 3.0, size=(25, 3))
    got = forward_kinematics(q)
    assert got.shape == (25, 4, 2)
    for i in range(len(q)):
        data.qpos[:] = model.qpos0
        data.qpos[qadr] = q[i]
        mujoco.mj_kinematics(model, data)
        want = np.array(
            [
                data.xpos[model.body("link1").id],
                data.xpos[model.body("link2").id],
                data.xpos[model.body("link3").id],
                data.site_xpos[model.site("hand").id],
            ]
        )[:, [0, 2]]
        np.testing.assert_allclose(got[i], want, atol=1e-9)
    geo = arm_geometry()
    assert geo.base == dmc_dart.BASE_POSITION
    np.testing.assert_allclose(geo.lengths, (0.5, 0.4, 0.3))
    with pytest.raises(ValueError, match="shape"):
        forward_kinematics(np.zeros((4, 2)))


def test_flight_path_ends_at_the_ballistic_hit():
    rng = np.random.default_rng(1)
    pos = rng.uniform([-0.8, 0.5], [0.8, 2.0], size=(30, 2))
    vel = rng.normal(0.0, 6.0, size=(30, 2))
    hit, _, t = dmc_dart.ballistic_hit(pos, vel)
    path = flight_path(pos, vel, t, n_points=9)
    assert path.shape == (30, 9, 2)
    np.testing.assert_allclose(path[:, 0], pos)
    np.testing.assert_allclose(path[:, -1], hit, atol=1e-9)
    # Several end times per dart: the flight up to each of them.
    partial = flight_path(pos, vel, np.stack([t / 2, t], axis=1), n_points=5)
    assert partial.shape == (30, 2, 5, 2)
    np.testing.assert_allclose(partial[:, 1, -1], hit, atol=1e-9)
    np.testing.assert_allclose(partial[:, 0, -1], path[:, 4], atol=1e-9)  # t/2 = sample 4 of 9


def test_select_animated_and_param_index():
    task_id = np.repeat([0, 1, 2], 6)
    index = np.tile([0, 1, 2], 6)
    finals = np.array([4, 7, 17])
    default = select_animated(task_id, index, finals)
    np.testing.assert_array_equal(default, [0, 3, 4, 6, 7, 9, 12, 15, 17])
    np.testing.assert_array_equal(select_animated(task_id, index, finals, animate="final"), finals)
    np.testing.assert_array_equal(
        select_animated(task_id, index, finals, animate="none", task=1), np.arange(6, 12)
    )
    assert len(select_animated(task_id, index, finals, animate="all")) == 18
    with pytest.raises(ValueError, match="animate"):
        select_animated(task_id, index, finals, animate="some")
    assert [param_index(p) for p in ("lambda", "g", "w1", "w01", "w35")] == [0, 1, 2, 2, 36]
    for bad in ("w0", "w36", "theta", "w"):
        with pytest.raises(ValueError, match="unknown policy parameter"):
            param_index(bad)


# -- the written view ---------------------------------------------------------------------------


def test_view_holds_every_rollout_update_and_task(rec, full_view):
    summary, ents = full_view
    n, n_upd, n_tasks = len(rec.rollouts), len(rec.updates), len(rec.tasks)
    assert (summary.tasks, summary.updates, summary.rollouts) == (n_tasks, n_upd, n)
    assert summary.entities == len(ents)
    # Static scene: description, room, target boards, z-up flip.
    for path in ("/description", "/world", "/world/room/walls", "/world/room/floor"):
        assert ents[path].static_rows == 1 and ents[path].rows == 0, path
    assert "TextDocument:text" in ents["/description"].components
    assert "Transform3D:scale" in ents["/world"].components
    assert "LineStrips2D:strips" in ents["/world/targets"].components
    # One still and one hit point per rollout, on the rollout timeline (the hit points also
    # on the task timeline, at their task).
    stills = ("/world/throw/arm", "/world/throw/flight", "/world/throw/hit", "/world/throw/miss")
    for path in ("/world/hits", *stills, "/world/throw/hit_mark"):
        assert ents[path].rows == n, path
        assert ents[path].timelines == (
            {"rollout", "task"} if path == "/world/hits" else {"rollout"}
        )
        assert sorted(ents[path].times["rollout"]) == list(range(n))
    # Per rollout plots: one value per rollout of each task; per update plots: one per update.
    for k, t in enumerate(rec.tasks):
        ups = len(rec.task_updates(t.task_id))
        assert ents[f"/progress/distance/task_{k:03d}"].rows == t.rollouts_used
        assert ents[f"/progress/return/task_{k:03d}"].rows == t.rollouts_used
        for path in (f"/progress/best_distance/task_{k:03d}", f"/policy/lambda/task_{k:03d}"):
            assert ents[path].rows == ups, path
            assert ents[path].timelines == {"update", "rollout", "task"}
            assert set(ents[path].times["task"]) == {t.task_id}
    updates = sorted(
        u
        for k in range(n_tasks)
        for u in ents[f"/progress/best_distance/task_{k:03d}"].times["update"]
    )
    assert updates == list(range(n_upd))
    assert ents["/tasks/updates_used"].rows == n_tasks
    assert ents["/tasks/updates_used"].times["task"] == list(range(n_tasks))
    for p in ("lambda", "g", "w01", "w12", "w24", "w35"):
        assert f"/policy/{p}/task_000" in ents
        assert ents[f"/manifold/params/{p}"].static_rows == 1
        assert f"/manifold/params/{p}/skill" in ents
    assert "/manifold/isomap/chart_0" in ents
    assert "/manifold/task_space/regions" in ents


def _rows(path, entity: str, column: str) -> list:
    """Every row of one component column of one entity (chunks without it skipped)."""
    out = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            if column in batch.schema.names:
                out += batch.column(column).to_pylist()
    return out


def test_view_opens_on_the_last_solved_tasks_final_throw(rec, full_view):
    summary, ents = full_view
    solved = [t for t in rec.tasks if t.solved]
    assert solved
    final = ents["/world/final/target"]
    assert final.timelines == {"task"}  # invisible on the rollout timeline
    assert sorted(final.times["task"]) == [t.task_id for t in solved]  # solved tasks only
    # the viewer opens on the task timeline, following (at its end): latest-at there is the
    # last solved task's final throw
    assert max(final.times["task"]) == solved[-1].task_id
    labels = _rows(summary.path, "/world/final/target", "Points2D:labels")
    last = solved[-1]
    assert any(lab and lab[0].startswith(f"task {last.task_id}: final throw") for lab in labels), (
        labels
    )
    hits = _rows(summary.path, "/world/final/hit_mark", "LineStrips2D:strips")
    assert all(len(row) == 2 for row in hits)  # a cross: two strokes per hit


def test_misses_are_coloured_segments_and_hits_are_crosses(rec, full_view):
    from repro.present.view.log import crosses

    summary, ents = full_view
    for path in ("/skill/errors", "/skill/hit_marks", "/world/throw/miss"):
        assert path in ents, path
    colors = _rows(summary.path, "/skill/errors", "LineStrips2D:colors")
    packed = [c for row in colors if row for c in row]
    white = 0xFFFFFFFF
    assert packed and white not in packed
    marks = _rows(summary.path, "/skill/hit_marks", "LineStrips2D:strips")[0]
    assert len(marks) == 2 * SWEEP
    cross = crosses(np.array([[1.0, 2.0]]), half=0.1)
    np.testing.assert_allclose(cross[0], [[0.9, 1.9], [1.1, 2.1]])
    np.testing.assert_allclose(cross[1], [[0.9, 2.1], [1.1, 1.9]])


def test_updates_per_task_are_bars_against_the_task(rec, full_view):
    summary, ents = full_view
    assert ents["/tasks/updates_used_bars"].static_rows == 1
    values = _rows(summary.path, "/tasks/updates_used_bars", "BarChart:values")
    assert values[0][0]["buffer"] == [t.updates_used for t in rec.tasks]  # x: the task id


def test_policy_tab_draws_each_tasks_path_through_parameter_space(rec, full_view):
    from repro.present.view import policy_pca

    summary, ents = full_view
    theta = np.array([u.theta for u in rec.updates])
    xy, explained = policy_pca(theta)
    assert xy.shape == (len(theta), 2) and 0 < explained[1] <= explained[0] <= 1
    # the projection is PCA of the standardised theta_k: uncorrelated, decreasing variance
    assert abs(np.corrcoef(xy.T)[0, 1]) < 1e-6
    for k, t in enumerate(rec.tasks):
        ups = rec.task_updates(t.task_id)
        if not ups:
            continue
        strips = _rows(summary.path, f"/policy/pca/task_{k:03d}", "LineStrips2D:strips")
        path = np.asarray(strips[0][0])
        rows = [i for i, u in enumerate(rec.updates) if u.task_id == t.task_id]
        np.testing.assert_allclose(path, xy[rows], rtol=1e-5, atol=1e-5)


def test_view_scalar_values_are_the_recorded_ones(rec, full_view):
    summary, _ = full_view
    np.testing.assert_array_equal(
        _scalars(summary.path, "/tasks/updates_used"), [t.updates_used for t in rec.tasks]
    )
    t = rec.tasks[1]
    np.testing.assert_array_equal(
        _scalars(summary.path, "/progress/distance/task_001"),
        rec.rollouts.distances[t.first_rollout : t.last_rollout + 1],
    )
    np.testing.assert_array_equal(
        _scalars(summary.path, "/policy/g/task_001"),
        [u.theta[1] for u in rec.task_updates(t.task_id)],
    )


def test_film_animates_the_chosen_rollouts(rec, full_view):
    summary, ents = full_view
    ro = rec.rollouts
    finals = set()
    for t in rec.tasks:
        rows = range(t.first_rollout, t.last_rollout + 1)
        finals.add(next(i for i in rows if np.array_equal(ro.thetas[i], t.final_policy)))
    expected = set(np.flatnonzero(ro.index == 0)) | finals | set(np.flatnonzero(ro.task_id == 1))
    assert summary.animated == len(expected)
    target = ents["/world/replay/target"]
    assert target.rows == len(expected) and target.timelines == {"replay_time"}
    starts = np.array(target.times["replay_time"])
    assert np.all(np.diff(np.sort(starts)) > 0)  # one slot per throw, no overlap
    arm = ents["/world/replay/arm"]
    assert arm.rows == ents["/world/replay/dart"].rows
    # Each throw: every joint sample of its swing (at most 50 frames/s) plus its flight frames.
    assert arm.rows >= 2 * len(expected)
    skill_frames = ents["/skill/replay/arm"].rows
    assert summary.frames == arm.rows + skill_frames
    assert min(ents["/skill/replay/target"].times["replay_time"]) > starts.max()
    assert ents["/skill/replay/target"].rows == SWEEP == summary.sweep
    for path in ("/skill/targets", "/skill/hits", "/skill/errors", "/skill/flights"):
        assert ents[path].static_rows == 1, path


def test_view_without_skill_and_without_film(run_path, rec, tmp_path):
    out = tmp_path / "plain.rrd"
    summary = write_view(run_path, out, charts=solved_charts(rec), animate="none")
    ents = read_rrd(out)
    assert summary.animated == 0 and summary.frames == 0 and summary.sweep == 0
    assert not [e for e in ents if e.startswith(("/skill", "/world/replay"))]
    assert "/manifold/task_space/regions" not in ents  # no classifier without a skill
    assert "/manifold/isomap/chart_0" in ents  # charts found on the recording itself
    assert ents["/world/hits"].rows == len(rec.rollouts)
    final = write_view(rec, tmp_path / "final.rrd", animate="final", params=("g",))
    assert final.animated == len(rec.tasks)
    assert "/policy/lambda/task_000" not in read_rrd(final.path)
    assert RrdReader(out).blueprints(), "the default blueprint is stored in the file"


def test_same_recording_gives_the_same_content(rec, run_path, tmp_path):
    charts = solved_charts(rec)
    a = write_view(rec, tmp_path / "a.rrd", charts=charts, task=0)
    b = write_view(
        run_path, tmp_path / "b.rrd", charts=solved_charts(read_recording(run_path)), task=0
    )
    c = write_view(rec, tmp_path / "c.rrd", charts=charts, task=0, animate="none")
    assert rrd_digest(a.path) == rrd_digest(b.path)
    assert rrd_digest(a.path) != rrd_digest(c.path)


def test_interrupted_recording_shows_its_completed_tasks(run_path, rec, tmp_path):
    data = run_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    partial = read_recording(cut)
    assert not partial.complete and 0 < len(partial.tasks) < len(rec.tasks)
    with pytest.warns(ViewWarning, match="completed tasks"):
        summary = write_view(cut, tmp_path / "cut.rrd", animate="none")
    assert summary.tasks == len(partial.tasks)
    assert summary.rollouts == partial.tasks[-1].last_rollout + 1
    assert len(summary.warnings) == 1 and "\n" not in summary.warnings[0]
    assert read_rrd(summary.path)["/world/hits"].rows == summary.rollouts


def test_the_threshold_is_the_recorded_configs(run_path, tmp_path):
    """The drawn success threshold is the run's (read by `recorded_config`); a config this
    version cannot read shows the paper's threshold, with a one-line warning naming it."""
    wide = read_recording(run_path)
    assert "threshold = 0.05" in wide.run_info.config_toml
    wide.run_info.config_toml = wide.run_info.config_toml.replace(
        "threshold = 0.05", "threshold = 0.2"
    )
    summary = write_view(wide, tmp_path / "wide.rrd", animate="none")
    assert summary.warnings == []
    np.testing.assert_allclose(_scalars(summary.path, "/progress/threshold"), 0.2)
    bad = read_recording(run_path)
    bad.run_info.config_toml = "not a config ["
    with pytest.warns(ViewWarning, match="not valid TOML") as caught:
        summary = write_view(bad, tmp_path / "bad.rrd", animate="none")
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    np.testing.assert_allclose(
        _scalars(summary.path, "/progress/threshold"), dmc_dart.SUCCESS_RADIUS
    )


def test_unreadable_files_give_one_line_errors(run_path, tmp_path):
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(run_path.read_bytes()[:300])
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    for bad in (stub, text):
        with pytest.raises(RecordingError) as info:
            write_view(bad, tmp_path / "x.rrd")
        assert str(info.value) and "\n" not in str(info.value)
        assert isinstance(info.value, ValueError)
    with pytest.raises(FileNotFoundError):
        write_view(tmp_path / "missing.mcap", tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()


def test_bad_arguments_are_value_errors(rec, tmp_path):
    with pytest.raises(ValueError, match="task 99"):
        write_view(rec, tmp_path / "x.rrd", task=99)
    with pytest.raises(ValueError, match="unknown policy parameter"):
        write_view(rec, tmp_path / "x.rrd", params=("theta",))
    with pytest.raises(ValueError, match="animate"):
        write_view(rec, tmp_path / "x.rrd", animate="most")
    (tmp_path / "y.rrd").write_bytes(b"")
    with pytest.raises(FileExistsError):
        write_view(rec, tmp_path / "y.rrd", overwrite=False)
    light = read_recording(rec.path, load_trajectories=False)
    with pytest.raises(ValueError, match="trajectories"):
        write_view(light, tmp_path / "x.rrd")


# -- the viewer ---------------------------------------------------------------------------------


def _vulkan_driver() -> bool:
    dirs = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
    return any(glob.glob(os.path.join(d, "*.json")) for d in dirs)


@pytest.mark.integration
def test_headless_screenshot_shows_the_default_blueprint(full_view, tmp_path):
    try:
        rerun_executable()
    except FileNotFoundError:
        pytest.skip("the rerun viewer executable is not installed")
    if not _vulkan_driver() and shutil.which("nvidia-smi") is None:
        pytest.skip("no Vulkan driver: apt-get install mesa-vulkan-drivers to render on the CPU")
    from matplotlib.image import imread

    summary, _ = full_view
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        png = screenshot(summary.path, tmp_path / "view.png", size=(1024, 640), timeout=90)
    img = imread(png)[..., :3]
    assert img.shape[0] >= 640 and img.shape[1] >= 1024  # (HiDPI may double it)
    rgb = np.round(img * 255).astype(np.int64)
    colors = np.unique(rgb.reshape(-1, 3) // 8, axis=0)
    # A viewer that has not loaded the data yet shows ~70 distinct colours (dark frame, grey
    # text); the default blueprint with data has thousands (task colours, plots, arm).
    assert img.std() > 0.05 and len(colors) > 500, f"the screenshot looks blank ({len(colors)})"
    # The Throw view draws the arm in its own colour (205, 145, 85).
    near = np.all(np.abs(rgb - np.array([205, 145, 85])) <= 10, axis=-1).sum()
    assert near >= 200, f"the arm is not drawn ({near} pixels of its colour)"


@pytest.mark.integration
def test_serve_web_serves_on_loopback(full_view):
    try:
        rerun_executable()
    except FileNotFoundError:
        pytest.skip("the rerun viewer executable is not installed")
    web = serve_web(full_view[0].path)  # returns once the web viewer answers
    try:
        assert web.url.startswith(f"http://127.0.0.1:{web.web_port}/?url=")
        assert f"127.0.0.1%3A{web.grpc_port}" in web.url
        with urllib.request.urlopen(f"http://127.0.0.1:{web.web_port}/", timeout=5) as r:
            assert r.status == 200
        assert web.process.poll() is None
    finally:
        web.terminate()
    assert web.process.poll() is not None


def test_every_entity_is_documented(full_view):
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "RECORDING.md").read_text()
    documented = set(re.findall(r"`([a-z_./A-Z]+)`", doc))
    params = r"(lambda|g|w\d\d)"
    missing = []
    for path in full_view[1]:
        name = path.lstrip("/")
        name = re.sub(r"task_\d{3}", "task_KKK", name)
        name = re.sub(r"chart_\d+", "chart_C", name)
        name = re.sub(rf"^policy/{params}/", "policy/P/", name)
        name = re.sub(rf"^manifold/params/{params}", "manifold/params/P", name)
        name = re.sub(r"^(world|skill)/replay/", ".../replay/", name)
        if name not in documented:
            missing.append(name)
    assert not missing, f"entities missing from docs/RECORDING.md: {sorted(set(missing))}"


def test_active_selection_order_is_shown(tmp_path):
    from repro.core.config import load_config
    from repro.runs.run import run_experiment

    cfg = load_config(
        "smoke",
        ("experiment.selection=active", "experiment.n_tasks=4", "experiment.active_candidates=30"),
    )
    path = tmp_path / "active.mcap"
    run_experiment(cfg, 2, path)
    ents = read_rrd(write_view(path, tmp_path / "active.rrd", animate="none").path)
    assert ents["/world/selection_order"].static_rows == 1
    assert ents["/world/selection_order/path"].static_rows == 1
    uniform = tmp_path / "uniform.mcap"
    run_experiment(load_config("smoke", ("experiment.n_tasks=2",)), 2, uniform)
    assert "/world/selection_order" not in read_rrd(
        write_view(uniform, tmp_path / "u.rrd", animate="none").path
    )


# -- the analysis handed to the view ------------------------------------------------------------


def test_the_analysis_is_computed_once_and_handed_over(rec, run_path, skill_path, tmp_path):
    _, charts, sweep = analyze_run(rec, skill_path, sweep=SWEEP)
    solved = [k for k, t in enumerate(rec.tasks) if t.solved]
    assert charts.tasks.tolist() == solved
    assert charts.labels is not None and len(charts.labels) == len(solved)
    assert all(e is None or e.shape == (len(solved), 2) for e in charts.embeddings)
    assert sweep is not None and len(sweep.u) == len(sweep.joint_traj) == SWEEP
    assert sweep.hits.shape == sweep.targets.shape == (SWEEP, 2)
    np.testing.assert_allclose(sweep.distances, np.linalg.norm(sweep.hits - sweep.targets, axis=1))
    assert set(sweep.charts.tolist()) <= set(sweep.chart_map.values())
    # a path reads the recording; a skill file and no skill; no sweep
    read, charts_again, _ = analyze_run(run_path, None)
    assert len(read.rollouts) == len(rec.rollouts) and read.rollouts.trajectories_loaded
    np.testing.assert_array_equal(charts_again.labels, solved_charts(rec).labels)
    assert analyze_run(rec, skill_path, sweep=0)[2] is None
    with pytest.raises(ValueError, match="sweep"):
        analyze_run(rec, skill_path, sweep=-1)
    # without charts the view shows the solved tasks uncharted
    plain = write_view(rec, tmp_path / "plain.rrd", animate="none")
    assert plain.charts is None
    assert not [e for e in read_rrd(plain.path) if e.startswith("/manifold/isomap")]
    other = solved_charts(read_recording(run_path))
    other = type(other)(other.tasks[:-1], None, None, [], "fewer")
    with pytest.raises(ValueError, match="solved tasks"):
        write_view(rec, tmp_path / "x.rrd", charts=other)
