"""SimbaV2-style hyperspherical layers (core/hyperspherical.py) and TD3 on them
(`make_ddpg(hyperspherical=True)`)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.algos.ddpg import config as ddpg_config
from jaxrl_hb.algos.ddpg.networks import VALUE_HORIZON, HyperActor, HyperCritic
from jaxrl_hb.core.agent import soft_update
from jaxrl_hb.core.errors import ConfigError
from jaxrl_hb.core.hyperspherical import (
    HyperBlock,
    HyperEncoder,
    RunningNorm,
    RunningRMS,
    Scaler,
    project_hyper_kernels,
)
from jaxrl_hb.launch.config import from_preset

from helpers import probe_hparams, probe_trainer

# The training loop with this learner in it stalls under jax 0.10.2 on CPU (the reason
# `validate` refuses it there); its updates outside the loop run on every version.
needs_loop = pytest.mark.skipif(
    ddpg_config.jax_release() < (0, 11), reason="the hyperspherical loop needs jax >= 0.11"
)


def kernels(tree) -> list:
    """Every HyperDense kernel in a params tree."""
    found = []
    for name, value in tree.items():
        if name.startswith("HyperDense"):
            found.append(value["kernel"])
        elif isinstance(value, dict):
            found += kernels(value)
    return found


def test_running_norm_takes_the_first_batch_then_pools_and_normalises_in_both_modes():
    a = jnp.array([[0.0, 10.0], [2.0, 14.0], [4.0, 18.0], [6.0, 22.0]])
    b = a + jnp.array([8.0, -4.0])
    layer = RunningNorm(momentum=0.01)
    variables = layer.init(jax.random.key(0), a)
    y, updated = layer.apply(variables, a, train=True, mutable=["batch_stats"])
    stats = updated["batch_stats"]
    np.testing.assert_allclose(stats["mean"], a.mean(0), rtol=1e-6)  # the first batch, exactly
    np.testing.assert_allclose(stats["var"], a.var(0), rtol=1e-6)
    np.testing.assert_allclose(y, (a - a.mean(0)) / jnp.sqrt(a.var(0)), rtol=1e-5)
    # The second call moves by max(1/2, momentum): the two equal batches pooled.
    both = jnp.concatenate([a, b])
    _, again = layer.apply({"batch_stats": stats}, b, train=True, mutable=["batch_stats"])
    np.testing.assert_allclose(again["batch_stats"]["mean"], both.mean(0), rtol=1e-6)
    np.testing.assert_allclose(again["batch_stats"]["var"], both.var(0), rtol=1e-5)
    assert int(again["batch_stats"]["calls"]) == 2
    # Acting: the running statistics, unchanged.
    acted = layer.apply({"batch_stats": again["batch_stats"]}, b)
    np.testing.assert_allclose(acted, (b - both.mean(0)) / jnp.sqrt(both.var(0)), rtol=1e-5)


def test_running_norm_moves_by_its_momentum_once_past_one_over_calls():
    layer = RunningNorm(momentum=0.25)
    x = jnp.ones((3, 1))
    stats = {"mean": jnp.zeros(1), "var": jnp.ones(1), "calls": jnp.asarray(9, jnp.int32)}
    _, updated = layer.apply({"batch_stats": stats}, x, train=True, mutable=["batch_stats"])
    # rate max(1/10, 0.25) = 0.25: mean 0.25, var 0.75 * (1 + 0.25 * 1) + 0.25 * 0
    np.testing.assert_allclose(updated["batch_stats"]["mean"], [0.25], rtol=1e-6)
    np.testing.assert_allclose(updated["batch_stats"]["var"], [0.9375], rtol=1e-6)


def test_running_rms_is_the_root_mean_square_of_what_it_saw():
    layer = RunningRMS()
    variables = layer.init(jax.random.key(0), jnp.zeros(()))
    rewards = jnp.array([3.0, -4.0, 0.0, 5.0])  # mean square 12.5
    rms, updated = layer.apply(variables, rewards, train=True, mutable=["batch_stats"])
    np.testing.assert_allclose(rms, math.sqrt(12.5), rtol=1e-6)
    np.testing.assert_allclose(layer.apply(updated, jnp.zeros(())), math.sqrt(12.5), rtol=1e-6)


def test_scaler_starts_at_start_and_its_parameter_at_scale():
    variables = Scaler(start=0.5, scale=0.01).init(jax.random.key(0), jnp.ones((2, 3)))
    np.testing.assert_allclose(variables["params"]["scaler"], [0.01] * 3)
    out = Scaler(start=0.5, scale=0.01).apply(variables, jnp.full((2, 3), 4.0))
    np.testing.assert_allclose(out, 2.0, rtol=1e-6)


def test_encoder_features_and_kernels_lie_on_the_unit_sphere():
    encoder = HyperEncoder((16, 16))
    x = 50.0 * jax.random.normal(jax.random.key(1), (8, 5))  # inputs far off unit scale
    variables = encoder.init(jax.random.key(0), x)
    features = encoder.apply(variables, x)
    assert features.shape == (8, 16)
    np.testing.assert_allclose(jnp.linalg.norm(features, axis=-1), 1.0, rtol=1e-5)
    found = kernels(variables["params"])
    # embedder: 6 -> 16 (the appended constant); each block: 16 -> 64 -> 16
    assert sorted(k.shape for k in found) == sorted([(6, 16)] + [(16, 64), (64, 16)] * 2)
    for kernel in found:
        np.testing.assert_allclose(jnp.linalg.norm(kernel, axis=0), 1.0, rtol=1e-5)


def test_a_block_starts_one_over_blocks_plus_one_of_the_way_to_its_mlp():
    """At init the LERP rate is 1/(num_blocks+1): the output is the normalised
    x + (y - x) / (num_blocks + 1) of the block's own MLP output y."""
    x = jax.random.normal(jax.random.key(1), (4, 8))
    x = x / jnp.linalg.norm(x, axis=-1, keepdims=True)
    block = HyperBlock(num_blocks=3)
    variables = block.init(jax.random.key(0), x)
    params = variables["params"]
    # The inner scaler starts and scales at sqrt(2/32): its factor is its parameter.
    np.testing.assert_allclose(params["Scaler_0"]["scaler"], math.sqrt(2.0 / 32), rtol=1e-6)
    inner = jax.nn.relu(x @ params["HyperDense_0"]["kernel"] * params["Scaler_0"]["scaler"])
    y = inner @ params["HyperDense_1"]["kernel"]
    y = y / jnp.linalg.norm(y, axis=-1, keepdims=True)
    want = x + (y - x) / 4.0
    want = want / jnp.linalg.norm(want, axis=-1, keepdims=True)
    np.testing.assert_allclose(block.apply(variables, x), want, rtol=1e-4, atol=1e-6)


def test_project_hyper_kernels_sets_unit_columns_and_leaves_the_rest():
    critic = HyperCritic((16,))
    obs, actions = jnp.ones((4, 3)), jnp.zeros((4, 1))
    keys = jax.random.split(jax.random.key(0), 2)
    params = jax.vmap(lambda k: critic.init(k, obs, actions))(keys)["params"]  # [2, ...]
    grown = jax.tree.map(lambda x: 3.0 * x + 0.1, params)
    projected = project_hyper_kernels(grown)
    for kernel in kernels(projected):
        assert kernel.shape[0] == 2  # the ensemble axis kept
        np.testing.assert_allclose(jnp.linalg.norm(kernel, axis=-2), 1.0, rtol=1e-5)
    # Everything but those kernels (scalers, the Dense head) is as it was.
    flat = jax.tree_util.tree_leaves_with_path
    kept = [(path, a, b) for (path, a), (_, b) in zip(flat(projected), flat(grown), strict=True)
            if "HyperDense" not in jax.tree_util.keystr(path)]  # fmt: skip
    assert any("scaler" in jax.tree_util.keystr(path) for path, _, _ in kept)
    for path, a, b in kept:
        np.testing.assert_array_equal(a, b, err_msg=jax.tree_util.keystr(path))


def test_the_critic_is_its_head_in_units_of_the_reward_rms():
    critic = HyperCritic((16,))
    obs = jax.random.normal(jax.random.key(1), (32, 3))
    actions = jax.random.uniform(jax.random.key(2), (32, 1), minval=-1, maxval=1)
    variables = critic.init(jax.random.key(0), obs, actions)
    before = critic.apply(variables, obs, actions)  # RMS 1 before any training pass
    rewards = jnp.full((32,), 4.0)
    _, updated = critic.apply(variables, obs, actions, rewards, train=True, mutable=["batch_stats"])
    # The same obs statistics as a pass without rewards: only the RMS differs (4 x).
    _, obs_only = critic.apply(variables, obs, actions, train=True, mutable=["batch_stats"])
    trained = {"params": variables["params"], "batch_stats": updated["batch_stats"]}
    same_obs = {"params": variables["params"], "batch_stats": obs_only["batch_stats"]}
    np.testing.assert_allclose(
        critic.apply(trained, obs, actions), 4.0 * critic.apply(same_obs, obs, actions), rtol=1e-5
    )
    assert VALUE_HORIZON == 100.0 and before.shape == (32,)


def test_actor_actions_stay_in_the_box():
    actor = HyperActor((16,), action_dim=2, action_low=-0.4, action_high=0.4)
    obs = 100.0 * jax.random.normal(jax.random.key(1), (64, 5))
    variables = actor.init(jax.random.key(0), obs)
    action = actor.apply(variables, obs)
    assert action.shape == (64, 2) and float(jnp.max(jnp.abs(action))) <= 0.4


# -- the learner ---------------------------------------------------------------------------


def random_batches(obs_dim: int):
    from test_ddpg import random_batches as batches

    return batches(obs_dim)


def test_hyper_update_block_equals_select_based_updates_and_keeps_the_sphere():
    env, agent, _ = probe_trainer(num_critics=2, policy_delay=2, hyperspherical=True)
    hparams = probe_hparams(target_noise=0.2)
    state = agent.init(jax.random.key(0), hparams)
    assert set(state.critic_params) == {"params", "batch_stats"}
    batches = random_batches(env.obs_dim)
    keys = jax.random.split(jax.random.key(8), 2)
    reference = state
    for i in range(2):
        batch = jax.tree.map(lambda x, i=i: x[i], batches)
        reference, _ = jax.jit(agent.update)(reference, batch, hparams, keys[i])
    blocked, _ = jax.jit(agent.update_block)(state, batches, hparams, keys)
    for got, want in zip(jax.tree.leaves(blocked), jax.tree.leaves(reference), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    # Every unit-norm kernel went back onto the sphere after its Adam steps.
    for params in (blocked.critic_params["params"], blocked.actor_params["params"]):
        for kernel in kernels(params):
            np.testing.assert_allclose(jnp.linalg.norm(kernel, axis=-2), 1.0, rtol=1e-5)
    # Two critic passes moved the critic's obs statistics; the targets follow by tau.
    calls = blocked.critic_params["batch_stats"]["RunningNorm_0"]["calls"]
    np.testing.assert_array_equal(calls, [2, 2])
    want = soft_update(state.target_critic_params, blocked.critic_params, 0.05)
    for got, expected in zip(
        jax.tree.leaves(blocked.target_critic_params), jax.tree.leaves(want), strict=True
    ):
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-7)


def _train(trainer, hparams, chunks):
    run_chunk = jax.jit(trainer.run_chunk)
    state = jax.jit(trainer.init)(jax.random.key(0), hparams)
    for _ in range(chunks):
        state, metrics = run_chunk(state, hparams)
    return state, metrics


@needs_loop
def test_hyper_critic_converges_to_r_over_one_minus_gamma():
    _, _, trainer = probe_trainer(num_critics=2, policy_delay=2, hyperspherical=True)
    _, metrics = _train(trainer, probe_hparams(target_noise=0.2), chunks=30)
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.05)


@needs_loop
def test_hyper_actor_finds_the_best_action_and_q_its_value():
    env, agent, trainer = probe_trainer(penalty=2.0, policy_delay=2, hyperspherical=True)
    state, metrics = _train(trainer, probe_hparams(), chunks=40)
    obs = jax.random.normal(jax.random.key(1), (256, env.obs_dim))
    action = agent.greedy(state.agent, obs)
    np.testing.assert_allclose(float(jnp.mean(action)), 0.5, atol=0.05)
    np.testing.assert_allclose(float(metrics.agent["q_mean"]), 10.0, rtol=0.1)


# -- its settings --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            dict(batch_renorm=True),
            "batch-renorm=True is invalid: must be off with --hyperspherical",
        ),
        (dict(critic_layer_norm=True), "critic-layer-norm=True is invalid: must be off with"),
        (dict(critic_hidden=(128, 64)), "critic-hidden=(128, 64) is invalid: must be one width"),
        (dict(actor_hidden=(64, 128)), "actor-hidden=(64, 128) is invalid: must be one width"),
    ],
)
def test_what_a_hyperspherical_learner_cannot_take_is_one_line(overrides, message):
    with pytest.raises(ConfigError) as err:
        ddpg_config.validate(from_preset("hyper128", algo="ddpg", **overrides))
    assert message in str(err.value) and "\n" not in str(err.value), str(err.value)


@pytest.mark.parametrize("release, refused", [((0, 10), True), ((0, 11), False), ((1, 0), False)])
def test_the_hyperspherical_learner_is_refused_under_jax_older_than_0_11(
    release, refused, monkeypatch
):
    monkeypatch.setattr(ddpg_config, "jax_release", lambda: release)
    config = from_preset("hyper128", algo="ddpg")
    if not refused:
        ddpg_config.validate(config)
        return
    with pytest.raises(ConfigError, match=r"hyperspherical=True is invalid: must be off under jax"):
        ddpg_config.validate(config)


def _hyper_policy_with_moved_statistics():
    """(config, agent, state) of a fresh probe-env hyperspherical agent whose actor's
    running observation statistics are moved off their init (mean 1.5, var 4), so a
    policy that dropped them would act differently."""
    from jaxrl_hb.launch import policy

    config = from_preset("hyper128", algo="ddpg", env="probe")
    agent, state = policy.initial_agent(config)
    stats = state.actor_params["batch_stats"]["RunningNorm_0"]
    moved = {
        **stats,
        "mean": jnp.full_like(stats["mean"], 1.5),
        "var": jnp.full_like(stats["var"], 4.0),
    }
    actor = {**state.actor_params, "batch_stats": {"RunningNorm_0": moved}}
    return config, agent, state.replace(actor_params=actor)


def test_a_hyperspherical_policy_keeps_the_actors_running_statistics():
    from jaxrl_hb.launch import policy

    config, agent, state = _hyper_policy_with_moved_statistics()
    spec = policy.make_spec(config, 0)
    leaves = policy.greedy_leaves(agent, state, spec)
    assert all(path.startswith(".actor_params") for path in leaves)
    assert {
        ".actor_params['batch_stats']['RunningNorm_0']['mean']",
        ".actor_params['batch_stats']['RunningNorm_0']['var']",
    } <= set(leaves)
    assert not any("critic" in path for path in leaves)
    # The stored leaves in a fresh template act as the whole moved agent, and the
    # statistics matter: the template alone acts otherwise.
    _, template = policy.initial_agent(config)
    filled = policy.fill_template(template, leaves, "test")
    obs = np.random.default_rng(0).normal(size=(5, 2)).astype(np.float32)
    greedy = jax.jit(agent.greedy)
    np.testing.assert_array_equal(greedy(filled, obs), greedy(state, obs))
    assert not np.allclose(greedy(template, obs), greedy(state, obs))


@pytest.mark.skipif(
    ddpg_config.jax_release() < (0, 11), reason="a hyperspherical config validates on jax >= 0.11"
)
def test_a_hyperspherical_policy_file_loads_to_the_same_actions(tmp_path):
    import jaxrl_hb
    from jaxrl_hb.launch import policy
    from jaxrl_hb.launch.config import to_json_dict
    from jaxrl_hb.store import policy_file

    config, agent, state = _hyper_policy_with_moved_statistics()
    spec = policy.make_spec(config, 0)
    leaves = policy.greedy_leaves(agent, state, spec)
    manifest = {"spec": spec.to_json(), "config": to_json_dict(config)}
    policy_file.write(str(tmp_path / "pol"), leaves, manifest)
    loaded = jaxrl_hb.load_policy(tmp_path / "pol")
    obs = np.random.default_rng(1).normal(size=(7, 2)).astype(np.float32)
    np.testing.assert_array_equal(loaded(obs), np.asarray(jax.jit(agent.greedy)(state, obs)))
