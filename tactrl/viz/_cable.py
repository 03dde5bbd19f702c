"""Plots of cable-world data: (d, alpha) coverage coloured by tension, marker fields as arrows."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

MARKER_FIELD_CMAP = "plasma"  # arrow colour: displacement magnitude |u| (mm), one scale shared by every panel


def plot_cable_coverage(length_m: np.ndarray, angle_rad: np.ndarray, tension_n: np.ndarray, path: str | Path) -> Path:
    """Scatter of visited grasp points, in the (d, alpha) plane and in x-y, coloured by tension ``[N]``."""
    return _save(_coverage_figure(length_m, angle_rad, tension_n), path)


def _coverage_figure(length_m: np.ndarray, angle_rad: np.ndarray, tension_n: np.ndarray) -> plt.Figure:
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
    ax1.set_title("gripper position in the plane (x-y)")
    ax1.legend(loc="lower left")
    fig.colorbar(sc, ax=(ax0, ax1), label="cable tension (N)")
    return fig


def plot_marker_fields(
    markers_mm: np.ndarray, grid_mm: np.ndarray, path: str | Path, titles: Sequence[str] | None = None, scale: float = 3.0
) -> Path:
    """Arrows of ``K`` marker displacement fields ``[K, M, 2]`` (mm) on the pad grid ``[M, 2]`` (mm).

    Arrows are drawn ``scale`` times their length so sub-millimetre shear is visible; their colour is the
    displacement magnitude (mm) on one scale for every panel (the colour bar), grey dots are the markers'
    rest positions, and a reference arrow gives the length scale.
    """
    return _save(_marker_fields_figure(markers_mm, grid_mm, titles, scale), path)


def _marker_fields_figure(markers_mm: np.ndarray, grid_mm: np.ndarray, titles: Sequence[str] | None = None,
                          scale: float = 3.0) -> plt.Figure:
    fields = np.asarray(markers_mm, dtype=float)
    grid = np.asarray(grid_mm, dtype=float)
    k = fields.shape[0]
    mag = np.linalg.norm(fields, axis=-1)  # [K, M] mm
    top = float(np.nanmax(mag)) if np.isfinite(mag).any() else 0.0
    norm = Normalize(vmin=0.0, vmax=top if top > 0 else 1.0)
    ref_mm = _reference_length(top)
    fig, axes = plt.subplots(1, k, figsize=(3.2 * k + 1.2, 3.4), squeeze=False)
    quivers = []
    for i, ax in enumerate(axes[0]):
        u = fields[i]
        q = ax.quiver(grid[:, 0], grid[:, 1], u[:, 0], u[:, 1], mag[i], angles="xy", scale_units="xy",
                      scale=1.0 / scale, cmap=MARKER_FIELD_CMAP, norm=norm)
        quivers.append(q)
        ax.scatter(grid[:, 0], grid[:, 1], s=2, c="0.6")
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(titles[i] if titles else f"field {i}", fontsize=9)
    # the length key under the first panel (every panel draws to the same scale), the rest-marker key under the last
    axes[0, 0].quiverkey(quivers[0], 0.05, -0.08, ref_mm, f"{ref_mm:g} mm displacement", labelpos="E",
                         coordinates="axes", color="k", fontproperties={"size": 8})
    rest = Line2D([], [], ls="", marker="o", ms=3, color="0.6", label="marker at rest")
    axes[0, -1].legend(handles=[rest], loc="upper right", bbox_to_anchor=(1.0, -0.02), fontsize=8, frameon=False)
    fig.colorbar(quivers[0], ax=list(axes[0]), label="arrow colour: displacement |u| (mm)", shrink=0.9)
    fig.suptitle(f"GelSight marker displacement (arrows x{scale:g} their length)", fontsize=10)
    return fig


def _reference_length(top_mm: float) -> float:
    """A round arrow length for the key: 1, 2 or 5 x 10^n mm, at most the largest displacement shown."""
    if not np.isfinite(top_mm) or top_mm <= 0:
        return 1.0
    e = 10.0 ** np.floor(np.log10(top_mm))
    return float(max(m * e for m in (1.0, 2.0, 5.0) if m * e <= top_mm))


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
