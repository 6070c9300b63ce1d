"""The policy API: `jaxrl_hb.load_policy` from a run directory and from an exported file
(`python -m jaxrl_hb.export`), the leaves a policy keeps, and every bad input."""

import json
import shutil

import jax
import numpy as np
import pytest

import jaxrl_hb
from jaxrl_hb.core.errors import ConfigError
from jaxrl_hb.launch import export, policy
from jaxrl_hb.launch.config import from_preset

pytestmark = pytest.mark.slow  # loads the shared CLI runs


def _probe_obs(n=5, seed=0):
    return np.random.default_rng(seed).normal(size=(n, 2)).astype(np.float32)


def _pixel_obs(n=3, seed=0):
    return np.random.default_rng(seed).integers(0, 255, (n, 4, 84, 84), dtype=np.uint8)


def test_a_run_policy_acts_as_the_whole_restored_agent(ddpg_run):
    out, _, proc = ddpg_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = jaxrl_hb.load_policy(out)
    spec = loaded.spec
    assert (spec.algo, spec.env, spec.env_steps) == ("ddpg", "probe", 100)
    assert (spec.obs_shape, spec.action_shape, spec.num_actions) == ((2,), (1,), None)
    assert "actor-hidden=(32,)" in spec.networks
    obs = _probe_obs()
    actions = loaded(obs)
    assert actions.shape == (5, 1) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    # The greedy action of the full agent state, critics and optimizer included (both
    # jitted: XLA fuses an unjitted call differently, at float rounding).
    agent, full_state = policy.load_from_run(policy.run_source(str(out)))
    np.testing.assert_array_equal(actions, np.asarray(jax.jit(agent.greedy)(full_state, obs)))
    # One observation in, one action out, its row of the batch (to rounding: XLA's CPU
    # kernels differ by batch size).
    np.testing.assert_allclose(loaded(obs[2]), actions[2], rtol=1e-6, atol=1e-7)
    older = jaxrl_hb.load_policy(out, step=40)
    assert older.spec.env_steps == 40 and not np.array_equal(older(obs), actions)


def test_export_writes_only_the_actor_and_loads_to_the_same_actions(ddpg_run, tmp_path):
    out, _, _ = ddpg_run
    assert export.main([str(out), str(tmp_path / "pol")]) == 0
    manifest = json.loads((tmp_path / "pol" / "manifest.json").read_text())
    assert all("actor_params" in path for path in manifest["leaves"])
    assert manifest["spec"]["env"] == "probe" and manifest["config"]["env"] == "probe"
    assert "lr" not in manifest["config"]  # a DDPG config holds no DQN field
    final = json.loads((out / "eval.json").read_text())
    assert manifest["measured_return"] == {
        "mean": pytest.approx(np.mean(final["returns"])),
        "episodes": len(final["returns"]),
        "source": "eval.json",
    }
    assert manifest["code"]["jaxrl_hb"] == jaxrl_hb.__version__
    assert manifest["source"]["run_dir"] == str(out.absolute())  # outside the working dir
    obs = _probe_obs(7, seed=1)
    from_file = jaxrl_hb.load_policy(tmp_path / "pol")
    from_run = jaxrl_hb.load_policy(out)
    np.testing.assert_array_equal(from_file(obs), from_run(obs))
    assert from_file.spec == from_run.spec
    # The file alone: no run directory, no orbax read.
    shutil.copytree(tmp_path / "pol", tmp_path / "moved")
    np.testing.assert_array_equal(jaxrl_hb.load_policy(tmp_path / "moved")(obs), from_run(obs))


def test_a_periodic_step_exports_its_logged_evaluation(ddpg_run, tmp_path):
    out, _, _ = ddpg_run
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    logged = {r["env_step"]: r.get("eval_return") for r in records}
    assert export.main([str(out), str(tmp_path / "p40"), "--step", "40"]) == 0
    manifest = json.loads((tmp_path / "p40" / "manifest.json").read_text())
    expected = (
        None if logged[40] is None else {"mean": logged[40], "source": "metrics.jsonl eval_return"}
    )
    assert manifest["measured_return"] == expected
    assert manifest["spec"]["env_steps"] == 40


def test_a_sweep_lane_policy_equals_its_single_run(sweep_and_single):
    sweep, single = sweep_and_single
    obs = _probe_obs(4, seed=2)
    lane = jaxrl_hb.load_policy(sweep, lane=5)
    np.testing.assert_allclose(lane(obs), jaxrl_hb.load_policy(single)(obs), rtol=1e-5, atol=1e-6)
    assert not np.allclose(jaxrl_hb.load_policy(sweep, lane=0)(obs), lane(obs))


def test_a_dqn_policy_picks_discrete_actions_and_survives_export(dqn_run, tmp_path):
    out, _, proc = dqn_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = jaxrl_hb.load_policy(out)
    assert (loaded.spec.obs_shape, loaded.spec.obs_dtype) == ((4, 84, 84), "uint8")
    assert loaded.spec.action_shape == () and loaded.spec.num_actions == 4
    obs = _pixel_obs()
    actions = loaded(obs)
    assert actions.shape == (3,) and np.issubdtype(actions.dtype, np.integer)
    assert np.all((0 <= actions) & (actions < 4))
    agent, full_state = policy.load_from_run(policy.run_source(str(out)))
    np.testing.assert_array_equal(actions, np.asarray(jax.jit(agent.greedy)(full_state, obs)))
    assert export.main([str(out), str(tmp_path / "pol")]) == 0
    manifest = json.loads((tmp_path / "pol" / "manifest.json").read_text())
    assert manifest["leaves"] and not any("target" in p for p in manifest["leaves"])
    np.testing.assert_array_equal(jaxrl_hb.load_policy(tmp_path / "pol")(obs), actions)
    # Half the file in float16; the Q-values move by float16's rounding, the actions not
    # (ties aside: none here).
    assert export.main([str(out), str(tmp_path / "half"), "--float16"]) == 0
    half_manifest = json.loads((tmp_path / "half" / "manifest.json").read_text())
    assert half_manifest["weights_dtype"] == "float16"
    assert {dtype for dtype, _ in half_manifest["leaves"].values()} == {"float16"}
    sizes = [(tmp_path / name / "policy.msgpack").stat().st_size for name in ("pol", "half")]
    assert 0.49 < sizes[1] / sizes[0] < 0.51
    half = jaxrl_hb.load_policy(tmp_path / "half")
    np.testing.assert_array_equal(half(obs), actions)


def test_the_crossq_policy_keeps_the_batch_renorm_statistics():
    config = from_preset("default", algo="ddpg", env="probe")
    assert config.batch_renorm  # the default preset is CrossQ-style
    lane = config
    agent, state = policy.initial_agent(lane)
    paths = policy.greedy_leaf_paths(agent, state, policy.make_spec(lane, 0))
    assert any("batch_stats" in p for p in paths) and all("actor" in p for p in paths)
    every = [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(state)[0]]
    assert any("critic" in p for p in every)  # what it leaves out exists


def _error(fn, *args, **kwargs) -> str:
    with pytest.raises(ConfigError) as caught:
        fn(*args, **kwargs)
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_bad_input_gets_one_line(ddpg_run, tmp_path, capsys):
    out, _, _ = ddpg_run
    assert "is neither a run directory" in _error(jaxrl_hb.load_policy, tmp_path)
    assert "lane=3 is not a lane of" in _error(jaxrl_hb.load_policy, out, lane=3)
    assert "step=7 has no checkpoint" in _error(jaxrl_hb.load_policy, out, step=7)
    loaded = jaxrl_hb.load_policy(out)
    assert "obs of shape (3,) does not fit this policy: it takes (2,)" in _error(
        loaded, np.zeros(3)
    )
    assert "does not fit this policy" in _error(loaded, np.zeros((4, 3)))
    assert export.main([str(tmp_path / "nope"), str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.startswith("error: policy=")


def test_export_refuses_a_bad_out_before_reading_the_checkpoint(
    ddpg_run, tmp_path, monkeypatch, capsys
):
    out, _, _ = ddpg_run
    assert export.main([str(out), str(tmp_path / "pol")]) == 0
    kept = (tmp_path / "pol" / "policy.msgpack").read_bytes()
    (tmp_path / "a-file").write_text("")

    def no_read(source):
        raise AssertionError("the checkpoint was read")

    monkeypatch.setattr(policy, "load_from_run", no_read)
    capsys.readouterr()
    for target, message in [
        (tmp_path / "pol", "already holds a policy: pass --force to replace it"),
        (tmp_path / "a-file" / "sub", "cannot be created: "),
        (tmp_path / "a-file", "is a file"),
    ]:
        assert export.main([str(out), str(target)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("error: out=") and message in err, err
    assert (tmp_path / "pol" / "policy.msgpack").read_bytes() == kept
    monkeypatch.undo()
    assert export.main([str(out), str(tmp_path / "pol"), "--force", "--float16"]) == 0
    assert (tmp_path / "pol" / "policy.msgpack").read_bytes() != kept


def test_a_truncated_or_altered_policy_file_gets_one_line(ddpg_run, tmp_path):
    out, _, _ = ddpg_run
    assert export.main([str(out), str(tmp_path / "pol")]) == 0
    good = (tmp_path / "pol" / "policy.msgpack").read_bytes()
    for name, data in [("cut", good[: len(good) // 2]), ("flip", good[:-1] + b"\x00")]:
        shutil.copytree(tmp_path / "pol", tmp_path / name)
        (tmp_path / name / "policy.msgpack").write_bytes(data)
        assert "does not match the checksum" in _error(jaxrl_hb.load_policy, tmp_path / name)
    # Bytes that match their checksum but are no policy: refused, never executed.
    from jaxrl_hb.store import policy_file

    shutil.copytree(tmp_path / "pol", tmp_path / "junk")
    junk = b"\x93\x01\x02\x03"
    (tmp_path / "junk" / "policy.msgpack").write_bytes(junk)
    manifest = json.loads((tmp_path / "junk" / "manifest.json").read_text())
    manifest["sha256"] = policy_file.sha256(junk)
    (tmp_path / "junk" / "manifest.json").write_text(json.dumps(manifest))
    assert "is not a readable policy file" in _error(jaxrl_hb.load_policy, tmp_path / "junk")
    (tmp_path / "junk" / "manifest.json").write_text("{not json")
    assert "manifest.json is corrupt" in _error(jaxrl_hb.load_policy, tmp_path / "junk")


def test_the_python_api_trains_a_sweep_and_returns_its_policies(tmp_path):
    """`jaxrl_hb.train` is the CLI's run: a list sweeps, the Run holds eval.json and the
    lanes' policies; bad settings raise one line before anything runs."""
    from helpers import TINY_FLAGS

    flags = dict(zip(TINY_FLAGS[0::2], TINY_FLAGS[1::2]))  # "--num-envs" -> "2"
    settings = {k[2:].replace("-", "_"): v for k, v in flags.items()}
    settings = {
        k: tuple(int(w) for w in v.split(",")) if k.endswith("hidden") else int(v)
        for k, v in settings.items()
    }
    out = tmp_path / "api"
    run = jaxrl_hb.train(
        algo="ddpg", env="probe", gamma=[0.99, 0.9], seed=1, out=str(out), **settings
    )
    assert run.run_dir == str(out) and run.config.sweep == (("gamma", (0.99, 0.9)),)
    final = json.loads((out / "eval.json").read_text())
    assert run.eval == final and len(final["lanes"]) == 2
    assert [lane["gamma"] for lane in final["lanes"]] == [0.99, 0.9]
    obs = _probe_obs(3, seed=4)
    np.testing.assert_array_equal(run.policy(obs), jaxrl_hb.load_policy(out, lane=0)(obs))
    assert not np.array_equal(run.policy_of(1)(obs), run.policy(obs))
    assert "gamma=1.5 is invalid" in _error(jaxrl_hb.train, env="probe", gamma=1.5)
    assert "does not know" in _error(jaxrl_hb.train, env="probe", no_such_setting=1)
    assert not (tmp_path / "never").exists()


def test_a_manifest_records_a_run_under_the_working_directory_relative_to_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "a").mkdir(parents=True)
    assert export.recorded_path("runs/a") == "runs/a"
    assert export.recorded_path(str(tmp_path / "runs" / "a")) == "runs/a"
    assert export.recorded_path(str(tmp_path.parent)) == str(tmp_path.parent)
    (tmp_path / "..runs").mkdir()  # a name that starts with "..", inside
    assert export.recorded_path(str(tmp_path / "..runs")) == "..runs"
