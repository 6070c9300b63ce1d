"""DDPG pieces and the whole loop on probe envs with known answers."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_hb.algos.ddpg.agent import td_target
from jaxrl_hb.core.agent import soft_update
from jaxrl_hb.core.trees import Transition

from helpers import probe_hparams, probe_trainer


def _train(trainer, hparams, chunks, seed=0):
    run_chunk = jax.jit(trainer.run_chunk)
    state = jax.jit(trainer.init)(jax.random.key(seed), hparams)
    for _ in range(chunks):
        state, metrics = run_chunk(state, hparams)
    return state, metrics


def test_td_target_cuts_only_at_termination():
    batch = Transition(
        obs=None,
        action=None,
        next_obs=None,
        reward=jnp.array([1.0, 1.0]),
        terminated=jnp.array([False, True]),
    )
    np.testing.assert_allclose(td_target(batch, jnp.array([10.0, 10.0]), 0.9), [10.0, 1.0])


def test_soft_update_is_polyak_average():
    out = soft_update({"w": jnp.array([0.0, 10.0])}, {"w": jnp.array([1.0, 0.0])}, 0.1)
    np.testing.assert_allclose(out["w"], [0.1, 9.0], rtol=1e-6)


def test_critic_converges_to_r_over_one_minus_gamma():
    """Constant reward 1, never terminated, truncated every 20 steps: Q = 1 / (1 - 0.9) = 10.

    Truncation must bootstrap: treating it as terminal would pull Q well below 10.
    """
    env, agent, trainer = probe_trainer(penalty=0.0)
    hparams = probe_hparams()
    state, metrics = _train(trainer, hparams, chunks=30)  # 3000 env steps, 3000 updates
    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    actions = jax.random.uniform(jax.random.key(2), (256, 1), minval=-1, maxval=1)
    from jaxrl_hb.algos.ddpg.networks import Critic

    only_critic = jax.tree.map(lambda x: x[0], state.agent.critic_params)  # ensemble of one
    q = Critic((32, 32)).apply(only_critic, obs, actions)
    np.testing.assert_allclose(float(jnp.mean(q)), 10.0, rtol=0.05)
    assert float(jnp.std(q)) < 0.5
    assert float(metrics.episode_return) == 20.0  # 20 steps of reward 1


def test_actor_finds_the_best_action_and_q_its_value():
    """Reward 1 - 2 |a - 0.5|^2: the policy must move to a = 0.5, and Q(s, mu(s)) to 10."""
    env, agent, trainer = probe_trainer(penalty=2.0)
    state, metrics = _train(trainer, probe_hparams(), chunks=40)
    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    action = agent.greedy(state.agent, obs)
    np.testing.assert_allclose(float(jnp.mean(action)), 0.5, atol=0.05)
    # started near 0 for every obs; a few rare (large-norm) noise obs may lag behind
    assert float(jnp.percentile(jnp.abs(action - 0.5), 95)) < 0.1
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.1)


def test_random_actions_before_learning_starts_then_policy_plus_noise():
    env, agent, trainer = probe_trainer()
    hparams = probe_hparams(exploration_noise=0.0)
    params = agent.init(jax.random.key(0), hparams)
    obs = jnp.zeros((512, env.obs_dim))
    early = agent.act(params, obs, jax.random.key(1), hparams, 0)
    late = agent.act(params, obs, jax.random.key(1), hparams, 64)
    assert float(jnp.std(early)) > 0.5  # uniform on [-1, 1] has std 0.58
    np.testing.assert_allclose(late, agent.greedy(params, obs))  # noise 0: exactly mu(s)


def test_twin_critics_with_smoothing_also_reach_r_over_one_minus_gamma():
    from helpers import probe_trainer as make

    env, agent, trainer = make(penalty=0.0, num_critics=2, policy_delay=2)
    hparams = probe_hparams(target_noise=0.2)
    state, metrics = _train(trainer, hparams, chunks=30)
    assert jax.tree.leaves(state.agent.critic_params)[0].shape[0] == 2
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.05)


def test_policy_delay_moves_actor_and_targets_every_second_update():
    env, agent, trainer = probe_trainer(num_critics=2, policy_delay=2)
    hparams = probe_hparams()
    state = agent.init(jax.random.key(0), hparams)
    batch = Transition(
        obs=jax.random.normal(jax.random.key(1), (32, env.obs_dim)),
        action=jax.random.uniform(jax.random.key(2), (32, 1)),
        reward=jnp.ones(32),
        next_obs=jax.random.normal(jax.random.key(3), (32, env.obs_dim)),
        terminated=jnp.zeros(32, bool),
    )
    update = jax.jit(agent.update)
    one, _ = update(state, batch, hparams, jax.random.key(4))
    two, _ = update(one, batch, hparams, jax.random.key(5))

    def same(a, b):
        return all(
            bool(jnp.array_equal(x, y))
            for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
        )

    assert not same(one.critic_params, state.critic_params)  # critics learn every update
    assert same(one.actor_params, state.actor_params)
    assert same(one.target_critic_params, state.target_critic_params)
    assert not same(two.actor_params, one.actor_params)
    assert not same(two.target_critic_params, one.target_critic_params)


def random_batches(obs_dim: int) -> Transition:
    """Two batches of 32 random transitions (leaves [2, 32, ...]), one terminal in each."""
    keys = jax.random.split(jax.random.key(7), 4)
    return Transition(
        obs=jax.random.normal(keys[0], (2, 32, obs_dim)),
        action=jax.random.uniform(keys[1], (2, 32, 1), minval=-1.0, maxval=1.0),
        reward=jax.random.normal(keys[2], (2, 32)),
        next_obs=jax.random.normal(keys[3], (2, 32, obs_dim)),
        terminated=jnp.array([[False] * 31 + [True]] * 2),
    )


def test_update_block_equals_select_based_updates_with_the_actor_computed_once():
    """update_block (policy_delay critic steps, then one actor step) gives the parameters of
    policy_delay calls of the reference `update`, for the same batches and keys."""
    env, agent, _ = probe_trainer(num_critics=2, policy_delay=2)
    hparams = probe_hparams(target_noise=0.2)
    state = agent.init(jax.random.key(0), hparams)
    batches = random_batches(env.obs_dim)
    update_keys = jax.random.split(jax.random.key(8), 2)
    update = jax.jit(agent.update)
    reference = state
    for i in range(2):
        reference, _ = update(
            reference, jax.tree.map(lambda x, i=i: x[i], batches), hparams, update_keys[i]
        )
    blocked, metrics = jax.jit(agent.update_block)(state, batches, hparams, update_keys)
    assert int(blocked.updates) == int(reference.updates) == 2
    for got, want in zip(jax.tree.leaves(blocked), jax.tree.leaves(reference), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    assert set(metrics) == {"critic_loss", "actor_loss", "q_mean"}


def test_update_block_skips_the_discarded_actor_gradient():
    """The compiled block does one actor backward pass, not policy_delay of them: it costs
    fewer FLOPs than policy_delay reference updates (XLA's own cost analysis)."""
    env, agent, _ = probe_trainer(num_critics=2, policy_delay=2)
    hparams = probe_hparams()
    state = agent.init(jax.random.key(0), hparams)
    batch = Transition(
        obs=jnp.zeros((2, 32, env.obs_dim)),
        action=jnp.zeros((2, 32, 1)),
        reward=jnp.zeros((2, 32)),
        next_obs=jnp.zeros((2, 32, env.obs_dim)),
        terminated=jnp.zeros((2, 32), bool),
    )
    keys = jax.random.split(jax.random.key(1), 2)

    def two_updates(state, batches, hparams, keys):
        for i in range(2):
            state, _ = agent.update(
                state, jax.tree.map(lambda x, i=i: x[i], batches), hparams, keys[i]
            )
        return state

    def flops(fn):
        return jax.jit(fn).lower(state, batch, hparams, keys).compile().cost_analysis()["flops"]

    assert flops(agent.update_block) < 0.9 * flops(two_updates)


# -- the CrossQ-style variant (batch renorm, no target networks, joint critic pass) -------


def test_batch_renorm_normalises_by_batch_then_moves_running_stats_by_momentum():
    from jaxrl_hb.core.networks import BatchRenorm

    x = jnp.array([[0.0, 10.0], [2.0, 14.0], [4.0, 18.0]])  # per feature: mean 2/14, var 8/3, 32/3
    layer = BatchRenorm(momentum=0.1, warmup_steps=1, epsilon=0.0)
    variables = layer.init(jax.random.key(0), x)
    # Warm-up (first training call): plain batch norm, running stats 10% of the way.
    y, updated = layer.apply(variables, x, train=True, mutable=["batch_stats"])
    np.testing.assert_allclose(y[:, 0], [-1.2247449, 0.0, 1.2247449], rtol=1e-5)
    stats = updated["batch_stats"]
    np.testing.assert_allclose(stats["mean"], [0.2, 1.4], rtol=1e-6)
    np.testing.assert_allclose(stats["var"], [0.9 + 0.1 * 8 / 3, 0.9 + 0.1 * 32 / 3], rtol=1e-6)
    # After warm-up: r and d pull the batch statistics towards the running ones, clipped.
    after = {"params": variables["params"], "batch_stats": stats}
    y2, _ = layer.apply(after, x, train=True, mutable=["batch_stats"])
    std, running_std = np.sqrt(8 / 3), np.sqrt(0.9 + 0.1 * 8 / 3)
    r = np.clip(std / running_std, 1 / 3, 3)
    d = np.clip((2.0 - 0.2) / running_std, -5, 5)
    np.testing.assert_allclose(y2[:, 0], (np.array([0, 2, 4]) - 2) / std * r + d, rtol=1e-5)
    # Evaluation: the running statistics alone.
    y3 = layer.apply(after, x, train=False)
    np.testing.assert_allclose(y3[:, 1], (x[:, 1] - 1.4) / np.sqrt(stats["var"][1]), rtol=1e-5)


def test_crossq_critic_converges_to_r_over_one_minus_gamma_without_target_networks():
    env, agent, trainer = probe_trainer(
        penalty=0.0, num_critics=2, policy_delay=2, batch_renorm=True
    )
    hparams = probe_hparams(target_noise=0.2)
    state, metrics = _train(trainer, hparams, chunks=30)
    assert state.agent.target_critic_params == {} and state.agent.target_actor_params == {}
    assert "batch_stats" in state.agent.critic_params
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.05)
    # Evaluated with the running statistics, on fresh (s, a): Q = 10 everywhere.
    from jaxrl_hb.algos.ddpg.networks import RenormCritic

    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    actions = jax.random.uniform(jax.random.key(2), (256, 1), minval=-1, maxval=1)
    first = jax.tree.map(lambda x: x[0], state.agent.critic_params)
    q = RenormCritic((32, 32)).apply(first, obs, actions, train=False)
    np.testing.assert_allclose(float(jnp.mean(q)), 10.0, rtol=0.05)


def test_crossq_actor_finds_the_best_action_and_q_its_value():
    env, agent, trainer = probe_trainer(penalty=2.0, policy_delay=2, batch_renorm=True)
    hparams = probe_hparams()
    state, metrics = _train(trainer, hparams, chunks=40)
    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    action = agent.greedy(state.agent, obs)
    np.testing.assert_allclose(float(jnp.mean(action)), 0.5, atol=0.05)
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.1)


def test_unit_norm_hidden_layers_keep_the_training_output_and_set_unit_columns():
    from jaxrl_hb.algos.ddpg.networks import RenormCritic
    from jaxrl_hb.core.networks import unit_norm_hidden_layers

    critic = RenormCritic((16, 8))
    obs = jax.random.normal(jax.random.key(1), (64, 3))
    actions = jax.random.uniform(jax.random.key(2), (64, 1), minval=-1, maxval=1)
    variables = critic.init(jax.random.key(0), obs, actions)
    # Weights far from unit norm, as training can leave them, and biases off zero.
    grown = jax.tree.map(lambda x: 3.0 * x, variables["params"])
    for index, name in enumerate(("Dense_0", "Dense_1")):
        bias = grown["RenormMLP_0"][name]["bias"]
        grown["RenormMLP_0"][name]["bias"] = jax.random.normal(jax.random.key(index), bias.shape)
    projected = unit_norm_hidden_layers(grown, num_hidden=2)
    for name in ("Dense_0", "Dense_1"):
        kernel = projected["RenormMLP_0"][name]["kernel"]
        np.testing.assert_allclose(jnp.linalg.norm(kernel, axis=0), 1.0, rtol=1e-5)
    out = projected["RenormMLP_0"]["Dense_2"]
    np.testing.assert_array_equal(out["kernel"], grown["RenormMLP_0"]["Dense_2"]["kernel"])

    def q(params):  # training mode: batch statistics, within batch renorm's warm-up
        stats = {"batch_stats": variables["batch_stats"]}
        return critic.apply({"params": params, **stats}, obs, actions, train=True,
                            mutable=["batch_stats"])[0]  # fmt: skip

    # Equal but for batch renorm's epsilon (1e-3 added to each unit's variance), which
    # weighs differently at another weight scale: 0.2% here, where the scale changes 3x.
    np.testing.assert_allclose(q(projected), q(grown), rtol=5e-3, atol=1e-3)
    # Its bias left as it was, a rescaled kernel would move the ReLU's kink: not equal.
    kernel_only = jax.tree.map(lambda x: x, grown)
    kernel_only["RenormMLP_0"]["Dense_0"]["kernel"] = projected["RenormMLP_0"]["Dense_0"]["kernel"]
    assert not np.allclose(q(kernel_only), q(grown), rtol=5e-2)


def test_crossq_with_weight_norm_finds_the_best_action_and_q_its_value():
    env, agent, trainer = probe_trainer(
        penalty=2.0, policy_delay=2, batch_renorm=True, weight_norm=True
    )
    state, metrics = _train(trainer, probe_hparams(), chunks=40)
    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    action = agent.greedy(state.agent, obs)
    np.testing.assert_allclose(float(jnp.mean(action)), 0.5, atol=0.05)
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.1)
    # Both networks' hidden layers stayed at unit norm per unit through 4,000 updates.
    critic = state.agent.critic_params["params"]["RenormMLP_0"]
    actor = state.agent.actor_params["params"]["RenormMLP_0"]
    for kernel in (
        critic["Dense_0"]["kernel"],
        critic["Dense_1"]["kernel"],
        actor["Dense_0"]["kernel"],
    ):
        np.testing.assert_allclose(jnp.linalg.norm(kernel, axis=-2), 1.0, rtol=1e-5)


def test_crossq_update_block_equals_select_based_updates():
    env, agent, _ = probe_trainer(num_critics=2, policy_delay=2, batch_renorm=True)
    hparams = probe_hparams(target_noise=0.2)
    state = agent.init(jax.random.key(0), hparams)
    batches = random_batches(env.obs_dim)
    update_keys = jax.random.split(jax.random.key(8), 2)
    reference = state
    for i in range(2):
        batch = jax.tree.map(lambda x, i=i: x[i], batches)
        reference, _ = jax.jit(agent.update)(reference, batch, hparams, update_keys[i])
    blocked, _ = jax.jit(agent.update_block)(state, batches, hparams, update_keys)
    for got, want in zip(jax.tree.leaves(blocked), jax.tree.leaves(reference), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


def test_averaged_actor_is_evaluated_and_leaves_training_unchanged():
    """actor_average_tau: the state's target_actor_params follow the actor by Polyak
    averaging on each actor step (batch renorm's int step counts copied), greedy acts
    with them, and everything the training reads is bit for bit the plain learner's."""
    from jaxrl_hb.algos.ddpg.networks import RenormActor

    env, plain, _ = probe_trainer(num_critics=2, policy_delay=2, batch_renorm=True)
    _, averaging, _ = probe_trainer(
        num_critics=2, policy_delay=2, batch_renorm=True, actor_average_tau=0.25
    )
    hparams = probe_hparams(target_noise=0.2)
    a = plain.init(jax.random.key(0), hparams)
    b = averaging.init(jax.random.key(0), hparams)
    assert a.target_actor_params == {}
    want = b.actor_params  # the average starts at the initial actor
    batches, keys = random_batches(env.obs_dim), jax.random.split(jax.random.key(8), 2)
    for _ in range(3):  # three blocks: three actor steps
        a, _ = jax.jit(plain.update_block)(a, batches, hparams, keys)
        b, _ = jax.jit(averaging.update_block)(b, batches, hparams, keys)
        want = soft_update(want, b.actor_params, 0.25)
    for field in ("actor_params", "critic_params", "actor_opt_state", "updates"):
        same = jax.tree.map(np.array_equal, getattr(a, field), getattr(b, field))
        assert all(jax.tree.leaves(same)), field
    for got, expected in zip(jax.tree.leaves(b.target_actor_params), jax.tree.leaves(want)):
        np.testing.assert_allclose(got, expected, rtol=1e-6)
    steps = jax.tree.leaves(b.target_actor_params["batch_stats"])
    assert [x.dtype for x in steps if x.ndim == 0] == [jnp.int32, jnp.int32]
    obs = jax.random.normal(jax.random.key(1), (16, env.obs_dim))
    actor = RenormActor((32,), 1, -1.0, 1.0)
    averaged = actor.apply(b.target_actor_params, obs, train=False)
    np.testing.assert_allclose(averaging.greedy(b, obs), averaged, rtol=1e-6)
    assert not np.allclose(averaging.greedy(b, obs), plain.greedy(a, obs))
    # without_average: the same greedy program acting as the trained actor (the plain one)
    assert plain.without_average is None
    as_actor = averaging.without_average(b)
    np.testing.assert_array_equal(averaging.greedy(as_actor, obs), plain.greedy(a, obs))
    assert as_actor.target_actor_params is b.actor_params
    # so an export holds the averaged actor's leaves, and only those
    from types import SimpleNamespace

    from jaxrl_hb.launch.policy import greedy_leaf_paths

    spec = SimpleNamespace(obs_shape=(env.obs_dim,), obs_dtype=np.float32)
    paths = greedy_leaf_paths(averaging, b, spec)
    assert paths and all(p.startswith(".target_actor_params") for p in paths), paths


def test_crossq_with_an_averaged_actor_finds_the_best_action():
    env, agent, trainer = probe_trainer(
        penalty=2.0, policy_delay=2, batch_renorm=True, actor_average_tau=0.05
    )
    state, metrics = _train(trainer, probe_hparams(), chunks=40)
    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    action = agent.greedy(state.agent, obs)  # the averaged actor's
    np.testing.assert_allclose(float(jnp.mean(action)), 0.5, atol=0.05)
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.1)


def test_crossq_at_two_updates_per_env_step_finds_the_best_action_and_q_its_value():
    # The default preset's replay ratio: 8 updates per vector step of 4 envs, in blocks
    # of policy_delay 2, played through an averaged actor.
    env, agent, trainer = probe_trainer(
        penalty=2.0, updates_per_step=8, policy_delay=2, batch_renorm=True, actor_average_tau=0.05
    )
    state, metrics = _train(trainer, probe_hparams(), chunks=40)  # the env steps of the others
    assert int(metrics.updates) == 25 * 8  # every period of the last chunk made 8
    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    action = agent.greedy(state.agent, obs)
    np.testing.assert_allclose(float(jnp.mean(action)), 0.5, atol=0.05)
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.1)
