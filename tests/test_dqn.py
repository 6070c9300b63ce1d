"""DQN pieces and the whole loop on a chain MDP with exact Q-values."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.algos.dqn.agent import DQNHParams, epsilon_at, make_dqn
from jaxrl_hb.algos.dqn.networks import MLPQNetwork, NatureQNetwork
from jaxrl_hb.buffers import make_uniform_buffer
from jaxrl_hb.envs.probe import ChainProbe
from jaxrl_hb.networks import lecun_normal_1d
from jaxrl_hb.train import make_train
from jaxrl_hb.types import Transition


def dqn_hparams(**overrides) -> DQNHParams:
    values = dict(
        gamma=0.9,
        lr=1e-3,
        epsilon_start=1.0,
        epsilon_end=0.1,
        explore_steps=2000,
        learning_starts=200,
        memory_size=4096,
        target_update_every=50,
    )
    values.update(overrides)
    ints = ("explore_steps", "learning_starts", "memory_size", "target_update_every")
    return DQNHParams(
        **{k: jnp.asarray(v, jnp.int32 if k in ints else jnp.float32) for k, v in values.items()}
    )


def test_epsilon_falls_linearly_then_stays():
    hp = dqn_hparams(epsilon_start=1.0, epsilon_end=0.1, explore_steps=800_000)
    steps = jnp.array([0, 400_000, 800_000, 2_000_000])
    np.testing.assert_allclose(
        jax.vmap(lambda s: epsilon_at(hp, s))(steps), [1, 0.55, 0.1, 0.1], rtol=1e-6
    )


@pytest.mark.parametrize("shape", [(8, 8, 4, 32), (3, 3, 64, 64), (3136, 512)])
def test_flat_kernel_init_draws_flax_lecun_normal(shape):
    key = jax.random.key(7)
    ours = lecun_normal_1d(key, shape)
    assert ours.shape == shape
    np.testing.assert_allclose(ours, nn.initializers.lecun_normal()(key, shape), rtol=1e-6)
    assert abs(float(ours.std()) - (1.0 / np.prod(shape[:-1])) ** 0.5) < 0.05 * float(ours.std())


def test_nature_network_shapes_and_parameter_count():
    net = NatureQNetwork(num_actions=4)
    params = net.init(jax.random.key(0), jnp.zeros((1, 4, 84, 84), jnp.uint8))
    q = net.apply(params, jnp.zeros((3, 4, 84, 84), jnp.uint8))
    assert q.shape == (3, 4)
    # conv 8x8x4x32, 4x4x32x64, 3x3x64x64, dense 3136x512, 512x4 (with biases): Mnih et al.
    expected = (8 * 8 * 4 + 1) * 32 + (4 * 4 * 32 + 1) * 64 + (3 * 3 * 64 + 1) * 64
    expected += (7 * 7 * 64 + 1) * 512 + (512 + 1) * 4
    assert sum(x.size for x in jax.tree.leaves(params)) == expected


def _chain_run(double: bool, chunks=60, seed=0):
    env = ChainProbe(num_envs=8, length=5)
    agent = make_dqn(MLPQNetwork((64, 64), 2), jnp.zeros((env.obs_dim,)), 2, double=double)
    example = Transition(
        obs=jnp.zeros((env.obs_dim,)),
        action=jnp.zeros((), jnp.int32),
        reward=jnp.zeros(()),
        next_obs=jnp.zeros((env.obs_dim,)),
        terminated=jnp.zeros((), bool),
    )
    buffer = make_uniform_buffer(4096, 64, env.num_envs, example)
    trainer = make_train(env, agent, buffer, steps_per_chunk=25, updates_per_step=2)
    hp = dqn_hparams()
    run_chunk = jax.jit(trainer.run_chunk)
    state = jax.jit(trainer.init)(jax.random.key(seed), hp)
    for _ in range(chunks):
        state, metrics = run_chunk(state, hp)
    obs = jax.nn.one_hot(jnp.arange(env.length - 1), env.length)
    q = MLPQNetwork((64, 64), 2).apply(state.agent.params, obs)
    return np.asarray(q), np.asarray(env.optimal_q(0.9)), metrics


@pytest.mark.parametrize("double", [True, False])
def test_dqn_learns_exact_chain_values(double):
    q, q_star, metrics = _chain_run(double)
    np.testing.assert_allclose(q, q_star, atol=0.05)
    assert (q.argmax(axis=1) == 1).all()  # right is optimal everywhere
    assert np.isfinite(metrics.agent["loss"]) and metrics.updates > 0


def test_target_network_is_copied_every_c_updates():
    agent = make_dqn(MLPQNetwork((8,), 2), jnp.zeros((3,)), 2)
    hp = dqn_hparams(target_update_every=3, lr=0.1)
    state = agent.init(jax.random.key(0), hp)
    batch = Transition(
        obs=jnp.eye(3),
        action=jnp.array([0, 1, 0]),
        reward=jnp.ones(3),
        next_obs=jnp.eye(3),
        terminated=jnp.array([False, True, False]),
    )
    update = jax.jit(agent.update)
    first_target = state.target_params
    for n in range(1, 7):
        state, _ = update(state, batch, hp, jax.random.key(n))
        same_as_online = jax.tree.map(np.array_equal, state.target_params, state.params)
        unchanged = jax.tree.map(np.array_equal, state.target_params, first_target)
        if n % 3 == 0:
            assert all(jax.tree.leaves(same_as_online))
            first_target = state.target_params
        else:
            assert not all(jax.tree.leaves(same_as_online)) and all(jax.tree.leaves(unchanged))
