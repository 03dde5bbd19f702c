"""Plots of page-world rollouts: apical-tuft BioTac traces per family (fig. 2.3 in sim), binder displacement."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ._cable import _save  # noqa: E402

# fig. 2.3's colours: semi-circular green, warping blue, aggressive red
FAMILY_COLOURS = {"semi_circular": "tab:green", "warping": "tab:blue", "aggressive": "tab:red"}
FINGER_NAMES = ("top", "bottom")


def plot_tuft_traces(traces: dict[str, list[dict[str, np.ndarray]]], path: str | Path, title: str = "") -> Path:
    """Fig. 2.3 in sim: mean of electrodes 7–10 minus its start value (counts), top and bottom fingers, every
    rollout of every family (thin lines), with P_dc minus its start value below (the shift: its largest |value| is
    flip_demos' ``max_pdc_shift``; ``max_dpdc`` is the largest 10 ms jump of the same trace).

    ``traces[family]`` is a list of :func:`tactrl.data.flip_traces` dicts (``t_s [T]``, ``tuft [T, 2, 4]``,
    ``pdc [T, 2]``).
    """
    return _save(_tuft_figure(traces, title), path)


def _tuft_figure(traces: dict[str, list[dict[str, np.ndarray]]], title: str = "") -> plt.Figure:
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), sharex=True)
    for family, rows in sorted(traces.items(), key=lambda kv: kv[0] == "semi_circular"):  # smooth ones on top
        colour = FAMILY_COLOURS.get(family, "k")
        for i, tr in enumerate(rows):
            tuft = tr["tuft"].mean(axis=2)
            pdc = tr["pdc"]
            for f in range(2):
                label = family.replace("_", "-") if (i == 0 and f == 0) else None
                axes[0, f].plot(tr["t_s"], tuft[:, f] - tuft[0, f], color=colour, lw=0.7, alpha=0.6, label=label)
                axes[1, f].plot(tr["t_s"], pdc[:, f] - pdc[0, f], color=colour, lw=0.7, alpha=0.6)
    for f, name in enumerate(FINGER_NAMES):
        axes[0, f].set_title(f"({'ab'[f]}) {name} finger: apical tuft E7–E10 (mean shift)")
        axes[0, f].set_ylabel("counts")
        axes[1, f].set_ylabel("P_dc shift from start (counts)")
        axes[1, f].set_xlabel("time (s)")
        axes[1, f].set_title(f"{name} finger: P_dc shift (peak |shift|: max_pdc_shift)", fontsize=9)
    axes[0, 0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.text(0.5, -0.01, "summary.json: max_pdc_shift = largest |P_dc - P_dc(0)| as plotted here; "
             "max_dpdc = largest 10 ms jump |P_dc[t] - P_dc[t-1]| of the same traces", ha="center", va="top", fontsize=8)
    return fig


def plot_binder_displacement(traces: dict[str, dict[str, list[dict[str, np.ndarray]]]], path: str | Path) -> Path:
    """Binder markers' net y–z offset from their start (mm, mean over markers) vs time, one panel per page size.

    Its largest value is flip_demos' ``max_binder_mm``; ``binder_displacement_mm`` (D_markers of eq. 2.20) is the
    distance the markers travelled, summed over markers and steps, which grows with every back-and-forth."""
    return _save(_binder_figure(traces), path)


def _binder_figure(traces: dict[str, dict[str, list[dict[str, np.ndarray]]]]) -> plt.Figure:
    pages = list(traces)
    fig, axes = plt.subplots(1, len(pages), figsize=(6 * len(pages), 3.8), squeeze=False, sharey=True)
    for ax, page in zip(axes[0], pages):
        for family, rows in traces[page].items():
            colour = FAMILY_COLOURS.get(family, "k")
            for i, tr in enumerate(rows):
                ax.plot(tr["t_s"], tr["binder_mm"], color=colour, lw=0.8, alpha=0.6,
                        label=family.replace("_", "-") if i == 0 else None)
        ax.set_title(f"{page} page")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("mean net offset from start (mm)")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle("binder markers' net offset from their start; summary.json: max_binder_mm = its peak,\n"
                 "binder_displacement_mm = D_markers (eq. 2.20), the travel summed over markers and steps", fontsize=9)
    fig.tight_layout()
    return fig
