"""The fast engine agrees with the dm_control environment (issue 2)."""

import numpy as np
import pytest

import dmc_dart
from repro.learning.dmp import default_policy
from repro.learning.engine import Engine, run_dm_control

AGREEMENT_TOLERANCE = 0.01  # metres, the bound; measured agreement is ~1e-6 m


@pytest.fixture(scope="module")
def engine():
    with Engine(nthread=0) as e:
        yield e


def _surface_policies(engine, per_surface=2, seed=0):
    """Random policies whose darts hit each of left wall, ceiling and right wall."""
    rng = np.random.default_rng(seed)
    found = {0: [], 1: [], 2: []}
    while min(len(v) for v in found.values()) < per_surface:
        th = np.zeros((200, 37))
        th[:, 0] = rng.uniform(0.05, 0.9, 200)
        th[:, 1] = rng.uniform(-2.5, 2.5, 200)
        th[:, 2:] = rng.normal(0, 300, (200, 35))
        res = engine.simulate(th, (2.0, 1.0))
        for b in range(200):
            s = int(res.surfaces[b])
            if s in found and len(found[s]) < per_surface:
                found[s].append(th[b])
    return [p for s in (0, 1, 2) for p in found[s]]


def test_fast_engine_matches_dm_control(engine):
    policies = _surface_policies(engine)
    targets = [(-2.0, 1.0), (0.5, 3.0), (2.0, 2.2)]
    worst = 0.0
    seen = set()
    for target in targets:
        env = dmc_dart.load("throw", task_kwargs={"target": target})
        fast = engine.simulate(np.array(policies), target)
        for b, theta in enumerate(policies):
            hit, surface, distance, ret, _ = run_dm_control(theta, target, env=env)
            assert surface == fast.surfaces[b]
            seen.add(surface)
            worst = max(worst, float(np.linalg.norm(hit - fast.hits[b])))
            assert abs(distance - fast.distances[b]) < AGREEMENT_TOLERANCE
            assert abs(ret - fast.returns[b]) < 0.1
    assert seen == {0, 1, 2}
    assert worst < AGREEMENT_TOLERANCE, worst
    assert worst < 1e-4  # what we actually reach: interpolation of the simulated flight


def test_batch_composition_does_not_change_results(engine):
    rng = np.random.default_rng(3)
    th = np.tile(default_policy(), (12, 1))
    th[:, 2:] += rng.normal(0, 20, (12, 35))
    th[:, 0] += rng.normal(0, 0.05, 12)
    a = engine.simulate(th, (2.0, 1.0), trajectories=True)
    b = engine.simulate(th[::-1], (2.0, 1.0))
    np.testing.assert_array_equal(a.hits, b.hits[::-1])
    single = engine.simulate(th[4], (2.0, 1.0))
    np.testing.assert_array_equal(single.hits[0], a.hits[4])
    # threaded engine: same numbers and trajectories
    with Engine(nthread=2) as threaded:
        c = threaded.simulate(th, (2.0, 1.0), trajectories=True)
    np.testing.assert_array_equal(a.hits, c.hits)
    for q_a, q_c in zip(a.joint_traj, c.joint_traj, strict=True):
        np.testing.assert_array_equal(q_a, q_c)
    # trajectories end at release, sampled every 10 ms
    for b_, q in enumerate(a.joint_traj):
        assert q.shape[1] == 3
        expected = int(np.ceil((a.release_steps[b_] + 1) / 5))
        assert q.shape[0] in (expected, expected + 1)
    assert a.traj_dt == pytest.approx(0.01)


@pytest.mark.parametrize("stride", [2, 5, 7])
def test_trajectory_samples_are_every_stride_steps_and_the_release(engine, stride):
    """Strided trajectories are the every-step trajectory at steps 0, s, 2s, ... plus the
    release step (two independent gathers of the same simulated states)."""
    rng = np.random.default_rng(4)
    th = np.tile(default_policy(), (16, 1))
    th[:, 2:] += rng.normal(0, 20, (16, 35))
    th[:, 0] = rng.uniform(0.05, 0.99, 16)
    th[0, 0] = 1.5  # released at step 0
    every = engine.simulate(th, (-2.0, 1.0), trajectories=True, traj_stride=1)
    strided = engine.simulate(th, (-2.0, 1.0), trajectories=True, traj_stride=stride)
    assert strided.traj_dt == pytest.approx(stride * engine.dmp.config.dt)
    for b, (full, q) in enumerate(zip(every.joint_traj, strided.joint_traj, strict=True)):
        r = int(strided.release_steps[b])
        assert full.shape == (r + 1, 3) and full.dtype == np.float32
        steps = sorted(set(range(0, r + 1, stride)) | {r})
        np.testing.assert_array_equal(q, full[steps])
    assert every.joint_traj[0].shape == (1, 3)
    np.testing.assert_array_equal(every.joint_traj[0][0], np.zeros(3, np.float32))
    # the last sample is the released arm: its hand is where the dart left
    for b in range(1, 16):
        pos, _ = engine.hand_state(every.joint_traj[b][-1:].astype(float), np.zeros((1, 3)))
        np.testing.assert_allclose(pos[0], every.release_pos[b], atol=1e-5)


def test_engine_refuses_bad_input(engine):
    with pytest.raises(ValueError, match="target"):
        engine.simulate(default_policy(), (0.0, 0.0))
    with pytest.raises(ValueError, match="policies"):
        engine.simulate(np.zeros((2, 5)), (2.0, 1.0))
    with pytest.raises(ValueError, match="finite"):
        engine.simulate(np.full(37, np.nan), (2.0, 1.0))


def test_closed_form_hand_kinematics_match_mujoco(engine):
    rng = np.random.default_rng(9)
    q = rng.uniform(-3, 3, (20, 3))
    qd = rng.uniform(-30, 30, (20, 3))
    pos, vel = engine.hand_state(q, qd)
    for b in range(20):
        p_ref, v_ref = engine.mujoco_hand_state(q[b], qd[b])
        np.testing.assert_allclose(pos[b], p_ref, atol=1e-12)
        np.testing.assert_allclose(vel[b], v_ref, atol=1e-10)
