"""The memory preflight: replay, agent and env estimates equal what is really allocated."""

import jax
import pytest

from jaxrl_hb.algos import ALGOS
from jaxrl_hb.core.trees import tree_nbytes
from jaxrl_hb.envs.hopper import HopperMJX
from jaxrl_hb.launch.config import from_preset, to_hparams
from jaxrl_hb.launch.preflight import agent_nbytes
from jaxrl_hb.launch.train import main


@pytest.mark.parametrize("algo", ["ddpg", "dqn"])
def test_agent_estimate_is_the_allocated_agent_state(algo):
    config = from_preset("default", algo=algo)
    agent = ALGOS[algo].build_agent(config)
    state = jax.jit(agent.init)(jax.random.key(0), to_hparams(config))
    assert agent_nbytes(config) == tree_nbytes(state)
    if algo == "dqn":  # params + target + Adam's two moments: 4 copies of the CNN
        assert agent_nbytes(config) >= 4 * tree_nbytes(state.params) > 4 * 6.5e6


def test_hopper_env_estimate_is_the_allocated_env_state():
    config = from_preset("default", algo="ddpg", num_envs=3, eval_episodes=2)
    allocated = tree_nbytes(HopperMJX(num_envs=3).reset(jax.random.key(0)))
    allocated += tree_nbytes(HopperMJX(num_envs=2).reset(jax.random.key(0)))
    assert ALGOS["ddpg"].env_nbytes(config, num_lanes=2) == 2 * allocated


def test_an_agent_too_big_for_memory_is_refused_naming_its_widths(tmp_path, capsys):
    out = tmp_path / "never"
    code = main(["--actor-hidden", "200000,200000", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("error: actor-hidden=(200000, 200000)") and "agent " in err, err
    assert not out.exists()
