"""Motion-capture markers on the binder (dissertation §2.4.3, §2.5.1): D_markers of eq. 2.19–2.20.

§2.4.4 penalises "total displacement distances of the binder markers", D_markers, in R_markers = -lambda D
(eq. 2.20); §2.5.1 tracks the binder with Vicon markers at 100 Hz and uses "the binder displacement values in
the y-z plane". Defined here, once, for the reward and for the demonstrations' statistics alike:

    D = 1000 * sum_k sum_i || p_k[i+1] - p_k[i] ||_2        (mm)

over every marker k and every pair of successive samples i of its y–z position p_k (m) during the rollout: the
distance each marker travelled in the y–z plane, summed over the markers. Why the path length, summed: "total"
and "distances" (plural, per marker) say a distance travelled added up, not a net offset; a binder lifted off
the support and set back down (an aggressive flip, §2.4.3) ends where it started yet moved; and table 2.1
reports 24–185 mm (std 0.5–9.9 mm) for flips that were functional before and after learning, which reads as
travel added up over markers and 100 Hz samples more than as a binder dragged 18 cm. Units: positions in m,
D in mm (the unit of table 2.1). Samples that are not finite (a lost marker, the frame after a physics blow-up)
are bridged: the distance is taken between the valid samples either side.
"""

from __future__ import annotations

from typing import Any

import numpy as np

MARKER_YZ_KEY = ("state", "binder_marker_yz")


def _fill_gaps(x: np.ndarray) -> np.ndarray:
    """Replace non-finite samples ``[..., T, K, 2]`` with the marker's previous valid one (or its first valid one)."""
    ok = np.isfinite(x).all(axis=-1, keepdims=True)  # [..., T, K, 1]
    if ok.all():
        return x
    t = x.shape[-3]
    idx = np.where(ok, np.arange(t)[:, None, None], -1)
    last = np.maximum.accumulate(idx, axis=-3)  # latest valid sample at or before i
    first = np.where(ok.any(axis=-3, keepdims=True), np.argmax(ok, axis=-3)[..., None, :, :], 0)
    src = np.where(last >= 0, last, first)
    out = np.take_along_axis(x, np.broadcast_to(src, x.shape), axis=-3)
    return np.where(np.isfinite(out), out, 0.0)  # a marker never seen contributes nothing


def _track(rollout: Any) -> np.ndarray:
    """A rollout TensorDict ``[..., T]`` -> the marker track ``[..., T+1, K, 2]`` (reset frame, then every step)."""
    first = rollout.get(MARKER_YZ_KEY)
    nxt = rollout.get(("next", *MARKER_YZ_KEY))
    axis = rollout.ndim - 1
    first = first.detach().cpu().numpy() if hasattr(first, "detach") else np.asarray(first)
    nxt = nxt.detach().cpu().numpy() if hasattr(nxt, "detach") else np.asarray(nxt)
    return np.concatenate([np.take(first, [0], axis=axis), nxt], axis=axis)


def binder_displacement_mm(markers: Any) -> Any:
    """D_markers of eq. 2.20 (mm): the y–z distance each binder marker travelled, summed over markers and time.

    Args:
        markers: marker positions (or displacements; only differences matter) in m, ``[..., T, K, 2]`` (T samples,
            K markers, y–z) as a numpy array or torch tensor; or a page-world rollout TensorDict ``[..., T]`` with
            ``("state","binder_marker_yz")`` at the root and under ``"next"`` (its reset frame and every step).

    Returns: ``[...]`` float64 (mm): a numpy array (a float for one rollout), or a torch tensor for tensor input.
    """
    torch_out = False
    if hasattr(markers, "get") and hasattr(markers, "batch_size"):
        x = _track(markers).astype(np.float64)
    else:
        torch_out = hasattr(markers, "detach")
        x = (markers.detach().cpu().numpy() if torch_out else np.asarray(markers)).astype(np.float64)
    if x.ndim < 3 or x.shape[-1] != 2:
        raise ValueError(f"binder_displacement_mm: markers must be [..., T, K, 2] (y, z in m), got {list(x.shape)}")
    x = _fill_gaps(x)
    d = 1e3 * np.sqrt((np.diff(x, axis=-3) ** 2).sum(axis=-1)).sum(axis=(-2, -1))
    if torch_out:
        import torch

        return torch.as_tensor(d, dtype=torch.float64)
    return float(d) if d.ndim == 0 else d
