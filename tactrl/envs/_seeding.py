"""Per-episode seeds: every episode of an env draws its randomness from its own seed.

Episode ``k`` of an env seeded with ``s`` uses ``episode_seed(s, k)``; the env publishes it as
``("meta","episode_seed")`` so a recording or buffer row says which seed made it, policies can key
their own draws on it, and ``env.reset(TensorDict({("meta","reset_seed"): seed}))`` replays that
episode alone (``("meta","reset_seed")`` is an input only, so a Collector's carried-over keys never
trigger it). A resumed collection starts the env at ``first_episode`` and gets the same episodes.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase

EPISODE_SEED_KEY = ("meta", "episode_seed")
RESET_SEED_KEY = ("meta", "reset_seed")
_MASK = (1 << 63) - 1


def episode_seed(base_seed: int, episode: int) -> int:
    """A well-mixed non-negative int64 seed for episode ``episode`` of an env seeded ``base_seed``."""
    return int(np.random.SeedSequence([int(base_seed) & _MASK, int(episode)]).generate_state(1, np.uint64)[0]) & _MASK


class EpisodeSeeder:
    """Hands out the seed of each new episode; ``set_base`` restarts at ``first_episode``."""

    def __init__(self, first_episode: int = 0) -> None:
        if first_episode < 0:
            raise ValueError(f"first_episode must be >= 0, got {first_episode}")
        self.first_episode = int(first_episode)
        self.base = int(np.random.SeedSequence().generate_state(1, np.uint64)[0]) & _MASK
        self.episode = self.first_episode

    def set_base(self, seed: int | None) -> None:
        if seed is not None:
            self.base = int(seed) & _MASK
            self.episode = self.first_episode

    def next(self, tensordict: TensorDictBase | None = None) -> int:
        """The seed for the episode now starting: the caller's ``("meta","reset_seed")`` or the next one."""
        if tensordict is not None:
            given = tensordict.get(RESET_SEED_KEY, None)
            if given is not None:
                return int(torch.as_tensor(given).reshape(-1)[0]) & _MASK
        seed = episode_seed(self.base, self.episode)
        self.episode += 1
        return seed
