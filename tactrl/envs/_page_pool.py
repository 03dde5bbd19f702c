"""Independent open-loop page-flip rollouts in worker processes (one :class:`PageFlipEnv` per worker).

Policy search rolls out many independent samples per update (§2.5.2: a pool of 40, then 5 per update); on a
2-core machine two workers do two at once. Each rollout is :meth:`PageFlipEnv.rollout_targets` in a worker;
the episode seeds are handed out by the pool in submission order, so the results are those of one serial env
built with the same arguments calling ``rollout_targets`` on the same trajectories in the same order — whatever
worker ran which rollout (tested).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from ._seeding import RESET_SEED_KEY, episode_seed

_ENV = None  # the worker's env


def _init_worker(env_kwargs: dict) -> None:
    global _ENV
    torch.set_num_threads(1)
    from ._page_flip import PageFlipEnv

    _ENV = PageFlipEnv(**env_kwargs)


def _rollout(env, targets: np.ndarray, seed: int, given: bool) -> TensorDict:
    """``env.rollout_targets`` of episode ``seed``; without ``("meta","reset_seed")`` unless the caller gave the
    seed, so the result has the keys of a serial env's next episode."""
    td = env.rollout_targets(targets, reset_seed=seed)
    if not given:
        del td[RESET_SEED_KEY]
    return td


def _run(targets: np.ndarray, seed: int, given: bool) -> TensorDict:
    return _rollout(_ENV, targets, seed, given)


class PageFlipRolloutPool:
    """Run joint-target trajectories as independent page-flip rollouts, ``workers`` at a time.

    Args:
        env_kwargs: keyword arguments of :class:`PageFlipEnv` (``page``, ``world``, ``biotac``, ``seed``, ...); a
            Hydra ``_target_`` key naming ``PageFlipEnv`` is accepted and dropped. Every worker builds the same env,
            so the BioTac units (seeded from ``seed``; drawn once here when it is None) are the same in all.
        workers: worker processes; ``0`` runs the rollouts in this process (no workers, same results).
        first_episode: the episode index the first rollout gets (episode ``k`` uses the env's seed for episode
            ``k``, as ``PageFlipEnv(seed=s, first_episode=...)`` would).
        mp_context: ``multiprocessing`` start method for the workers. ``"forkserver"`` (the default where the
            platform has it): a server process imports tactrl's env stack once and forks every worker from it —
            safe with torch (the server never runs torch's thread pools) and one import instead of one per
            worker; ``"spawn"`` elsewhere.

    Use as a context manager (or call :meth:`close`); the workers start on first use and stay up between
    calls, so a search pays their start-up (imports, model compile: a few seconds) once.
    """

    def __init__(self, env_kwargs: Mapping[str, Any] | None = None, workers: int = 2, first_episode: int = 0,
                 mp_context: str | None = None) -> None:
        kwargs = dict(env_kwargs or {})
        target = kwargs.pop("_target_", None)
        if target is not None and not str(target).endswith("PageFlipEnv"):
            raise ValueError(f"env_kwargs._target_ must name tactrl.envs.PageFlipEnv, got {target!r}")
        if int(workers) < 0:
            raise ValueError(f"workers must be >= 0, got {workers}")
        if int(first_episode) < 0:
            raise ValueError(f"first_episode must be >= 0, got {first_episode}")
        if kwargs.get("seed") is None:
            kwargs["seed"] = int(np.random.SeedSequence().generate_state(1, np.uint64)[0] >> np.uint64(1))
        kwargs.pop("first_episode", None)  # the pool hands out the episode seeds itself
        self.env_kwargs = kwargs
        self.workers = int(workers)
        self.episode = int(first_episode)
        if mp_context is None:
            mp_context = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
        self._mp_context = mp_context
        self._executor: ProcessPoolExecutor | None = None
        self._local = None

    @property
    def seed(self) -> int:
        return int(self.env_kwargs["seed"])

    def next_seeds(self, n: int) -> list[int]:
        """The episode seeds the next ``n`` rollouts get (advances the pool's episode counter)."""
        seeds = [episode_seed(self.seed, self.episode + i) for i in range(int(n))]
        self.episode += int(n)
        return seeds

    def rollout_targets(self, trajectories: Sequence[np.ndarray | torch.Tensor],
                        reset_seeds: Sequence[int] | None = None) -> list[TensorDict]:
        """One rollout per trajectory ``[T_i, 3]`` (rad), in order; a list of TensorDicts ``[T_i']``.

        ``reset_seeds`` replays given episodes (one seed per trajectory) instead of the pool's next ones. A
        trajectory a worker rejects raises ``ValueError`` naming its index in ``trajectories``.
        """
        trajectories = [t.detach().cpu().numpy() if isinstance(t, torch.Tensor) else np.asarray(t)
                        for t in trajectories]
        given = reset_seeds is not None
        if not given:
            seeds = self.next_seeds(len(trajectories))
        else:
            seeds = [int(s) for s in reset_seeds]
            if len(seeds) != len(trajectories):
                raise ValueError(f"reset_seeds: need one seed per trajectory ({len(trajectories)}), got {len(seeds)}")
        if self.workers == 0:
            if self._local is None:
                from ._page_flip import PageFlipEnv

                self._local = PageFlipEnv(**self.env_kwargs)
            return [self._call(i, _rollout, self._local, t, s, given)
                    for i, (t, s) in enumerate(zip(trajectories, seeds))]
        if self._executor is None:
            ctx = multiprocessing.get_context(self._mp_context)
            if self._mp_context == "forkserver":
                ctx.set_forkserver_preload(["tactrl.envs._page_flip"])  # used when the server first starts
            self._executor = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                                 initializer=_init_worker, initargs=(self.env_kwargs,))
        futures = [self._executor.submit(_run, t, s, given) for t, s in zip(trajectories, seeds)]
        return [self._call(i, f.result) for i, f in enumerate(futures)]

    @staticmethod
    def _call(index: int, fn, *args):
        try:
            return fn(*args) if args else fn()
        except ValueError as err:
            raise ValueError(f"trajectory {index}: {err}") from err

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        if self._local is not None:
            self._local.close()
            self._local = None

    def __enter__(self) -> "PageFlipRolloutPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass
