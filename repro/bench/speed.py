"""`repro bench`: measured speed of the simulator paths and of recording, side by side.

Simulator: the same policies (the rollouts PoWER actually explores while learning 6 targets
spread over both walls and the ceiling, so release times are realistic) are thrown by

* the fast engine (`repro.learning.engine.Engine`, batches of 20 as PoWER runs them), and
* a plain dm_control loop (`dmc_dart.load("throw")`, one `env.step` per 2 ms control step, the
  dart's flight simulated until it hits),

each for about `seconds` of wall time, in the same process, one after the other; the figures are
rollouts per second and their ratio. Recording: the paper-size run (configs/paper.toml) with
recording on and off, same seed, in the same process, in 15 adjacent pairs (off then on, on then
off, by turns); the overhead is the median of the pairs' ratios, printed with a bootstrap 90%
interval of that median. One run takes under a second and these machines are noisy (single
pairs ranged from about -15% to +60% in one day's bench runs), so single timings are not to be
trusted.
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np

import dmc_dart
from repro.core.config import load_config
from repro.learning.dmp import default_policy
from repro.learning.engine import Engine, run_dm_control
from repro.learning.experiment import learn_task
from repro.runs.run import run_experiment

BENCH_TARGETS_U = (1.0, 2.5, 4.0, 6.0, 7.5, 9.0)


def bench_policies(engine: Engine, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(target, policies (B, 37)) batches explored by PoWER on a few targets."""
    config = load_config("paper")
    batches = []
    for i, u in enumerate(BENCH_TARGETS_U):
        target = dmc_dart.surface_point(u)

        def keep(update, theta_k, policies, result, best, target=target):
            batches.append((target, policies.copy()))

        learn_task(
            engine,
            target,
            default_policy(),
            config,
            np.random.default_rng(seed + i),
            on_batch=keep,
        )
    return batches


def time_fast(engine: Engine, batches, seconds: float) -> tuple[float, int]:
    n, t0 = 0, time.perf_counter()
    while True:
        for target, policies in batches:
            engine.simulate(policies, target)
            n += policies.shape[0]
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return n / elapsed, n


def time_dm_control(batches, seconds: float) -> tuple[float, int]:
    envs: dict[tuple, object] = {}
    n, t0 = 0, time.perf_counter()
    flat = [(t, p) for t, ps in batches for p in ps]
    rng = np.random.default_rng(0)
    order = rng.permutation(len(flat))
    for k in order:
        target, policy = flat[k]
        key = tuple(target)
        if key not in envs:
            envs[key] = dmc_dart.load("throw", task_kwargs={"target": key})
        run_dm_control(policy, target, env=envs[key])
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    return n / elapsed, n


def median_interval(values, level: float = 0.9, resamples: int = 2000) -> tuple[float, float]:
    """Bootstrap interval of the median of `values` (percentile method, fixed seed, so the same
    timings always give the same interval)."""
    x = np.asarray(values, dtype=float)
    rng = np.random.default_rng(0)
    medians = np.median(x[rng.integers(0, x.size, (resamples, x.size))], axis=1)
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(medians, [tail, 100 - tail])
    return float(lo), float(hi)


def time_recording(seed: int = 0, repeats: int = 15) -> dict:
    """The paper-size run with recording off and on, alternated `repeats` times.

    Each repeat is an adjacent pair of runs, off then on or on then off by turns (so neither
    gains from always going first), and a slow spell of the machine hits both runs of a pair;
    the overhead is the median of the pairs' on/off ratios (less 1), reported with a bootstrap
    90% interval of that median and the spread of the ratios.
    """
    config = load_config("paper")
    with Engine() as engine, tempfile.TemporaryDirectory() as tmp:
        run_experiment(config, seed, None, engine=engine)  # warm-up: imports, caches
        t_off, t_on = [], []
        path = os.path.join(tmp, "bench.mcap")
        for k in range(repeats):
            for recording in (False, True) if k % 2 == 0 else (True, False):
                t0 = time.perf_counter()
                if recording:
                    on = run_experiment(config, seed, path, engine=engine, force=True)
                    t_on.append(time.perf_counter() - t0)
                else:
                    off = run_experiment(config, seed, None, engine=engine)
                    t_off.append(time.perf_counter() - t0)
        size = os.path.getsize(path)
    ratios = np.array(t_on) / np.array(t_off) - 1.0
    low, high = median_interval(ratios)
    return {
        "paper_run_s_recording_off": float(np.median(t_off)),
        "paper_run_s_recording_on": float(np.median(t_on)),
        "recording_overhead": float(np.median(ratios)),
        "recording_overhead_90_low": low,
        "recording_overhead_90_high": high,
        "recording_overhead_min": float(ratios.min()),
        "recording_overhead_max": float(ratios.max()),
        "recording_pairs": repeats,
        "paper_run_rollouts": on["rollouts"],
        "paper_run_solved": on["solved"],
        "paper_run_tasks": on["tasks"],
        "recording_bytes": size,
        "same_rollouts_on_and_off": on["rollouts"] == off["rollouts"],
    }


def run_benchmarks(
    seconds: float = 3.0, with_recording: bool = True, echo: bool = True, pairs: int = 15
) -> dict:
    """Runs the benchmarks and returns their figures (printing them if `echo`)."""

    def say(text: str) -> None:
        if echo:
            print(text, flush=True)

    with Engine() as engine:
        batches = bench_policies(engine)
        n_pol = sum(p.shape[0] for _, p in batches)
        releases = np.concatenate([engine.dmp.release_steps(p) for _, p in batches])
        say(
            f"policies: {n_pol} explored by PoWER on {len(BENCH_TARGETS_U)} targets "
            f"(mean release at {releases.mean() * engine.dmp.config.dt:.3f} s)"
        )
        fast, n_fast = time_fast(engine, batches, seconds)
    say(f"fast engine          {fast:10.0f} rollouts/s  ({n_fast} rollouts)")
    slow, n_slow = time_dm_control(batches, seconds)
    say(f"dm_control step loop {slow:10.1f} rollouts/s  ({n_slow} rollouts)")
    result = {
        "fast_rollouts_per_s": fast,
        "dm_control_rollouts_per_s": slow,
        "ratio": fast / slow,
        "cpu_count": os.cpu_count(),
    }
    say(f"ratio                {fast / slow:10.1f}x   (targets: >= 5000 rollouts/s, >= 50x)")
    if with_recording:
        rec = time_recording(repeats=pairs)
        result.update(rec)
        say(
            f"paper run ({rec['paper_run_tasks']} tasks, {rec['paper_run_rollouts']} rollouts, "
            f"{rec['paper_run_solved']} solved), medians of {rec['recording_pairs']} "
            f"alternated pairs: recording off {rec['paper_run_s_recording_off']:.2f} s, "
            f"on {rec['paper_run_s_recording_on']:.2f} s (target < 60 s)"
        )
        say(
            f"recording overhead   {100 * rec['recording_overhead']:10.1f}%  (median of the "
            f"pairs, 90% interval {100 * rec['recording_overhead_90_low']:.1f}% to "
            f"{100 * rec['recording_overhead_90_high']:.1f}%; single pairs "
            f"{100 * rec['recording_overhead_min']:.1f}% to "
            f"{100 * rec['recording_overhead_max']:.1f}%; target <= 25%), "
            f"file {rec['recording_bytes'] / 1e6:.1f} MB"
        )
    return result
