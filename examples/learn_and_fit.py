"""Learn a few dart throws with PoWER, fit the paper's parameterized skill on the solutions,
then predict the policy for a target it never practised and throw it.

The library's API directly, no files written: `python examples/learn_and_fit.py [N_TASKS]`.
"""

from __future__ import annotations

import sys

import numpy as np

import dmc_dart
from repro.core.config import load_config
from repro.learning.engine import Engine
from repro.learning.experiment import RunPlan, learn_task
from repro.skill.fitting import make_skill


def main(n_tasks: int = 8, seed: int = 0) -> float:
    """Learns `n_tasks` targets, fits the skill, throws its prediction for a new target and
    returns how far (m) from the target the dart landed."""
    config = load_config("quick", (f"experiment.n_tasks={n_tasks}",))
    targets, policies = [], []
    with Engine(nthread=0) as engine:
        plan = RunPlan(config, seed, engine)  # the paper's protocol: targets drawn uniformly,
        for task_id in range(n_tasks):  # each later task warm-started from the nearest solved
            task = plan.next(task_id)
            rng = np.random.default_rng(task.seed)
            outcome = learn_task(engine, task.target, task.theta0, config, rng)
            plan.learned(task_id, task, outcome)
            print(
                f"task {task_id}: target ({task.target[0]:+.2f}, {task.target[1]:.2f}) m, "
                f"{'solved' if outcome.solved else 'not solved'} after "
                f"{outcome.updates_used} updates, best {100 * outcome.best_distance:.1f} cm"
            )
            if outcome.solved:
                targets.append(task.target)
                policies.append(outcome.final_policy)

        skill = make_skill(config=config).fit(np.array(targets), np.array(policies))
        new_target = np.array([2.0, 1.0])  # the right wall, 1 m above the floor
        dmc_dart.validate_target(new_target)
        policy = skill.predict(new_target[None, :])
        hit = engine.simulate(policy, new_target).hits[0]
    distance = float(np.linalg.norm(hit - new_target))
    print(
        f"skill fitted on {len(targets)} solved tasks ({skill.n_charts_} charts); its policy for "
        f"({new_target[0]:+.2f}, {new_target[1]:.2f}) m lands at ({hit[0]:+.2f}, {hit[1]:.2f}) m, "
        f"{100 * distance:.1f} cm away before any learning"
    )
    return distance


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 8)
