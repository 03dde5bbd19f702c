"""Input checks shared by tactrl's envs: actions before physics, parameter objects at construction."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
import torch

P = TypeVar("P")


def check_action(value: Any, shape: tuple[int, ...], key: str = "action") -> np.ndarray:
    """Return ``value`` (floating point) as a float64 array of ``shape``; ``ValueError`` naming ``key`` otherwise."""
    if value is None:
        raise ValueError(f"missing {key!r} in the input tensordict (expected shape {list(shape)})")
    arr = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
    if not np.issubdtype(arr.dtype, np.floating):  # a bool or integer action would be cast silently
        dtype = value.dtype if isinstance(value, torch.Tensor) else arr.dtype
        raise ValueError(f"{key!r} must be a floating-point tensor, got dtype {dtype} (shape {list(arr.shape)})")
    if tuple(arr.shape) != tuple(shape):
        raise ValueError(f"{key!r} must have shape {list(shape)}, got {list(arr.shape)}")
    arr = arr.astype(np.float64)
    if not np.isfinite(arr).all():
        raise ValueError(f"{key!r} must be finite, got {arr.tolist()} (shape {list(shape)})")
    return arr


def coerce_params(value: P | Mapping[str, Any] | None, cls: type[P], name: str) -> P:
    """Accept a params dataclass, a mapping of its fields (e.g. a Hydra DictConfig) or None (defaults)."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping) or hasattr(value, "keys"):
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(value.keys()) - fields)
        if unknown:
            raise ValueError(f"{name}: unknown field(s) {unknown} for {cls.__name__}; expected some of {sorted(fields)}")
        return cls(**{k: value[k] for k in value.keys()})
    raise TypeError(f"{name} must be a {cls.__name__} or a mapping of its fields, got {type(value).__name__}")
