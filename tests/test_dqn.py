"""DQN pieces and the whole loop on a chain MDP with exact Q-values."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.algos.dqn.agent import (
    RESET_STREAM,
    annealed_view,
    epsilon_at,
    evaluated,
    make_dqn,
)
from jaxrl_hb.algos.dqn.networks import MLPQNetwork, NatureQNetwork
from jaxrl_hb.core.networks import lecun_normal_1d
from jaxrl_hb.core.trees import Transition
from jaxrl_hb.engine.loop import make_jax_env_loop
from jaxrl_hb.envs.probe import ChainProbe
from jaxrl_hb.launch.config import hparams_class
from jaxrl_hb.replay.uniform import make_uniform_buffer

from helpers import single_lane


def dqn_hparams(**overrides):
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
    return hparams_class("dqn")(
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


def _chain_run(double: bool, chunks=60, seed=0, dtype=jnp.float32, reset_every=0):
    env = ChainProbe(num_envs=8, length=5)
    network = MLPQNetwork((64, 64), 2, dtype=dtype)
    agent = make_dqn(network, jnp.zeros((env.obs_dim,)), 2, double=double, reset_every=reset_every)
    example = Transition(
        obs=jnp.zeros((env.obs_dim,)),
        action=jnp.zeros((), jnp.int32),
        reward=jnp.zeros(()),
        next_obs=jnp.zeros((env.obs_dim,)),
        terminated=jnp.zeros((), bool),
    )
    buffer = make_uniform_buffer(4096, 64, env.num_envs, example)
    trainer = single_lane(make_jax_env_loop(env, agent, buffer, 25, updates_per_step=2))
    hp = dqn_hparams()
    run_chunk = jax.jit(trainer.run_chunk)
    state = jax.jit(trainer.init)(jax.random.key(seed), hp)
    for _ in range(chunks):
        state, metrics = run_chunk(state, hp)
    obs = jax.nn.one_hot(jnp.arange(env.length - 1), env.length)
    q = network.apply(state.agent.params, obs)
    return np.asarray(q), np.asarray(env.optimal_q(0.9)), metrics


@pytest.mark.parametrize("double", [True, False])
def test_dqn_learns_exact_chain_values(double):
    q, q_star, metrics = _chain_run(double)
    np.testing.assert_allclose(q, q_star, atol=0.05)
    assert (q.argmax(axis=1) == 1).all()  # right is optimal everywhere
    assert np.isfinite(metrics.agent["loss"]) and metrics.updates > 0


def test_dqn_learns_exact_chain_values_in_bfloat16():
    """Mixed precision (bfloat16 compute, float32 parameters and loss) learns the same
    values: bfloat16's 8-bit mantissa rounds each layer's output by up to 0.4%, so the
    tolerance is 0.06 where float32's is 0.05 (Q* is at most 1)."""
    q, q_star, metrics = _chain_run(double=True, dtype=jnp.bfloat16)
    assert q.dtype == np.float32
    np.testing.assert_allclose(q, q_star, atol=0.06)
    assert (q.argmax(axis=1) == 1).all()


def test_dqn_learns_exact_chain_values_after_a_reset():
    """A reset at update 1500 of ~2950 (the MLP has no conv encoder: every layer is drawn
    afresh, Adam restarts) and the values are relearned from the replay to the same
    tolerance."""
    q, q_star, metrics = _chain_run(double=True, reset_every=1500)
    # 50 updates per chunk, the first chunk warming up (200 env steps): 60 chunks make
    # 2,950 updates, so exactly one reset, at 1,500
    assert int(metrics.updates) == 50
    np.testing.assert_allclose(q, q_star, atol=0.05)
    assert (q.argmax(axis=1) == 1).all()


class TinyConvQ(nn.Module):
    """A conv encoder and a dense head on [..., 6, 6, 2] inputs: the shape of the Nature
    CNN's parameter tree (Conv_*, then Dense_*) at a test's size."""

    @nn.compact
    def __call__(self, obs):
        x = nn.relu(nn.Conv(4, (3, 3))(obs))
        x = nn.relu(nn.Dense(8)(x.reshape(x.shape[:-3] + (-1,))))
        return nn.Dense(3)(x)


def _tiny_batch() -> Transition:
    """A fixed batch of 5 TinyConvQ transitions [5, 6, 6, 2] with 3 actions."""
    obs = jax.random.uniform(jax.random.key(0), (5, 6, 6, 2))
    return Transition(
        obs=obs,
        action=jnp.array([0, 1, 2, 0, 1]),
        reward=jnp.arange(5.0),
        next_obs=obs[::-1],
        terminated=jnp.array([False, True, False, False, True]),
    )


def _three_updates(**settings):
    """(plain, other, fresh): TinyConvQ's state after 3 jitted updates on `_tiny_batch`
    from the same init and keys, by a plain DQN and by one built with `settings`, and the
    draw a reset at the third update takes. Asserts the first two updates are the same,
    bit for bit, when `settings` reset at update 3."""
    net, batch = TinyConvQ(), _tiny_batch()
    obs = batch.obs
    hp = dqn_hparams(lr=0.01)
    plain, other = make_dqn(net, obs[0], 3), make_dqn(net, obs[0], 3, **settings)
    state = plain.init(jax.random.key(1), hp)
    a, b = state, state
    for n in range(1, 4):
        key = jax.random.key(10 + n)
        a, _ = jax.jit(plain.update)(a, batch, hp, key)
        b, _ = jax.jit(other.update)(b, batch, hp, key)
        if n < 3 and settings.get("reset_every") == 3:  # no reset yet: the same update
            assert all(jax.tree.leaves(jax.tree.map(np.array_equal, a, b)))
    fresh = net.init(jax.random.fold_in(key, RESET_STREAM), obs[:1])["params"]
    return a, b, fresh


def test_a_reset_draws_the_dense_layers_afresh_and_keeps_the_encoder():
    a, b, fresh = _three_updates(reset_every=3)
    kept, got = a.params["params"], b.params["params"]
    assert sorted(got) == ["Conv_0", "Dense_0", "Dense_1"]
    # the encoder has all three updates; the dense layers are a fresh draw
    assert all(jax.tree.leaves(jax.tree.map(np.array_equal, got["Conv_0"], kept["Conv_0"])))
    for name in ("Dense_0", "Dense_1"):
        assert all(jax.tree.leaves(jax.tree.map(np.array_equal, got[name], fresh[name])))
        assert not np.array_equal(got[name]["kernel"], kept[name]["kernel"])
    # Adam restarts for every layer; the update count and the target go on
    adam = b.opt_state  # optax's ScaleByAdamState
    assert int(adam.count) == 0
    assert all(float(jnp.abs(x).max()) == 0 for x in jax.tree.leaves(adam.mu))
    assert int(b.updates) == 3
    assert all(jax.tree.leaves(jax.tree.map(np.array_equal, b.target_params, a.target_params)))


def test_a_shrinking_reset_moves_the_encoder_towards_a_fresh_draw():
    """encoder_keep 0.25: the encoder becomes 0.25 * its trained weights + 0.75 * the
    fresh draw's; the dense layers are the fresh draw's, as with a plain reset."""
    a, b, fresh = _three_updates(reset_every=3, encoder_keep=0.25)
    trained, got = a.params["params"], b.params["params"]
    for leaf in ("kernel", "bias"):
        want = 0.25 * trained["Conv_0"][leaf] + 0.75 * fresh["Conv_0"][leaf]
        np.testing.assert_allclose(got["Conv_0"][leaf], want, rtol=1e-6, atol=1e-7)
    assert not np.allclose(got["Conv_0"]["kernel"], trained["Conv_0"]["kernel"])
    np.testing.assert_array_equal(got["Dense_1"]["kernel"], fresh["Dense_1"]["kernel"])


def test_weight_decay_takes_lr_times_decay_times_params_off_each_update():
    """Three updates with decay 0.5 at lr 0.01, against the plain ones: Adam's step is the
    same function of the gradients, so the difference is the decay's alone. With zero
    decay the update is the plain one, bit for bit."""
    a, b, _ = _three_updates(weight_decay=0.0)
    assert all(jax.tree.leaves(jax.tree.map(np.array_equal, a, b)))
    # One update from a shared state, so the only difference is the decay term.
    net, batch = TinyConvQ(), _tiny_batch()
    obs = batch.obs
    hp, key = dqn_hparams(lr=0.01), jax.random.key(3)
    plain, decaying = make_dqn(net, obs[0], 3), make_dqn(net, obs[0], 3, weight_decay=0.5)
    start = plain.init(jax.random.key(1), hp)
    p, _ = plain.update(start, batch, hp, key)
    d, _ = decaying.update(start, batch, hp, key)
    want = jax.tree.map(lambda new, old: new - 0.01 * 0.5 * old, p.params, start.params)
    for got, expected in zip(jax.tree.leaves(d.params), jax.tree.leaves(want), strict=True):
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-7)
    # Adam's moments see the gradients only, not the decay
    for x, y in zip(jax.tree.leaves(d.opt_state), jax.tree.leaves(p.opt_state), strict=True):
        np.testing.assert_array_equal(x, y)


def test_nature_network_in_bfloat16_keeps_float32_params_and_outputs(dueling=True):
    frames = jax.random.randint(jax.random.key(1), (8, 4, 84, 84), 0, 256).astype(jnp.uint8)
    full = NatureQNetwork(num_actions=4, dueling=dueling)
    mixed = NatureQNetwork(num_actions=4, dueling=dueling, dtype=jnp.bfloat16)
    params = full.init(jax.random.key(0), frames[:1])
    # The same parameter tree, all float32: checkpoints and exports do not change.
    mixed_params = mixed.init(jax.random.key(0), frames[:1])
    assert jax.tree.structure(params) == jax.tree.structure(mixed_params)
    assert {x.dtype for x in jax.tree.leaves(mixed_params)} == {jnp.dtype(jnp.float32)}
    q_full, q_mixed = full.apply(params, frames), mixed.apply(params, frames)
    assert q_mixed.dtype == jnp.float32
    # Five bfloat16 layers: within 3% of the float32 Q-values' scale.
    scale = float(jnp.abs(q_full).max())
    assert float(jnp.abs(q_mixed - q_full).max()) < 0.03 * scale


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


def _chain_n_step_batch(env: ChainProbe, n: int, gamma: float) -> Transition:
    """Every (state, action) of the chain as an n-step transition: the action, then up to
    n - 1 optimal (right) steps, stopped at the goal. With the optimal continuation the
    n-step target's fixed point is Q* itself."""
    rows = []
    for s in range(env.length - 1):
        for a in (0, 1):
            position, ret, done, m = s, 0.0, False, 0
            for k in range(n):
                step = 1 if (a if k == 0 else 1) else -1  # the action, then right
                position = min(max(position + step, 0), env.length - 1)
                done, m = position == env.length - 1, k + 1
                reward = float(done)
                ret += gamma**k * reward
                if done:
                    break
            rows.append((s, a, ret, position, done, 0.0 if done else gamma**m))
    s, a, ret, nxt, done, discount = map(np.array, zip(*rows))
    return Transition(
        obs=jax.nn.one_hot(s, env.length),
        action=jnp.asarray(a, jnp.int32),
        reward=jnp.asarray(ret, jnp.float32),
        next_obs=jax.nn.one_hot(nxt, env.length),
        terminated=jnp.asarray(done),
        discount=jnp.asarray(discount, jnp.float32),
    )


@pytest.mark.parametrize("shared_target", [False, True])
def test_n_step_targets_reach_the_exact_chain_values(shared_target):
    env, gamma = ChainProbe(num_envs=1, length=5), 0.9
    batch = _chain_n_step_batch(env, n=3, gamma=gamma)
    # From state 0, right: no reward in 3 steps, then bootstrap gamma^3 * Q*(3, right).
    assert float(batch.reward[1]) == 0.0 and float(batch.discount[1]) == pytest.approx(0.729)
    agent = make_dqn(MLPQNetwork((64, 64), 2), jnp.zeros((5,)), 2, shared_target=shared_target)
    hp = dqn_hparams(gamma=gamma, target_update_every=1 if shared_target else 20)
    state = agent.init(jax.random.key(0), hp)

    @jax.jit
    def train(state):
        def one(state, key):
            return agent.update(state, batch, hp, key)[0], None

        return jax.lax.scan(one, state, jax.random.split(jax.random.key(1), 3000))[0]

    state = train(state)
    q = MLPQNetwork((64, 64), 2).apply(state.params, jnp.eye(5)[:4])
    np.testing.assert_allclose(q, env.optimal_q(gamma), atol=0.02)


def test_a_shared_target_equals_a_target_copied_every_update():
    net = MLPQNetwork((16,), 3)
    rng = np.random.default_rng(0)
    batch = Transition(
        obs=jnp.asarray(rng.normal(size=(8, 4)), jnp.float32),
        action=jnp.asarray(rng.integers(0, 3, 8), jnp.int32),
        reward=jnp.asarray(rng.normal(size=8), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(8, 4)), jnp.float32),
        terminated=jnp.asarray(rng.random(8) < 0.2),
    )
    hp = dqn_hparams(target_update_every=1, lr=0.05)
    states = []
    for shared in (False, True):
        agent = make_dqn(net, jnp.zeros((4,)), 3, double=True, shared_target=shared)
        state = agent.init(jax.random.key(0), hp)
        for n in range(5):
            state, _ = jax.jit(agent.update)(state, batch, hp, jax.random.key(n))
        states.append(state)
    copied, shared = states
    for a, b in zip(jax.tree.leaves(copied.params), jax.tree.leaves(shared.params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    # The copied target follows the params; the shared one keeps no copy: init's stays.
    for a, b in zip(jax.tree.leaves(copied.target_params), jax.tree.leaves(copied.params)):
        np.testing.assert_array_equal(a, b)
    initial = agent.init(jax.random.key(0), hp).params
    for a, b in zip(jax.tree.leaves(shared.target_params), jax.tree.leaves(initial), strict=True):
        np.testing.assert_array_equal(a, b)


def test_random_shift_moves_each_stack_by_its_own_offset_within_the_edge_padding():
    from jaxrl_hb.algos.dqn.augment import random_shift

    rng = np.random.default_rng(0)
    stacks = rng.integers(0, 256, (64, 4, 84, 84), np.uint8)
    shifted = np.asarray(random_shift(jax.random.key(3), jnp.asarray(stacks)))
    assert shifted.shape == stacks.shape and shifted.dtype == np.uint8
    padded = np.pad(stacks, ((0, 0), (0, 0), (4, 4), (4, 4)), mode="edge")
    offsets = []
    for i in range(64):  # each crop is one of the 81 windows of its padded stack
        found = [
            (dy, dx)
            for dy in range(9)
            for dx in range(9)
            if np.array_equal(shifted[i], padded[i, :, dy : dy + 84, dx : dx + 84])
        ]
        assert len(found) == 1
        offsets.append(found[0])
    assert len(set(offsets)) > 20  # drawn per stack, not one shift for the batch
    # s and s' get their own shifts inside the update (different keys).
    again = np.asarray(random_shift(jax.random.key(4), jnp.asarray(stacks)))
    assert not np.array_equal(again, shifted)


def test_dueling_head_advantage_is_mean_zero_and_q_averages_to_the_value():
    from jaxrl_hb.algos.dqn.networks import DuelingHead

    head = DuelingHead(num_actions=4, hidden=32)
    features = jax.random.normal(jax.random.key(0), (10, 50))
    params = head.init(jax.random.key(1), features)
    q = head.apply(params, features)
    value, advantage = head.apply(params, features, method=DuelingHead.streams)
    assert q.shape == (10, 4) and value.shape == (10, 1)
    np.testing.assert_allclose(q.mean(axis=-1), value[:, 0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(q - value, advantage - advantage.mean(-1, keepdims=True), atol=1e-6)
    net = NatureQNetwork(num_actions=4, dueling=True)
    stacks = jnp.zeros((2, 4, 84, 84), jnp.uint8)
    assert net.apply(net.init(jax.random.key(0), stacks[:1]), stacks).shape == (2, 4)


@pytest.mark.parametrize("dueling", [True, False])
def test_head_width_sets_the_head_layers_and_zero_keeps_the_default(dueling):
    """head_width=0 is the head's own width (256 per dueling stream, 512 plain): the same
    parameters and Q-values as leaving it out; another width changes only the head."""
    from jaxrl_hb.algos.dqn.networks import PLAIN_HEAD_WIDTH, DuelingHead

    stacks = jax.random.randint(jax.random.key(3), (2, 4, 84, 84), 0, 256).astype(jnp.uint8)
    own = DuelingHead.hidden if dueling else PLAIN_HEAD_WIDTH
    default = NatureQNetwork(num_actions=4, dueling=dueling)
    params = default.init(jax.random.key(0), stacks[:1])
    same = NatureQNetwork(num_actions=4, dueling=dueling, head_width=0)
    explicit = NatureQNetwork(num_actions=4, dueling=dueling, head_width=own)
    for net in (same, explicit):
        other = net.init(jax.random.key(0), stacks[:1])
        for x, y in zip(jax.tree.leaves(params), jax.tree.leaves(other), strict=True):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(default.apply(params, stacks), same.apply(params, stacks))
    narrow = NatureQNetwork(num_actions=4, dueling=dueling, head_width=64)
    narrow_params = narrow.init(jax.random.key(0), stacks[:1])["params"]
    shapes = jax.tree.map(lambda x: x.shape, narrow_params)
    if dueling:
        head = shapes["DuelingHead_0"]
        assert head["value"]["kernel"] == head["advantage"]["kernel"] == (3136, 64)
        assert (head["value_out"]["kernel"], head["advantage_out"]["kernel"]) == ((64, 1), (64, 4))
    else:
        assert (shapes["Dense_0"]["kernel"], shapes["Dense_1"]["kernel"]) == ((3136, 64), (64, 4))
    # The encoder is untouched: same shapes, same draws.
    for name in ("Conv_0", "Conv_1", "Conv_2"):
        np.testing.assert_array_equal(
            narrow_params[name]["kernel"], params["params"][name]["kernel"]
        )
    assert narrow.apply({"params": narrow_params}, stacks).shape == (2, 4)


def test_run_config_head_width_reaches_the_built_network():
    """--head-width 64 in a run config builds the agent whose dueling streams have 64
    units, which checkpoints, evaluation and exported policies all rebuild from."""
    from jaxrl_hb.algos import ALGOS
    from jaxrl_hb.launch.config import from_preset, validate

    config = validate(from_preset("default", algo="dqn", head_width=64))
    params = ALGOS["dqn"].build_agent(config).init(jax.random.key(0), None).params
    head = params["params"]["DuelingHead_0"]
    assert head["value"]["kernel"].shape == head["advantage"]["kernel"].shape == (3136, 64)


def test_annealing_moves_horizon_and_discount_geometrically():
    """BBF's schedule, 10 -> 3 and 0.97 -> 0.997 over 10k updates: the ends, the middle
    (geometric means, the discount's through 1 - gamma), and flat after the span."""
    view = jax.jit(lambda since: annealed_view(since, 10_000, 10, 3, 0.97, 0.997))
    for since, horizon, gamma in [
        (0, 10, 0.97),
        (5_000, round(10 * 0.3**0.5), 1 - 0.03 * 0.1**0.5),  # 5.48 -> 5
        (10_000, 3, 0.997),
        (25_000, 3, 0.997),
    ]:
        got = view(jnp.int32(since))
        assert got.horizon.dtype == jnp.int32 and int(got.horizon) == horizon
        assert float(got.gamma) == pytest.approx(gamma, rel=1e-6)


def test_the_replay_view_restarts_its_annealing_at_every_reset():
    net, obs = TinyConvQ(), _tiny_batch().obs
    settings = dict(anneal_updates=4, n_step=8, n_step_final=2, gamma_start=0.9)
    agent = make_dqn(net, obs[0], 3, reset_every=6, **settings)
    hp = dqn_hparams(gamma=0.99)
    state = agent.init(jax.random.key(0), hp)
    views = [agent.replay_view(state.replace(updates=jnp.int32(u)), hp) for u in range(13)]
    horizons = [int(v.horizon) for v in views]
    assert horizons[:6] == horizons[6:12] and horizons[12] == 8  # restarted at 6 and 12
    assert horizons[:6] == [8, 6, 4, 3, 2, 2]  # 8 * 0.25^(u/4), rounded
    assert float(views[0].gamma) == pytest.approx(0.9) and float(views[5].gamma) == (
        pytest.approx(0.99)
    )
    assert make_dqn(net, obs[0], 3).replay_view is None  # no annealing: the loop's hparams


def test_one_step_targets_take_the_annealed_discount():
    """With one-step targets the update itself reads the discount: at update 0 of an
    annealing from 0.5 it is the plain update at gamma 0.5, bit for bit."""
    net, batch = TinyConvQ(), _tiny_batch()
    annealing = make_dqn(net, batch.obs[0], 3, anneal_updates=100, gamma_start=0.5)
    plain = make_dqn(net, batch.obs[0], 3)
    hp, key = dqn_hparams(lr=0.01, gamma=0.99), jax.random.key(3)
    state = plain.init(jax.random.key(1), hp)
    got, _ = jax.jit(annealing.update)(state, batch, hp, key)
    want, _ = jax.jit(plain.update)(state, batch, hp.replace(gamma=jnp.float32(0.5)), key)
    assert all(jax.tree.leaves(jax.tree.map(np.array_equal, got, want)))
    other, _ = jax.jit(plain.update)(state, batch, hp, key)
    assert not np.array_equal(
        other.params["params"]["Dense_1"]["kernel"], got.params["params"]["Dense_1"]["kernel"]
    )


def test_an_averaged_q_network_trains_as_the_plain_one_and_evaluates_as_its_average():
    """policy_average_tau 0.25: the params are the plain DQN's bit for bit, the average
    is the Polyak sequence of them, `greedy` acts with the average while `act` (training)
    acts with the params, and `without_average` gives the params back to evaluation."""
    net, batch = TinyConvQ(), _tiny_batch()
    hp = dqn_hparams(lr=0.05, epsilon_start=0.0, epsilon_end=0.0)
    plain = make_dqn(net, batch.obs[0], 3)
    averaging = make_dqn(net, batch.obs[0], 3, policy_average_tau=0.25)
    a = plain.init(jax.random.key(1), hp)
    b = averaging.init(jax.random.key(1), hp)
    assert a.average_params == {}
    want = a.params
    for n in range(3):
        key = jax.random.key(20 + n)
        a, _ = jax.jit(plain.update)(a, batch, hp, key)
        b, _ = jax.jit(averaging.update)(b, batch, hp, key)
        want = jax.tree.map(lambda avg, p: 0.25 * p + 0.75 * avg, want, a.params)
    assert all(jax.tree.leaves(jax.tree.map(np.array_equal, a.params, b.params)))
    for got, ref in zip(jax.tree.leaves(b.average_params), jax.tree.leaves(want)):
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-7)
    # Which network acts: give the state an average far from its params (another draw).
    obs = jax.random.uniform(jax.random.key(5), (64, 6, 6, 2))
    other = b.replace(average_params=net.init(jax.random.key(99), obs[:1]))
    by_average = np.asarray(jnp.argmax(net.apply(other.average_params, obs), axis=-1))
    by_params = np.asarray(jnp.argmax(net.apply(other.params, obs), axis=-1))
    assert (by_average != by_params).any()  # the two networks disagree somewhere
    np.testing.assert_array_equal(averaging.greedy(other, obs), by_average)
    np.testing.assert_array_equal(averaging.act(other, obs, jax.random.key(0), hp, 0), by_params)
    np.testing.assert_array_equal(
        averaging.act(evaluated(other), obs, jax.random.key(0), hp, 0), by_average
    )
    np.testing.assert_array_equal(
        averaging.greedy(averaging.without_average(other), obs), by_params
    )
    assert plain.without_average is None


def test_a_reset_restarts_the_average_with_the_network():
    net, batch = TinyConvQ(), _tiny_batch()
    agent = make_dqn(net, batch.obs[0], 3, reset_every=2, policy_average_tau=0.1)
    hp = dqn_hparams(lr=0.05)
    state = agent.init(jax.random.key(1), hp)
    state, _ = jax.jit(agent.update)(state, batch, hp, jax.random.key(2))
    assert not np.array_equal(
        state.average_params["params"]["Dense_1"]["kernel"],
        state.params["params"]["Dense_1"]["kernel"],
    )
    state, _ = jax.jit(agent.update)(state, batch, hp, jax.random.key(3))  # the reset
    assert all(jax.tree.leaves(jax.tree.map(np.array_equal, state.average_params, state.params)))
