"""The velocity-command protocol of dissertation §3.4.2 as a TensorDict policy.

[0, 360) deg is divided into ``sectors`` non-overlapping sectors (60 deg wide for six). The rollout is
cut into segments of ``segment_s`` seconds, grouped in cycles of ``sectors`` segments; within a cycle
every sector is visited once, in a random order, and each segment's direction is drawn from its
sector at ``resolution_deg`` resolution. The magnitude is fixed (3 cm/s in the paper).

Directions are drawn when an env's clock ``("time","sim")`` reads 0 (a fresh episode), from a
generator seeded by the policy's seed and the env's ``("meta","episode_seed")``: an episode's
commands depend only on those two seeds, so a resumed or replayed episode gets the same ones.

The paper does not give the segment length. One 15 s segment per sector (90 s / 6) carries a 3 cm/s
command 45 cm, past the 12 cm-deep default workspace, so 87 % of steps were pinned at its boundary
(measured with seed 3, 4 rollouts); 2 s segments (6 cm moves) keep the cable inside and cover it. The segment is chosen from the episode clock ``("time","sim")``, and new
the policy needs no episode bookkeeping and works on batched envs.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict.nn import TensorDictModule
from torch import nn


class SectorCommand(nn.Module):
    """``time [*B, 1]`` (s since reset), ``episode_seed [*B, 1]`` -> planar velocity ``[*B, 2]`` (m/s)."""

    def __init__(
        self,
        speed_m_per_s: float = 0.03,
        sectors: int = 6,
        resolution_deg: float = 5.0,
        segment_s: float = 2.0,
        cycles: int = 64,
        seed: int | None = None,
    ) -> None:
        super().__init__()
        if speed_m_per_s <= 0:
            raise ValueError(f"speed_m_per_s must be > 0, got {speed_m_per_s}")
        if sectors < 1:
            raise ValueError(f"sectors must be >= 1, got {sectors}")
        width = 360.0 / sectors
        if resolution_deg <= 0 or resolution_deg > width:
            raise ValueError(f"resolution_deg must be in (0, {width}] for {sectors} sectors, got {resolution_deg}")
        if segment_s <= 0:
            raise ValueError(f"segment_s must be > 0, got {segment_s}")
        if cycles < 1:
            raise ValueError(f"cycles must be >= 1, got {cycles}")
        self.speed = float(speed_m_per_s)
        self.sectors = int(sectors)
        self.width_deg = width
        self.choices = int(math.floor(width / resolution_deg + 1e-9))  # directions per sector
        self.resolution_deg = float(resolution_deg)
        self.segment_s = float(segment_s)
        self.cycles = int(cycles)  # cycles drawn per episode; later segments wrap around
        self.seed = int(torch.randint(0, 2**62, (1,)).item()) if seed is None else int(seed)
        self._gen = torch.Generator().manual_seed(self.seed)
        self._angles: torch.Tensor | None = None  # [N, cycles * sectors] radians, in visiting order
        self._velocity = torch.zeros(0, 0, 2)

    def _draw(self, n: int, gen: torch.Generator) -> torch.Tensor:
        shape = (n, self.cycles, self.sectors)
        order = torch.argsort(torch.rand(shape, generator=gen), dim=-1)
        offset = torch.randint(0, self.choices, shape, generator=gen)
        return torch.deg2rad(order * self.width_deg + offset * self.resolution_deg).reshape(n, -1)

    def _draw_for(self, episode_seeds: torch.Tensor | None, n: int) -> torch.Tensor:
        if episode_seeds is None:
            return self._draw(n, self._gen)
        rows = []
        for s in episode_seeds.tolist():
            mixed = int(np.random.SeedSequence([self.seed, int(s) & (2**63 - 1)]).generate_state(1, np.uint64)[0])
            rows.append(self._draw(1, torch.Generator().manual_seed(mixed & (2**63 - 1))))
        return torch.cat(rows)

    def forward(self, time_s: torch.Tensor, episode_seed: torch.Tensor | None = None) -> torch.Tensor:
        t = time_s.reshape(-1)
        n = t.numel()
        seeds = None if episode_seed is None else episode_seed.reshape(-1)
        fresh = t <= 1e-9
        if self._angles is None or self._angles.shape[0] != n:
            self._angles = self._draw_for(seeds, n)
        elif fresh.any():
            self._angles[fresh] = self._draw_for(None if seeds is None else seeds[fresh], int(fresh.sum()))
        else:
            fresh = None
        if fresh is not None:  # commands of every segment, [N, K, 2] m/s
            self._velocity = (self.speed * torch.stack([torch.cos(self._angles), torch.sin(self._angles)], -1)).float()
        segment = (t / self.segment_s + 1e-9).floor().long().clamp_min(0) % self._angles.shape[1]
        v = self._velocity[torch.arange(n), segment]
        return v.reshape(*time_s.shape[:-1], 2)


class RandomSectorPolicy(TensorDictModule):
    """Reads ``("time","sim")``, ``("meta","episode_seed")``; writes ``"action"`` (see :class:`SectorCommand`)."""

    def __init__(self, speed_m_per_s: float = 0.03, sectors: int = 6, resolution_deg: float = 5.0,
                 segment_s: float = 2.0, cycles: int = 64, seed: int | None = None) -> None:
        super().__init__(SectorCommand(speed_m_per_s, sectors, resolution_deg, segment_s, cycles, seed),
                         in_keys=[("time", "sim"), ("meta", "episode_seed")], out_keys=["action"])
