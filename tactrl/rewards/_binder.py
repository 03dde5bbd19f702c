"""The binder-marker displacement D_markers of eq. 2.19/2.20 (dissertation §2.4.4, §2.5.1, table 2.1).

The text: "total displacement distances of the binder markers", tracked by motion capture in the y–z plane.
Defined here once (units and which markers and times) and used by the nominal reward and the page-learning
summaries:

    D = 1000 * max_t mean_k |p_k(t) - p_k(0)|_yz                                                  (mm)

over the 3 binder markers k and every 100 Hz sample t of the rollout (the reset sample included), where
``("state","binder_markers")`` already holds |p_k(t) - p_k(0)|_yz in metres. The largest excursion (not
the path length) is what "how far was the binder dragged or lifted" means in table 2.1, and it is the
definition ``recipes/flip_demos.py`` reports as ``binder_displacement_mm``.
"""

from __future__ import annotations

import numpy as np
import torch

from ._errors import RewardError


def binder_displacement_mm(binder_markers_m: np.ndarray | torch.Tensor) -> np.ndarray:
    """D (mm) of a rollout ``[..., T, 3]`` of per-marker y–z displacements (m) -> ``[...]``.

    Samples where the physics went unstable (NaN) are skipped; a rollout with no finite sample gives NaN.
    """
    x = np.asarray(binder_markers_m.detach().cpu() if isinstance(binder_markers_m, torch.Tensor)
                   else binder_markers_m, dtype=np.float64)
    if x.ndim < 2 or x.shape[-1] != 3:
        raise RewardError(f"binder_markers must be [..., T, 3] (m, one column per marker), got {list(x.shape)}",
                          "binder_markers")
    mean = x.mean(axis=-1)
    finite = np.isfinite(mean)
    out = np.where(finite, mean, -np.inf).max(axis=-1)
    return np.where(finite.any(axis=-1), 1e3 * out, np.nan)
