"""C-REPS beside the paper's skill in `repro reproduce`, at equal budgets of training rollouts.

The paper solves K training tasks one at a time with PoWER and then regresses task -> policy;
contextual REPS (`repro.learning.creps_dart`) learns the task-conditioned policy directly from
rollouts, each with a target drawn afresh from the same task distribution and the same reward.

Budget
    For a training-set size n the skill methods have spent the rollouts PoWER used on the
    first n training tasks of the seed's recording (``TaskRecord.rollouts_used``, summed:
    `train_rollouts`). C-REPS gets exactly that many: one run per seed, of as many rollouts as
    the largest measured n, its mean policy read at each smaller n's budget (the batch before a
    budget is shortened so that an update ends there). Measured at ``reproduce.creps_sizes``.
Measures
    The same as every other method's (`repro.study.method_eval.evaluate_job`), on the same
    held-out tasks with the same PoWER cap and seeds: where C-REPS's mean prediction
    ``a + A phi(target)`` lands before learning, and the PoWER updates from it to the threshold.
Recording
    Each seed's run is recorded to ``creps-s<seed>.mcap`` in the recordings folder
    (`repro.recording.creps`: every rollout, every update of the upper-level policy), with the
    study's config, the seed, the versions and the command line; a side output, the rows are
    the same without it.
Total rollouts
    A method's training rollouts at n plus the rollouts PoWER spends after the prediction on
    the held-out tasks, counted as updates to the threshold times ``power.rollouts_per_update``
    (`total_rollouts`): what the whole pipeline costs to solve the held-out tasks.
"""

from __future__ import annotations

import contextlib
import hashlib
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import dmc_dart
from repro import recording as rec
from repro.core.config import RunConfig
from repro.learning.creps_dart import DartCrepsConfig, run_creps_dart
from repro.learning.experiment import learn_task
from repro.recording.creps import CrepsBatch, CrepsWriter
from repro.runs.run import mjcf_bytes
from repro.skill.dataset import training_set
from repro.study.jobs import (
    PER_TASK_FIELDS,
    improve_config,
    policy_measures,
    read_cached,
    shared_engine,
)
from repro.study.measures import curve, landing_distances

__all__ = [
    "creps_config",
    "creps_job",
    "creps_name",
    "creps_writer",
    "creps_sizes",
    "extra_curve",
    "rollout_curves",
    "total_rollouts",
    "train_rollouts",
]


def creps_sizes(config: RunConfig) -> list[int]:
    """The sizes n at which "creps" is measured: ``creps_sizes`` among ``train_sizes`` (the
    largest training size if none is)."""
    rp = config.reproduce
    sizes = sorted(set(rp.creps_sizes) & set(rp.train_sizes))
    return sizes or [max(rp.train_sizes)]


def creps_config(config: RunConfig) -> DartCrepsConfig:
    """C-REPS's settings: the start policy PoWER starts from, the study's batch size."""
    return DartCrepsConfig(
        rollouts_per_update=config.reproduce.creps_rollouts_per_update,
        lambda0=config.policy.lambda0,
        g0=config.policy.g0,
    )


def train_rollouts(train, sizes: Sequence[int]) -> dict[int, int]:
    """Rollouts PoWER executed on the first n tasks of the recording ``train``, per n."""
    used = np.cumsum([int(t.rollouts_used) for t in train.tasks])
    return {int(n): int(used[min(int(n), used.size) - 1]) for n in sizes if used.size}


def creps_name(seed: int) -> str:
    """The recording of one seed's C-REPS run."""
    return f"creps-s{seed}.mcap"


def creps_writer(
    path: str | Path, config: RunConfig, seed: int, command_line: str, provenance: dict
) -> CrepsWriter:
    """A `repro.recording.creps.CrepsWriter` for one seed's run: the study's config, the seed,
    the versions, the MJCF attached; the command line and `provenance` in the provenance."""
    mjcf = mjcf_bytes()
    info = rec.RunInfo(
        config_toml=config.to_toml(),
        root_seed=int(seed),
        task_seeds=[],
        versions=rec.library_versions(),
        n_tasks=0,
        mjcf_sha256=hashlib.sha256(mjcf).hexdigest(),
    )
    prov = {**rec.make_provenance(), "command_line": command_line, **provenance}
    return CrepsWriter(
        path, info, provenance=prov, attachments={rec.MJCF_ATTACHMENT: mjcf}, overwrite=True
    )


def _recorder(writer: CrepsWriter | None, epsilon: float):
    """`run_creps_dart`'s ``on_batch`` that writes each batch to `writer` (None: no callback)."""
    if writer is None:
        return None

    def on_batch(targets, thetas, sim, distances, returns, learner) -> None:
        u = dmc_dart.surface_coordinate(targets)
        batch = CrepsBatch(targets, u, thetas, returns, sim.hits, distances, sim.surfaces)
        writer.write_batch(batch, learner.policy, learner.history[-1], epsilon)

    return on_batch


def _train(
    config: RunConfig,
    seed: int,
    engine,
    n_rollouts: int,
    targets: np.ndarray,
    checkpoints: tuple[int, ...],
    record_path: str | None,
    command_line: str,
    provenance: dict,
):
    """`run_creps_dart` of the study's settings, recorded to `record_path` when given; returns
    the run and the CPU seconds the recording took (0 without one)."""
    cfg = creps_config(config)
    opening = 0.0
    with contextlib.ExitStack() as stack:
        writer = None
        if record_path is not None:
            t0 = time.process_time()
            writer = stack.enter_context(
                creps_writer(record_path, config, seed, command_line, provenance)
            )
            opening = time.process_time() - t0
        result = run_creps_dart(
            engine,
            n_rollouts,
            targets,
            cfg,
            seed=seed,
            checkpoints=checkpoints,
            on_batch=_recorder(writer, cfg.epsilon),
        )
    return result, opening + (writer.cpu_s if writer is not None else 0.0)


def creps_job(
    config: RunConfig,
    seed: int,
    train_path: str,
    test_path: str,
    record_path: str | None = None,
    command_line: str = "",
) -> dict:
    """One seed of C-REPS: trained for the budget of every size of `creps_sizes`, measured on the
    held-out tasks of `test_path` like `repro.study.method_eval.evaluate_job` measures a skill.
    Also measured at ``reproduce.creps_extra_rollouts`` larger than every equal budget (rows
    with ``n`` None). With `record_path` the training run is recorded there (every rollout and
    update, `repro.recording.creps`; a side output: the rows are the same without it).
    Returns ``{"rows": [one row per n], "extra_rows", "train_cpu_s" (C-REPS's learning, without
    the recording), "record_cpu_s", "cpu_s" (the whole job)}``."""

    t0 = time.process_time()
    train = read_cached(train_path)
    test = read_cached(test_path)
    targets = np.array([[t.target_x, t.target_z] for t in test.tasks])
    seeds = [int(t.seed) for t in test.tasks]
    budgets: dict[int | None, int] = {
        n: b for n, b in train_rollouts(train, creps_sizes(config)).items()
    }
    largest = max(budgets.values())
    extra = sorted(b for b in set(config.reproduce.creps_extra_rollouts) if b > largest)
    engine = shared_engine(config.domain.variant)
    result, record_cpu = _train(
        config,
        seed,
        engine,
        max([largest, *extra]),
        targets,
        (*budgets.values(), *extra),
        record_path,
        command_line,
        {
            "train": Path(train_path).name,
            "test": Path(test_path).name,
            "budgets": ", ".join(f"n={n}: {b}" for n, b in budgets.items()),
        },
    )
    train_cpu = time.process_time() - t0 - record_cpu  # C-REPS's cost, not the recording's
    improve = improve_config(config)
    k = len(test.tasks)
    rows = []
    for n, budget in [*budgets.items(), *((None, b) for b in extra)]:
        pred = result.predictions[budget]
        # the training set only for figure 5's mean-policy baseline
        dataset = training_set([train], max_tasks=n or len(train.tasks))
        row: dict[str, Any] = {
            "seed": seed,
            "method": "creps",
            "n": n,
            "n_samples": budget,
            "n_charts": 1,
            **{key: [None] * k for key in PER_TASK_FIELDS},
            "note": "",
            "rollouts": budget,
        }
        policy_measures(row, pred, test, dataset, engine, config.experiment.threshold)
        hits = engine.simulate(pred, targets[0]).hits
        row["distance_m"] = landing_distances(hits, targets).tolist()
        row["hit"] = hits.tolist()
        outcomes = [
            learn_task(engine, targets[i], pred[i], improve, np.random.default_rng(seeds[i]))
            for i in range(k)
        ]
        row["updates"] = [int(o.updates_used) for o in outcomes]
        row["improved"] = [bool(o.solved) for o in outcomes]
        rows.append(row)
    return {
        "rows": [r for r in rows if r["n"] is not None],
        "extra_rows": [r for r in rows if r["n"] is None],
        "train_cpu_s": train_cpu,
        "record_cpu_s": record_cpu,
        "cpu_s": time.process_time() - t0,
    }


def extra_curve(
    rows: Sequence[Mapping], seeds: Sequence[int], rollouts_per_update: int
) -> list[dict]:
    """metrics.json ``methods.creps.beyond_budget``: per extra budget (rollouts), the distance
    before learning, the updates to the threshold (each a mean over seeds of the per-seed mean
    over held-out tasks) and the `total_rollouts` (mean over seeds), each with its 95%
    interval."""
    out = []
    for b in sorted({int(r["rollouts"]) for r in rows}):
        mine = [r for r in rows if int(r["rollouts"]) == b and r["seed"] in seeds]
        point: dict[str, Any] = {"rollouts": b}
        for key, field in (("distance_before_learning_m", "distance_m"), ("updates", "updates")):
            per_seed = [float(np.mean([v for v in r[field] if v is not None])) for r in mine]
            (point[key],) = curve({0: per_seed})
            point[key].pop("n")
        (point["total_rollouts"],) = curve(
            {0: [total_rollouts(r, b, rollouts_per_update) for r in mine]}
        )
        point["total_rollouts"].pop("n")
        out.append(point)
    return out


def total_rollouts(row: Mapping, train: int, rollouts_per_update: int) -> float:
    """A row's training rollouts plus the rollouts after the prediction on its held-out tasks
    (updates to the threshold x rollouts per update, summed over the tasks)."""
    updates = [u for u in row["updates"] if u is not None]
    return float(train + rollouts_per_update * sum(updates))


def rollout_curves(
    rows: Sequence[Mapping],
    train: Mapping[int, Mapping[int, int]],
    sizes: Sequence[int],
    seeds: Sequence[int],
    rollouts_per_update: int,
) -> dict:
    """metrics.json's per-method ``rollouts`` (training rollouts spent at n) and
    ``total_rollouts`` (`total_rollouts`), each a curve over seeds (mean, 95% interval).
    ``train[seed][n]``: the training rollouts of the seed's first n tasks (C-REPS's rows carry
    their own, equal by construction)."""
    spent: dict[int, list[float]] = {int(n): [] for n in sizes}
    total: dict[int, list[float]] = {int(n): [] for n in sizes}
    for r in rows:
        n, s = int(r["n"]), r["seed"]
        if s not in seeds or n not in spent:
            continue
        budget = r.get("rollouts", (train.get(s) or {}).get(n))
        if budget is None:
            continue
        spent[n].append(float(budget))
        total[n].append(total_rollouts(r, int(budget), rollouts_per_update))
    return {"rollouts": curve(spent), "total_rollouts": curve(total)}
