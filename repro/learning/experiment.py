"""The experiment behind `repro run`: draw tasks, learn each with PoWER, record everything.

Protocol (paper, section 6): N targets are drawn uniformly along the 10 m of walls and ceiling;
each is learned with PoWER (a policy update every 20 rollouts) until the first rollout lands
within the threshold (5 cm) of its target, or until `max_updates`; each later task starts from a
policy computed for an earlier one (config ``experiment.init``).

Seeds (one door for randomness): the root seed makes a `numpy.random.SeedSequence`; its child
``(split,)`` draws the targets (split 0 = "train", 1 = "test", so held-out tasks differ from
training tasks under the same root seed), and each task's PoWER gets its own child seed
(``task_seeds``, recorded). A task's learning depends only on its seed, its target and its
initial policy, so a resumed run continues exactly where the interrupted one stopped.

The learner never writes files: `learn_tasks` (the loop of `repro run` and of the study) hands
every batch and every finished task to a recorder; `repro.runs.run` writes them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from repro.core.config import RunConfig
from repro.learning.dmp import N_PARAMS, default_policy
from repro.learning.engine import Engine, RolloutResult
from repro.learning.power import Power, PowerSettings
from repro.learning.selection import TaskOrder, before_distance


@dataclass
class TaskOutcome:
    """What learning one task produced."""

    solved: bool
    updates_used: int
    """Policy updates performed before the batch holding the first success (or all of them)."""
    rollouts_used: int
    final_policy: np.ndarray
    """The first policy that reached the threshold, or the best one found."""
    best_distance: float
    thetas: list[np.ndarray] = field(default_factory=list)
    """The mean policy theta_k of every batch: the trajectory through policy space."""


BatchCallback = Callable[[int, np.ndarray, np.ndarray, RolloutResult, float], None]
"""on_batch(update, theta_k, policies, result, best_distance_so_far)"""


def sigma_vector(config: RunConfig) -> np.ndarray:
    """PoWER's per-parameter exploration standard deviations (lambda, g, w_1..w_35)."""
    p = config.power
    return np.concatenate([[p.sigma_lambda, p.sigma_g], np.full(N_PARAMS - 2, p.sigma_w)])


def power_settings(config: RunConfig) -> PowerSettings:
    p = config.power
    return PowerSettings(
        rollouts_per_update=p.rollouts_per_update, n_best=p.n_best, include_mean=p.include_mean
    )


def learn_task(
    engine: Engine,
    target,
    theta0: np.ndarray,
    config: RunConfig,
    rng: np.random.Generator,
    *,
    trajectories: bool = False,
    on_batch: BatchCallback | None = None,
) -> TaskOutcome:
    """Learns one target with PoWER from `theta0` until the threshold or `max_updates`.

    Solved (``experiment.solved_by``): "rollout", by the batch's first rollout within the
    threshold (the paper's criterion); "policy", by the batch's unperturbed mean policy (row 0).
    PoWER's update is the config's ``power.update`` ("feature": `DMP.power_weighting`).
    """
    exp = config.experiment
    weighting = {
        "identity": None,
        "feature": engine.power_weighting,
        "feature_full": lambda thetas: engine.power_weighting(thetas, full=True),
    }[config.power.update]
    learner = Power(
        theta0, sigma_vector(config), power_settings(config), rng=rng, weighting=weighting
    )
    by_policy = exp.solved_by == "policy"  # row 0 of every batch is then theta_k itself
    best_d, best_theta = np.inf, np.array(theta0, dtype=float)
    thetas: list[np.ndarray] = []
    rollouts = 0
    stride = config.recording.traj_stride
    for update in range(exp.max_updates + 1):
        theta_k = learner.theta
        thetas.append(theta_k)
        policies = learner.ask()
        result = engine.simulate(policies, target, trajectories=trajectories, traj_stride=stride)
        rollouts += policies.shape[0]
        j = int(np.argmin(result.distances))
        if result.distances[j] < best_d:
            best_d, best_theta = float(result.distances[j]), policies[j].copy()
        if on_batch is not None:
            on_batch(update, theta_k, policies, result, best_d)
        hits = np.flatnonzero(result.distances <= exp.threshold)
        if by_policy:
            hits = hits[:1] if hits.size and hits[0] == 0 else hits[:0]
        if hits.size:
            first = int(hits[0])
            return TaskOutcome(True, update, rollouts, policies[first].copy(), best_d, thetas)
        if update == exp.max_updates:
            break
        learner.tell(policies, result.returns)
    return TaskOutcome(False, exp.max_updates, rollouts, best_theta, best_d, thetas)


def initial_policy(rule: str, target, solved: list[tuple[int, np.ndarray, np.ndarray]], config):
    """Initial policy and its source task id (-1: the default policy) for a new task.

    `solved` lists (task_id, target, final_policy) of the tasks solved so far, in order.
    """
    default = default_policy(config.policy.lambda0, config.policy.g0)
    if rule == "scratch" or not solved:
        return default, -1
    if rule == "previous":
        task_id, _, policy = solved[-1]
        return policy.copy(), task_id
    d = [float(np.linalg.norm(np.asarray(t) - np.asarray(target))) for _, t, _ in solved]
    task_id, _, policy = solved[int(np.argmin(d))]
    return policy.copy(), task_id


@dataclass
class TaskPlan:
    """What the loop learns next: the target, its PoWER seed, the initial policy and where it
    came from (the task it was copied from, -1 for none), and the rule that chose the task."""

    target: np.ndarray
    seed: int
    theta0: np.ndarray
    source: int
    init_rule: str
    selection: tuple[str, float] = ("uniform", float("nan"))


class RunPlan:
    """The `repro run` protocol's plan: the task order of ``experiment.selection`` (uniform: the
    drawn targets in order; or active) and the initial policy of ``experiment.init`` from the
    tasks solved so far (`initial_policy`)."""

    def __init__(self, config: RunConfig, root_seed: int, engine: Engine) -> None:
        self.config, self.engine = config, engine
        self.order = TaskOrder(config, root_seed)
        self.seeds = self.order.seeds
        self.solved: list[tuple[int, np.ndarray, np.ndarray]] = []

    def resume_from(self, tasks) -> None:
        """The tasks of a resumed recording, as if this plan had chosen them."""
        for t in tasks:
            target = np.array([t.target_x, t.target_z])
            if self.order.active:
                self.order.learned(target, before_distance(self.engine, t.initial_policy, target))
            if t.solved:
                self.solved.append((t.task_id, target, t.final_policy))

    def next(self, task_id: int) -> TaskPlan:
        exp = self.config.experiment
        target, chosen_by, acquisition = self.order.next(task_id)
        theta0, source = initial_policy(exp.init, target, self.solved, self.config)
        rule = exp.init if source >= 0 else "scratch"
        return TaskPlan(target, self.seeds[task_id], theta0, source, rule, (chosen_by, acquisition))

    def learned(self, task_id: int, plan: TaskPlan, outcome: TaskOutcome) -> None:
        if self.order.active:
            self.order.learned(plan.target, before_distance(self.engine, plan.theta0, plan.target))
        if outcome.solved:
            self.solved.append((task_id, plan.target, outcome.final_policy))


class GivenPlan:
    """Given targets, seeds and initial policies (the study's held-out tasks, started from the
    nearest training solution or from a skill's prediction)."""

    def __init__(self, targets, seeds, theta0s, sources, init_rule: str) -> None:
        self.tasks = list(zip(targets, seeds, theta0s, sources, strict=True))
        self.init_rule = init_rule

    def next(self, task_id: int) -> TaskPlan:
        target, seed, theta0, source = self.tasks[task_id]
        return TaskPlan(target, int(seed), np.asarray(theta0, dtype=float), source, self.init_rule)

    def learned(self, task_id: int, plan: TaskPlan, outcome: TaskOutcome) -> None:
        pass


def learn_tasks(
    engine: Engine,
    config: RunConfig,
    plan: RunPlan | GivenPlan,
    task_ids: Iterable[int],
    recorder: Any,
    *,
    trajectories: bool,
) -> list[TaskOutcome]:
    """The learning loop of `repro run` and of the study: each task of `plan` learned with
    PoWER (`learn_task`) from its own seed, handed to `recorder` (``start(task_id,
    max_updates) -> on_batch`` and ``finish(...)``, e.g. `repro.runs.run.TaskRecorder`, which
    also reports the run's progress)."""
    outcomes = []
    for task_id in task_ids:
        p = plan.next(task_id)
        outcome = learn_task(
            engine,
            p.target,
            p.theta0,
            config,
            np.random.default_rng(p.seed),
            trajectories=trajectories,
            on_batch=recorder.start(task_id, config.experiment.max_updates),
        )
        outcomes.append(outcome)
        plan.learned(task_id, p, outcome)
        recorder.finish(p.target, p.seed, p.init_rule, p.source, p.theta0, outcome, p.selection)
    return outcomes
