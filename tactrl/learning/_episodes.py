"""Page-flip rollouts for episodic policy search: run one policy for one episode, keep the traces learning needs.

An :class:`Episode` holds the reset sample plus every step (``T + 1`` samples at 100 Hz): P_dc ``[T+1, 2]``,
electrodes ``[T+1, 2, 19]`` (counts), the binder markers' y–z displacement ``binder_yz [T+1, 3, 2]`` and its norm
``binder_markers [T+1, 3]`` (m), page angle ``[T+1]`` (rad), pinch pose ``[T+1, 3]``, joints ``[T+1, 3]``. A rollout the env truncated early (MuJoCo instability) is padded to full
length by holding its last valid sample and flagged ``truncated``, so every rollout of a search compares on the
same grid (a truncated rollout's traces are what the sensors last read, as the env itself reports them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from ..envs import PageFlipEnv

KEYS = {
    "pdc": ("tactile", "pdc"),
    "electrodes": ("tactile", "electrodes"),
    "binder_markers": ("state", "binder_markers"),
    "binder_yz": ("state", "binder_marker_yz"),
    "page_angle": ("state", "page_angle"),
    "pinch": ("state", "pinch_pos"),
    "joints": ("joints", "pos"),
}


@dataclass
class Episode:
    """One rollout's traces (float64 numpy, ``T + 1`` samples), its reset seed and cost."""

    pdc: np.ndarray
    electrodes: np.ndarray
    binder_markers: np.ndarray
    binder_yz: np.ndarray
    page_angle: np.ndarray
    pinch: np.ndarray
    joints: np.ndarray
    reset_seed: int
    truncated: bool
    sim_s: float
    wall_s: float
    clipped: int = 0

    @property
    def steps(self) -> int:
        return int(self.pdc.shape[0] - 1)

    @property
    def binder_displacement_mm(self) -> float:
        """D_markers of eq. 2.20 (:func:`tactrl.sensors.binder_displacement_mm`, mm)."""
        from ..sensors import binder_displacement_mm

        return float(binder_displacement_mm(self.binder_yz))

    def flip_traces(self, step_s: float) -> dict[str, np.ndarray]:
        """The dict :func:`tactrl.data.flip_metrics` reads (time, P_dc, tuft electrodes, binder mm, angle deg)."""
        from ..sensors import APICAL_TUFT

        t = np.arange(self.pdc.shape[0]) * step_s
        return {"t_s": t, "pdc": self.pdc, "tuft": self.electrodes[:, :, [j - 1 for j in APICAL_TUFT]],
                "binder_mm": 1e3 * self.binder_markers.mean(axis=1), "binder_yz_m": self.binder_yz,
                "page_angle_deg": np.degrees(self.page_angle)}


def episode_from_rollout(rollout: TensorDictBase, steps: int, reset_seed: int, wall_s: float, step_s: float,
                         clipped: int = 0) -> Episode:
    """Reset sample + ``rollout["next"]`` of a ``[T']`` rollout, padded to ``steps`` steps."""
    def cat(key):
        x = torch.cat([rollout[key][:1], rollout["next"][key]]).to(torch.float64).numpy()
        x = x.reshape(x.shape[0], -1) if key == KEYS["page_angle"] else x
        return x

    out = {}
    n_real = int(rollout.shape[0])
    for name, key in KEYS.items():
        x = cat(key)
        finite = np.isfinite(x.reshape(x.shape[0], -1)).all(axis=1)
        last = int(np.nonzero(finite)[0][-1]) if finite.any() else 0
        x = x[: last + 1]
        if x.shape[0] < steps + 1:
            x = np.concatenate([x, np.repeat(x[-1:], steps + 1 - x.shape[0], axis=0)], axis=0)
        out[name] = x[: steps + 1]
    out["page_angle"] = out["page_angle"][:, 0]
    truncated = n_real < steps or bool(rollout["next", "safety", "unstable"].any())
    return Episode(**out, reset_seed=int(reset_seed), truncated=truncated, sim_s=n_real * step_s, wall_s=wall_s,
                   clipped=int(clipped))


def run_episode(env: PageFlipEnv, policy, steps: int, reset_seed: int, recorder=None) -> Episode:
    """One episode of ``policy`` in ``env`` from a reset with ``reset_seed`` (``("meta","reset_seed")``), at most
    ``steps`` steps; written to ``recorder`` (a :class:`tactrl.record.Recorder`) as one episode when given."""
    t0 = time.perf_counter()
    with torch.no_grad():
        td = env.reset(TensorDict({("meta", "reset_seed"): torch.tensor([int(reset_seed)])}, batch_size=[]))
        rollout = env.rollout(int(steps), policy, auto_reset=False, tensordict=td, break_when_any_done=True)
    wall = time.perf_counter() - t0
    if recorder is not None:
        recorder.write(rollout)
        recorder.end_episode()
    return episode_from_rollout(rollout, int(steps), reset_seed, wall, float(env.world.step_s),
                                clipped=int(getattr(policy, "clipped", 0)))
