"""Page world throughput: simulated seconds per wall second, level by level, with the arm and both BioTacs.

    python tools/bench/page_sim.py [--episodes 3] [--page small] [--family warping] [--parallel 4] [--world '{...}']

One JSON line per measurement (never asserts):

- ``mujoco_bare_resting``: bare ``mj_step`` of the same model at rest (physics alone);
- ``mujoco_biotac``: the env's own per-step work without TorchRL or observation frames: the joint-target ramp
  over the substeps, the touch forces, contact extraction and the BioTac model once per 10 ms step;
- ``env_step``: ``PageFlipEnv.step`` through ``env.rollout`` playing the demonstration (the TorchRL path);
- ``collector``: the TorchRL ``Collector`` (``tactrl.data.collect_episodes``) playing it;
- ``fast_path``: ``PageFlipEnv.rollout_targets`` on the same targets (what the policy search uses);
- ``rollouts_serial`` / ``rollouts_parallel``: ``--parallel`` whole-flip rollouts (``fast_path``) one after the
  other in this process vs through ``PageFlipRolloutPool(workers=2)`` (workers started beforehand), as rollouts
  per minute.

Ratios are against ``mujoco_biotac`` (``rollouts_parallel``: against ``rollouts_serial``), measured in the same
run. Goal (issue 9): ``fast_path`` >= 10 sim s / wall s on one core.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np
import torch

from tactrl.data import collect_episodes
from tactrl.envs import PageFlipEnv, PageFlipRolloutPool
from tactrl.primitives import TrajectoryPolicy, make_demonstrations


def demo_targets(env: PageFlipEnv, demo) -> np.ndarray:
    """The demonstration's targets at the step times, as TrajectoryPolicy emits them ``[T, 3]``."""
    step_s = env.world.step_s
    steps = int(round(demo.t_s[-1] / step_s))
    times = torch.arange(steps, dtype=torch.float64)[:, None] * step_s
    return TrajectoryPolicy.from_demonstration(demo, lead_s=step_s).module(times).numpy()


def bare_mujoco(env: PageFlipEnv, seconds: float) -> float:
    env.reset()
    m, d = env.mj_model, env.mj_data
    n = int(round(seconds / env.world.timestep_s))
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n)
    return seconds / (time.perf_counter() - t0)


def raw_with_biotac(env: PageFlipEnv, targets: np.ndarray, episodes: int) -> float:
    """Physics + sensing per step, no TensorDicts and no observation frames."""
    targets = targets.astype(np.float64)
    sim = 0.0
    t0 = time.perf_counter()
    for _ in range(episodes):
        env.reset()
        for target in targets:
            _, _, forces = env._advance(target)
            env.sensor.step(env._contacts(), forces)
        sim += len(targets) * env.world.step_s
    return sim / (time.perf_counter() - t0)


def env_rollout(env: PageFlipEnv, demo, episodes: int) -> float:
    policy = TrajectoryPolicy.from_demonstration(demo, lead_s=env.world.step_s)
    steps = int(round(demo.t_s[-1] / env.world.step_s))
    with torch.no_grad():
        env.rollout(5, policy)  # warm-up
        t0 = time.perf_counter()
        for _ in range(episodes):
            env.rollout(steps, policy, break_when_any_done=False)
    return episodes * steps * env.world.step_s / (time.perf_counter() - t0)


def collector(kwargs: dict, demo, episodes: int) -> float:
    env = PageFlipEnv(**kwargs)
    steps = int(round(demo.t_s[-1] / env.world.step_s))
    stats = collect_episodes(lambda: PageFlipEnv(**kwargs), TrajectoryPolicy.from_demonstration(demo),
                             episodes=episodes, episode_steps=steps, step_s=env.world.step_s, progress=False, seed=0)
    env.close()
    return stats.realtime_factor


def fast_path(env: PageFlipEnv, targets: np.ndarray, episodes: int) -> float:
    env.rollout_targets(targets[:5])  # warm-up
    t0 = time.perf_counter()
    for _ in range(episodes):
        env.rollout_targets(targets)
    return episodes * len(targets) * env.world.step_s / (time.perf_counter() - t0)


def rollouts_per_minute(kwargs: dict, trajectories: list[np.ndarray]) -> tuple[float, float]:
    """(serial, 2 workers) whole rollouts per minute of wall time on the same trajectories."""
    env = PageFlipEnv(**kwargs)
    env.rollout_targets(trajectories[0][:5])
    t0 = time.perf_counter()
    for t in trajectories:
        env.rollout_targets(t)
    serial = len(trajectories) / (time.perf_counter() - t0) * 60
    with PageFlipRolloutPool(kwargs, workers=2) as pool:
        pool.rollout_targets([t[:5] for t in trajectories[:2]])  # start the workers
        t0 = time.perf_counter()
        pool.rollout_targets(trajectories)
        parallel = len(trajectories) / (time.perf_counter() - t0) * 60
    return serial, parallel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--page", default="small", choices=["small", "large"])
    ap.add_argument("--family", default="warping")
    ap.add_argument("--parallel", type=int, default=4, help="rollouts for the serial vs parallel figure (0: skip)")
    ap.add_argument("--world", default="{}", help="PageWorldParams overrides as JSON, e.g. '{\"sheets\": 1}'")
    ap.add_argument("--skip-collector", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    kwargs = {"page": args.page, "seed": 0, "world": json.loads(args.world)}
    env = PageFlipEnv(**kwargs)
    demos = make_demonstrations(args.family, max(1, args.parallel), env.geometry, env.arm, seed=0)
    targets = demo_targets(env, demos[0])
    raw = raw_with_biotac(env, targets, args.episodes)
    common = {"page": args.page, "family": args.family, "world": kwargs["world"], "timestep_s": env.world.timestep_s,
              "sheets": env.world.sheets}

    def emit(name: str, value: float, unit: str = "sim s / wall s", ref: str = "mujoco_biotac",
             ref_value: float = raw, goal: str | None = None) -> None:
        row = {"measurement": name, **common, "value": round(value, 2), "unit": unit, "reference": ref,
               "reference_value": round(ref_value, 2), "ratio_to_reference": round(value / ref_value, 3)}
        if goal:
            row["goal"] = goal
        print(json.dumps(row), flush=True)

    emit("mujoco_bare_resting", bare_mujoco(env, 5.0))
    emit("mujoco_biotac", raw)
    emit("env_step", env_rollout(env, demos[0], args.episodes))
    if not args.skip_collector:
        emit("collector", collector(kwargs, demos[0], args.episodes))
    emit("fast_path", fast_path(env, targets, args.episodes), goal=">= 10")
    env.close()
    if args.parallel > 0:
        serial, parallel = rollouts_per_minute(kwargs, [demo_targets(env, d) for d in demos])
        emit("rollouts_serial", serial, unit="rollouts / min", ref="rollouts_serial", ref_value=serial)
        emit("rollouts_parallel", parallel, unit="rollouts / min (2 workers)", ref="rollouts_serial", ref_value=serial)


if __name__ == "__main__":
    main()
