"""Page world throughput: simulated seconds per wall second at three levels, with the BioTac model.

    python tools/bench/page_sim.py [--episodes 3] [--page small] [--family semi_circular]

(a) raw MuJoCo: the env's own substep loop (joint-target ramp, touch forces per substep) plus the contact
    extraction and the BioTac model once per 10 ms step, no TorchRL;
(b) ``PageFlipEnv.step`` through ``env.rollout`` playing a demonstration;
(c) the TorchRL ``Collector`` (via ``tactrl.data.collect_episodes``) playing the same demonstration.
Also (a0): bare ``mj_step`` of the same model, for the cost of the BioTac and the Python loop. One JSON line
per measurement; ratios are against (a), measured in the same run. Goal (issue 3): >= 10x real time on one
core. Never asserts.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np
import torch

from tactrl.data import collect_episodes
from tactrl.envs import PageFlipEnv
from tactrl.primitives import TrajectoryPolicy, make_demonstrations


def bare_mujoco(env: PageFlipEnv, seconds: float) -> float:
    env.reset()
    m, d = env.mj_model, env.mj_data
    n = int(round(seconds / env.world.timestep_s))
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n)
    return seconds / (time.perf_counter() - t0)


def raw_with_biotac(env: PageFlipEnv, demo, episodes: int) -> float:
    """The env's physics + sensing, without TensorDicts: targets from the demo, BioTac each step."""
    m, d = env.mj_model, env.mj_data
    step_s, n = env.world.step_s, env.world.substeps
    steps = int(round(demo.t_s[-1] / step_s))
    tt = np.arange(1, steps + 1) * step_s
    targets = np.stack([np.interp(tt, demo.t_s, demo.joints[:, j]) for j in range(3)], axis=-1)
    ramp = (np.arange(1, n + 1) / n)[:, None]
    sim = 0.0
    t0 = time.perf_counter()
    for _ in range(episodes):
        env.reset()
        prev = env.home_joints.copy()
        for k in range(steps):
            delta = targets[k] - prev
            d.ctrl[3:6] = delta / step_s
            forces = np.empty((n, 2))
            for i, q in enumerate(prev + delta * ramp):
                d.ctrl[0:3] = q
                mujoco.mj_step(m, d)
                forces[i] = d.sensordata[0:2]
            prev = targets[k]
            env.sensor.step(env._contacts(), forces.T)
        sim += steps * step_s
    return sim / (time.perf_counter() - t0)


def env_rollout(env: PageFlipEnv, demo, episodes: int) -> float:
    policy = TrajectoryPolicy.from_demonstration(demo)
    steps = int(round(demo.t_s[-1] / env.world.step_s))
    env.rollout(5, policy)  # warm-up
    t0 = time.perf_counter()
    with torch.no_grad():
        for _ in range(episodes):
            env.rollout(steps, policy, break_when_any_done=False)
    return episodes * steps * env.world.step_s / (time.perf_counter() - t0)


def collector(page: str, demo, episodes: int) -> float:
    env = PageFlipEnv(page=page, seed=0)
    steps = int(round(demo.t_s[-1] / env.world.step_s))
    stats = collect_episodes(lambda: PageFlipEnv(page=page, seed=0), TrajectoryPolicy.from_demonstration(demo),
                             episodes=episodes, episode_steps=steps, step_s=env.world.step_s, progress=False, seed=0)
    env.close()
    return stats.realtime_factor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--page", default="small", choices=["small", "large"])
    ap.add_argument("--family", default="semi_circular")
    args = ap.parse_args()
    torch.set_num_threads(1)
    env = PageFlipEnv(page=args.page, seed=0)
    demo = make_demonstrations(args.family, 1, env.geometry, env.arm, seed=0)[0]
    bare = bare_mujoco(env, 5.0)
    raw = raw_with_biotac(env, demo, args.episodes)
    rows = [("mujoco_bare_resting", bare), ("mujoco_biotac", raw), ("env_step", env_rollout(env, demo, args.episodes)),
            ("collector", collector(args.page, demo, args.episodes))]
    for name, value in rows:
        print(json.dumps({"measurement": name, "page": args.page, "family": args.family,
                          "sim_s_per_wall_s": round(value, 2), "unit": "sim s / wall s",
                          "reference": "mujoco_biotac", "reference_value": round(raw, 2),
                          "ratio_to_reference": round(value / raw, 3), "goal": ">= 10"}))
    env.close()


if __name__ == "__main__":
    main()
