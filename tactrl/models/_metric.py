"""The validation metric of §3.4.3/§3.4.5: open-loop latent reconstruction error of a window.

For a window of W frames, the *original* latent trajectory z_0..z_{W-1} is the world model's filter output on
the window (normalised latent units); the *reconstructed* one starts at z_hat_0 = z_0 and rolls the latent
GP's predictive mean open-loop under the recorded actions, z_hat_{t+1} = mu(z_hat_t, u_t). The error is the
mean Euclidean distance sum_{t=1}^{W-1} ||z_hat_t - z_t|| / (W - 1) (t = 0 is zero by construction and left
out). The hold-last-state baseline predicts z_hat_t = z_0 throughout. Actions follow the frames convention:
``actions[:, t]`` was applied before frame t, so step t -> t+1 uses ``actions[:, t + 1]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from ._errors import ModelError

Dynamics = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def _mean_fn(dynamics) -> Dynamics:
    if hasattr(dynamics, "predict"):
        return lambda x, u: dynamics.predict(x, u)[0]
    if callable(dynamics):
        return dynamics
    raise ModelError(f"dynamics must be a LatentSVGP or a callable (x, u) -> x_next, got {type(dynamics).__name__}")


def _check(latents: torch.Tensor, actions: torch.Tensor | None, window: int | None) -> int:
    if latents.ndim != 3:
        raise ModelError(f"latents must be [K, W, n_x], got {tuple(latents.shape)}", key="latents")
    w = latents.shape[1] if window is None else int(window)
    if not 2 <= w <= latents.shape[1]:
        raise ModelError(f"window must lie in [2, {latents.shape[1]}], got {w}", key="window")
    if actions is not None and (actions.ndim != 3 or actions.shape[:2] != latents.shape[:2]):
        raise ModelError(f"actions must be [K, W, n_u] with latents' K, W; got {tuple(actions.shape)} for "
                         f"latents {tuple(latents.shape)}", key="actions")
    return w


@torch.no_grad()
def open_loop_rollout(z0: torch.Tensor, actions: torch.Tensor, dynamics) -> torch.Tensor:
    """Reconstructed latents ``[K, T, n_x]`` from ``z0`` ``[K, n_x]`` under ``actions`` ``[K, T, n_u]`` (frames
    convention: ``actions[:, 0]`` is not used)."""
    step = _mean_fn(dynamics)
    z = [z0]
    for t in range(1, actions.shape[1]):
        z.append(step(z[-1], actions[:, t]).to(z0.dtype))
    return torch.stack(z, 1)


@torch.no_grad()
def open_loop_error(latents: torch.Tensor, actions: torch.Tensor, dynamics, window: int | None = None) -> torch.Tensor:
    """Per-window open-loop error ``[K]`` of ``dynamics`` (a :class:`LatentSVGP` or ``(x, u) -> x_next``) on
    original latents ``[K, W, n_x]`` and actions ``[K, W, n_u]``, over the first ``window`` frames."""
    w = _check(latents, actions, window)
    z = latents[:, :w]
    pred = open_loop_rollout(z[:, 0], actions[:, :w], dynamics)
    return (pred[:, 1:] - z[:, 1:]).norm(dim=-1).mean(-1)


def hold_last_error(latents: torch.Tensor, window: int | None = None) -> torch.Tensor:
    """Per-window error ``[K]`` of the hold-last-state baseline z_hat_t = z_0."""
    w = _check(latents, None, window)
    z = latents[:, :w]
    return (z[:, 1:] - z[:, :1]).norm(dim=-1).mean(-1)


def summarize_errors(errors: dict[int, tuple[torch.Tensor, torch.Tensor]]) -> dict[str, dict[str, float]]:
    """``{"30": {"median", "mean", "hold_median", "hold_mean", "p25", "p75", "sequences"}, ...}`` from per-window
    errors and hold-baseline errors keyed by window length."""
    out = {}
    for w, (err, hold) in sorted(errors.items()):
        e, h = np.asarray(err, dtype=float), np.asarray(hold, dtype=float)
        out[str(int(w))] = {"median": float(np.median(e)), "mean": float(e.mean()),
                            "hold_median": float(np.median(h)), "hold_mean": float(h.mean()),
                            "p25": float(np.percentile(e, 25)), "p75": float(np.percentile(e, 75)),
                            "sequences": int(e.size)}
    return out


def window_errors(latents: torch.Tensor, actions: torch.Tensor, dynamics,
                  windows: Sequence[int]) -> dict[int, tuple[torch.Tensor, torch.Tensor]]:
    """:func:`open_loop_error` and :func:`hold_last_error` for each window length (one rollout shared)."""
    w_max = _check(latents, actions, max(windows))
    pred = open_loop_rollout(latents[:, 0], actions[:, :w_max], dynamics)
    dist = (pred - latents[:, :w_max]).norm(dim=-1)
    hold = (latents[:, :w_max] - latents[:, :1]).norm(dim=-1)
    return {int(w): (dist[:, 1:w].mean(-1), hold[:, 1:w].mean(-1)) for w in windows}
