"""DQN on Breakout wired into a laned `Runtime`: ALE host envs, frame replay, Nature CNN.

All lanes' envs live in one host vector env (`lanes * envs` games, each lane's seeded
apart), stepped once per vector step through `host.py`'s ordered callback.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_hb.agents.dqn import make_dqn
from jaxrl_hb.compose import Runtime
from jaxrl_hb.config import RunConfig, to_hparams
from jaxrl_hb.envs.atari import FRAME_SHAPE, SEEDS_PER_LANE, STACK, BreakoutHost, host_seeds
from jaxrl_hb.frame_replay import make_frame_buffer
from jaxrl_hb.host import make_host_step
from jaxrl_hb.networks import NatureQNetwork
from jaxrl_hb.train_host import make_host_train

# Evaluation games are seeded half a lane's seed range away from the training games.
EVAL_SEED_OFFSET = SEEDS_PER_LANE // 2


def chunk_unroll(config: RunConfig) -> int:
    """Periods unrolled per scan step: all of them on CPU (conv in a loop body is ~10x slower
    there, FACTS.md), none on accelerators (a rolled loop compiles faster, runs as fast).
    """
    if config.chunk_unroll:
        return config.chunk_unroll
    return config.periods_per_chunk if jax.default_backend() == "cpu" else 1


def build_dqn_runtime(config: RunConfig, lanes: list[RunConfig], host_factory=None) -> Runtime:
    """host_factory(num_envs) -> host env (default: ALE Breakout); tests pass a fake."""
    host_factory = host_factory or (lambda n: BreakoutHost(n, num_threads=0))
    num_lanes, envs = len(lanes), config.num_envs
    host = host_factory(num_lanes * envs)
    obs_example = jnp.zeros((STACK,) + FRAME_SHAPE, jnp.uint8)
    q_network = NatureQNetwork(host.num_actions)
    agent = make_dqn(q_network, obs_example, host.num_actions, double=config.double_dqn)
    buffer = make_frame_buffer(config.memory_size, config.batch_size, envs)
    trainer = make_host_train(
        make_host_step(host),
        agent,
        buffer,
        num_lanes=num_lanes,
        envs_per_lane=envs,
        steps_per_period=config.steps_per_period,
        updates_per_period=config.updates_per_period,
        periods_per_chunk=config.periods_per_chunk,
        unroll=chunk_unroll(config),
        capacity_of=lambda hparams: hparams.memory_size,
    )
    lane_seeds = np.array([lane.seed for lane in lanes])
    learning_starts = np.array([lane.learning_starts for lane in lanes])
    chunk_steps = config.env_steps_per_chunk

    def reset_host(restart: int = 0):
        """Fresh games in every env; `restart` shifts the seeds (resumed runs)."""
        obs = host.reset(host_seeds(lane_seeds, envs) + restart)
        return jnp.asarray(obs.reshape((num_lanes, envs) + obs.shape[1:]))

    jit_init = jax.jit(trainer.init)
    chunk_fns = {
        learn: jax.jit(lambda s, hp, learn=learn: trainer.run_chunk(s, hp, learn), donate_argnums=0)
        for learn in (False, True)
    }

    def init(keys, hparams):
        return jit_init(keys, hparams, reset_host())

    def run_chunk(state, hparams):
        # Collect-only chunks until some lane reaches learning_starts within this chunk.
        steps = int(np.asarray(state.env_steps)[0])
        learn = bool(np.any(steps + chunk_steps >= learning_starts))
        return chunk_fns[learn](state, hparams)

    def reattach(state):
        # ALE games in flight are not in the checkpoint: new games start (seeded by the step
        # so a resumed run does not replay its first games), and the replay marks them new.
        steps = int(np.asarray(state.env_steps)[0])
        return state.replace(obs=reset_host(restart=steps), first=jnp.ones_like(state.first))

    evaluate = make_dqn_evaluate(agent, config, lane_seeds, host_factory)
    description = (
        f"{envs} ALE envs per lane ({num_lanes * envs} in one host call), 1 update per "
        f"{config.train_frequency} agent steps, chunk of {config.periods_per_chunk} periods "
        f"(unroll {chunk_unroll(config)})"
    )
    return Runtime(init, run_chunk, evaluate, reattach, host.close, description)


def make_dqn_evaluate(agent, config: RunConfig, lane_seeds, host_factory):
    """evaluate(agent_state [lanes], keys [lanes]) -> (scores, lengths) [lanes, episodes].

    Each eval env plays one full game (all lives, unclipped score) with epsilon
    `eval_epsilon`, capped at `eval_max_steps` agent steps.
    """
    num_lanes, episodes = len(lane_seeds), config.eval_episodes

    # The agent's own epsilon-greedy `act`, with epsilon held at eval_epsilon.
    eps = config.eval_epsilon
    eval_hparams = to_hparams(dataclasses.replace(config, epsilon_start=eps, epsilon_end=eps))

    @jax.jit
    def eval_actions(agent_state, obs, keys):
        def one_lane(state, lane_obs, key):
            return agent.act(state, lane_obs, key, eval_hparams, 0)

        return jax.vmap(one_lane)(agent_state, obs, keys)

    def evaluate(agent_state, keys):
        host = host_factory(num_lanes * episodes)
        obs = host.reset(host_seeds(lane_seeds, episodes) + EVAL_SEED_OFFSET)
        scores = np.zeros(num_lanes * episodes, np.float32)
        lengths = np.zeros(num_lanes * episodes, np.int32)
        running = np.ones(num_lanes * episodes, bool)
        for step in range(config.eval_max_steps):
            step_keys = jax.vmap(jax.random.fold_in, (0, None))(keys, step)
            lane_obs = obs.reshape((num_lanes, episodes) + obs.shape[1:])
            actions = np.asarray(eval_actions(agent_state, lane_obs, step_keys)).reshape(-1)
            out = host.step(actions)
            scores += np.where(running, out.reward, 0.0)
            lengths += running
            running &= ~out.game_over
            obs = out.obs
            if not running.any():
                break
        host.close()
        return scores.reshape(num_lanes, episodes), lengths.reshape(num_lanes, episodes)

    return evaluate
