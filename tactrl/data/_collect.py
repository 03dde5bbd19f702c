"""Fill a replay buffer from an env with a TorchRL Collector, with progress and metrics."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase
from tqdm.auto import tqdm



@dataclass
class CollectStats:
    """Totals of one collection: transitions, episodes, simulated and wall seconds."""

    pairs: int = 0
    episodes: int = 0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    batches: list[dict[str, float]] = field(default_factory=list)

    @property
    def realtime_factor(self) -> float:
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else float("nan")


BatchHook = Callable[[TensorDictBase], None]


def collect_episodes(
    make_env: Callable[[], EnvBase],
    policy: Callable[[TensorDictBase], TensorDictBase],
    episodes: int,
    episode_steps: int,
    step_s: float,
    buffer: ReplayBuffer | None = None,
    logger: Any | None = None,
    hooks: Iterable[BatchHook] = (),
    progress: bool = True,
    seed: int | None = None,
    done: CollectStats | None = None,
    on_batch: Callable[[CollectStats], None] | None = None,
) -> CollectStats:
    """Run ``episodes`` full episodes of ``episode_steps`` through a :class:`torchrl.collectors.Collector`.

    Each Collector batch holds exactly one episode per env (``frames_per_batch = n_envs *
    episode_steps``), so trajectories stay contiguous in ``buffer`` (flattened ``[n_envs * T]``) and
    keep the Collector's ``("collector","traj_ids")``. ``hooks`` see every batch ``[n_envs, T]`` (e.g. a
    recorder); ``logger`` gets per-batch scalars; ``on_batch`` runs after each batch is in ``buffer``
    (checkpointing). ``done``: totals of an earlier, resumed part of the run; ``episodes`` counts both.
    """
    if episodes < 1 or episode_steps < 1:
        raise ValueError(f"episodes and episode_steps must be >= 1, got {episodes}, {episode_steps}")
    stats = CollectStats() if done is None else CollectStats(done.pairs, done.episodes, done.sim_seconds,
                                                             done.wall_seconds, list(done.batches))
    if stats.episodes >= episodes:
        return stats
    env = make_env()
    if seed is not None:
        env.set_seed(seed)  # before the Collector's first reset
        torch.manual_seed(seed)
    n_envs = max(int(env.batch_size.numel()), 1)
    frames_per_batch = n_envs * episode_steps
    n_batches = -(-(episodes - stats.episodes) // n_envs)
    collector = Collector(
        env, policy, frames_per_batch=frames_per_batch, total_frames=n_batches * frames_per_batch,
        max_frames_per_traj=episode_steps, reset_at_each_iter=False, split_trajs=False,
        auto_register_policy_transforms=False,
    )
    if stats.episodes:  # a resumed run numbers its trajectories on (one per env and batch), through the
        # Collector's public state dict, which carries its trajectory counter ("traj_pool"); torchrl then
        # gives the envs' first trajectories the ids that follow (the rest of the state stays fresh)
        collector.load_state_dict({"frames": 0, "iter": 0, "traj_pool": {"traj_id": torch.tensor(stats.episodes)}},
                                  strict=False)
    try:
        return consume_batches(collector, n_envs, episodes, episode_steps, step_s, stats, buffer=buffer, logger=logger,
                               hooks=hooks, progress=progress, on_batch=on_batch)
    finally:
        collector.shutdown()


def consume_batches(
    batches: Iterable[TensorDictBase],
    n_envs: int,
    episodes: int,
    episode_steps: int,
    step_s: float,
    stats: CollectStats,
    buffer: ReplayBuffer | None = None,
    logger: Any | None = None,
    hooks: Iterable[BatchHook] = (),
    progress: bool = True,
    on_batch: Callable[[CollectStats], None] | None = None,
) -> CollectStats:
    """Take collector batches of one episode per env (``[n_envs, T]`` or flat) until ``episodes`` are in:
    hooks, buffer, metrics, checkpoints, progress. The batches' trajectory ids are the caller's: numbered on
    after ``stats.episodes`` on a resumed run (the local Collector through its state dict, the Ray backend by
    episode index). Shared by the local Collector and the Ray backend (:mod:`tactrl.data._ray`)."""
    start = time.perf_counter() - stats.wall_seconds
    bar = tqdm(total=episodes, initial=stats.episodes, desc="collect", unit="episode", disable=not progress)
    try:
        for batch in batches:
            batch = batch.reshape(n_envs, episode_steps) if batch.ndim == 1 else batch
            take = min(n_envs, episodes - stats.episodes)
            batch = batch[:take]
            for hook in hooks:
                hook(batch)
            if buffer is not None:
                buffer.extend(batch.reshape(-1).cpu())
            stats.episodes += take
            stats.pairs += take * episode_steps
            stats.sim_seconds += take * episode_steps * step_s
            stats.wall_seconds = time.perf_counter() - start
            row = _batch_metrics(batch, stats)
            stats.batches.append(row)
            if logger is not None:
                for k, v in row.items():
                    logger.log_scalar(k, v, step=stats.pairs)
            if on_batch is not None:
                on_batch(stats)
            bar.update(take)
            bar.set_postfix(x_realtime=f"{stats.realtime_factor:.0f}")
            if stats.episodes >= episodes:
                break
    finally:
        bar.close()
    stats.wall_seconds = time.perf_counter() - start
    return stats


def _batch_metrics(batch: TensorDictBase, stats: CollectStats) -> dict[str, float]:
    nxt = batch["next"]
    row = {"x_realtime": stats.realtime_factor, "episodes": float(stats.episodes)}
    for key, name in ((("state", "cable_tension"), "tension_mean_n"), (("safety", "projected"), "projected_frac"),
                      (("safety", "slipped"), "slip_frac"), (("safety", "unstable"), "unstable_frac")):
        if key in nxt.keys(include_nested=True):
            row[name] = float(nxt[key].float().mean())
    return row


