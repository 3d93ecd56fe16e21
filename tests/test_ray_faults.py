"""Ray: a local instance ignores a dead session's address file, listens on the loopback
interface only, and a job whose worker dies is retried before it fails the run.

One local instance for the module, in a Ray temp folder of its own (``RAY_TMPDIR``): the
stale ``ray_current_cluster`` file it holds does not disturb other users of /tmp/ray. In the
xdist group of tests/test_ray.py's instance, so that one local instance runs at a time.
(Losing a node of a cluster: tests/test_ray_cluster.py.)
"""

import operator
import os
import shutil
import tempfile
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")

from repro.jobs.executors import Job, JobFailed, RayExecutor  # noqa: E402
from tests import ray_sockets  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("local_ray")]


@pytest.fixture(scope="module")
def stale_ray():
    """A RayExecutor started (1 CPU) where a dead cluster's address is still on file; its jobs
    have two tries, not `RayExecutor.MAX_RETRIES` + 1 (each try of a job whose worker dies
    starts a worker)."""
    saved = os.environ.get("RAY_TMPDIR")
    # short: Ray's socket paths live under it (a Unix socket path has at most 107 bytes)
    temp = tempfile.mkdtemp(prefix="rf", dir="/tmp")
    Path(temp, "ray").mkdir()
    Path(temp, "ray", "ray_current_cluster").write_text("127.0.0.1:6399\n")  # nobody listens
    os.environ["RAY_TMPDIR"] = temp
    executor = RayExecutor(workers=1)
    executor.MAX_RETRIES = 1
    try:
        assert not ray.is_initialized()
        executor.start()
        yield executor
    finally:
        executor.shutdown()
        shutil.rmtree(temp, ignore_errors=True)
        if saved is None:
            os.environ.pop("RAY_TMPDIR", None)
        else:
            os.environ["RAY_TMPDIR"] = saved


def test_a_local_instance_starts_despite_a_dead_sessions_address(stale_ray):
    # start() ran its warm-up task on the new instance, whose one node is this machine's loopback
    assert stale_ray.workers == 1 and ray.is_initialized()
    assert [n["NodeManagerAddress"] for n in ray.nodes() if n["Alive"]] == ["127.0.0.1"]


def test_a_local_instance_listens_on_loopback_only(stale_ray):
    sockets = ray_sockets.of_this_process()
    names = {name for name, _, _ in sockets}
    assert {"gcs_server", "raylet"} <= names, sockets  # the instance's processes were found
    exposed = sorted(s for s in sockets if not ray_sockets.is_loopback(s[1]))
    assert exposed == [], exposed


def test_a_job_whose_worker_dies_is_retried_then_fails_in_one_line(stale_ray, tmp_path):
    job = Job("j", "cell 000, seed 0, test", "test", operator.add, (1, 2), str(tmp_path))
    os.environ["REPRO_FAULT"] = "j:exit"
    try:
        with pytest.raises(JobFailed) as failed:
            stale_ray.run([job], lambda *_: None)
    finally:
        del os.environ["REPRO_FAULT"]
    message = str(failed.value)
    tries = stale_ray.MAX_RETRIES + 1
    assert tries == 2
    assert message.startswith("cell 000, seed 0, test failed: its worker process died")
    assert f"on the last of its {tries} tries" in message and "\n" not in message
