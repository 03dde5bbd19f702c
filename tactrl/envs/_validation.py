"""Input checks shared by tactrl's envs: actions before physics, parameter objects at construction."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
import torch

P = TypeVar("P")


def floating_array(value: Any, key: str = "action") -> np.ndarray:
    """A floating-point tensor or array (bfloat16 included) as a float64 array; a bool, integer or complex one
    (which a cast would turn into 1.0 m/s or a rounded target) is a ``ValueError`` naming ``key`` and its dtype."""
    is_tensor = isinstance(value, torch.Tensor)
    arr = value if is_tensor else np.asarray(value)
    floating = value.dtype.is_floating_point if is_tensor else np.issubdtype(arr.dtype, np.floating)
    if not floating:
        raise ValueError(f"{key!r} must be a floating-point tensor, got dtype {arr.dtype} (shape {list(arr.shape)})")
    return value.detach().cpu().to(torch.float64).numpy() if is_tensor else arr.astype(np.float64)


def check_action(value: Any, shape: tuple[int, ...], key: str = "action") -> np.ndarray:
    """Return ``value`` (floating point) as a float64 array of ``shape``; ``ValueError`` naming ``key`` otherwise."""
    if value is None:
        raise ValueError(f"missing {key!r} in the input tensordict (expected shape {list(shape)})")
    arr = floating_array(value, key)
    if tuple(arr.shape) != tuple(shape):
        raise ValueError(f"{key!r} must have shape {list(shape)}, got {list(arr.shape)}")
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
