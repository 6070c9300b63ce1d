"""The env registry: each algorithm trains on the envs it lists (its default first), each
registered with the kind of loop that steps it and the shapes it declares; `--env` is
checked against the algorithm's list before anything is built."""

import pytest

from jaxrl_hb.algos import ALGOS
from jaxrl_hb.launch.config import from_preset, validate
from jaxrl_hb.launch.train import main

# What each algorithm's loop steps: JAX envs inside the scan, host envs behind the callback.
ENV_KIND = {"ddpg": "jax", "dqn": "host"}


@pytest.mark.parametrize("name", list(ALGOS))
def test_every_env_an_algorithm_lists_is_registered_and_of_its_kind(name):
    from jaxrl_hb.envs.registry import ENVS
    from jaxrl_hb.store.rundir import default_out

    algorithm = ALGOS[name]
    assert len(algorithm.envs) == len(set(algorithm.envs)) >= 2  # a real env and a probe
    for env in algorithm.envs:
        entry = ENVS[env]
        assert entry.name == env and entry.kind == ENV_KIND[name]
        config = validate(from_preset("default", algo=name, env=env))
        assert f"{name}-{env}-default-seed0" in default_out(config)  # the run's own name


def test_an_env_of_another_algorithm_is_refused_naming_the_choices(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["--env", "pixel-probe", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "error: env='pixel-probe' is invalid: must be one of ('hopper', 'probe') for --algo ddpg"
    )
    assert not out.exists()


def test_the_probe_envs_have_the_shapes_their_entries_declare():
    import jax
    import numpy as np

    from jaxrl_hb.envs.registry import ENVS

    config = from_preset("default", algo="ddpg", env="probe")
    probe = ENVS["probe"]
    state = probe.make(3, config).reset(jax.random.key(0))
    assert state.obs.shape == (3, probe.obs_dim)
    stepped = probe.make(3, config).step(state, np.full((3, probe.action_dim), 0.25))
    np.testing.assert_array_equal(probe.trace(stepped), np.full((3, probe.action_dim), 0.25))
    pixel = ENVS["pixel-probe"]
    host = pixel.make(2, from_preset("default", algo="dqn", env="pixel-probe"))
    obs = host.reset(np.array([0, 1]))
    assert obs.shape == (2, *pixel.obs_shape) and obs.dtype == pixel.obs_dtype
    lengths = []
    for _ in range(25):
        out = host.step(np.ones(2, np.int32))
        lengths += [int(n) for n in out.game_length[out.game_over]]
    assert lengths == [20, 20] and host.num_actions == pixel.num_actions
