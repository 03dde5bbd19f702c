"""Plots of cable-world data: (d, alpha) coverage coloured by tension, marker fields as arrows."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_cable_coverage(length_m: np.ndarray, angle_rad: np.ndarray, tension_n: np.ndarray, path: str | Path) -> Path:
    """Scatter of visited grasp points, in the (d, alpha) plane and in x-y, coloured by tension ``[N]``."""
    d, a, t = (np.asarray(v, dtype=float).reshape(-1) for v in (length_m, angle_rad, tension_n))
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
    sc = ax0.scatter(np.degrees(a), d * 100, c=t, s=3, cmap="viridis")
    ax0.set_xlabel("cable angle alpha (deg)")
    ax0.set_ylabel("cable length d (cm)")
    ax0.set_title(f"coverage: {d.size} observation-action pairs")
    ax1.scatter(d * np.cos(a) * 100, d * np.sin(a) * 100, c=t, s=3, cmap="viridis")
    ax1.plot([0], [0], "k+", ms=12, label="anchor point (rod)")
    ax1.set_aspect("equal")
    ax1.set_xlabel("x (cm)")
    ax1.set_ylabel("y (cm)")
    ax1.legend(loc="lower left")
    fig.colorbar(sc, ax=(ax0, ax1), label="cable tension (N)")
    return _save(fig, path)


def plot_marker_fields(
    markers_mm: np.ndarray, grid_mm: np.ndarray, path: str | Path, titles: Sequence[str] | None = None, scale: float = 3.0
) -> Path:
    """Arrows of ``K`` marker displacement fields ``[K, M, 2]`` (mm) on the pad grid ``[M, 2]`` (mm).

    Arrows are drawn ``scale`` times their length so sub-millimetre shear is visible.
    """
    fields = np.asarray(markers_mm, dtype=float)
    k = fields.shape[0]
    fig, axes = plt.subplots(1, k, figsize=(3.2 * k, 3.0), squeeze=False)
    for i, ax in enumerate(axes[0]):
        u = fields[i]
        ax.quiver(grid_mm[:, 0], grid_mm[:, 1], u[:, 0], u[:, 1], np.linalg.norm(u, axis=-1),
                  angles="xy", scale_units="xy", scale=1.0 / scale, cmap="plasma")
        ax.scatter(grid_mm[:, 0], grid_mm[:, 1], s=2, c="0.6")
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(titles[i] if titles else f"field {i}", fontsize=9)
    fig.suptitle(f"GelSight marker displacement (arrows x{scale:g})", fontsize=10)
    return _save(fig, path)


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
