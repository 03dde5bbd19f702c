"""Play a joint trajectory (a demonstration, later a DMP rollout) as a TensorDict policy."""

from __future__ import annotations

import numpy as np
import torch
from tensordict.nn import TensorDictModule
from torch import nn


class TrajectoryCommand(nn.Module):
    """``time [*B, 1]`` (s since reset) -> joint targets ``[*B, J]`` (rad), linear between samples.

    The target returned at time t is the trajectory at ``t + lead_s`` (one env step ahead: the env moves to
    it during the step); past the end, the last sample is held.
    """

    def __init__(self, t_s: np.ndarray, joints: np.ndarray, lead_s: float = 0.01) -> None:
        super().__init__()
        t = np.asarray(t_s, dtype=np.float64)
        q = np.asarray(joints, dtype=np.float64)
        if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0] or t.shape[0] < 2:
            raise ValueError(f"need t_s [T] and joints [T, J] with T >= 2, got {list(t.shape)} and {list(q.shape)}")
        if not np.all(np.diff(t) > 0):
            raise ValueError("t_s must be strictly increasing")
        if not (np.isfinite(t).all() and np.isfinite(q).all()):
            raise ValueError("t_s and joints must be finite")
        self.register_buffer("t_s", torch.as_tensor(t))
        self.register_buffer("joints", torch.as_tensor(q))
        self.lead_s = float(lead_s)
        self._t_np, self._q_np = t, q  # numpy copies: np.interp is ~10x cheaper than torch ops on a few values

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    def forward(self, time_s: torch.Tensor) -> torch.Tensor:
        t = time_s.detach().reshape(-1).cpu().numpy().astype(np.float64) + self.lead_s
        q = np.stack([np.interp(t, self._t_np, self._q_np[:, j]) for j in range(self._q_np.shape[1])], axis=-1)
        return torch.from_numpy(q.astype(np.float32)).reshape(*time_s.shape[:-1], q.shape[-1]).to(time_s.device)


class TrajectoryPolicy(TensorDictModule):
    """TensorDictModule reading ``("time","sim")`` and writing ``"action"`` (see :class:`TrajectoryCommand`)."""

    def __init__(self, t_s: np.ndarray, joints: np.ndarray, lead_s: float = 0.01) -> None:
        super().__init__(TrajectoryCommand(t_s, joints, lead_s), in_keys=[("time", "sim")], out_keys=["action"])

    @classmethod
    def from_demonstration(cls, demo, lead_s: float = 0.01) -> "TrajectoryPolicy":
        """From a :class:`~tactrl.primitives.Demonstration` (50 Hz joints)."""
        return cls(demo.t_s, demo.joints, lead_s)
