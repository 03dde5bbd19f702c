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

Each sim-time figure is given per wall second (``value``) and per second of this process's CPU time
(``per_cpu_s``: what one core delivers when the machine is shared and wall time is not), the best of
``--repeats``. Ratios are against ``mujoco_biotac`` (``rollouts_parallel``: against ``rollouts_serial``), measured
in the same run. Goal (issue 9): ``fast_path`` >= 10 sim s per second on one core.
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


class Clock:
    """Wall and CPU seconds of a block; keeps the best (smallest) of repeated measurements."""

    def __init__(self) -> None:
        self.wall = self.cpu = float("inf")

    def __enter__(self) -> "Clock":
        self._w, self._c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall = min(self.wall, time.perf_counter() - self._w)
        self.cpu = min(self.cpu, time.process_time() - self._c)


REPEATS = 3


def demo_targets(env: PageFlipEnv, demo) -> np.ndarray:
    """The demonstration's targets at the step times, as TrajectoryPolicy emits them ``[T, 3]``."""
    step_s = env.world.step_s
    steps = int(round(demo.t_s[-1] / step_s))
    times = torch.arange(steps, dtype=torch.float64)[:, None] * step_s
    return TrajectoryPolicy.from_demonstration(demo, lead_s=step_s).module(times).numpy()


def per_second(sim_s: float, clock: Clock) -> tuple[float, float]:
    return sim_s / clock.wall, sim_s / clock.cpu


def bare_mujoco(env: PageFlipEnv, seconds: float) -> tuple[float, float]:
    m, d = env.mj_model, env.mj_data
    n = int(round(seconds / env.world.timestep_s))
    clock = Clock()
    for _ in range(REPEATS):
        env.reset()
        with clock:
            mujoco.mj_step(m, d, nstep=n)
    return per_second(seconds, clock)


def raw_with_biotac(env: PageFlipEnv, targets: np.ndarray, episodes: int) -> tuple[float, float]:
    """Physics + sensing per step, no TensorDicts and no observation frames."""
    targets = targets.astype(np.float64)
    clock = Clock()
    for _ in range(REPEATS):
        with clock:
            for _ in range(episodes):
                env.reset()
                for target in targets:
                    _, _, forces = env._advance(target)
                    env.sensor.step(env._contacts(), forces)
    return per_second(episodes * len(targets) * env.world.step_s, clock)


def env_rollout(env: PageFlipEnv, demo, episodes: int) -> tuple[float, float]:
    policy = TrajectoryPolicy.from_demonstration(demo, lead_s=env.world.step_s)
    steps = int(round(demo.t_s[-1] / env.world.step_s))
    clock = Clock()
    with torch.no_grad():
        env.rollout(5, policy)  # warm-up
        for _ in range(REPEATS):
            with clock:
                for _ in range(episodes):
                    env.rollout(steps, policy, break_when_any_done=False)
    return per_second(episodes * steps * env.world.step_s, clock)


def collector(kwargs: dict, demo, episodes: int) -> tuple[float, float]:
    env = PageFlipEnv(**kwargs)
    steps = int(round(demo.t_s[-1] / env.world.step_s))
    clock = Clock()
    for _ in range(REPEATS):
        with clock:
            collect_episodes(lambda: PageFlipEnv(**kwargs), TrajectoryPolicy.from_demonstration(demo),
                             episodes=episodes, episode_steps=steps, step_s=env.world.step_s, progress=False, seed=0)
    env.close()
    return per_second(episodes * steps * env.world.step_s, clock)


def fast_path(env: PageFlipEnv, targets: np.ndarray, episodes: int) -> tuple[float, float]:
    env.rollout_targets(targets[:5])  # warm-up
    clock = Clock()
    for _ in range(REPEATS):
        with clock:
            for _ in range(episodes):
                env.rollout_targets(targets)
    return per_second(episodes * len(targets) * env.world.step_s, clock)


def rollouts_per_minute(kwargs: dict, trajectories: list[np.ndarray]) -> tuple[float, float]:
    """(serial, 2 workers) whole rollouts per minute of wall time on the same trajectories (best of repeats)."""
    env = PageFlipEnv(**kwargs)
    env.rollout_targets(trajectories[0][:5])
    serial, parallel = Clock(), Clock()
    for _ in range(REPEATS):
        with serial:
            for t in trajectories:
                env.rollout_targets(t)
    with PageFlipRolloutPool(kwargs, workers=2) as pool:
        pool.rollout_targets([t[:5] for t in trajectories[:2]])  # start the workers
        for _ in range(REPEATS):
            with parallel:
                pool.rollout_targets(trajectories)
    return len(trajectories) / serial.wall * 60, len(trajectories) / parallel.wall * 60


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--page", default="small", choices=["small", "large"])
    ap.add_argument("--family", default="warping")
    ap.add_argument("--parallel", type=int, default=4, help="rollouts for the serial vs parallel figure (0: skip)")
    ap.add_argument("--world", default="{}", help="PageWorldParams overrides as JSON, e.g. '{\"sheets\": 1}'")
    ap.add_argument("--repeats", type=int, default=3, help="best of this many timings per measurement")
    ap.add_argument("--skip-collector", action="store_true")
    args = ap.parse_args()
    global REPEATS
    REPEATS = max(1, args.repeats)
    torch.set_num_threads(1)
    kwargs = {"page": args.page, "seed": 0, "world": json.loads(args.world)}
    env = PageFlipEnv(**kwargs)
    demos = make_demonstrations(args.family, max(1, args.parallel), env.geometry, env.arm, seed=0)
    targets = demo_targets(env, demos[0])
    raw = raw_with_biotac(env, targets, args.episodes)
    common = {"page": args.page, "family": args.family, "world": kwargs["world"], "timestep_s": env.world.timestep_s,
              "sheets": env.world.sheets}

    def emit(name: str, value, unit: str = "sim s / wall s", ref: str = "mujoco_biotac", ref_value=raw,
             goal: str | None = None) -> None:
        wall, cpu = value if isinstance(value, tuple) else (value, None)
        ref_wall, ref_cpu = ref_value if isinstance(ref_value, tuple) else (ref_value, None)
        row = {"measurement": name, **common, "value": round(wall, 2), "unit": unit, "reference": ref,
               "reference_value": round(ref_wall, 2), "ratio_to_reference": round(wall / ref_wall, 3)}
        if cpu is not None:
            row.update(per_cpu_s=round(cpu, 2), cpu_unit="sim s / CPU s (this process)")
            if ref_cpu is not None:
                row["cpu_ratio_to_reference"] = round(cpu / ref_cpu, 3)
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
