"""``collect.backend=ray``: the collect recipe's envs as Ray workers, through torchrl's RayCollector.

Each of the ``W`` workers runs one env in its own remote torchrl ``Collector``; the RayCollector is
synchronous, so every batch holds one episode from each worker. Worker ``w`` plays episodes
``first + w, first + w + W, ...``: an :class:`EpisodeSchedule` transform sets ``("meta","reset_seed")`` =
``episode_seed(seed, k)`` before each of its resets (:mod:`tactrl.envs._seeding`), and the batch's
trajectory ids are set to ``k``. The envs draw everything from their episode's seed and the policy keys its
draws on it, so round ``r`` of a W-worker run holds exactly episodes ``rW .. rW + W - 1`` of a local
single-env run with the same seed: the same dataset, in the same order.

``ray`` is an optional extra (``pip install -e ".[ray]"``); without it this backend fails at start with the
install hint.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable, Iterable, Iterator
from functools import partial
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase, Transform, TransformedEnv

from ..config import ConfigError
from ..envs import episode_seed
from ._buffers import TRAJ_KEY
from ._collect import BatchHook, CollectStats, consume_batches

log = logging.getLogger(__name__)
RESET_SEED_KEY = ("meta", "reset_seed")
BACKENDS = ("local", "ray")


def check_collect_backend(cfg: DictConfig) -> str:
    """``collect.backend`` checked at start: its value, ray installed, no batch of hardware envs."""
    c = cfg.collect
    backend = str(c.get("backend", "local"))
    if backend not in BACKENDS:
        raise ConfigError(f"collect.backend must be one of {list(BACKENDS)}, got {backend!r}")
    target = str(cfg.env.get("_target_", ""))
    if target.startswith("tactrl.hardware") and int(c.num_envs) > 1:
        raise ConfigError(f"collect.num_envs={c.num_envs} with env={target}: one robot runs one env "
                          "(collect.num_envs=1)")
    if backend == "ray":
        cpus = float(c.ray.num_cpus_per_worker)
        if not cpus > 0:
            raise ConfigError(f"collect.ray.num_cpus_per_worker must be > 0, got {cpus}")
        require_ray()
    return backend


def require_ray():
    try:
        import ray
    except ImportError as err:
        raise ImportError("collect.backend=ray needs Ray: pip install -e \".[ray]\" (or pip install ray)") from err
    return ray


class EpisodeSchedule(Transform):
    """Before each reset, ask the env for episode ``k`` of a run seeded ``seed`` (``("meta","reset_seed")``),
    then move on to ``k + stride``: worker ``w`` of ``W`` starts at ``first + w`` with stride ``W``."""

    def __init__(self, seed: int, start: int, stride: int) -> None:
        super().__init__(in_keys=[], out_keys=[])
        if stride < 1 or start < 0:
            raise ValueError(f"EpisodeSchedule needs start >= 0, stride >= 1, got {start}, {stride}")
        self.seed, self.next_episode, self.stride = int(seed), int(start), int(stride)

    def _reset_env_preprocess(self, tensordict: TensorDictBase | None) -> TensorDictBase:
        from tensordict import TensorDict

        if tensordict is None:
            tensordict = TensorDict(batch_size=self.parent.batch_size if self.parent is not None else [])
        seed = episode_seed(self.seed, self.next_episode)
        tensordict.set(RESET_SEED_KEY, torch.tensor([seed], dtype=torch.int64))
        self.next_episode += self.stride
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset


def scheduled_env(env_cfg: dict[str, Any], seed: int, start: int, stride: int) -> EnvBase:
    """The configured env (``env_cfg``: a plain container of the Hydra node) playing episodes ``start``,
    ``start + stride``, ... of a run seeded ``seed``."""
    env = instantiate(OmegaConf.create(env_cfg), _convert_="object")
    env.set_seed(seed)
    return TransformedEnv(env, EpisodeSchedule(seed, start, stride))


def _numbered(batches: Iterable[TensorDictBase], workers: int, episode_steps: int,
              first: int = 0) -> Iterator[TensorDictBase]:
    """Worker-major batches ``[W, T]`` with trajectory ids = episode index, counted from the run's start
    (``first``: the episodes an earlier, resumed part of the run has)."""
    for r, batch in enumerate(batches):
        batch = batch.reshape(workers, episode_steps)
        ids = (first + r * workers + torch.arange(workers, dtype=torch.int64))[:, None].expand(workers, episode_steps)
        batch.set(TRAJ_KEY, ids.clone())
        yield batch


def collect_episodes_ray(
    env_cfg: DictConfig,
    policy: Callable[[TensorDictBase], TensorDictBase],
    workers: int,
    episodes: int,
    episode_steps: int,
    step_s: float,
    ray_cfg: DictConfig | None = None,
    buffer: ReplayBuffer | None = None,
    logger: Any | None = None,
    hooks: Iterable[BatchHook] = (),
    progress: bool = True,
    seed: int = 0,
    done: CollectStats | None = None,
    on_batch: Callable[[CollectStats], None] | None = None,
) -> CollectStats:
    """Like :func:`~tactrl.data.collect_episodes`, with ``workers`` envs on a Ray cluster (a local instance when
    ``ray_cfg.address`` is null). Same dataset as a local single-env run with the same ``seed``."""
    ray = require_ray()
    from torchrl.collectors import Collector
    from torchrl.collectors.distributed import RayCollector

    if workers < 1:
        raise ConfigError(f"collect.num_envs (Ray workers) must be >= 1, got {workers}")
    stats = CollectStats() if done is None else CollectStats(done.pairs, done.episodes, done.sim_seconds,
                                                             done.wall_seconds, list(done.batches))
    if stats.episodes >= episodes:
        return stats
    address = None if ray_cfg is None else ray_cfg.get("address")
    cpus = 1.0 if ray_cfg is None else float(ray_cfg.get("num_cpus_per_worker", 1.0))
    started_here = not ray.is_initialized()
    if started_here:
        init = dict(address=address, ignore_reinit_error=True, include_dashboard=False, log_to_driver=False,
                    configure_logging=True, logging_level="warning")
        if address is None:  # a local instance sized for the job (this machine is shared)
            init.update(num_cpus=max(int(round(workers * cpus)), 1), object_store_memory=256 * 1024**2)
        ray.init(**init)
    # the policy is a stateless TensorDictModule made per worker by policy_factory: there are no weights to sync
    warnings.filterwarnings("ignore", message=".*policy is not an nn.Module.*")
    warnings.filterwarnings("ignore", message=".*iteration started before weight synchronization.*")
    container = OmegaConf.to_container(env_cfg, resolve=True)
    rounds = -(-(episodes - stats.episodes) // workers)
    makers = [partial(scheduled_env, container, int(seed), stats.episodes + w, workers) for w in range(workers)]
    collector = RayCollector(
        makers, policy_factory=[lambda p=policy: p] * workers, collector_class=Collector,
        collector_kwargs={"split_trajs": False}, frames_per_batch=workers * episode_steps,
        total_frames=rounds * workers * episode_steps, max_frames_per_traj=episode_steps, sync=True,
        num_collectors=workers, remote_configs={"num_cpus": cpus, "memory": None, "num_gpus": None},
        ray_init_config={"address": address, "ignore_reinit_error": True},
    )
    try:
        batches = _numbered(collector, workers, episode_steps, first=stats.episodes)
        return consume_batches(batches, workers, episodes, episode_steps, step_s,
                               stats, buffer=buffer, logger=logger, hooks=hooks, progress=progress, on_batch=on_batch)
    finally:
        collector.shutdown()
        if started_here:
            ray.shutdown()
