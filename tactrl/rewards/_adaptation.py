"""The adaptation reward of dissertation §2.4.5 (eq. 2.22): match the nominal tactile traces.

Legend: S_nom -> ``nominal [T, C]`` (the representation's channels along the nominal rollouts, their mean over
rollouts), S_cur -> ``current [..., T, C]`` (this rollout), both on the 100 Hz step grid t_k = k dt whose phase
is s_k = max(0, 1 - t_k / tau) (eq. 2.5); C channels of a representation (§2.4.6).

    R(tau) = -[S_nom(tau(s)) - S_cur(tau(s))]^2  =  -sum_k sum_c (S_nom[k, c] - S_cur[k, c])^2          eq. 2.22

The square of the perceptual coupling term, "summed over the course of an entire page flipping trajectory":
over every channel and every phase sample of the rollout. While s > 0 the samples are indexed by phase; the
hold after the movement (s = 0) is compared step by step at the same times, since the page still settles
there and the fingertips feel it. Per-channel sums (fig. 2.14's boxes per principal component) are
``per_channel=True``.
"""

from __future__ import annotations

import numpy as np
import torch

from ._errors import RepresentationError


def _np(x) -> np.ndarray:
    return np.asarray(x.detach().cpu() if isinstance(x, torch.Tensor) else x, dtype=np.float64)


def trace_reward(current, nominal, per_channel: bool = False, name: str = "traces") -> np.ndarray:
    """Eq. 2.22: ``current [..., T, C]`` against ``nominal [T, C]`` -> ``[...]`` (or ``[..., C]`` per channel)."""
    cur, nom = _np(current), _np(nominal)
    if nom.ndim != 2 or cur.shape[-2:] != nom.shape:
        raise RepresentationError(f"{name}: current traces [..., T, C] must match the nominal traces "
                                  f"{list(nom.shape)} in steps and channels, got {list(cur.shape)}", name)
    if not (np.isfinite(cur).all() and np.isfinite(nom).all()):
        raise RepresentationError(f"{name}: traces must be finite", name)
    sq = (nom - cur) ** 2
    per = -sq.sum(axis=-2)
    return per if per_channel else per.sum(axis=-1)
