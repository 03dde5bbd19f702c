"""Argument and checkpoint checks shared by MORE and CMAES: each failure names the key."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from ._errors import SearchError
from ._gaussian import as_float64


def real(value: Any, key: str, *, low: float | None = None, low_open: bool = False,
         high: float | None = None) -> float:
    """A finite real ``value`` with ``value >= low`` (``> low`` if ``low_open``) and ``<= high``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SearchError(f"expected a real number, got {value!r} ({type(value).__name__})", key=key)
    v = float(value)
    if not math.isfinite(v):
        raise SearchError(f"expected a finite number, got {v!r}", key=key)
    if low is not None and (v <= low if low_open else v < low):
        raise SearchError(f"expected {'>' if low_open else '>='} {low}, got {v!r}", key=key)
    if high is not None and v > high:
        raise SearchError(f"expected <= {high}, got {v!r}", key=key)
    return v


def integer(value: Any, key: str, *, low: int | None = None) -> int:
    """An integer ``value >= low`` (an integral float such as ``40.0`` is refused: write ``40``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SearchError(f"expected an integer, got {value!r} ({type(value).__name__})", key=key)
    v = int(value)
    if low is not None and v < low:
        raise SearchError(f"expected an integer >= {low}, got {v}", key=key)
    return v


def choice(value: Any, key: str, options: tuple[str, ...]) -> str:
    if value not in options:
        raise SearchError(f"expected one of {list(options)}, got {value!r}", key=key)
    return str(value)


def seed(value: Any, key: str = "seed") -> int | None:
    """A seed ``>= 0`` or ``None`` (the search then draws one from OS entropy: :func:`draw_seed`)."""
    return None if value is None else integer(value, key, low=0)


def draw_seed(value: int | None) -> int:
    """The seed a sampler uses: ``value``, or one drawn from OS entropy when it is ``None``."""
    return int(np.random.SeedSequence().entropy % (2**63)) if value is None else int(value)


def batch(samples: Any, rewards: Any, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Checked float64 ``(samples [n, D], rewards [n])``; a single sample ``[D]`` with a scalar reward is
    promoted to a batch of one. Non-finite entries fail naming the key and the sample index."""
    x = as_float64(samples, "samples")
    r = as_float64(rewards, "rewards")
    if x.ndim == 1 and x.size == dim:
        x = x[None, :]
    if r.ndim == 0:
        r = r[None]
    if x.ndim != 2 or x.shape[1] != dim:
        raise SearchError(f"expected shape [n, {dim}], got {list(x.shape)}", key="samples")
    if r.ndim != 1 or r.shape[0] != x.shape[0]:
        raise SearchError(f"expected shape [{x.shape[0]}] (one reward per sample), got {list(r.shape)}",
                          key="rewards")
    if x.shape[0] == 0:
        raise SearchError("expected at least one sample, got none", key="samples")
    bad_rows = np.flatnonzero(~np.all(np.isfinite(x), axis=1))
    if bad_rows.size:
        i = int(bad_rows[0])
        j = int(np.flatnonzero(~np.isfinite(x[i]))[0])
        raise SearchError(f"sample has a non-finite entry {x[i, j]!r} at coordinate {j}"
                          f" ({bad_rows.size} bad sample(s) in all)", key="samples", index=i)
    bad = np.flatnonzero(~np.isfinite(r))
    if bad.size:
        i = int(bad[0])
        raise SearchError(f"reward is not finite ({r[i]!r}; {bad.size} bad reward(s) in all)", key="rewards",
                          index=i)
    return x, r


def compare_config(saved: Mapping[str, Any], current: Mapping[str, Any]) -> None:
    """Fail naming the first key where a checkpoint's config and this search's config disagree.

    ``seed`` is compared only when this search names one: a search made with ``seed=None`` takes the
    checkpoint's random state as it is (the RNG state itself is part of the checkpoint).
    """
    for key in sorted(set(saved) | set(current)):
        if key == "seed" and current.get(key) is None:
            continue
        if key not in saved:
            raise SearchError(f"this search sets {current[key]!r} but the checkpoint has no such key",
                              key=f"config.{key}")
        if key not in current:
            raise SearchError(f"the checkpoint sets {saved[key]!r} but this search has no such key",
                              key=f"config.{key}")
        a, b = saved[key], current[key]
        same = (a == b) or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))
        if not same:
            raise SearchError(f"the checkpoint was written with {a!r}, this search has {b!r}", key=f"config.{key}")


def close_array(saved: Any, current: np.ndarray, key: str) -> None:
    """Fail naming ``key`` when a checkpoint's array differs from this search's (beyond float64 round-off)."""
    s = np.asarray(saved, float)
    if s.shape != current.shape or not np.allclose(s, current, rtol=1e-9, atol=1e-12):
        raise SearchError("the checkpoint was started from another initial distribution"
                          f" (shapes {list(s.shape)} vs {list(current.shape)}"
                          + ("" if s.shape != current.shape else f", max |diff| {np.abs(s - current).max():.3g}")
                          + ")", key=key)
