"""A sweep on a Ray cluster of two nodes on this machine survives losing its worker node.

`ray.cluster_utils.Cluster` starts a head and a worker node, each its own raylet, both on
127.0.0.1, and this process connects to it as the driver (`repro.jobs.executors.RayExecutor`
with the head's address); `remove_node(node, allow_graceful=False)` kills every process of a
node at once, as a preempted machine or an OOM-killed raylet would go. Ray runs the jobs that
were on it again (`RayExecutor.MAX_RETRIES`), on the nodes left: the sweep's results equal those
of the same sweep undisturbed on the process pool. A job whose node is lost on every try fails
the sweep with one line.

The tests share one cluster (`cluster`: a head without CPUs, in a Ray temp folder of its own,
shut down after the module whatever happens); a test uses the worker node of one CPU it finds
(`worker`) or removes it, and adds, kills and replaces nodes as it needs. Each test, the
cluster's start and its shutdown take at most `LIMIT_S` seconds (a SIGALRM ends one that hangs).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import signal
import tempfile
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

ray = pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")
cluster_utils = pytest.importorskip("ray.cluster_utils")

from repro.cli import main  # noqa: E402
from repro.jobs.executors import LOCAL_HOST, RayExecutor  # noqa: E402
from repro.study.options import StudyOptions  # noqa: E402
from repro.study.sweep import run_sweep  # noqa: E402
from tests import ray_sockets, sweep_stubs  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("ray_cluster")]

LIMIT_S = 150
"""Longest a test of this module may take (cluster start and shutdown included)."""

# a small real sweep: one cell of one seed (the settings of `process_sweep`'s first cell)
GRID = {"power.sigma_w": ["2"]}

HEALTH_CHECKS = {"health_check_period_ms": 1000, "health_check_failure_threshold": 2}
"""How often the head checks that a node lives: a killed node fails each check at once, and is
declared dead after 2 checks in a row (2 s here, 15 s with Ray's defaults, a period of 3 s and
5 checks; the tasks whose leases it held wait until then). A live node fails a check only when
it does not answer within Ray's timeout, 10 s: a loaded machine does not lose its head."""


@contextlib.contextmanager
def _at_most(seconds: int, what: str):
    """Raises `TimeoutError` (a SIGALRM) in the block once it has run for `seconds`."""

    def too_long(signum, frame):
        raise TimeoutError(f"{what} ran for over {seconds} s")

    previous = signal.signal(signal.SIGALRM, too_long)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def cluster():
    """A `Cluster` of a head without CPUs whose nodes listen on 127.0.0.1 (Ray puts a node
    whose IP is the loopback address on the machine's network address unless clusters are
    disabled, as on macOS: the nodes inherit the setting), shut down after the module.

    Every node inherits REPRO_STUB_PAUSE=60 too: each stub job sleeps a minute
    (tests/sweep_stubs.py; only the every-try test runs stubs, the real sweep's jobs do not
    read it), so that a test of stubs can use the worker node an earlier test left."""
    temp = tempfile.mkdtemp(prefix="rc", dir="/tmp")  # short: Ray's socket paths live under it
    nodes = None
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAY_TMPDIR", temp)
        mp.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        mp.setattr(ray._private.ray_constants, "ENABLE_RAY_CLUSTER", False)
        mp.setenv("REPRO_STUB_PAUSE", "60")
        assert not ray.is_initialized()
        try:
            with _at_most(LIMIT_S, "the cluster's start"):
                # no token: the nodes and their ports are on the loopback interface only
                nodes = cluster_utils.Cluster(enable_token_auth=False)
                _add_node(nodes, 0)
            yield nodes
        finally:
            with _at_most(LIMIT_S, "the cluster's shutdown"):
                try:
                    ray.shutdown()
                    if nodes is not None:
                        nodes.shutdown()
                finally:
                    shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture(autouse=True)
def limited(cluster):
    """Each test: SIGALRM ends it after `LIMIT_S` seconds; the driver disconnects after it."""
    with _at_most(LIMIT_S, "a cluster test"):
        try:
            yield
        finally:
            ray.shutdown()


@pytest.fixture
def worker(cluster, limited):
    """The cluster's one worker node of one CPU when the test starts (started if the last test
    left none); the test may kill it."""
    live = list(cluster.worker_nodes)
    assert len(live) <= 1, live
    return live[0] if live else _add_node(cluster, 1)


def _add_node(cluster, cpus: int):
    """A node of `cpus` CPUs on 127.0.0.1: the head if there is none yet (no dashboard)."""
    head = {"include_dashboard": False, "_system_config": HEALTH_CHECKS}
    extra = head if cluster.head_node is None else {}
    return cluster.add_node(num_cpus=cpus, node_ip_address=LOCAL_HOST, **extra)


def _running_a_job(node) -> bool:
    """Whether a worker process of `node` runs a job (Ray names it after the task's function)."""
    raylet = node.all_processes[ray._private.ray_constants.PROCESS_TYPE_RAYLET][0].process
    try:
        workers = psutil.Process(raylet.pid).children(recursive=True)
    except psutil.Error:
        return False
    for worker in workers:
        try:
            if worker.cmdline()[:1] and worker.cmdline()[0].startswith("ray::_ray_execute"):
                return True
        except psutil.Error:
            pass
    return False


def _wait_for(condition, stop: threading.Event, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if stop.is_set() or time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _finished_jobs(out: Path) -> int:
    """Jobs listed in the journals of the cells of the sweep in `out` (a header line each)."""
    lines = 0
    for journal in out.glob("*/.jobs.jsonl"):
        lines += max(0, len(journal.read_text().splitlines()) - 1)
    return lines


def _without_timings(doc):
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if k != "elapsed_s"}
    if isinstance(doc, list):
        return [_without_timings(v) for v in doc]
    return doc


def _sweep(out: Path, address: str, sets: list[str]) -> dict:
    t0 = time.perf_counter()
    options = StudyOptions(
        out_dir=out,
        seeds=1,
        workers=None,
        address=address,
        executor="ray",
        log=lambda line: print(f"{time.perf_counter() - t0:6.1f} s {line}", flush=True),
    )
    return run_sweep(options, base="smoke", grid=GRID, sets=sets)


def _results(out: Path) -> dict:
    """sweep.json and every cell's metrics.json, timings aside."""
    files = {"sweep.json": json.loads((out / "sweep.json").read_text())}
    for metrics in sorted(out.glob("*/metrics.json")):
        files[str(metrics.relative_to(out))] = json.loads(metrics.read_text())
    return _without_timings(files)


def test_a_sweep_whose_worker_node_is_lost_finishes_with_the_same_results(
    process_sweep, cluster, worker, tmp_path, record_property
):
    """The reference is the same sweep on the process pool (`process_sweep` of
    tests/conftest.py, whose first cell has these settings; a session fixture, built before the
    cluster's nodes start): the cell's metrics.json, and its entry in sweep.json, equal the
    reference's, timings aside."""
    assert process_sweep["grid"].startswith("power.sigma_w=2,")  # its first cell is GRID's
    keeper, worker = worker, _add_node(cluster, 1)  # two nodes of one CPU: worker will be lost
    nodes = [cluster.head_node, keeper, worker]
    assert [node.node_ip_address for node in nodes] == [LOCAL_HOST] * 3
    sockets = ray_sockets.of_this_process()
    assert {"gcs_server", "raylet"} <= {name for name, _, _ in sockets}, sockets
    assert sorted(s for s in sockets if not ray_sockets.is_loopback(s[1])) == []

    lost = tmp_path / "lost"
    stop, killed = threading.Event(), []

    def kill_the_worker_node():
        # once a job has finished and another runs on the worker node
        busy = lambda: _finished_jobs(lost) >= 2 and _running_a_job(worker)  # noqa: E731
        if _wait_for(busy, stop, LIMIT_S):
            cluster.remove_node(worker, allow_graceful=False)
            killed.append(time.perf_counter())

    killer = threading.Thread(target=kill_the_worker_node, daemon=True)
    t1 = time.perf_counter()
    killer.start()
    try:
        _sweep(lost, cluster.address, process_sweep["sets"])
    finally:
        stop.set()
        killer.join(timeout=30)
        if not killed:  # the next test starts with one worker node
            cluster.remove_node(worker)
    end = time.perf_counter()
    assert killed, "the worker node never ran a job after the first ones finished"
    cell = "000-sigma_w=2"
    got = _results(lost)
    assert sorted(got) == [f"{cell}/metrics.json", "sweep.json"]
    reference = _without_timings(
        json.loads((process_sweep["out"] / cell / "metrics.json").read_text())
    )
    assert got[f"{cell}/metrics.json"] == reference
    assert [c["dir"] for c in got["sweep.json"]["cells"]] == [cell]
    assert got["sweep.json"]["cells"][0]["metrics"] == reference
    recovery = (
        f"worker node lost {killed[0] - t1:.1f} s into the sweep, which finished "
        f"{end - killed[0]:.1f} s later; {end - t1:.1f} s in all"
    )
    record_property("recovery", recovery)
    print(f"\nrecovery: {recovery}")


def test_a_job_whose_node_is_lost_on_every_try_fails_the_sweep_in_one_line(
    cluster, worker, tmp_path, monkeypatch
):
    """The head without CPUs and one worker node, killed as soon as the sweep's first job (a
    stub that sleeps: `cluster`) runs on it and replaced by a new one, until the job's tries
    run out. The sweep's driver runs in a thread: Ray starts a node from the main thread only.
    Two tries rather than `RayExecutor.MAX_RETRIES` + 1: each costs a node's start."""
    sweep_stubs.install(monkeypatch.setattr)
    monkeypatch.setattr(RayExecutor, "MAX_RETRIES", 1)
    node = worker
    out = tmp_path / "out"
    args = ["sweep", "--config", "smoke", "--grid", "power.sigma_w=2", "--seeds", "1"]
    args += ["--out", str(out), "--executor", "ray", "--address", cluster.address]
    ended, results = threading.Event(), []

    def sweep():
        try:
            results.append(CliRunner().invoke(main, args))
        finally:
            ended.set()

    driver = threading.Thread(target=sweep, daemon=True)
    driver.start()
    tries, kills = RayExecutor.MAX_RETRIES + 1, 0
    while kills < tries and _wait_for(lambda n=node: _running_a_job(n), ended, LIMIT_S):
        cluster.remove_node(node, allow_graceful=False)
        kills += 1
        if kills < tries:
            node = _add_node(cluster, 1)
    driver.join(timeout=LIMIT_S)
    assert results, "the sweep did not end"
    result = results[0]
    assert kills == tries, result.output
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.output
    line = errors[0]
    assert "cell 000 (power.sigma_w=2), seed 0, train failed: its node was lost" in line, line
    assert f"on the last of its {tries} tries" in line and "--resume" in line, line
