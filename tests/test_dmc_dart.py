"""The dart domain: model, registry, task (issue 2)."""

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

import dmc_dart
from dmc_dart import dart

NAMED_TAGS = (
    "body",
    "joint",
    "geom",
    "site",
    "camera",
    "position",
    "freejoint",
    "light",
    "material",
)


def _model():
    xml, assets = dmc_dart.get_model_and_assets()
    return mujoco.MjModel.from_xml_string(xml, assets)


@pytest.mark.parametrize("domain,task", dmc_dart.ALL_TASKS)
def test_registry_loads_every_task(domain, task):
    env = dmc_dart.load(task, task_kwargs={"random": 0})
    timestep = env.reset()
    assert set(timestep.observation) == {"state", "target", "dart"}
    assert timestep.observation["state"].shape == (7,)
    spec = env.action_spec()
    assert spec.shape == (3,)


def test_unknown_task_is_refused():
    with pytest.raises(ValueError, match="unknown task"):
        dmc_dart.load("juggle")


def test_every_element_is_named_and_two_cameras():
    xml, _ = dmc_dart.get_model_and_assets()
    root = ET.fromstring(xml)
    for tag in NAMED_TAGS:
        for el in root.iter(tag):
            assert el.get("name"), f"unnamed <{tag}> in dart.xml"
    m = _model()
    assert m.ncam >= 2
    for objtype, count in [
        (mujoco.mjtObj.mjOBJ_BODY, m.nbody),
        (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
        (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
    ]:
        for i in range(count):
            if objtype == mujoco.mjtObj.mjOBJ_BODY and i == 0:
                continue  # the world body
            assert mujoco.mj_id2name(m, objtype, i), f"unnamed {objtype} {i}"


def test_angles_are_radians_and_one_motor_on_joint_2():
    m = _model()
    np.testing.assert_allclose(m.joint("elbow").range, [-2.6, 2.6])
    np.testing.assert_allclose(m.joint("wrist").range, [-2.6, 2.6])
    assert m.joint("shoulder").limited == 0
    assert m.nu == 1 and m.actuator_trnid[0, 0] == m.joint("elbow").id


def test_actuator_tracks_a_desired_trajectory():
    """Regression test for a silent no-PD actuator (a general actuator without biastype)."""
    env = dmc_dart.load("throw", task_kwargs={"target": (0.0, 3.0)})
    env.reset()
    t = np.arange(400) * 0.002
    q_d = 0.8 * np.sin(2 * np.pi * 1.0 * t)
    qd_d = 0.8 * 2 * np.pi * np.cos(2 * np.pi * 1.0 * t)
    errors = []
    for i in range(t.size):
        env.step([q_d[i], qd_d[i], 0.0])
        errors.append(env.physics.joint_angles()[1] - q_d[min(i + 1, t.size - 1)])
    rms = float(np.sqrt(np.mean(np.square(errors[100:]))))
    assert rms < 0.1, rms  # tracks within 0.1 rad rms
    # The pitfall: a general actuator without biastype="affine" ignores biasprm (no PD at all).
    m = env.physics.model
    assert m.actuator_biastype[0] == mujoco.mjtBias.mjBIAS_AFFINE
    kp, kv = env.physics.pd_gains()
    assert (kp, kv) == (300.0, 15.0)
    np.testing.assert_allclose(m.actuator_biasprm[0, :3], [0.0, -kp, -kv])


def test_arm_hanging_at_rest_stays_at_rest():
    env = dmc_dart.load("throw", task_kwargs={"target": (2.0, 1.0)})
    env.reset()
    for _ in range(500):
        env.step([0.0, 0.0, 0.0])
    assert np.max(np.abs(env.physics.state()[:6])) < 1e-9
    assert env.physics.dart_held()


def test_released_dart_flies_ballistically():
    env = dmc_dart.load("throw", task_kwargs={"target": (2.0, 2.0)})
    env.reset()
    for _i in range(150):  # swing the elbow up
        env.step([2.0, 0.0, 0.0])
    physics = env.physics
    p0, v0 = physics.tip_position(), physics.tip_velocity()
    t0 = physics.data.time
    env.step([2.0, 0.0, 1.0])
    assert not physics.dart_held() and physics.state()[6] == 0.0
    g = 9.81
    worst = 0.0
    while not physics.dart_hit():
        env.step([2.0, 0.0, 1.0])
        t = physics.data.time - t0
        if physics.dart_hit():
            break
        expected = p0 + v0 * t + np.array([0.0, -0.5 * g * t * t])
        worst = max(worst, float(np.linalg.norm(physics.dart_position() - expected)))
    assert worst < 1e-9, worst
    hit, surface, _ = dmc_dart.ballistic_hit(p0, v0)
    np.testing.assert_allclose(physics.hit_point(), hit, atol=1e-5)
    assert physics.hit_surface() == int(surface)


def test_same_seed_same_targets_and_trajectories():
    def run(seed):
        env = dmc_dart.load("throw", task_kwargs={"random": seed})
        targets, states = [], []
        for _ in range(3):
            ts = env.reset()
            targets.append(ts.observation["target"])
            for i in range(60):
                ts = env.step([1.5, 0.0, 1.0 if i > 40 else 0.0])
                states.append(ts.observation["state"])
        return np.array(targets), np.array(states)

    t1, s1 = run(7)
    t2, s2 = run(7)
    t3, _ = run(8)
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(s1, s2)
    assert not np.array_equal(t1, t3)


def test_targets_drawn_uniformly_along_the_surface():
    task = dart.Throw(random=np.random.RandomState(0))
    physics = dart.Physics.from_xml_string(*dmc_dart.get_model_and_assets())
    us = []
    for _ in range(3000):
        task.initialize_episode(physics)
        target = task.target
        dmc_dart.validate_target(target)  # on a surface
        us.append(float(dmc_dart.surface_coordinate(target)))
    counts, _ = np.histogram(us, bins=10, range=(0, 10))
    # each metre of surface gets ~300 of 3000 draws (chi-square-ish bound, 5 sigma)
    assert np.all(np.abs(counts - 300) < 5 * np.sqrt(300)), counts
    # left wall 3 m, ceiling 4 m, right wall 3 m
    x = np.array([dmc_dart.surface_point(u) for u in us])
    frac_ceiling = np.mean(np.isclose(x[:, 1], 3.0) & (np.abs(x[:, 0]) < 2))
    assert abs(frac_ceiling - 0.4) < 0.04


def test_surface_coordinate_round_trip():
    u = np.linspace(0, 10, 101)
    np.testing.assert_allclose(
        dmc_dart.surface_coordinate(dmc_dart.surface_point(u)), u, atol=1e-12
    )


@pytest.mark.parametrize(
    "bad,match",
    [
        ((0.0, 0.0), "not on a target surface"),  # floor
        ((1.0, 1.0), "not on a target surface"),  # inside the room
        ((3.0, 1.0), "not on a target surface"),  # outside
        ((2.0, 3.5), "not on a target surface"),  # above the ceiling
        ((float("nan"), 3.0), "not finite"),
        ((1.0, 2.0, 3.0), "pair"),
        ("ab", "pair|not a pair"),
    ],
)
def test_bad_targets_refused(bad, match):
    with pytest.raises(ValueError, match=match) as info:
        dmc_dart.load("throw", task_kwargs={"target": bad})
    assert "left wall" in str(info.value) and "\n" not in str(info.value)


def test_target_angle_is_monotonic_along_the_surface():
    u = np.linspace(0, 10, 201)
    a = dmc_dart.target_angle(dmc_dart.surface_point(u))
    assert np.all(np.diff(a) > 0)
    np.testing.assert_allclose(dmc_dart.target_angle([0.0, 3.0]), np.pi / 2)


def test_the_reward_is_one_function_for_the_task_and_the_engine(monkeypatch):
    """Changing dmc_dart.geometry.reward changes both the dm_control task and the engine."""
    import numpy as np

    from dmc_dart import geometry
    from repro.learning.dmp import default_policy
    from repro.learning.engine import Engine, run_dm_control

    monkeypatch.setattr(geometry, "reward", lambda d: 0.25 + 0.0 * np.asarray(d))
    theta, target = default_policy(), (2.0, 1.0)
    with Engine(nthread=0) as engine:
        assert engine.simulate(theta[None], target).returns.tolist() == [0.25]
    assert run_dm_control(theta, target)[3] == 0.25


def test_geometry_reads_gravity_and_the_arm_from_the_mjcf():
    from dmc_dart import geometry

    xml = geometry.model_xml()
    assert geometry.GRAVITY == geometry.gravity_of(xml) == 9.81
    heavier = xml.replace('gravity="0 0 -9.81"', 'gravity="0 0 -20"')
    assert geometry.gravity_of(heavier) == 20.0
    geo = geometry.arm_geometry()
    assert geo.base == (0.0, 1.5) and all(v > 0 for v in geo.lengths)
    hand = geometry.forward_kinematics([[0.0, 0.0, 0.0]])[0, -1]
    assert hand[0] == 0.0 and abs(hand[1] - (1.5 - sum(geo.lengths))) < 1e-12
