"""The velocity-command protocol of dissertation §3.4.2 as a TensorDict policy.

[0, 360) deg is divided into ``sectors`` non-overlapping sectors (60 deg wide for six). The rollout is
cut into segments of ``segment_s`` seconds, grouped in cycles of ``sectors`` segments; within a cycle
every sector is visited once, in a random order, and each segment's direction is drawn from its
sector at ``resolution_deg`` resolution. The magnitude is fixed (3 cm/s in the paper).

The paper does not give the segment length. One 15 s segment per sector (90 s / 6) carries a 3 cm/s
command 45 cm, past the 12 cm-deep default workspace, so 87 % of steps were pinned at its boundary
(measured with seed 3, 4 rollouts); 2 s segments (6 cm moves) keep the cable inside and cover it. The segment is chosen from the episode clock ``("time","sim")``, and new
directions are drawn whenever an env's clock reads 0 (a fresh episode), so the policy needs no
episode bookkeeping and works on batched envs.
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule
from torch import nn


class SectorCommand(nn.Module):
    """``time [*B, 1]`` (s since reset) -> planar velocity ``[*B, 2]`` (m/s)."""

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
        self._gen = torch.Generator().manual_seed(0 if seed is None else int(seed))
        if seed is None:
            self._gen.seed()
        self._angles: torch.Tensor | None = None  # [N, cycles * sectors] radians, in visiting order

    def _draw(self, n: int) -> torch.Tensor:
        shape = (n, self.cycles, self.sectors)
        order = torch.argsort(torch.rand(shape, generator=self._gen), dim=-1)
        offset = torch.randint(0, self.choices, shape, generator=self._gen)
        return torch.deg2rad(order * self.width_deg + offset * self.resolution_deg).reshape(n, -1)

    def forward(self, time_s: torch.Tensor) -> torch.Tensor:
        t = time_s.reshape(-1)
        n = t.numel()
        if self._angles is None or self._angles.shape[0] != n:
            self._angles = self._draw(n)
        fresh = t <= 1e-9
        if fresh.any():
            self._angles[fresh] = self._draw(int(fresh.sum()))
        segment = (t / self.segment_s + 1e-9).floor().long().clamp_min(0) % self._angles.shape[1]
        angle = self._angles.gather(1, segment[:, None]).squeeze(1)
        v = self.speed * torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)
        return v.reshape(*time_s.shape[:-1], 2).to(torch.float32)


class RandomSectorPolicy(TensorDictModule):
    """TensorDictModule reading ``("time","sim")`` and writing ``"action"`` (see :class:`SectorCommand`)."""

    def __init__(self, speed_m_per_s: float = 0.03, sectors: int = 6, resolution_deg: float = 5.0,
                 segment_s: float = 2.0, cycles: int = 64, seed: int | None = None) -> None:
        super().__init__(SectorCommand(speed_m_per_s, sectors, resolution_deg, segment_s, cycles, seed),
                         in_keys=[("time", "sim")], out_keys=["action"])
