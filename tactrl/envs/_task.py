"""Spec and key pieces every tactrl task shares (sim and hardware envs alike): flags, done, time, meta.

Keys (DESIGN §4): ``("time","sim")`` ``[1]`` float64 s since the episode started (on hardware: the nominal
tick time, steps x period), ``("time","wall")`` ``[1]`` float64 Unix s and ``("time","jitter")`` ``[1]``
float64 s (observation time minus its nominal tick) on hardware only, ``("meta","episode_seed")`` ``[1]``
int64, ``reward`` ``[1]`` float32, ``done`` / ``terminated`` / ``truncated`` ``[1]`` bool.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torchrl.data import Binary, Composite, Unbounded

F32, F64 = torch.float32, torch.float64


def flag_spec() -> Binary:
    """A ``[1]`` bool flag."""
    return Binary(n=1, shape=(1,), dtype=torch.bool)


def time_spec(wall: bool = False) -> Composite:
    """``("time", ...)``: ``sim`` always; ``wall`` and ``jitter`` on hardware."""
    spec = Composite(sim=Unbounded(shape=(1,), dtype=F64))
    if wall:
        spec["wall"] = Unbounded(shape=(1,), dtype=F64)
        spec["jitter"] = Unbounded(shape=(1,), dtype=F64)
    return spec


def meta_spec() -> Composite:
    return Composite(episode_seed=Unbounded(shape=(1,), dtype=torch.int64))


def done_spec() -> Composite:
    return Composite(done=flag_spec(), terminated=flag_spec(), truncated=flag_spec())


def reward_spec() -> Unbounded:
    return Unbounded(shape=(1,), dtype=F32)


def flags_out(flags: Mapping[str, bool], names: Sequence[str]) -> dict[str, torch.Tensor]:
    """``{name: [1] bool}`` for ``names`` (a flag missing from ``flags`` is False)."""
    return {n: torch.tensor([bool(np.asarray(flags.get(n, False)).reshape(-1)[0])]) for n in names}


def time_out(time_s: float, wall_s: float | None = None, jitter_s: float | None = None) -> dict[str, torch.Tensor]:
    out = {"sim": torch.tensor([float(time_s)], dtype=F64)}
    if wall_s is not None:
        out["wall"] = torch.tensor([float(wall_s)], dtype=F64)
        out["jitter"] = torch.tensor([float(0.0 if jitter_s is None else jitter_s)], dtype=F64)
    return out


def episode_flags(out: dict, reset: bool, truncated: bool) -> dict:
    """Add ``reward`` (zero: the worlds define no task reward), ``terminated``, ``truncated``, ``done``."""
    if not reset:
        out["reward"] = torch.zeros(1, dtype=F32)
    out["terminated"] = torch.zeros(1, dtype=torch.bool)
    out["truncated"] = torch.tensor([bool(truncated) and not reset])
    out["done"] = out["truncated"].clone()
    return out


def finish_output(out: dict, state: Mapping | None, pixels: np.ndarray | None, reset: bool, truncated: bool) -> dict:
    """Add the privileged ``state`` (scalars become ``[1]``; none: no ``"state"`` entry), ``pixels`` and the
    episode flags to a task's output dict."""
    if state:
        out["state"] = {k: f32(np.reshape(v, (-1,))) for k, v in state.items()}
    else:
        out.pop("state", None)
    if pixels is not None:
        out["pixels"] = torch.from_numpy(np.ascontiguousarray(pixels))
    return episode_flags(out, reset, truncated)


def f32(value) -> torch.Tensor:
    return torch.as_tensor(np.asarray(value, dtype=np.float32))
