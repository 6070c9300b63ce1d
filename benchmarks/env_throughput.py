"""Env throughput: the MJX v5 envs (random actions inside lax.scan) at several env counts
beside the same env natively in gymnasium (one env, Python loop); MJX Ant's bare physics
(is its contact solve fast enough on CPU?); and how far each `--physics` setting moves
an env's dynamics from v5's (native MuJoCo, float64, so float32 plays no part).

    python benchmarks/env_throughput.py [--env hopper walker2d halfcheetah] \\
        [--envs 1 64 256 1024] [--other-envs 64] [--ant-envs 1 16 64] [--repeats 3]
    python benchmarks/env_throughput.py --divergence-only
"""

import os
import sys
import time

import gymnasium as gym
import jax
import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.envs import mujoco_v5  # noqa: E402
from jaxrl_hb.envs.halfcheetah import HalfCheetahMJX  # noqa: E402
from jaxrl_hb.envs.hopper import HopperMJX  # noqa: E402
from jaxrl_hb.envs.walker2d import Walker2dMJX  # noqa: E402

from common import hardware, median_rate, write_result  # noqa: E402

# Ant-v5 (not an env of the registry): gymnasium's ant.xml, 5 physics steps per env step.
ANT = ("Ant-v5", "ant.xml", 5)
# Ant's contact solve needs 8 iterations to keep v5's trajectories (4 do not: the
# divergence rows), so its fast candidate is RK4 with 8 solver / 8 line-search iterations.
EXTRA_PHYSICS = {"rk4-8iter": mujoco_v5.PhysicsOptions("rk4", 8, 8)}
ANT_PHYSICS = ("v5", "rk4-8iter")


def native_model(xml: str, physics: str) -> mujoco.MjModel:
    """gymnasium's model `xml` with a setting of mujoco_v5.PHYSICS or EXTRA_PHYSICS."""
    if physics in mujoco_v5.PHYSICS:
        return mujoco_v5.load_mj_model(xml, physics)
    model = mujoco_v5.load_mj_model(xml)
    options = EXTRA_PHYSICS[physics]
    model.opt.integrator = mujoco_v5.INTEGRATORS[options.integrator]
    model.opt.iterations, model.opt.ls_iterations = options.iterations, options.ls_iterations
    return model


DIVERGENCE_STEPS = 150


MJX = {"hopper": HopperMJX, "walker2d": Walker2dMJX, "halfcheetah": HalfCheetahMJX}


def timed_scan(step, state, action_shape, steps: int, repeats: int, num_envs: int):
    """(median env steps/s, all rates, compile s) of `steps` scanned calls of `step`."""

    @jax.jit
    def rollout(state, key):
        def body(s, k):
            return step(s, jax.random.uniform(k, action_shape, minval=-1, maxval=1)), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    start = time.perf_counter()
    state = jax.block_until_ready(rollout(state, jax.random.key(1)))
    compile_s = time.perf_counter() - start
    holder = {"s": state}

    def run():
        holder["s"] = jax.block_until_ready(rollout(holder["s"], jax.random.key(2)))

    rate, rates = median_rate(run, steps * num_envs, repeats)
    return rate, rates, compile_s


def mjx_rate(name: str, num_envs: int, physics: str, steps: int, repeats: int):
    env = MJX[name](num_envs=num_envs, physics=physics)
    state = env.reset(jax.random.key(0))
    return timed_scan(env.step, state, (num_envs, env.action_dim), steps, repeats, num_envs)


def ant_physics_rate(num_envs: int, physics: str, steps: int, repeats: int):
    """MJX Ant-v5's physics alone (5 substeps per env step, no obs, reward or resets): an
    upper bound on what an MJX Ant env could run at. physics: a name of ANT_PHYSICS."""
    from mujoco import mjx

    _, xml, frame_skip = ANT
    model = native_model(xml, physics)
    mjx_model = mjx.put_model(model)
    data = jax.vmap(lambda _: mjx.make_data(mjx_model))(np.arange(num_envs))

    def step(d, action):
        def one(d, a):
            d = d.replace(ctrl=a)
            return jax.lax.fori_loop(0, frame_skip, lambda _, x: mjx.step(mjx_model, x), d)

        return jax.vmap(one)(d, action)

    return timed_scan(step, data, (num_envs, model.nu), steps, repeats, num_envs)


def native_rate(env_id: str, steps: int, repeats: int):
    env = gym.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, shape))
            if term or trunc:
                env.reset()

    return median_rate(run, steps, repeats)


def divergence(env_id: str, xml: str, physics: str, scale: float) -> tuple[float, int]:
    """(max |qpos - v5's qpos|, steps compared) of native MuJoCo with `physics` against
    gymnasium's env as shipped, from the same start under the same actions (uniform in
    +-scale), until the native episode ends or DIVERGENCE_STEPS."""
    env = gym.make(env_id)
    env.reset(seed=0)
    unwrapped = env.unwrapped
    model = native_model(xml, physics)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = unwrapped.data.qpos, unwrapped.data.qvel
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    error, steps = 0.0, 0
    for _ in range(DIVERGENCE_STEPS):
        action = scale * rng.uniform(-1, 1, model.nu)
        _, _, term, trunc, _ = env.step(action)
        data.ctrl[:] = action
        mujoco.mj_step(model, data, nstep=unwrapped.frame_skip)
        error, steps = max(error, np.abs(data.qpos - unwrapped.data.qpos).max()), steps + 1
        if term or trunc:
            break
    env.close()
    return float(error), steps


def divergence_rows(names) -> list[dict]:
    rows = []
    specs = [(MJX[n].spec.name, MJX[n].spec.xml_file, n) for n in names]
    fast = [p for p in mujoco_v5.PHYSICS if p != "v5"]
    for env_id, xml, name in [*specs, (ANT[0], ANT[1], "ant")]:
        for physics in fast + (list(EXTRA_PHYSICS) if name == "ant" else []):
            for scale in (0.1, 1.0):
                error, steps = divergence(env_id, xml, physics, scale)
                rows.append(
                    {"env": name, "physics": physics, "action_scale": scale,
                     "max_qpos_error": error, "steps": steps}
                )  # fmt: skip
                print(
                    f"divergence {name:12s} {physics:12s} actions +-{scale}: max |qpos - v5| "
                    f"{error:.1e} over {steps} steps",
                    flush=True,
                )
    return rows


def main():
    parser = OneLineParser()
    parser.add_argument("--env", nargs="*", default=["hopper", "walker2d", "halfcheetah"])
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 64, 256, 1024])
    parser.add_argument(
        "--other-envs", type=int, default=64, help="env count of each env's other physics"
    )
    parser.add_argument("--ant-envs", type=int, nargs="*", default=[1, 16, 64])
    parser.add_argument("--ant-physics", nargs="*", default=list(ANT_PHYSICS))
    parser.add_argument("--divergence-only", action="store_true")
    parser.add_argument("--tag", default="", help="suffix of the result file name")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    result = {"rows": [], "divergence": divergence_rows(args.env)}
    write_result("env_throughput" + args.tag, result)
    if args.divergence_only:
        return
    print(f"hardware: {hardware()}")
    print(f"{'env':44s} {'envs':>5s} {'env steps/s':>12s} {'vs native':>9s} {'compile s':>9s}")

    def record(row, native):
        result["rows"].append(row)
        compile_s = f"{row['compile_s']:9.1f}" if "compile_s" in row else ""
        print(
            f"{row['env']:44s} {row['envs']:5d} {row['steps_per_s']:12,.0f} "
            f"{row['steps_per_s'] / native:9.2f} {compile_s}",
            flush=True,
        )
        # written after every row, so an interrupted run keeps what it measured
        write_result("env_throughput" + args.tag, result)

    runs = [(name, n, MJX[name].spec.physics[0]) for name in args.env for n in args.envs]
    runs += [(name, args.other_envs, p) for name in args.env for p in MJX[name].spec.physics[1:]]
    natives = {}
    for name, n, physics in runs:
        env_id = MJX[name].spec.name
        if env_id not in natives:
            natives[env_id], rates = native_rate(env_id, 3000, args.repeats)
            record({"env": f"gymnasium {env_id} (native MuJoCo)", "envs": 1,
                    "steps_per_s": natives[env_id], "all": rates}, natives[env_id])  # fmt: skip
        steps = max(20, min(200, 20_000 // n))
        rate, rates, compile_s = mjx_rate(name, n, physics, steps, args.repeats)
        row = {"env": f"MJX {env_id}, physics={physics}", "envs": n, "steps_per_s": rate,
               "all": rates, "compile_s": compile_s}  # fmt: skip
        record(row, natives[env_id])
    if args.ant_envs:
        native, rates = native_rate(ANT[0], 1000, args.repeats)
        record({"env": f"gymnasium {ANT[0]} (native MuJoCo)", "envs": 1, "steps_per_s": native,
                "all": rates}, native)  # fmt: skip
        for physics in args.ant_physics:
            for n in args.ant_envs:
                steps = max(10, min(100, 5_000 // n))
                rate, rates, compile_s = ant_physics_rate(n, physics, steps, args.repeats)
                row = {"env": f"MJX Ant-v5 physics only, physics={physics}", "envs": n,
                       "steps_per_s": rate, "all": rates, "compile_s": compile_s}  # fmt: skip
                record(row, native)


if __name__ == "__main__":
    main()
