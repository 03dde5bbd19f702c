"""Cable world throughput: simulated seconds per wall second at three levels, on one core.

    python tools/bench/cable_sim.py [--episodes 4] [--steps 450]

(a) raw MuJoCo stepping with the GelSight field (load-dependent patch) computed each control step
    (no TorchRL, no gel viscoelasticity or executed-motion model),
(b) ``CableEnv.step`` driven by the §3.4.2 policy (``env.rollout``),
(c) the TorchRL ``Collector`` filling a memmap replay buffer (what ``recipes/collect.py`` runs).
Prints one JSON line per measurement; ratios are against (a), measured in the same run. Each line has
the wall-clock rate and the rate per second of this process's CPU time (``cpu_sim_s_per_cpu_s``): on a
shared, loaded machine the second is the steadier figure of the code's own cost.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import mujoco
import numpy as np
import torch

from tactrl.data import collect_episodes, sequence_buffer
from tactrl.envs import CableEnv, CableWorldParams
from tactrl.policies import RandomSectorPolicy


def raw_mujoco(env: CableEnv, steps: int) -> float:
    """Physics + marker field per control step, the env's own substep pattern, no TorchRL."""
    env.reset()
    m, d = env.mj_model, env.mj_data
    chunks = int(env.world.interp_chunks)
    per = round(env.world.step_s / env.world.timestep_s) // chunks
    mocap = m.body_mocapid[m.body("gripper").id]
    sensor = env.sensor
    qadr = [m.jnt_qposadr[m.joint(n).id] for n in ("gel_x", "gel_y", "gel_twist")]
    start = d.mocap_pos[mocap].copy()
    grip = env.gel_params.grip_force_n
    patched = hasattr(sensor, "contact_patch")
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        for c in range(chunks):
            d.mocap_pos[mocap, 0] = start[0] + 0.01 * np.sin(0.05 * (k + c / chunks))
            mujoco.mj_step(m, d, nstep=per)
        shear = (d.qpos[qadr[:2]] - m.qpos_spring[qadr[:2]]) * 1e3
        if patched:  # a load-dependent patch (worlds before it had a fixed one)
            force = 5.0 * shear  # N
            patch = sensor.contact_patch(np.array([grip + float(np.hypot(*force))]), 6.0 * force[None], None)
            sensor.observe(shear[None], np.array([d.qpos[qadr[2]]]), np.array([0.75]), None, d.time, patch=patch)
        else:
            sensor.observe(shear[None], np.array([d.qpos[qadr[2]]]), np.array([0.75]), None, d.time)
    sim = steps * env.world.step_s
    return sim / (time.perf_counter() - t0), sim / (time.process_time() - c0)


def env_rollout(steps: int, episodes: int) -> float:
    env = CableEnv(world=CableWorldParams(episode_steps=steps), seed=0)
    policy = RandomSectorPolicy(seed=0)
    env.rollout(5, policy)  # warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(episodes):
        env.rollout(steps, policy, break_when_any_done=False)
    sim = episodes * steps * env.world.step_s
    return sim / (time.perf_counter() - t0), sim / (time.process_time() - c0)


def collector(steps: int, episodes: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        buf = sequence_buffer(tmp, capacity=steps * episodes)
        c0 = time.process_time()
        stats = collect_episodes(lambda: CableEnv(world=CableWorldParams(episode_steps=steps)),
                                 RandomSectorPolicy(seed=0), episodes=episodes, episode_steps=steps, step_s=0.2,
                                 buffer=buf, progress=False, seed=0)
        cpu = time.process_time() - c0
    return stats.realtime_factor, stats.sim_seconds / cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--steps", type=int, default=450)
    args = ap.parse_args()
    torch.set_num_threads(1)
    raw, raw_cpu = raw_mujoco(CableEnv(seed=0), args.episodes * args.steps)
    rows = [("mujoco_gelsight", (raw, raw_cpu)), ("env_step", env_rollout(args.steps, args.episodes)),
            ("collector", collector(args.steps, args.episodes))]
    for name, (value, cpu) in rows:
        print(json.dumps({"measurement": name, "sim_s_per_wall_s": round(value, 1), "unit": "sim s / wall s",
                          "cpu_sim_s_per_cpu_s": round(cpu, 1), "reference": "mujoco_gelsight",
                          "reference_value": round(raw, 1), "ratio_to_reference": round(value / raw, 3)}))
    coll = rows[-1][1][0]
    print(json.dumps({"measurement": "paper_dataset_minutes", "value": round(260 * 90 / coll / 60, 2),
                      "unit": "min for 260 x 90 s through the Collector", "goal": "<= 4"}))


if __name__ == "__main__":
    main()
