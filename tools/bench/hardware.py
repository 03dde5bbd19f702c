"""Hardware figures on the loopback: command round-trip latency, control-loop jitter, tracker frame rate, Ray
collection throughput against the local collector. One JSON line per measurement.

    python tools/bench/hardware.py                 # everything (~2-3 min on 2 cores)
    python tools/bench/hardware.py --quick         # tiny sizes (the test suite keeps it working)
    python tools/bench/hardware.py --no-ray        # skip the Ray comparison

Timings depend on the machine's load: on a shared machine quote them with the load average (printed).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

import tactrl  # noqa: F401


def emit(**row) -> None:
    print(json.dumps(row), flush=True)


def pct(x, q) -> float:
    return float(np.percentile(np.asarray(x), q))


def bench_latency(server, n: int) -> None:
    from tactrl.hardware import SocketDriver, SocketTactileDriver

    with SocketDriver(server.address, task="cable") as robot:
        tac = SocketTactileDriver(server.address)
        tac.connect()
        for name, fn in (("command", lambda: robot.send(np.array([0.0, 0.0]))), ("state", robot.read_state),
                         ("tactile", tac.read)):
            lat = []
            for _ in range(n):
                t0 = time.perf_counter()
                fn()
                lat.append((time.perf_counter() - t0) * 1e3)
                time.sleep(0.004)  # 250 Hz: a busy control loop, not a flood
            emit(figure=f"loopback_{name}_round_trip", unit="ms", p50=pct(lat, 50), p99=pct(lat, 99), n=n)
        tac.close()


def bench_jitter(task: str, server, steps: int) -> None:
    from tactrl.hardware import HardwareEnv, SocketDriver, SocketTactileDriver

    env = HardwareEnv(task, SocketDriver(server.address, task=task, timeout_s=0.1),
                      [SocketTactileDriver(server.address, reference_frames=2)],
                      world=dict(settle_s=0.1, move_s=0.2, episode_steps=steps + 1), seed=0)
    try:
        td = env.reset()
        rate = env.world.control_hz
        jit = []
        t0 = time.perf_counter()
        for _ in range(steps):
            td["action"] = (torch.tensor([0.02, 0.0]) if task == "cable" else td["safety", "applied_action"].clone())
            out = env.step(td)
            jit.append(out["next", "time", "jitter"].item() * 1e3)
            td = env.step_mdp(out)
        achieved = steps / (time.perf_counter() - t0)
        emit(figure=f"control_loop_jitter_{task}", unit="ms", rate_hz=rate, p50=pct(jit, 50), p99=pct(jit, 99),
             max=float(np.max(jit)), achieved_hz=achieved, ratio_achieved_to_nominal=achieved / rate, steps=steps)
    finally:
        env.close()


def bench_tracker(frames: int) -> None:
    from tactrl.sensors import GelSightModel, MarkerTracker, TrackerParams, grid_positions_px, render_markers

    p = TrackerParams()
    rng = np.random.default_rng(0)
    g = GelSightModel()
    tracker = MarkerTracker(p)
    tracker.set_reference(render_markers(grid_positions_px(p), rng=rng))
    imgs, truth = [], []
    for k in range(frames):
        s = 0.5 * np.sin(2 * np.pi * k / frames)
        f = g.field(np.array([[0.6 * s, 0.3 * s]]), np.array([0.05 * s]), np.array([0.75]))[0]
        imgs.append(render_markers(grid_positions_px(p, displacement_mm=f), rng=rng))
        truth.append(f)
    tracker.track(imgs[0])  # warm-up (first assignment, imports); the rate below is the steady state
    tracker.set_reference(render_markers(grid_positions_px(p), rng=rng))
    err = []
    t0 = time.perf_counter()
    for img, f in zip(imgs, truth):
        disp, _ = tracker.track(img)
        err.append(np.linalg.norm((disp - f) * p.px_per_mm, axis=-1))
    dt = time.perf_counter() - t0
    emit(figure="tracker_frame_rate", unit="frames/s", value=frames / dt, image="640x480", markers=p.num_markers,
         frames=frames)
    emit(figure="tracker_error", unit="px", mean=float(np.mean(err)), p99=pct(err, 99), max=float(np.max(err)))


def bench_ray(episodes: int, steps: int, workers: int) -> None:
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from tactrl.data import sequence_buffer
    from tactrl.data._collect import collect_episodes
    from tactrl.data._ray import collect_episodes_ray
    from tactrl.data._run import make_env_factory

    env_cfg = OmegaConf.create({"_target_": "tactrl.envs.CableEnv", "world": {"episode_steps": steps}})
    policy = instantiate(OmegaConf.create({"_target_": "tactrl.policies.RandomSectorPolicy", "seed": 0}))
    pairs = episodes * steps
    t0 = time.perf_counter()
    b = sequence_buffer(None, pairs, slice_len=10)
    collect_episodes(make_env_factory(env_cfg), policy, episodes, steps, 0.2, buffer=b, progress=False, seed=0)
    local = pairs / (time.perf_counter() - t0)
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, object_store_memory=256 * 1024**2,
             logging_level="warning")
    startup = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        b = sequence_buffer(None, pairs, slice_len=10)
        collect_episodes_ray(env_cfg, policy, workers, episodes, steps, 0.2, buffer=b, progress=False, seed=0)
        dist = pairs / (time.perf_counter() - t0)
    finally:
        ray.shutdown()
    emit(figure="ray_collection_throughput", unit="env steps/s", value=dist, reference_local=local,
         ratio=dist / local, workers=workers, episodes=episodes, steps=steps, ray_init_s=startup,
         note="includes starting the workers and their envs; the local collector runs one env in this process")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-ray", action="store_true")
    args = ap.parse_args()
    q = args.quick
    from tactrl.hardware import start_loopback

    emit(figure="machine", unit="load average (1 min)", value=os.getloadavg()[0], cores=os.cpu_count())
    with start_loopback("cable") as server:
        bench_latency(server, 30 if q else 500)
        bench_jitter("cable", server, 5 if q else 50)
    with start_loopback("page") as server:
        bench_jitter("page", server, 30 if q else 500)
    bench_tracker(10 if q else 200)
    if not args.no_ray:
        bench_ray(2 if q else 8, 20 if q else 450, 2)
    emit(figure="machine_after", unit="load average (1 min)", value=os.getloadavg()[0], cores=os.cpu_count())


if __name__ == "__main__":
    main()
