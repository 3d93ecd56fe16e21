"""Where the jobs of a study run: in this process, on a local process pool, or on Ray.

A study (`repro reproduce`, and every cell of `repro sweep`) is a list of `Job`: a module-level
function, its arguments, the files it reads (outputs of the jobs it needs) and the files it
writes, all named relative to one folder (`Job.folder`, a cell's recordings folder on the
driver). An `Executor` runs such a list respecting the dependencies and hands every finished
job's `JobResult` to a callback in the driver, as the jobs finish. The study code is the same
whatever the executor; only where the job's files live differs. The executors know nothing of
what the jobs compute: each worker first runs the `Executor.warm_up` its caller hands in
(`make_executor`; the study's builds the per-process simulator), then the jobs it is given.
The three executors:

``inline``
    Every job in this process, in list order (which is a topological order). Files are
    written straight into `Job.folder`.
``process``
    A pool of worker processes on this machine, fed the jobs whose inputs exist, in list
    order, follow-ups first, one job per idle worker. The workers write straight into
    `Job.folder` (one machine, one disk). On Linux they are forked from the driver when it
    runs no other thread and its OpenMP runtime has one (`worker_context`), and each dies with
    the driver (`worker_pool`): they start with the study's code already imported, where a
    "spawn" worker would import scikit-learn, SciPy and MuJoCo anew.
``ray``
    Every job is a Ray task (`ray.remote`, one CPU each), on any node of the cluster. The
    driver submits them all at once, in list order, each task given the ObjectRefs of the
    results of the jobs it needs: Ray starts a task once its inputs exist, on a node with a free
    CPU (near its inputs where it can). A follow-up is submitted when the callback returns it,
    as a task of its own function, which Ray queues apart from the study's tasks rather than
    behind them. A worker never touches the driver's disk: it writes its input files into a
    temporary folder of its own node, runs the job there, and returns the files it wrote as
    bytes in its result; the driver writes them into `Job.folder`, atomically, as each task
    finishes. The input files come from the results of the tasks it needs (Ray moves them
    through its object store) or, for a job finished in an earlier run and for a follow-up, from
    the driver's disk. Nothing assumes a file system shared by the nodes. The cost is moving
    each recording twice (worker to object store, object store to the driver and to the tasks
    that read it), a few MB a job.

A job that raises, or whose worker process dies (on Ray: on every try), stops the run: `run`
raises `JobFailed` naming the job (its label names the cell and the seed), and no job starts
after that. It never waits for a job that cannot finish. On Ray, a job whose worker process or
node dies is run again, up to `RayExecutor.MAX_RETRIES` times (Ray's retries of system
failures; a lost result that a task still needs is made again the same way, by running its job
again), and the line of one that dies on its last try says whether its worker or its node was
lost; a task that no live node can take (every node with CPUs lost) waits for a node to join,
as Ray does. The process pool cancels the jobs it has not started; the jobs still running end
with the pool's shutdown. On Ray nothing is cancelled (see `RayExecutor.run`): every task asks
the run's gate before its job starts, and a failure closes the gate (a job that raises closes
it itself, before its worker takes another task), so the tasks still queued end without
starting their jobs, and the jobs running end on their own, their results unread, or when the
local Ray instance is shut down; a driver's exit ends its tasks on a cluster.

For tests, ``REPRO_FAULT=<glob>[:raise|:exit]`` in the driver's environment makes every job
whose key matches the glob raise (or its worker process exit at once) instead of running.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fnmatch
import heapq
import os
import queue
import shutil
import socket
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from repro.core.safeio import atomic_output, init_worker, stop_workers

__all__ = [
    "EXECUTORS",
    "FileRef",
    "Job",
    "JobResult",
    "JobFailed",
    "Executor",
    "InlineExecutor",
    "ProcessExecutor",
    "RayExecutor",
    "make_executor",
    "no_warm_up",
    "worker_context",
    "worker_pool",
    "RAY_MISSING",
]

EXECUTORS = ("ray", "process", "inline")
LOCAL_HOST = "127.0.0.1"
"""The address a local Ray instance listens on (its node IP: every port it opens)."""
RAY_MISSING = (
    "the ray executor needs Ray: pip install 'repro[ray]' (or pip install ray), "
    "or pass --executor process"
)


@dataclasses.dataclass(frozen=True)
class FileRef:
    """A file of the job's folder, as an argument: the executor turns it into a path."""

    name: str


@dataclasses.dataclass(frozen=True)
class Job:
    """One unit of work of a study.

    `key` is unique within one `Executor.run`; `label` is what a failure message names (cell,
    seed, stage). `inputs` are file names written by the jobs in `needs` (keys); `outputs` the
    file names this job writes; both are relative to `folder`.
    """

    key: str
    label: str
    stage: str
    fn: Callable[..., Any]
    args: tuple
    folder: str
    needs: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    fault: str | None = None


@dataclasses.dataclass
class JobResult:
    """What a job returned, when it ran (worker clock, s since the epoch) and the files it wrote
    (bytes, only when they had to travel: the ray executor)."""

    value: Any
    start: float
    end: float
    host: str
    files: dict[str, bytes] = dataclasses.field(default_factory=dict)


class JobFailed(ValueError):
    """A job raised or its worker died; the message is one line naming the job."""

    def __init__(self, job: Job, reason: str) -> None:
        super().__init__(f"{job.label} failed: {reason}")
        self.job = job
        self.reason = reason


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    name = type(exc).__name__
    return text if text.startswith(name) else f"{name}: {text}"


def _with_fault(job: Job) -> Job:
    spec = os.environ.get("REPRO_FAULT", "")
    if not spec:
        return job
    pattern, _, mode = spec.partition(":")
    if fnmatch.fnmatchcase(job.key, pattern):
        return dataclasses.replace(job, fault=mode or "raise")
    return job


def _follow_ups(returned, seen: set[str]) -> list[Job]:
    """The jobs an `on_done` callback returned (None: none), checked and named uniquely."""
    more = [_with_fault(j) for j in (returned or ())]
    for job in more:
        if job.key in seen:
            raise ValueError(f"two jobs named {job.key}")
        seen.add(job.key)
    return more


def _execute(job: Job, workdir: str, files_in: dict[str, bytes] | None, ship: bool) -> JobResult:
    """Runs one job in `workdir` (worker side): writes its input files there first when they
    are given, and returns its output files as bytes when `ship`."""
    if files_in:
        for name in job.inputs:
            Path(workdir, name).write_bytes(files_in[name])
    if job.fault == "exit":
        os._exit(17)
    if job.fault:
        raise RuntimeError(f"fault injected by REPRO_FAULT into {job.key}")
    args = tuple(str(Path(workdir, a.name)) if isinstance(a, FileRef) else a for a in job.args)
    start = time.time()
    value = job.fn(*args)
    end = time.time()
    files = {name: Path(workdir, name).read_bytes() for name in job.outputs} if ship else {}
    return JobResult(value, start, end, socket.gethostname(), files)


def _execute_here(job: Job) -> JobResult:
    """A job in its own folder (one machine: the workers share the driver's disk)."""
    return _execute(job, job.folder, None, ship=False)


class Executor:
    """Runs jobs with their dependencies; see the module docstring."""

    name = ""
    workers = 1

    warm_up: Callable[[], float] | None = None
    """What each worker runs once when it starts, before any job (`make_executor`'s
    ``warm_up``: the caller's, e.g. building the per-process state its jobs share), returning
    the CPU s it spent; a module-level function, so that every kind of worker can run it. None:
    nothing (`no_warm_up`)."""

    startup_cpu = 0.0
    """CPU s that starting the workers cost them (set by `__enter__`)."""

    def __enter__(self) -> Executor:
        self.startup_cpu = self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown(interrupted=exc[0] is not None and issubclass(exc[0], KeyboardInterrupt))

    def start(self) -> float:
        """Starts the workers and runs `warm_up` in each; returns the CPU s spent."""
        return 0.0

    def shutdown(self, interrupted: bool = False) -> None:
        """Stops the workers (all of them, at once, when `interrupted`)."""

    def run(
        self,
        jobs: Sequence[Job],
        on_done: Callable[[Job, JobResult], Sequence[Job] | None],
        done: Sequence[Job] = (),
    ) -> None:
        """Runs `jobs` (each after the jobs it needs) and calls `on_done` in this process as
        each finishes, with its files already in `Job.folder`. `done`: jobs finished earlier
        (their files are in their folders) that `jobs` may need. `on_done` may return more
        jobs (follow-ups: a sweep's cell report once its last job is in), whose needs have all
        finished; they run before the jobs not started yet. An input that no needed job writes
        is a file already in the job's folder on the driver. Raises `JobFailed`."""
        raise NotImplementedError

    @staticmethod
    def _check(jobs: Sequence[Job], done: Sequence[Job] = ()) -> list[Job]:
        keys: set[str] = {j.key for j in done}
        for job in jobs:
            if job.key in keys:
                raise ValueError(f"two jobs named {job.key}")
            missing = [k for k in job.needs if k not in keys]
            if missing:
                raise ValueError(f"{job.key} needs {missing[0]}, which does not come before it")
            keys.add(job.key)
        return [_with_fault(j) for j in jobs]


def no_warm_up() -> float:
    """The warm-up of an executor given none: nothing to do, no CPU spent."""
    return 0.0


def worker_context():
    """The multiprocessing context of local worker pools: "fork" on Linux when forking is
    safe, else "spawn". Safe: this process runs no Python thread but its main one (so no lock
    of theirs can be held at the fork) and its OpenMP runtimes are limited to one thread
    (importing `repro.skill.charts` does that; GNU OpenMP deadlocks in a child forked after
    it ran a team of threads). OpenBLAS's threads are fork-safe (it re-creates them in the
    child).

    A forked worker starts with everything the driver has imported (scikit-learn, SciPy,
    MuJoCo, the study's code), where a spawned one imports them anew. It
    inherits no job state that matters: the jobs' results depend on their arguments only
    (tests/test_executors.py compares a forked pool's results with inline ones)."""
    import multiprocessing
    import sys
    import threading

    if sys.platform == "linux" and threading.active_count() == 1 and _openmp_single_threaded():
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def worker_pool(workers: int):
    """A `concurrent.futures.ProcessPoolExecutor` of `workers` local processes, as every pool of
    repro is made: forked where that is safe (`worker_context`), each worker ignoring Ctrl-C
    (the parent stops them), with SIGTERM's default action, and dying with its parent
    (`repro.core.safeio.init_worker`)."""
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(
        workers, mp_context=worker_context(), initializer=init_worker, initargs=(os.getpid(),)
    )


def _openmp_single_threaded() -> bool:
    from threadpoolctl import threadpool_info

    return all(i["num_threads"] == 1 for i in threadpool_info() if i["user_api"] == "openmp")


class _Ready:
    """The jobs of one `run` whose needs have all finished, in the order they start:
    follow-ups first, in the order they came, then the list's order (the process pool's
    order; Ray orders its tasks itself)."""

    def __init__(self, order: Sequence[Job], done: Sequence[Job]) -> None:
        self._order = list(order)
        finished = {j.key for j in done}
        self._missing = [{k for k in j.needs if k not in finished} for j in self._order]
        self._dependents: dict[str, list[int]] = {}
        for i, missing in enumerate(self._missing):
            for k in missing:
                self._dependents.setdefault(k, []).append(i)
        # a heap of (0 for a follow-up else 1, list position)
        self._heap = [(1, i) for i, missing in enumerate(self._missing) if not missing]
        heapq.heapify(self._heap)

    def __bool__(self) -> bool:
        return bool(self._heap)

    def pop(self) -> Job:
        """The next job to start (there must be one)."""
        return self._order[heapq.heappop(self._heap)[1]]

    def finished(self, key: str) -> None:
        """Job `key` finished: the jobs waiting for it alone become ready."""
        for i in self._dependents.pop(key, ()):
            self._missing[i].discard(key)
            if not self._missing[i]:
                heapq.heappush(self._heap, (1, i))

    def follow_up(self, job: Job) -> None:
        """A follow-up (its needs have finished): it starts before every job not started."""
        self._order.append(job)
        self._missing.append(set())
        heapq.heappush(self._heap, (0, len(self._order) - 1))


class InlineExecutor(Executor):
    """Every job in this process, one after the other."""

    name = "inline"

    def run(self, jobs, on_done, done=()):
        stack = list(reversed(self._check(jobs, done)))  # follow-ups go on top
        seen = {j.key for j in done} | {j.key for j in stack}
        while stack:
            job = stack.pop()
            if job.fault == "exit":
                raise JobFailed(job, "its worker process died (REPRO_FAULT)")
            try:
                result = _execute_here(job)
            except Exception as exc:
                raise JobFailed(job, _reason(exc)) from exc
            more = _follow_ups(on_done(job, result), seen)
            stack.extend(reversed(more))


class ProcessExecutor(Executor):
    """A pool of `workers` processes on this machine, forked where safe, else spawned
    (`worker_context`)."""

    name = "process"

    def __init__(self, workers: int = 2) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self._pool: Any = None

    def start(self) -> float:
        if self._pool is not None:
            raise RuntimeError("the process pool is already started")
        self._pool = worker_pool(self.workers)
        warm = self.warm_up or no_warm_up
        return sum(f.result() for f in [self._pool.submit(warm) for _ in range(self.workers)])

    def shutdown(self, interrupted=False):
        if self._pool is None:
            return
        if interrupted:
            stop_workers(self._pool)  # Ctrl-C: the workers ignore it, the parent stops them
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None

    def run(self, jobs, on_done, done=()):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        order = self._check(jobs, done)
        seen = {j.key for j in done} | {j.key for j in order}
        ready = _Ready(order, done)
        running: dict[Any, Job] = {}

        def submit_ready() -> None:
            while ready and len(running) < self.workers:
                job = ready.pop()
                running[self._pool.submit(_execute_here, job)] = job

        try:
            submit_ready()
            while running:
                finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                results = []
                for future in finished:
                    job = running.pop(future)
                    try:
                        results.append((job, future.result()))
                    except BrokenProcessPool:
                        raise JobFailed(job, "a worker process died") from None
                    except Exception as exc:
                        raise JobFailed(job, _reason(exc)) from exc
                    ready.finished(job.key)
                # the callbacks first: the follow-ups they return go ahead of the jobs ready
                for job, result in results:
                    for follow in _follow_ups(on_done(job, result), seen):
                        ready.follow_up(follow)
                submit_ready()
        finally:
            for future in running:
                future.cancel()


class _Gate:
    """What every Ray task asks before its job starts (an actor on the driver's node, see
    `RayExecutor.run`): whether the run it belongs to is still on, i.e. no job of it failed."""

    def __init__(self) -> None:
        self._closed: set[int] = set()

    def is_open(self, run: int) -> bool:
        return run not in self._closed

    def close(self, run: int) -> None:
        self._closed.add(run)


def _ray_execute(job: Job, gate: Any, run: int, *needed: JobResult) -> JobResult | None:
    """The Ray task: a job in a temporary folder of the worker's node (see the module doc), or
    None, its job not started, once the run it belongs to has failed (`gate`). A job that
    raises closes the gate itself, before its worker is free to take another task."""
    import ray

    if not ray.get(gate.is_open.remote(run)):
        return None
    files_in: dict[str, bytes] = {}
    for r in needed:
        files_in.update(r.files)
    workdir = tempfile.mkdtemp(prefix="repro-job-")
    try:
        return _execute(job, workdir, files_in, ship=True)
    except Exception:
        with contextlib.suppress(Exception):  # the driver closes it too, once it has the error
            ray.get(gate.close.remote(run), timeout=30)
        raise
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def _ray_follow_up(job: Job, gate: Any, run: int, *needed: JobResult) -> JobResult | None:
    """`_ray_execute` under another name: a follow-up is a task of its own function, so Ray
    queues it apart from the study's tasks (its own scheduling class) instead of behind them."""
    return _ray_execute(job, gate, run, *needed)


def _shipped(job: Job, names: Sequence[str]) -> JobResult:
    """Files of `job`'s folder on the driver's disk, as a result a Ray task can read."""
    return JobResult(None, 0.0, 0.0, "", {n: Path(job.folder, n).read_bytes() for n in names})


@contextlib.contextmanager
def _loopback_only(ray: Any, local: bool) -> Iterator[None]:
    """While a ``local`` Ray instance starts, or this driver connects to a cluster at a loopback
    address (one machine's nodes, as in tests/test_ray_cluster.py): the node IP is the loopback
    address, so that every port of a local instance listens on 127.0.0.1 only and the driver
    looks for its nodes there. Ray turns a node IP or an address of 127.0.0.1 into the machine's
    network address unless clusters are disabled, as Ray does on macOS and Windows
    (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, read by this process's Ray at import and by the
    instance's processes, which inherit it)."""
    if not local:
        yield
        return
    constants = ray._private.ray_constants
    saved = os.environ.get(_RAY_CLUSTERS), constants.ENABLE_RAY_CLUSTER
    os.environ[_RAY_CLUSTERS] = "0"
    constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        if saved[0] is None:
            os.environ.pop(_RAY_CLUSTERS, None)
        else:
            os.environ[_RAY_CLUSTERS] = saved[0]
        constants.ENABLE_RAY_CLUSTER = saved[1]


_RAY_CLUSTERS = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def _on_loopback(address: str) -> bool:
    """Whether a cluster address ("host:port") names this machine's loopback interface."""
    import ipaddress

    host = address.rpartition(":")[0].strip("[]") or address
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class RayExecutor(Executor):
    """Every job a Ray task. `address` None: the RAY_ADDRESS environment variable if set, else a
    new local Ray instance with `workers` CPUs (None: all of them), listening on 127.0.0.1 only
    and started whatever an earlier, dead session left in Ray's temp folder (Ray's
    address="local"), shut down afterwards; "auto" or "host:port": a running cluster, left
    running (`workers` is then the cluster's CPUs)."""

    name = "ray"

    MAX_RETRIES = 3
    """Times Ray runs a job again when its worker process or its node dies (a system failure;
    an exception the job raises is never retried: it stops the run at once). A job is a pure
    function of its arguments, its files travel in its result: running it again is safe."""

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError(RAY_MISSING) from None
        self._ray = ray
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self.workers = workers or os.cpu_count() or 1
        self._started = False
        self._task: Any = None
        self._follow_up: Any = None
        self._gate: Any = None
        self._runs = 0

    def start(self) -> float:
        ray = self._ray
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "configure_logging": False,
            }
            address = self.address
            if address is None:
                # "local": a new instance whatever an earlier session left behind (a dead
                # cluster's address in ray_current_cluster would be connected to instead),
                # listening on the loopback interface only. Its raylet, and so every worker,
                # inherits this process's environment (MUJOCO_GL included; REPRO_FAULT is read
                # here, on the driver): no runtime environment, which would start each worker
                # through Ray's runtime-env agent, a Python process more per worker.
                address = "local"
                kwargs["num_cpus"] = self.workers
                kwargs["_node_ip_address"] = LOCAL_HOST
            try:
                with _loopback_only(ray, self.address is None or _on_loopback(self.address)):
                    ray.init(address=address, **kwargs)
            except ConnectionError as exc:
                raise ValueError(f"cannot reach the Ray cluster at {self.address}: {exc}") from None
            self._started = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", self.workers)))
        retries = self.MAX_RETRIES
        self._task = ray.remote(num_cpus=1, max_retries=retries)(_ray_execute)
        self._follow_up = ray.remote(num_cpus=1, max_retries=retries)(_ray_follow_up)
        # the gate lives on the driver's node: it goes when the driver goes, not before
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        here = ray.get_runtime_context().get_node_id()
        strategy = NodeAffinitySchedulingStrategy(here, soft=False)
        self._gate = ray.remote(num_cpus=0, scheduling_strategy=strategy)(_Gate).remote()
        warm = ray.remote(num_cpus=1, max_retries=retries)(self.warm_up or no_warm_up)
        cpu = float(sum(ray.get([warm.remote() for _ in range(self.workers)])))
        ray.get(self._gate.is_open.remote(0))
        return cpu

    def _lost(self, exc: BaseException) -> str:
        """Why a task that did not raise has no result: its worker or its node died on its last
        try, or another failure of Ray's (its first line)."""
        errors = self._ray.exceptions
        tries = f"on the last of its {self.MAX_RETRIES + 1} tries"
        if isinstance(exc, errors.NodeDiedError | errors.LocalRayletDiedError):
            return f"its node was lost {tries}"
        if isinstance(exc, errors.WorkerCrashedError):
            return f"its worker process died {tries} (or its node was lost)"
        if isinstance(exc, errors.ObjectLostError):
            return f"an input it reads was lost with its node and could not be made again ({exc})"
        return _reason(exc).splitlines()[0][:300]

    def shutdown(self, interrupted=False):
        self._gate = self._task = self._follow_up = None  # the gate ends with its last holder
        if self._started:
            self._ray.shutdown()
            self._started = False

    def run(self, jobs, on_done, done=()):
        """Submits every job at once, each task given the ObjectRefs of the results it needs
        (Ray starts it when they exist, and runs it again, or the jobs whose lost results it
        needs, when a worker or node dies), then handles the results as they arrive.

        A failure cancels nothing: `ray.cancel` of a task whose worker's reply is in flight trips
        a check in Ray's core worker ("Tried to complete task that was not pending",
        task_manager.cc) that aborts the driver with exit code 1 and no message (seen in this
        project's CI, Ray 2.61). The run's gate is closed instead: by a job that raises, before
        its worker is free again, and by the driver before it raises `JobFailed` (a worker or
        node lost on the last try). A task asks the gate before its job starts, so the tasks
        still queued end at once, their jobs not started, and those running end on their own,
        their results unread, or with the local instance `shutdown` stops."""
        ray = self._ray
        order = self._check(jobs, done)
        seen = {j.key for j in done} | {j.key for j in order}
        self._runs += 1
        run = self._runs
        writes = {j.key: j.outputs for j in (*done, *order)}
        finished: queue.SimpleQueue = queue.SimpleQueue()  # (job, future), as they finish
        pending: dict[str, Any] = {}  # the refs of the jobs submitted and not yet handled

        def submit(job: Job, task: Any, refs: dict[str, Any]) -> Any:
            needs = [k for k in job.needs if k in refs]
            args = [refs[k] for k in needs]
            given = {n for k in needs for n in writes[k]}
            on_disk = [n for n in job.inputs if n not in given]
            if on_disk:  # inputs no result given here holds: files on the driver's disk
                args.append(ray.put(_shipped(job, on_disk)))
            ref = pending[job.key] = task.remote(job, self._gate, run, *args)
            ref.future().add_done_callback(lambda f: finished.put((job, f)))
            return ref

        # finished earlier: their files travel from the driver's disk
        needed = {k for job in order for k in job.needs}
        refs = {j.key: ray.put(_shipped(j, j.outputs)) for j in done if j.key in needed}
        try:
            for job in order:
                refs[job.key] = submit(job, self._task, refs)
            refs.clear()  # the tasks that read a result hold its ref while Ray needs it
            while pending:
                job, future = finished.get()
                del pending[job.key]
                result = self._result(job, future)
                if result is None:  # not started: a failed job closed the gate, its error follows
                    continue
                for name, data in result.files.items():
                    with atomic_output(Path(job.folder, name), force=True) as tmp:
                        tmp.write_bytes(data)
                result.files = {}
                for follow in _follow_ups(on_done(job, result), seen):
                    submit(follow, self._follow_up, {})  # its inputs are on the driver's disk
        except BaseException:
            with contextlib.suppress(Exception):
                ray.get(self._gate.close.remote(run), timeout=30)
            raise

    def _result(self, job: Job, future: Any) -> JobResult | None:
        """The result of `job`'s task (None: the gate was closed before it started), or
        `JobFailed` with its one line."""
        ray = self._ray
        try:
            return future.result()
        except ray.exceptions.RayTaskError as exc:
            cause = exc.cause if exc.cause is not None else exc
            raise JobFailed(job, _reason(cause)) from None
        except ray.exceptions.RayError as exc:
            raise JobFailed(job, self._lost(exc)) from None


def make_executor(
    name: str,
    workers: int | None = None,
    address: str | None = None,
    *,
    warm_up: Callable[[], float] | None = None,
) -> Executor:
    """The executor called `name` (one of `EXECUTORS`); `workers` None: all the cores;
    `warm_up` what each of its workers runs when it starts (`Executor.warm_up`)."""
    if name not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {name!r}")
    if address is not None and name != "ray":
        raise ValueError(f"--address is for the ray executor, not {name}")
    executor: Executor
    if name == "ray":
        executor = RayExecutor(workers, address)
    elif name == "process":
        executor = ProcessExecutor(workers or os.cpu_count() or 1)
    else:
        executor = InlineExecutor()
    executor.warm_up = warm_up
    return executor
