"""Synthetic tactile sequences with a known 2-D latent system (tests and benchmarks).

The latent s_k in a square of half-width ``half_width_m`` moves as a velocity-commanded gripper does,
s_{k+1} = clip(s_k + dt u_k) (the cable protocol of §3.4.2: constant speed, directions held for
``segment_steps``), optionally seen through a first-order lag (a gel relaxing with time constant ``lag_s``).
A fixed random two-layer tanh map (seeded by ``map_seed``) sends the (lagged) state to ``obs_dim`` marker
components (mm), plus white noise. Rows come out as a collect buffer's: ``observation``, ``action``,
``("next","observation")``, ``("collector","traj_ids")``, and ``state``/``("next","state")`` with
``cable_length`` = s_0 and ``cable_angle`` = s_1 (m) standing in for the privileged cable state.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict


def synthetic_transitions(episodes: int = 20, steps: int = 100, *, obs_dim: int = 260, seed: int = 0,
                          map_seed: int = 1234, speed_m_per_s: float = 0.03, dt_s: float = 0.2,
                          segment_steps: int = 10, half_width_m: float = 0.06, noise_mm: float = 0.01,
                          field_mm: float = 0.5, hidden: int = 32, lag_s: float = 0.0) -> TensorDict:
    """``episodes * steps`` transition rows ``[N]`` of the synthetic system (see the module docstring)."""
    gm = torch.Generator().manual_seed(int(map_seed))
    a1 = torch.randn(hidden, 2, generator=gm) * 1.5
    b1 = torch.randn(hidden, generator=gm)
    a2 = torch.randn(obs_dim, hidden, generator=gm) / math.sqrt(hidden)
    g = torch.Generator().manual_seed(int(seed))

    def field(p: torch.Tensor) -> torch.Tensor:
        return field_mm * torch.tanh(torch.tanh((p / half_width_m) @ a1.T + b1) @ a2.T)

    rows = []
    keep = math.exp(-dt_s / lag_s) if lag_s > 0 else 0.0
    for ep in range(episodes):
        s = (torch.rand(2, generator=g) * 2 - 1) * half_width_m * 0.8
        p = s.clone()
        n_seg = -(-steps // segment_steps)
        angles = torch.rand(n_seg, generator=g) * 2 * math.pi
        u = torch.stack([torch.cos(angles), torch.sin(angles)], -1).repeat_interleave(segment_steps, 0)[:steps]
        u = u * speed_m_per_s
        ss, ps = [s], [p]
        for k in range(steps):
            s = (s + dt_s * u[k]).clamp(-half_width_m, half_width_m)
            p = keep * p + (1 - keep) * s
            ss.append(s)
            ps.append(p)
        ss, ps = torch.stack(ss), torch.stack(ps)
        obs = field(ps) + noise_mm * torch.randn(steps + 1, obs_dim, generator=g)
        state = {"cable_length": ss[:, :1], "cable_angle": ss[:, 1:], "cable_tension": ss.norm(dim=-1, keepdim=True)}
        rows.append(TensorDict({
            "observation": obs[:-1], "action": u.float(),
            "collector": {"traj_ids": torch.full((steps,), ep, dtype=torch.long)},
            "state": {k: v[:-1] for k, v in state.items()},
            "next": {"observation": obs[1:], "state": {k: v[1:] for k, v in state.items()}},
        }, batch_size=[steps]))
    return torch.cat(rows, 0)
