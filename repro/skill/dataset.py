"""The training set K of the parameterized skill, read from recordings (paper, section 3).

Plain samples: for every *solved* task, (its target, its final policy): the policy that first
landed within the threshold. Unsolved tasks are left out and counted.

Trajectory reuse (the paper's future work, section 8): PoWER moves through policy space while it
learns a task, and in this deterministic simulator every policy it executed is, in hindsight, an
exact solution of the task whose target is where its dart actually landed. Two sources:

``updates`` (the paper's proposal: "at each policy update ... a new sample")
    the mean policy theta_k of every batch, relabelled with the hit point of its own throw
    (rollout 0 of the batch is theta_k unperturbed when ``power.include_mean`` is on);
``rollouts``
    every executed policy theta_k + eps, relabelled with its hit point.

Rules for a relabelled sample to count (`ReuseRules`): the dart hit a target surface (left
wall, ceiling or right wall, never the floor); the sample comes from a task used for training
(so held-out tasks never leak in); optionally only from solved tasks; copies of the task's
final policy (already in K) and of its initial policy (a warm start copies another task's
solution) are dropped; at most `max_per_task` samples per task (evenly spaced along the
trajectory, always keeping the last ones, which are the most refined). Every sample is exact
for its label, so no weighting by reliability is needed here; what differs is how far a sample
is from the manifold of *good* policies (early exploration is noisy), which the cap and the
``updates`` default keep in check.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import dmc_dart
from repro.core.config import ConfigError
from repro.recording import recorded_config

SOURCES = ("final", "updates", "rollouts")


@dataclass(frozen=True)
class ReuseRules:
    """Which relabelled samples of PoWER's trajectories count."""

    source: str = "updates"
    """"updates" (mean policies theta_k) or "rollouts" (every executed policy)."""
    solved_only: bool = True
    """Only reuse the trajectories of tasks that were solved."""
    max_per_task: int = 20
    """At most this many relabelled samples per task."""

    def __post_init__(self):
        if self.source not in ("updates", "rollouts"):
            raise ValueError(f"reuse source must be updates or rollouts, got {self.source!r}")
        if self.max_per_task < 1:
            raise ValueError("max_per_task must be >= 1")


@dataclass
class SkillDataset:
    """Pairs (task, policy) with where each came from."""

    tasks: np.ndarray
    """(n, 2) targets (x, z)."""
    policies: np.ndarray
    """(n, 37) policies."""
    source: np.ndarray
    """(n,) "final", "updates" or "rollouts"."""
    task_id: np.ndarray
    """(n,) the recorded task the sample came from."""
    recording: np.ndarray
    """(n,) index of the recording the sample came from."""
    report: dict = field(default_factory=dict)
    """Counts: tasks, solved, unsolved left out, samples per source."""

    def __len__(self) -> int:
        return int(self.tasks.shape[0])

    def subset(self, mask) -> SkillDataset:
        return SkillDataset(
            self.tasks[mask],
            self.policies[mask],
            self.source[mask],
            self.task_id[mask],
            self.recording[mask],
            dict(self.report),
        )


def _evenly(idx: np.ndarray, k: int) -> np.ndarray:
    if idx.size <= k:
        return idx
    pick = np.unique(np.round(np.linspace(0, idx.size - 1, k)).astype(int))
    return idx[pick]


def training_set(
    recordings,
    *,
    max_tasks: int | None = None,
    reuse: ReuseRules | None = None,
) -> SkillDataset:
    """K from recordings: solved tasks' (target, final policy), plus reuse samples if asked.

    Parameters
    ----------
    recordings : list of repro.recording.Recording
    max_tasks : int, optional
        Use only the first `max_tasks` tasks of each recording (in task order), solved or not:
        "the first n training tasks".
    reuse : ReuseRules, optional
        Add the relabelled samples of PoWER's trajectories of those tasks.
    """
    tasks, policies, source, task_ids, rec_ids = [], [], [], [], []
    report: dict = {"recordings": len(recordings), "tasks": 0, "solved": 0}
    report["unsolved_left_out"] = 0
    report["samples"] = {s: 0 for s in SOURCES}
    for r_i, rec in enumerate(recordings):
        chosen = rec.tasks if max_tasks is None else rec.tasks[:max_tasks]
        report["tasks"] += len(chosen)
        for t in chosen:
            if not t.solved:
                report["unsolved_left_out"] += 1
                continue
            report["solved"] += 1
            tasks.append([t.target_x, t.target_z])
            policies.append(t.final_policy)
            source.append("final")
            task_ids.append(t.task_id)
            rec_ids.append(r_i)
        report["samples"]["final"] = len(tasks)
        if reuse is None:
            continue
        extra = _reuse_samples(rec, chosen, reuse)
        for target, policy, task_id in extra:
            tasks.append(target)
            policies.append(policy)
            source.append(reuse.source)
            task_ids.append(task_id)
            rec_ids.append(r_i)
        report["samples"][reuse.source] += len(extra)
    report["samples"]["final"] = int(sum(1 for s in source if s == "final"))
    n = len(tasks)
    return SkillDataset(
        np.asarray(tasks, dtype=float).reshape(n, 2),
        np.asarray(policies, dtype=float).reshape(n, -1) if n else np.zeros((0, 37)),
        np.asarray(source, dtype=object),
        np.asarray(task_ids, dtype=np.int64),
        np.asarray(rec_ids, dtype=np.int64),
        report,
    )


def _reuse_samples(rec, chosen, rules: ReuseRules):
    """(target, policy, task_id) relabelled samples of the chosen tasks of one recording."""
    if not rec.rollouts_read:
        raise ValueError("trajectory reuse needs the recording's rollouts (load_rollouts=True)")
    table = rec.rollouts
    out = []
    if rules.source == "updates" and not _include_mean(rec):
        raise ValueError(
            "trajectory reuse from updates needs power.include_mean = true in the recording "
            "(rollout 0 of each batch is then the mean policy); use the rollouts source"
        )
    for t in chosen:
        if rules.solved_only and not t.solved:
            continue
        rows = np.arange(t.first_rollout, t.last_rollout + 1)
        rows = rows[(rows >= 0) & (rows < len(table))]
        if rules.source == "updates":
            rows = rows[table.index[rows] == 0]
        keep = rows[table.surfaces[rows] != dmc_dart.FLOOR]  # landed on a target surface
        same = np.all(table.thetas[keep] == t.final_policy, axis=1)
        same |= np.all(table.thetas[keep] == t.initial_policy, axis=1)
        keep = keep[~same]
        for i in _evenly(keep, rules.max_per_task):
            out.append((table.hits[i].copy(), table.thetas[i].copy(), t.task_id))
    return out


def _include_mean(rec) -> bool:
    """Whether the run's batches held its mean policy (`repro.recording.recorded_config`; the
    default, true, for a recording whose config this version cannot read)."""
    try:
        return recorded_config(rec).power.include_mean
    except ConfigError:
        return True
