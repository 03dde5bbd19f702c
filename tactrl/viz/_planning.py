"""Plots of the closed-loop latent MPC (dissertation §3.4.6): latent plans with their uncertainty over the
latent map (fig. 3.12) and the plan-consistency metric (fig. 3.13)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from ._cable import _save  # noqa: E402


def _ellipse(mean: np.ndarray, cov: np.ndarray, n_std: float, **kw) -> Ellipse | None:
    cov = 0.5 * (cov + cov.T)
    w, v = np.linalg.eigh(cov)
    if not np.all(np.isfinite(w)) or w.max() <= 0:
        return None
    w = np.clip(w, 0.0, None)
    angle = float(np.degrees(np.arctan2(v[1, 1], v[0, 1])))
    return Ellipse(tuple(mean), 2 * n_std * np.sqrt(w[1]), 2 * n_std * np.sqrt(w[0]), angle=angle, **kw)


def plot_latent_plans(map_latents: np.ndarray, map_length_m: np.ndarray, map_angle_rad: np.ndarray,
                      episodes: Sequence[dict], path: str | Path, n_std: float = 2.0, title: str = "") -> Path:
    """Fig. 3.12: the latent map ``[M, 2]`` coloured by the privileged cable length d (left) and angle alpha
    (right), with each episode's plans over it.

    ``episodes[k]``: ``{"plans": [(mean [N+1, 2], cov [N+1, 2, 2]), ...]`` (one per MPC iteration),
    ``"path": [T, 2]`` (the filtered latents while the MPC ran), ``"start": [2]``, ``"goal": [2]``,
    ``"success": bool}``. Plans are drawn as lines with ``n_std``-sigma ellipses of Σ_i (every few steps).
    """
    z = np.asarray(map_latents, dtype=float).reshape(-1, 2)
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 5.6))
    colours = plt.get_cmap("tab10")
    for ax, values, name, scale in ((axes[0], map_length_m, "cable length d (cm)", lambda v: 100 * v),
                                    (axes[1], map_angle_rad, "cable angle alpha (deg)", np.degrees)):
        sc = ax.scatter(z[:, 0], z[:, 1], s=3, c=scale(np.asarray(values, dtype=float).reshape(-1)), cmap="viridis",
                        alpha=0.6, rasterized=True)
        fig.colorbar(sc, ax=ax, label=name)
        for k, ep in enumerate(episodes):
            c = colours(k % 10)
            for j, (mean, cov) in enumerate(ep["plans"]):
                mean, cov = np.asarray(mean, dtype=float), np.asarray(cov, dtype=float)
                ax.plot(mean[:, 0], mean[:, 1], "--", color=c, lw=1.0, alpha=0.9,
                        label="MPC plan (mean, 2σ ellipses)" if k == 0 and j == 0 else None)
                for i in range(0, mean.shape[0], max(1, mean.shape[0] // 6)):
                    e = _ellipse(mean[i, :2], cov[i, :2, :2], n_std, fill=False, ec=c, lw=0.7, alpha=0.7)
                    if e is not None:
                        ax.add_patch(e)
            p = np.asarray(ep["path"], dtype=float).reshape(-1, 2)
            if len(p):
                ax.plot(p[:, 0], p[:, 1], "-", color=c, lw=1.6, label="executed (filtered latent)" if k == 0 else None)
            ax.plot(*np.asarray(ep["start"])[:2], "o", color=c, mec="k", ms=7, label="start" if k == 0 else None)
            ax.plot(*np.asarray(ep["goal"])[:2], "*", color=c, mec="k", ms=14,
                    label="goal (encoded touch)" if k == 0 else None)
        ax.set_title(f"latent plans over the latent map coloured by {name.split(' (')[0]}", fontsize=10)
        ax.set_xlabel("z1 (normalised)")
        ax.set_ylabel("z2 (normalised)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_plan_consistency(distances: Sequence[Sequence[float]], path: str | Path, title: str = "") -> Path:
    """Fig. 3.13: per MPC iteration i >= 2, the latent distance between the iteration's start q(o) and the
    end state the previous iteration's plan predicted for that moment; one line per episode, the median
    across episodes in black."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    longest = max((len(d) for d in distances), default=0)
    for k, d in enumerate(distances):
        if len(d):
            ax.plot(np.arange(2, len(d) + 2), d, ".-", lw=0.8, alpha=0.5, color=plt.get_cmap("tab10")(k % 10))
    if longest:
        med = [np.median([d[i] for d in distances if len(d) > i]) for i in range(longest)]
        ax.plot(np.arange(2, longest + 2), med, "k-", lw=2.2, label="median over episodes")
        ax.legend(fontsize=8)
    ax.set_xlabel("MPC iteration")
    ax.set_ylabel("|start - previous predicted end| (latent units)")
    ax.set_title(title or "plan consistency (fig. 3.13)", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)
