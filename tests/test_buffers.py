import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.replay.uniform import buffer_nbytes, make_uniform_buffer


def _example():
    return {"x": jnp.zeros((2,), jnp.float32), "i": jnp.zeros((), jnp.int32)}


def _items(start, n):
    ids = jnp.arange(start, start + n, dtype=jnp.int32)
    return {"x": jnp.stack([ids, -ids], axis=-1).astype(jnp.float32), "i": ids}


class ReferenceRing:
    """The obvious list-based ring buffer the functional one must agree with."""

    def __init__(self, capacity):
        self.capacity, self.slots, self.pos = capacity, [None] * capacity, 0

    def add(self, items):
        for item in items:
            self.slots[self.pos] = item
            self.pos = (self.pos + 1) % self.capacity

    def contents(self):
        return sorted(s for s in self.slots if s is not None)


def test_wraparound_matches_reference_ring():
    buf = make_uniform_buffer(memory_size=10, batch_size=4, add_batch_size=3, example=_example())
    state, ref = buf.init(), ReferenceRing(10)
    add = jax.jit(buf.add)
    for step in range(9):  # 27 items through 10 slots: wraps twice, not aligned to 3
        items = _items(3 * step, 3)
        state = add(state, items)
        ref.add([int(i) for i in items["i"]])
        filled = np.asarray(state.data["i"])[: int(state.size)]
        assert sorted(filled.tolist()) == ref.contents()
        np.testing.assert_array_equal(
            np.asarray(state.data["x"])[: int(state.size), 0], filled.astype(np.float32)
        )
    assert int(state.size) == 10
    assert int(state.position) == 27 % 10


def test_samples_only_filled_slots():
    buf = make_uniform_buffer(
        memory_size=1000, batch_size=512, add_batch_size=4, example=_example()
    )
    state = buf.add(buf.add(buf.init(), _items(1, 4)), _items(5, 4))  # ids 1..8 filled
    batch = jax.jit(buf.sample)(state, jax.random.key(0))
    ids = np.asarray(batch["i"])
    assert ids.shape == (512,)
    assert set(ids.tolist()) == set(range(1, 9))  # every filled slot, never an empty one
    np.testing.assert_array_equal(np.asarray(batch["x"])[:, 1], -ids.astype(np.float32))


def test_live_capacity_below_allocation_wraps_there():
    buf = make_uniform_buffer(memory_size=16, batch_size=2, add_batch_size=2, example=_example())
    state = buf.init(capacity=5)
    for step in range(6):
        state = buf.add(state, _items(2 * step, 2))
    assert int(state.size) == 5
    assert sorted(np.asarray(state.data["i"])[:5].tolist()) == [7, 8, 9, 10, 11]
    assert np.all(np.asarray(state.data["i"])[5:] == 0)  # slots past the live capacity unused


def test_vmapped_lanes_with_different_capacities_match_single_lanes():
    buf = make_uniform_buffer(memory_size=12, batch_size=3, add_batch_size=2, example=_example())
    caps = jnp.array([4, 12])
    states = jax.vmap(buf.init)(caps)
    for step in range(5):
        items = jax.tree.map(lambda x: jnp.stack([x, x + 100]), _items(2 * step, 2))
        states = jax.vmap(buf.add)(states, items)
    for lane, cap in enumerate([4, 12]):
        single = buf.init(cap)
        for step in range(5):
            single = buf.add(single, jax.tree.map(lambda x: x + 100 * lane, _items(2 * step, 2)))
        lane_state = jax.tree.map(lambda x: x[lane], states)
        np.testing.assert_array_equal(lane_state.data["i"], single.data["i"])
        assert int(lane_state.size) == int(single.size)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(memory_size=0, batch_size=1, add_batch_size=1), "memory_size=0"),
        (dict(memory_size=8, batch_size=16, add_batch_size=1), "batch_size=16 is larger"),
        (dict(memory_size=8, batch_size=4, add_batch_size=9), "add_batch_size=9 is larger"),
        (dict(memory_size=8, batch_size=-1, add_batch_size=1), "batch_size=-1"),
    ],
)
def test_bad_sizes_are_refused_before_allocation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_uniform_buffer(example=_example(), **kwargs)


def test_nbytes_counts_every_leaf():
    assert buffer_nbytes(1000, _example()) == 1000 * (2 * 4 + 4)
