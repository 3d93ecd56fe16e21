"""Shared test set-up: physics only, no rendering back-end, and the inputs many tests read.

The session fixtures below are built once per test session, whatever the number of
pytest-xdist workers: the first worker that needs one builds it under a file lock in the
session's base temporary folder, the others wait and read it (`_built_once`). They are
read-only by contract: a test that changes one of their files copies it first (into its own
`tmp_path`).
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("MUJOCO_GL", "disable")

# Hypothesis: no deadline (a loaded host makes any example slow) and no example database (no
# .hypothesis folder in the checkout; a failure prints its example and the seed to rerun it).
settings.register_profile("repro", deadline=None, database=None, print_blob=True)
settings.load_profile("repro")

#: Fixtures whose tests are integration tests whatever else they do (whole studies, Ray).
INTEGRATION_FIXTURES = ("smoke_study", "demo_study", "process_sweep", "local_ray")
#: Fixtures whose users run on one xdist worker, a group per fixture: the local Ray instance (one
#: at a time), and the inputs built while their users wait: the demo study (a program of one
#: process), the smoke study (a pool of 2, but serial in parts: its driver, its report's last
#: figures) and a module's own `built_once` inputs (a group per module). Another worker waiting
#: for one of them to be built would leave a core idle; on one worker, the other runs other
#: tests meanwhile. (The shared sweep's users are few and its cells run on a pool of 2.)
GROUPED_FIXTURES = ("local_ray", "demo_study", "smoke_study", "built_once")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Marks `integration` every test that uses a fixture of `INTEGRATION_FIXTURES`, and puts
    the users of one of `GROUPED_FIXTURES` in one xdist group per fixture (per module for
    `built_once`).

    Then puts the modules that hold an integration test (the long tests) first, each module's
    tests still together and in their order: pytest-xdist hands the tests out in this order
    (after its groups), so the long tests start early and the short ones fill in at the end,
    rather than one worker starting a long test when the other has nothing left to run."""
    for item in items:
        names = getattr(item, "fixturenames", ())
        if any(name in names for name in INTEGRATION_FIXTURES):
            item.add_marker(pytest.mark.integration)
        grouped = [name for name in GROUPED_FIXTURES if name in names]
        if grouped:
            group = grouped[0]
            if group == "built_once":
                group += ":" + item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(group))
    heavy = {item.nodeid.split("::")[0] for item in items if item.get_closest_marker("integration")}
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in heavy)


@pytest.fixture(autouse=True)
def _no_thread_left_running():
    """Fails a test that leaves a thread of its own running (an engine never closed, say).
    While another thread runs, this process's worker pools are spawned, not forked
    (`repro.jobs.executors.worker_context`): every pool of the later tests on this xdist
    worker would import scikit-learn, MuJoCo and the study's code anew in each of its
    workers. The threads of wider fixtures (a module's Ray instance) are started before."""
    import threading

    before = set(threading.enumerate())
    yield
    left = [t for t in threading.enumerate() if t not in before]
    for thread in left:
        thread.join(timeout=2)  # one that is ending
    left = [t.name for t in left if t.is_alive()]
    assert not left, f"the test left these threads running: {left}"


@pytest.fixture(scope="session", autouse=True)
def _no_process_left_running(tmp_path_factory):
    """Fails the session (an error at its last test) when a process started on this worker's
    temporary files outlives it, after killing it: a `rerun --serve-web` orphaned by a failed
    test would keep a core busy after pytest exits, slowing every later run on the machine.
    Processes get 5 s to end first."""
    from tests import processes

    folder = tmp_path_factory.getbasetemp()
    yield
    left = processes.kill_left(lambda: processes.naming(folder), 5)
    assert not left, f"processes outlived the tests that started them (killed): {left}"


def _session_root(tmp_path_factory) -> Path:
    """The session's base temporary folder, one for all the xdist workers (each worker's own
    is a subfolder of it)."""
    root = tmp_path_factory.getbasetemp()
    return root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root


def _built_once(tmp_path_factory, name: str, build: Callable[[Path], object]):
    """`build(folder)`'s JSON result, computed once per session in ``<session tmp>/<name>``."""
    root = _session_root(tmp_path_factory)
    folder, done = root / name, root / f"{name}.json"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            folder.mkdir(exist_ok=True)
            done.write_text(json.dumps(build(folder)))
    return json.loads(done.read_text())


@pytest.fixture(scope="session")
def built_once(tmp_path_factory) -> Callable[[str, Callable[[Path], object]], object]:
    """`built_once(name, build)`: `build(folder)`'s JSON result, computed once per session for
    every xdist worker (`_built_once`), for a module's own read-only inputs."""
    return lambda name, build: _built_once(tmp_path_factory, name, build)


#: `repro run` settings of the shared smoke recording (seed 0): 6 tasks of the smoke config.
SMOKE_RUN = ("--config", "smoke", "--set", "experiment.n_tasks=6")


@pytest.fixture(scope="session")
def smoke_recording(tmp_path_factory) -> Path:
    """`repro run --config smoke --set experiment.n_tasks=6` (seed 0): a complete recording."""
    from click.testing import CliRunner

    from repro.cli import main

    def build(folder: Path) -> str:
        path = folder / "smoke.mcap"
        result = CliRunner().invoke(main, ["run", *SMOKE_RUN, "--out", str(path), "--quiet"])
        assert result.exit_code == 0, result.output
        return str(path)

    return Path(_built_once(tmp_path_factory, "smoke-recording", build))


@pytest.fixture(scope="session")
def smoke_skill(smoke_recording, tmp_path_factory) -> Path:
    """`repro fit` of `smoke_recording` (the paper's skill, and its compiled predictor)."""
    from click.testing import CliRunner

    from repro.cli import main

    def build(folder: Path) -> str:
        path = folder / "skill.skops"
        result = CliRunner().invoke(main, ["fit", str(smoke_recording), "--out", str(path)])
        assert result.exit_code == 0, result.output
        return str(path)

    return Path(_built_once(tmp_path_factory, "smoke-skill", build))


@pytest.fixture(scope="session")
def smoke_study(tmp_path_factory) -> dict:
    """`repro reproduce --config smoke --seeds 2` on the process pool (2 workers), with its
    report and figures: {"rec", "out", "metrics", "log", "config"} (the metrics as JSON
    gives them back)."""
    from repro.core.config import load_config
    from repro.present.report import report as write_report
    from repro.study import reproduce as rp

    def build(base: Path) -> dict:
        lines: list[str] = []
        options = rp.StudyOptions(
            out_dir=base / "report",
            recordings_dir=base / "recordings",
            seeds=2,
            workers=2,
            log=lines.append,
            command_line="test",
            report=write_report,
        )
        metrics = rp.reproduce(load_config("smoke"), options)
        return {
            "rec": str(options.recordings_dir),
            "out": str(options.out_dir),
            "metrics": metrics,
            "log": lines,
        }

    doc = _built_once(tmp_path_factory, "smoke-study", build)
    return {**doc, "rec": Path(doc["rec"]), "out": Path(doc["out"]), "config": load_config("smoke")}


#: `repro sweep` settings of the shared real sweep: the smoke config, 1 seed, sizes 2 and 4, 2
#: held-out tasks, the protocol's rule only (no chart structure of other rules: the smoke study
#: covers them), the paper's skill plain only, two cells.
SWEEP_SETS = (
    "reproduce.train_sizes=[2, 4]",
    "reproduce.n_test_tasks=2",
    "reproduce.structure_rules=[]",
    'reproduce.methods=["paper"]',
    "reproduce.compare_selection=false",
)
SWEEP_GRID = "power.sigma_w=2,5"


@pytest.fixture(scope="session")
def process_sweep(tmp_path_factory) -> dict:
    """`repro sweep --config smoke` of `SWEEP_SETS` over `SWEEP_GRID` on the process pool (2
    workers): {"out", "sets", "grid"}. Its cells are the reference of tests/test_sweep.py and
    of the Ray cluster's sweep that loses a node (tests/test_ray_cluster.py). A session fixture,
    so that a test that also starts Ray builds it first: a pool started while Ray runs in this
    process spawns its workers instead of forking them."""
    from click.testing import CliRunner

    from repro.cli import main

    def build(base: Path) -> str:
        out = base / "out"
        args = ["sweep", "--config", "smoke", "--grid", SWEEP_GRID, "--seeds", "1"]
        args += [x for s in SWEEP_SETS for x in ("--set", s)]
        args += ["--out", str(out), "--executor", "process", "--workers", "2"]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, result.output
        return str(out)

    out = Path(_built_once(tmp_path_factory, "process-sweep", build))
    return {"out": out, "sets": list(SWEEP_SETS), "grid": SWEEP_GRID}


#: `repro reproduce` arguments of the demo study: the smoke config, 1 seed, sizes 2 and 4, 2
#: held-out tasks, the paper's skill (plain and with reuse) and the protocol's rule only; the
#: jobs in the command's own process (one worker), where the extras are blocked.
DEMO_ARGS = (
    *("reproduce", "--config", "smoke", "--seeds", "1", "--workers", "1"),
    *("--set", "reproduce.train_sizes=[2, 4]", "--set", "reproduce.n_test_tasks=2"),
    *("--set", 'reproduce.methods=["paper", "paper_reuse"]'),
    *("--set", "reproduce.compare_selection=false", "--set", "reproduce.structure_rules=[]"),
)


@pytest.fixture(scope="session")
def demo_study(tmp_path_factory) -> dict:
    """A small `repro reproduce` (`DEMO_ARGS`) as a user runs it on the runtime install alone:
    a process of its own, started from the repository root, the extras' modules unimportable
    (tests/blocked_extras.py), stderr not a terminal. Its report folder has a stand-in reach
    report beside it (``<base>/reach/REPORT.md``), which the report links to.
    {"base", "out", "rec", "returncode", "stderr"}."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]

    def build(base: Path) -> dict:
        (base / "reach").mkdir()
        (base / "reach" / "REPORT.md").write_text("# reach\n")
        out, rec = base / "report", base / "rec"
        script = root / "tests" / "blocked_extras.py"
        args = [*DEMO_ARGS, "--out", str(out), "--recordings", str(rec)]
        env = {**os.environ, "MUJOCO_GL": "disable", "PYTHONPATH": str(root)}
        done = subprocess.run(
            [sys.executable, str(script), *args],
            cwd=root,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        return {
            "base": str(base),
            "out": str(out),
            "rec": str(rec),
            "returncode": done.returncode,
            "stderr": done.stderr,
        }

    doc = _built_once(tmp_path_factory, "demo-study", build)
    return {**doc, **{k: Path(doc[k]) for k in ("base", "out", "rec")}}


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance of 2 CPUs, started by `RayExecutor.start` where a dead cluster's
    address is still on file: the executor that started it, for one module (its users are in
    one xdist group). It allows one retry, not `RayExecutor.MAX_RETRIES`: each try of a job
    whose worker dies starts a worker. In a Ray temp folder of its own (``RAY_TMPDIR``), so
    that the stale ``ray_current_cluster`` file it holds disturbs no other user of /tmp/ray.

    Module-scoped, not session-scoped: while Ray runs, this process holds Ray's threads, and a
    process pool started then spawns its workers (`repro.jobs.executors.worker_context`)
    instead of forking them; after `ray.shutdown` the next module's pools fork again."""
    import shutil
    import tempfile

    pytest.importorskip("ray")
    from repro.jobs.executors import RayExecutor

    # short: Ray's socket paths live under it (a Unix socket path has at most 107 bytes)
    temp = tempfile.mkdtemp(prefix="rl", dir="/tmp")
    Path(temp, "ray").mkdir()
    Path(temp, "ray", "ray_current_cluster").write_text("127.0.0.1:6399\n")  # nobody listens
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAY_TMPDIR", temp)
        executor = RayExecutor(workers=2)
        executor.MAX_RETRIES = 1
        try:
            executor.start()
            yield executor
        finally:
            executor.shutdown()
            shutil.rmtree(temp, ignore_errors=True)
