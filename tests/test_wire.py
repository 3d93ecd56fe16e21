"""repro.recording.wire: the vectorised /rollout encoder gives protobuf's own bytes, row for row."""

from __future__ import annotations

import hypothesis.extra.numpy as hnp
import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

from repro.learning.engine import Engine
from repro.recording import RolloutBatch, wire
from repro.recording.schemas import message_class
from repro.runs.run import _batch

Rollout = message_class("repro.Rollout")


def make_batch(rng, n=6, dim=37, *, task_id=3, update=2, first=40, lengths=None, traj_dt=0.01):
    if lengths is None:
        lengths = rng.integers(0, 60, n)  # past 32 samples the packed length needs two bytes
    return RolloutBatch(
        task_id=task_id,
        update=update,
        first_rollout=first,
        thetas=rng.normal(size=(n, dim)),
        returns=rng.random(n),
        hits=rng.normal(size=(n, 2)),
        distances=rng.random(n) * 3,
        surfaces=rng.integers(0, 4, n),
        release_steps=rng.integers(0, 500, n),
        release_times=rng.random(n),
        release_pos=rng.normal(size=(n, 2)),
        release_vel=rng.normal(size=(n, 2)) * 10,
        traj_dt=traj_dt,
        joint_traj=[rng.normal(size=(k, 3)).astype(np.float32) for k in lengths],
    )


def assert_same(batch, first_index=0):
    fast = wire.encode_rollouts(batch, first_index)
    reference = wire.encode_rollouts_reference(batch, first_index)
    assert len(fast) == len(reference) == len(batch)
    for i, (a, b) in enumerate(zip(fast, reference, strict=True)):
        assert a == b, f"row {i} differs"
    return fast


def test_random_batches_match_protobuf():
    rng = np.random.default_rng(0)
    for k in range(30):
        batch = make_batch(rng, n=int(rng.integers(1, 25)), task_id=k % 3, update=k % 2)
        assert_same(batch, first_index=int(rng.integers(0, 3)))


def test_decoded_fields_are_the_values_given():
    rng = np.random.default_rng(1)
    batch = make_batch(rng, n=4, first=7)
    for i, data in enumerate(assert_same(batch, first_index=5)):
        msg = Rollout.FromString(data)
        assert (msg.task_id, msg.update, msg.index, msg.rollout) == (3, 2, 5 + i, 7 + i)
        np.testing.assert_array_equal(msg.theta, batch.thetas[i])
        assert msg.distance == batch.distances[i] and msg.hit_z == batch.hits[i, 1]
        assert msg.release_step == batch.release_steps[i] and msg.surface == batch.surfaces[i]
        np.testing.assert_array_equal(np.array(msg.q2, np.float32), batch.joint_traj[i][:, 1])


def test_engine_batches_match_protobuf():
    rng = np.random.default_rng(2)
    thetas = np.column_stack([rng.uniform(0.2, 0.8, 20), rng.normal(0, 2, 20)])
    thetas = np.column_stack([thetas, rng.normal(0, 20, (20, 35))])
    with Engine(nthread=1) as engine:
        result = engine.simulate(thetas, (2.0, 1.0), trajectories=True)
    batch = _batch(0, 0, 0, thetas, result)
    assert_same(batch)


@pytest.mark.parametrize(
    "column",
    ["returns", "distances", "release_times", "hits", "release_pos", "release_vel"],
)
@pytest.mark.parametrize("value", [0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, -1e308])
def test_awkward_scalars(column, value):
    rng = np.random.default_rng(3)
    batch = make_batch(rng, n=5)
    array = getattr(batch, column)
    if array.ndim == 2:
        array[1, 0] = value
        array[3, 1] = value
    else:
        array[1] = value
        array[4] = value
    assert_same(batch)


@pytest.mark.parametrize("traj_dt", [0.0, -0.0, 0.004])
def test_traj_dt_and_zero_counters(traj_dt):
    rng = np.random.default_rng(4)
    batch = make_batch(rng, n=3, task_id=0, update=0, first=0, traj_dt=traj_dt)
    batch.surfaces[:] = 0  # LEFT_WALL is proto3's default: not written
    batch.release_steps[:] = [0, 1, 2**32 - 1]
    assert_same(batch)


def test_large_counters_and_odd_shapes():
    rng = np.random.default_rng(5)
    assert_same(make_batch(rng, n=3, task_id=2**32 - 1, update=2**20, first=2**63), 2**31)
    assert_same(make_batch(rng, n=4, lengths=[0, 0, 0, 0]))  # no trajectories at all
    assert_same(make_batch(rng, n=4, lengths=[0, 3, 0, 500]))
    assert_same(make_batch(rng, n=2, dim=0))  # an empty theta is not written
    assert_same(make_batch(rng, n=2, dim=1))


def test_non_finite_joint_angles_and_thetas():
    rng = np.random.default_rng(6)
    batch = make_batch(rng, n=5, lengths=[4, 0, 4, 4, 1])
    batch.joint_traj[0][2, 1] = np.nan
    batch.joint_traj[3][0, 0] = np.inf
    batch.thetas[2, 5] = np.nan
    batch.thetas[4, 0] = -0.0
    assert_same(batch)


def test_varint():
    assert wire.varint(0) == b"\x00"
    assert wire.varint(127) == b"\x7f"
    assert wire.varint(128) == b"\x80\x01"
    assert wire.varint(300) == b"\xac\x02"
    assert wire.varint(2**64 - 1) == b"\xff" * 9 + b"\x01"


def test_the_encoders_layout_follows_the_schemas_doubles():
    """A new scalar double in either block of doubles needs no change to the encoder; any other
    change of the Rollout schema stops the import with one line."""
    from repro.recording import wire

    fields = list(wire._ROLLOUT_FIELDS)
    at_b = fields.index(("release_step", "uint32")) + 1
    wire._check_layout(fields[:at_b] + [("new_double", "double")] + fields[at_b:])
    wire._check_layout(fields[:5] + [("another", "double")] + fields[5:])
    for bad in (
        fields + [("after_q3", "double")],
        fields[:at_b] + [("a_count", "uint32")] + fields[at_b:],
        [f for f in fields if f[0] != "surface"],
    ):
        with pytest.raises(ImportError, match="update the encoder"):
            wire._check_layout(bad)


# -- arbitrary arrays (Hypothesis) -------------------------------------------------------------

_any_double = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def _batches(draw):
    """A batch of arbitrary doubles (NaN, infinities, -0.0 and subnormals included), counters
    and joint trajectories of arbitrary float32 angles and lengths (empty ones included)."""
    n = draw(st.integers(1, 6))
    dim = draw(st.sampled_from([0, 1, 2, 37]))

    def doubles(*shape):
        return draw(hnp.arrays(np.float64, shape, elements=_any_double))

    lengths = draw(st.lists(st.integers(0, 40), min_size=n, max_size=n))
    angles = st.floats(allow_nan=True, allow_infinity=True, width=32)
    return RolloutBatch(
        task_id=draw(st.integers(0, 2**32 - 1)),
        update=draw(st.integers(0, 2**32 - 1)),
        first_rollout=draw(st.integers(0, 2**40)),
        thetas=doubles(n, dim),
        returns=doubles(n),
        hits=doubles(n, 2),
        distances=doubles(n),
        surfaces=draw(hnp.arrays(np.int64, n, elements=st.integers(0, 3))),
        release_steps=draw(hnp.arrays(np.int64, n, elements=st.integers(0, 2**32 - 1))),
        release_times=doubles(n),
        release_pos=doubles(n, 2),
        release_vel=doubles(n, 2),
        traj_dt=draw(_any_double),
        joint_traj=[draw(hnp.arrays(np.float32, (k, 3), elements=angles)) for k in lengths],
    )


@settings(max_examples=150)
@given(batch=_batches(), first_index=st.integers(0, 2**31))
def test_arbitrary_batches_match_protobuf(batch, first_index):
    assert_same(batch, first_index)
