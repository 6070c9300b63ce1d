"""The memory preflight: replay, agent and env estimates equal what is really allocated,
for every env an algorithm trains on."""

import jax
import pytest

from jaxrl_hb.algos import ALGOS
from jaxrl_hb.core.trees import tree_nbytes
from jaxrl_hb.envs.registry import ENVS
from jaxrl_hb.launch.config import from_preset, to_hparams
from jaxrl_hb.launch.preflight import agent_nbytes
from jaxrl_hb.launch.train import main

ALGO_ENVS = [(name, env) for name, algorithm in ALGOS.items() for env in algorithm.envs]


@pytest.mark.parametrize("algo, env", ALGO_ENVS)
def test_agent_estimate_is_the_allocated_agent_state(algo, env):
    config = from_preset("default", algo=algo, env=env)
    agent = ALGOS[algo].build_agent(config)
    state = jax.jit(agent.init)(jax.random.key(0), to_hparams(config))
    assert agent_nbytes(config) == tree_nbytes(state)
    if algo == "dqn":  # params + target + Adam's two moments: 4 copies of the CNN
        assert agent_nbytes(config) >= 4 * tree_nbytes(state.params) > 4 * 6.5e6


@pytest.mark.parametrize("env", ["hopper", "probe"])
def test_jax_env_estimate_is_the_allocated_env_state(env):
    config = from_preset("default", algo="ddpg", env=env, num_envs=3, eval_episodes=2)
    entry = ENVS[env]
    allocated = tree_nbytes(entry.make(3, config).reset(jax.random.key(0)))
    allocated += tree_nbytes(entry.make(2, config).reset(jax.random.key(0)))
    assert ALGOS["ddpg"].env_nbytes(config, num_lanes=2) == 2 * allocated


@pytest.mark.parametrize("env", ["hopper", "probe"])
def test_replay_estimate_is_the_allocated_replay(env):
    """DDPG's replay estimate takes the env's shapes from the registry: it equals the
    arrays of the buffer its recipe allocates on that env."""
    from jaxrl_hb.algos.ddpg import recipe

    config = from_preset("default", algo="ddpg", env=env, memory_size=512, batch_size=32)
    allocated = tree_nbytes(recipe.build(config).buffer.init().data)
    assert ALGOS["ddpg"].replay_nbytes(config) == allocated
    width = ENVS[env].obs_dim * 2 + ENVS[env].action_dim + 2  # obs, next obs, action, r, done
    assert allocated <= 512 * 4 * width


def test_host_env_estimates_grow_with_the_games():
    config = from_preset("default", algo="dqn", env="pixel-probe", num_envs=3, eval_episodes=2)
    # The pixel probe holds one 4x84x84 stack per game, lanes x (train + eval) games.
    assert ALGOS["dqn"].env_nbytes(config, num_lanes=2) == 2 * 5 * 4 * 84 * 84
    breakout = from_preset("default", algo="dqn", num_envs=3, eval_episodes=2)
    one, two = (ALGOS["dqn"].env_nbytes(breakout, num_lanes=n) for n in (1, 2))
    assert two - one == 5 * ENVS["breakout"].host_nbytes(1) - 5 * ENVS["breakout"].host_nbytes(0)


def test_an_agent_too_big_for_memory_is_refused_naming_its_widths(tmp_path, capsys):
    out = tmp_path / "never"
    code = main(["--actor-hidden", "200000,200000", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("error: actor-hidden=(200000, 200000)") and "agent " in err, err
    assert not out.exists()


@pytest.mark.parametrize("algo, env", [("ddpg", "hopper"), ("dqn", "breakout")])
def test_a_run_too_big_for_memory_is_refused_before_anything_compiles(algo, env, tmp_path):
    """In a fresh process (nothing compiled yet), the memory check runs from shapes alone:
    not one XLA program is compiled before the refusal."""
    import os
    import subprocess
    import sys

    argv = ["--algo", algo, "--env", env, "--seeds", "100000", "--out", str(tmp_path / "x")]
    code = (
        "import sys\n"
        "from jaxrl_hb.launch.config import ConfigError\n"
        "from jaxrl_hb.launch.train import prepare\n"
        "try:\n"
        f"    prepare({argv!r})\n"
        "except ConfigError as err:\n"
        "    print('refused:', err)\n"
    )
    env_vars = {**os.environ, "JAX_LOG_COMPILES": "1", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env_vars, timeout=300
    )
    assert proc.stdout.startswith("refused: memory-size="), proc.stdout + proc.stderr
    assert "Compiling" not in proc.stderr, proc.stderr
    assert not (tmp_path / "x").exists()
