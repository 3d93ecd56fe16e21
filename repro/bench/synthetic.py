"""Synthetic runs shaped like real ones, for timing the recording's writer and reader
(`bench_writer`) and for tests of the format."""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from repro.recording import (
    MJCF_ATTACHMENT,
    RecordingWriter,
    RolloutBatch,
    RunInfo,
    TaskRecord,
    UpdateRecord,
    library_versions,
    read_recording,
)

__all__ = ["bench_writer", "synthetic_run"]


def synthetic_run(
    n_rollouts: int, *, batch_size: int, updates_per_task: int, traj_len: int, dim: int, seed: int
) -> tuple[RunInfo, list[tuple[list[tuple[RolloutBatch, UpdateRecord]], TaskRecord]]]:
    """Random data shaped like a real run (for `bench_writer`)."""
    rng = np.random.default_rng(seed)
    per_task = batch_size * updates_per_task
    n_tasks = max(1, -(-n_rollouts // per_task))
    mjcf = b"<mujoco/>"
    info = RunInfo(
        config_toml="[run]\nseed = 0\n",
        root_seed=seed,
        task_seeds=rng.integers(0, 2**63, n_tasks).tolist(),
        versions=library_versions(),
        n_tasks=n_tasks,
        mjcf_sha256=hashlib.sha256(mjcf).hexdigest(),
    )
    tasks = []
    r = 0
    for t in range(n_tasks):
        first = r
        steps = []
        for k in range(updates_per_task):
            b = batch_size
            batch = RolloutBatch(
                task_id=t,
                update=k,
                first_rollout=r,
                thetas=rng.normal(size=(b, dim)),
                returns=rng.random(b),
                hits=rng.normal(size=(b, 2)),
                distances=rng.random(b),
                surfaces=rng.integers(0, 4, b),
                release_steps=rng.integers(100, 400, b),
                release_times=rng.random(b),
                release_pos=rng.normal(size=(b, 2)),
                release_vel=rng.normal(size=(b, 2)),
                traj_dt=0.01,
                joint_traj=list(rng.normal(size=(b, traj_len, 3)).astype(np.float32)),
            )
            r += b
            upd = UpdateRecord(t, k, rng.normal(size=dim), 0.1, 0.5, 0.1, 0.5, 0.9, r - 1)
            steps.append((batch, upd))
        task = TaskRecord(
            task_id=t,
            target_x=0.0,
            target_z=1.0,
            target_u=2.0,
            seed=info.task_seeds[t],
            init_rule="default",
            init_source_task=-1,
            initial_policy=np.zeros(dim),
            final_policy=rng.normal(size=dim),
            solved=True,
            updates_used=updates_per_task,
            rollouts_used=r - first,
            best_distance=0.01,
            first_rollout=first,
            last_rollout=r - 1,
        )
        tasks.append((steps, task))
    return info, tasks


def bench_writer(
    n_rollouts: int = 20_000,
    *,
    traj_len: int = 100,
    batch_size: int = 20,
    updates_per_task: int = 5,
    directory: str | os.PathLike[str] | None = None,
) -> dict[str, float]:
    """Time writing (protobuf encoding included) and reading back a synthetic recording.

    Returns
    -------
    dict
        rollouts, write_s, write_rollouts_per_s, read_s, read_rollouts_per_s, read_fast_s
        (without trajectories), file_bytes, bytes_per_rollout.
    """
    info, tasks = synthetic_run(
        n_rollouts,
        batch_size=batch_size,
        updates_per_task=updates_per_task,
        traj_len=traj_len,
        dim=37,
        seed=0,
    )
    n = sum(len(b) for steps, _ in tasks for b, _ in steps)
    with tempfile.TemporaryDirectory(dir=directory) as tmp:
        path = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        with RecordingWriter(
            path, info, provenance={"bench": "1"}, attachments={MJCF_ATTACHMENT: b"<mujoco/>"}
        ) as w:
            for steps, task in tasks:
                for batch, upd in steps:
                    w.write_rollouts(batch)
                    w.write_update(upd)
                w.write_task(task)
        t1 = time.perf_counter()
        rec = read_recording(path)
        t2 = time.perf_counter()
        read_recording(path, load_trajectories=False)
        t3 = time.perf_counter()
        size = path.stat().st_size
    assert len(rec.rollouts) == n
    return {
        "rollouts": float(n),
        "write_s": t1 - t0,
        "write_rollouts_per_s": n / (t1 - t0),
        "read_s": t2 - t1,
        "read_rollouts_per_s": n / (t2 - t1),
        "read_fast_s": t3 - t2,
        "file_bytes": float(size),
        "bytes_per_rollout": size / n,
    }
