"""DQN's recipe: the config's host env (`envs.registry`: an ALE game, or the pixel probe)
wired into a laned `Runtime` (frame replay, the Nature CNN), its `Policy` (full-game
evaluation, videos) and its memory estimate.

A process's lanes' envs live in one host vector env (`lanes * envs` games, each lane's
seeded apart), stepped once per vector step through `host_bridge.py`'s ordered callback.
With `--distributed` each process trains its own block of lanes (`process_lanes`) on
one device, its callback stepping only its own games (`host_bridge.per_host`), and
evaluates them on its own games too.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_hb.algos.base import Policy, Runtime
from jaxrl_hb.algos.dqn.agent import evaluated, make_dqn
from jaxrl_hb.algos.dqn.augment import random_shift
from jaxrl_hb.algos.dqn.config import env_steps_per_chunk, to_hparams
from jaxrl_hb.algos.dqn.networks import NatureQNetwork
from jaxrl_hb.engine.loop import LoopSpec, lane_map, make_loop
from jaxrl_hb.envs.atari import SEEDS_PER_LANE, host_seeds
from jaxrl_hb.envs.host_bridge import (
    from_host_lanes,
    host_lane_sharding,
    host_part,
    make_host_step,
    per_host,
    process_lanes,
)
from jaxrl_hb.envs.registry import ENVS, HostEnvEntry
from jaxrl_hb.envs.sides import HostCarry, host_env_side
from jaxrl_hb.replay.frames import FrameItem, frame_buffer_nbytes, laned_frames, make_frame_buffer

# Evaluation games are seeded half a lane's seed range away from the training games.
EVAL_SEED_OFFSET = SEEDS_PER_LANE // 2
# A weak agent can idle for a whole eval game (27k steps); a video stops at 4,500 (5 min).
VIDEO_MAX_STEPS = 4_500


def chunk_unroll(config) -> int:
    """Periods unrolled per scan step: all of them on CPU (a conv in a loop body runs ~10x slower
    there: jax-ml/jax#12868), none on accelerators (a rolled loop compiles faster, runs as fast).
    """
    if config.chunk_unroll:
        return config.chunk_unroll
    return config.periods_per_chunk if jax.default_backend() == "cpu" else 1


def lanes_unrolled(config, num_lanes: int) -> bool:
    """Whether each lane's act and update is its own computation instead of one vmap: on
    CPU, where a vmapped convolution becomes a grouped convolution and a 6-lane sweep
    trains ~2x slower (benchmarks/lane_batching.py); vmapped on accelerators, which
    compile one program faster. A single lane is never vmapped.
    """
    if num_lanes == 1:
        return True
    if config.lane_batching != "auto":
        return config.lane_batching == "unroll"
    return jax.default_backend() == "cpu"


def clip_reward(reward: jax.Array) -> jax.Array:
    """DQN's reward clipping to [-1, 1]: one scale of TD error across games."""
    return jnp.clip(reward, -1.0, 1.0)


def frame_item(games: HostCarry, actions: jax.Array, out) -> FrameItem:
    """The frame replay's item for one vector step (leaves [lanes, envs, ...]): the newest
    frame of the stack acted on, the action, the clipped reward, and where games start."""
    return FrameItem(
        frame=games.obs[:, :, -1],
        action=actions,
        reward=clip_reward(out.reward),
        terminated=out.terminated,
        first=games.first,
    )


def env_entry(config) -> HostEnvEntry:
    """The registry entry of the config's env (`validate` has checked it is DQN's)."""
    return ENVS[config.env]


def default_host_factory(config):
    """num_envs -> the config's host env (its registry entry) with the run's env settings."""
    return functools.partial(env_entry(config).make, settings=config)


def build_agent(config):
    """The Nature-CNN DQN agent on its env's uint8 frame stacks (no state is built)."""
    entry = env_entry(config)
    # numpy, not jnp: the memory check builds the agent, and a jnp array would be an
    # eager op compiled before the check could refuse the run.
    obs_example = np.zeros(entry.obs_shape, entry.obs_dtype)
    q_network = NatureQNetwork(
        entry.num_actions,
        dueling=config.dueling,
        head_width=config.head_width,
        dtype=jnp.dtype(config.compute_dtype),
    )
    return make_dqn(
        q_network,
        obs_example,
        entry.num_actions,
        double=config.double_dqn,
        augment=random_shift if config.augment else None,
        shared_target=config.target_update_every == 1
        and "target_update_every" not in dict(config.sweep),
        reset_every=config.reset_every,
        encoder_keep=config.encoder_keep,
        weight_decay=config.weight_decay,
        anneal_updates=config.anneal_updates,
        n_step=config.n_step,
        n_step_final=config.n_step_final,
        gamma_start=config.gamma_start,
        policy_average_tau=config.policy_average_tau,
    )


def build_policy(config, lanes: list, host_factory=None) -> Policy:
    """Greedy evaluation and videos of DQN lanes, on their own host games.

    evaluate(agent_state [lanes], keys [lanes]) plays this process's lanes only and
    returns their (scores, lengths) [its lanes, episodes] as numpy: `Host.fetch` joins
    the processes' blocks in lane order, so eval.json is the one-process run's. A lane's
    games depend on its seed alone, so they are the same whichever process plays them.
    record(agent_state [lanes] on the host, lane, key) films any lane.
    """
    host_factory = host_factory or default_host_factory(config)
    agent = build_agent(config)
    lane_seeds = np.array([lane.seed for lane in lanes])
    here = process_lanes(len(lanes))
    choose = make_eval_actions(agent, config)
    evaluate_here = make_dqn_evaluate(choose, config, lane_seeds[here], host_factory)
    record = make_host_recorder(choose, config, lane_seeds, host_factory)

    def evaluate(agent_state, keys):
        return evaluate_here(host_part(agent_state, here), host_part(keys, here))

    return Policy(agent=agent, evaluate=evaluate, record=record)


def make_host_loop(config, host, agent, buffer, num_lanes: int):
    """The training loop of DQN lanes on host games, with the measured CPU choices."""
    spec = LoopSpec(
        num_lanes=num_lanes,
        steps_per_period=config.steps_per_period,
        updates_per_period=config.updates_per_period,
        periods_per_chunk=config.periods_per_chunk,
        unroll=chunk_unroll(config),
        unroll_updates=True,  # no loop around the convolutions (see chunk_unroll)
        unroll_lanes=lanes_unrolled(config, num_lanes),
        defer_writes=True,  # a per-step write copies the whole ring on CPU (loop.py)
    )
    env_side = host_env_side(make_host_step(host), num_lanes, config.num_envs, frame_item)
    memory_size_of = lambda hparams: hparams.memory_size  # noqa: E731
    return make_loop(env_side, agent, laned_frames(buffer), spec, memory_size_of)


def first_lane_steps(state) -> int:
    """Env steps taken so far (every lane has taken the same), read from this process's
    shard: with several processes the whole array is not addressable here."""
    return int(np.asarray(state.env_steps.addressable_data(0))[0])


def build_runtime(config, lanes: list, host_factory=None) -> Runtime:
    """host_factory(num_envs) -> host env (default: the config's registry env).

    The state's [lanes] leaves are split over one device per process
    (`host_lane_sharding`); each process builds the loop, host env and replay of its
    own block of lanes only, and `per_host` runs it on them.
    """
    host_factory = host_factory or default_host_factory(config)
    num_lanes, envs = len(lanes), config.num_envs
    here = process_lanes(num_lanes)
    local = here.stop - here.start
    host = host_factory(local * envs)
    policy = build_policy(config, lanes, host_factory)
    agent = policy.agent
    buffer = make_frame_buffer(config.memory_size, config.batch_size, envs, config.n_step)
    trainer = make_host_loop(config, host, agent, buffer, local)
    lane_seeds = np.array([lane.seed for lane in lanes])[here]
    learning_starts = np.array([lane.learning_starts for lane in lanes])
    chunk_steps = env_steps_per_chunk(config)
    sharding = host_lane_sharding()
    processes = sharding.mesh.size

    def fresh_games(restart: int = 0) -> HostCarry:
        """New games in every env of this process, as global [lanes, envs] arrays;
        `restart` shifts the seeds (resumed runs)."""
        obs = host.reset(host_seeds(lane_seeds, envs) + restart)
        games = HostCarry(obs.reshape((local, envs) + obs.shape[1:]), np.ones((local, envs), bool))
        return from_host_lanes(games, sharding, num_lanes)

    on_lanes = dict(in_shardings=sharding, out_shardings=sharding)
    jit_init = jax.jit(per_host(trainer.init, sharding), **on_lanes)
    chunk_fns = {
        learn: jax.jit(
            per_host(functools.partial(trainer.run_chunk, learn=learn), sharding),
            donate_argnums=0,
            **on_lanes,
        )
        for learn in (False, True)
    }

    def init(keys, hparams):
        return jit_init(keys, hparams, fresh_games())

    def run_chunk(state, hparams):
        # Collect-only chunks until some lane reaches learning_starts within this chunk
        # (every process decides alike: all lanes' learning_starts are known to each).
        learn = bool(np.any(first_lane_steps(state) + chunk_steps >= learning_starts))
        return chunk_fns[learn](state, hparams)

    def reattach(state):
        # ALE games in flight are not in the checkpoint: new games start (seeded by the step
        # so a resumed run does not replay its first games), and the replay marks them new.
        # Each process restarts its own lanes' games, as one process restarts them all.
        return state.replace(env=fresh_games(restart=first_lane_steps(state)))

    per_call = f"{local * envs} in one host call" + (" per process" if processes > 1 else "")
    updates = f"{config.train_updates} update" + ("s" if config.train_updates > 1 else "")
    steps = "agent step" if config.train_frequency == 1 else f"{config.train_frequency} agent steps"
    description = (
        f"{envs} {config.env} envs per lane ({per_call}), {updates} per {steps}, "
        f"chunk of {config.periods_per_chunk} periods (unroll {chunk_unroll(config)})"
    )
    if local > 1:
        description += ", lanes " + ("unrolled" if lanes_unrolled(config, local) else "vmapped")
    if processes > 1:
        description += f", lanes on {processes} processes ({local} each)"
    return Runtime(init, run_chunk, policy, reattach, host.close, description)


def replay_nbytes(config) -> int:
    """One lane's frame replay, known without building it."""
    return frame_buffer_nbytes(config.memory_size, config.num_envs)


def env_nbytes(config, num_lanes: int) -> int:
    """Host memory of every lane's games, training and evaluation (the entry's estimate)."""
    games = num_lanes * (config.num_envs + config.eval_episodes)
    return env_entry(config).host_nbytes(games)


def memory_settings(config) -> dict[str, str]:
    """The flags behind each part of the memory estimate: the ones to lower."""
    return {
        "replay": f"memory-size={config.memory_size}",
        "agent": "the Nature CNN (its size is fixed)",
        "env": f"num-envs={config.num_envs}, eval-episodes={config.eval_episodes}",
    }


def make_eval_actions(agent, config):
    """actions(agent_state [lanes], obs [lanes, n, 4, 84, 84], keys [lanes], step) -> [lanes, n]:
    the agent's own epsilon-greedy `act`, with epsilon held at `eval_epsilon`, by the
    network evaluation acts with (`evaluated`: the average, where the run keeps one)."""
    eps = config.eval_epsilon
    eval_hparams = to_hparams(dataclasses.replace(config, epsilon_start=eps, epsilon_end=eps))

    @jax.jit
    def actions(agent_state, obs, keys, step):
        step_keys = jax.vmap(jax.random.fold_in, (0, None))(keys, step)

        def one_lane(state, lane_obs, key):
            return agent.act(evaluated(state), lane_obs, key, eval_hparams, 0)

        num_lanes = obs.shape[0]
        unrolled = lanes_unrolled(config, num_lanes)
        return lane_map(one_lane, num_lanes, unrolled)(agent_state, obs, step_keys)

    return actions


def play_games(host, seeds, choose, num_lanes: int, max_steps: int, on_step=None):
    """Play one full game in each of `host`'s envs (lanes x games per lane, lane-major).

    choose(obs [lanes, n, ...], step) -> actions [lanes, n]; on_step(actions [envs]) sees
    every action sent (the video twin replays them). Returns scores, lengths [envs]:
    unclipped game score and agent steps, counted until each game's end or `max_steps`.
    """
    obs = host.reset(seeds)
    scores = np.zeros(host.num_envs, np.float32)
    lengths = np.zeros(host.num_envs, np.int32)
    running = np.ones(host.num_envs, bool)
    for step in range(max_steps):
        lane_obs = obs.reshape((num_lanes, -1) + obs.shape[1:])
        actions = np.asarray(choose(lane_obs, step)).reshape(-1)
        out = host.step(actions)
        if on_step is not None:
            on_step(actions)
        scores += np.where(running, out.reward, 0.0)
        lengths += running
        running &= ~out.game_over
        obs = out.obs
        if not running.any():
            break
    host.close()
    return scores, lengths


def make_dqn_evaluate(choose, config, lane_seeds, host_factory):
    """evaluate(agent_state [lanes], keys [lanes]) -> (scores, lengths) [lanes, episodes].

    Each eval env plays one full game (all lives, unclipped score) with epsilon
    `eval_epsilon`, capped at `eval_max_steps` agent steps.
    """
    num_lanes, episodes = len(lane_seeds), config.eval_episodes

    def evaluate(agent_state, keys):
        host = host_factory(num_lanes * episodes)
        seeds = host_seeds(lane_seeds, episodes) + EVAL_SEED_OFFSET
        scores, lengths = play_games(
            host,
            seeds,
            lambda obs, step: choose(agent_state, obs, keys, step),
            num_lanes,
            config.eval_max_steps,
        )
        return scores.reshape(num_lanes, episodes), lengths.reshape(num_lanes, episodes)

    return evaluate


def make_host_recorder(choose, config, lane_seeds, host_factory):
    """record(agent_state [lanes], lane, key) -> EpisodeVideo of the lane's first eval game
    (the same game as its first `evaluate` episode), at most VIDEO_MAX_STEPS agent steps,
    in RGB from the env entry's video twin (fed the same seeds and actions)."""
    from jaxrl_hb.store.video import EpisodeVideo

    entry = env_entry(config)

    def record(agent_state, lane: int, key):
        one_lane = jax.tree.map(lambda x: x[lane : lane + 1], agent_state)
        seeds = host_seeds(lane_seeds[lane : lane + 1], 1) + EVAL_SEED_OFFSET
        twin = entry.make_video(1, config)
        frames = [twin.reset(seeds)[0]]
        scores, lengths = play_games(
            host_factory(1),
            seeds,
            lambda obs, step: choose(one_lane, obs, key[None], step),
            1,
            min(config.eval_max_steps, VIDEO_MAX_STEPS),
            on_step=lambda actions: frames.append(twin.step(actions)[0]),
        )
        twin.close()
        steps = int(lengths[0])
        return EpisodeVideo(np.stack(frames[: steps + 1]), entry.video_fps, float(scores[0]), steps)

    return record
