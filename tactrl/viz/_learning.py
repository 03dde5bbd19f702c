"""Plots of page-flip policy search (dissertation figs. 2.5–2.14): learning curves, reward components, touch and
binder traces before / after learning, trace distributions against the nominal, reward boxes."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ._cable import _save  # noqa: E402

BEFORE, AFTER, NOMINAL, IDEAL = "tab:red", "tab:green", "tab:blue", "tab:green"
FINGERS = ("top", "bottom")


def _band(ax, x, mean, std, colour, label=None):
    ax.plot(x, mean, color=colour, lw=1.6, label=label)
    ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.2)


def plot_learning_curves(history, path: str | Path, batch: int = 10, title: str = "",
                         components: Sequence[str] = (), components_path: str | Path | None = None,
                         overlay: dict | None = None) -> Path:
    """Fig. 2.5 / 2.10 / 2.12: mean ± std of the reward per batch of ``batch`` rollouts, every rollout as a dot;
    with ``components``, fig. 2.6's per-term curves into ``components_path``. ``overlay``: other curves
    ``{label: [{rollouts, mean, std}, ...]}`` drawn alongside (e.g. the CMA-ES baseline)."""
    curve = history.learning_curve(batch)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    r = np.asarray(history.rewards)
    ax.scatter(np.arange(1, len(r) + 1), r, s=5, c="0.6", label="rollouts")
    if curve:
        x = np.array([c["rollouts"] for c in curve])
        _band(ax, x, np.array([c["mean"] for c in curve]), np.array([c["std"] for c in curve]), "tab:blue",
              f"mean ± sd per {batch} rollouts")
    for i, (label, other) in enumerate((overlay or {}).items()):
        x = np.array([c["rollouts"] for c in other])
        _band(ax, x, np.array([c["mean"] for c in other]), np.array([c["std"] for c in other]), f"C{i + 1}", label)
    ax.set_xlabel("rollouts")
    ax.set_ylabel("reward")
    if len(r) and np.nanmin(r) < -10 * max(1e-9, float(np.nanmedian(np.abs(r)))):
        # a few crashing samples (penalties 100x the rest) would flatten the curve on a linear axis
        ax.set_yscale("symlog", linthresh=max(1e-3, float(np.nanmedian(np.abs(r)))))
        ax.set_ylabel("reward (symlog axis)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title)
    out = _save(fig, path)
    if components and components_path is not None:
        fig, axes = plt.subplots(1, len(components), figsize=(4.2 * len(components), 3.6), squeeze=False)
        for ax, key in zip(axes[0], components):
            rows = history.batched(key, batch)
            if rows:
                x = np.array([c["rollouts"] for c in rows])
                _band(ax, x, np.array([c["mean"] for c in rows]), np.array([c["std"] for c in rows]), "tab:blue")
            ax.set_title({"pdc": "R_Pdc (eq. 2.16)", "electrode": "R_E (eq. 2.18)",
                          "markers": "R_markers (eq. 2.20)"}.get(key, key))
            ax.set_xlabel("rollouts")
            ax.grid(alpha=0.3)
        axes[0, 0].set_ylabel("reward term")
        fig.suptitle(f"{title}: reward components, mean ± sd per {batch} rollouts")
        fig.tight_layout()
        _save(fig, components_path)
    return out


def _tared(x: np.ndarray) -> np.ndarray:
    return x - x[:, :1]


def plot_nominal_before_after(before, after, step_s: float, tau_s: float, folder: str | Path, page: str, arm) -> list[Path]:
    """Figs. 2.7 (19 electrodes, bottom finger), 2.8 (P_dc, both fingers), table 2.1 (binder displacement) and
    the gripper's path, for the rollouts of the first (red) and last (green) policy. Traces are shifts from each
    rollout's first sample (counts); the shaded span is the second half of the movement, where warping snaps."""
    folder = Path(folder)
    paths = []
    t = np.arange(before[0].pdc.shape[0]) * step_s
    span = (0.5 * tau_s, tau_s)

    def draw(ax, eps, get, colour, label):
        for i, ep in enumerate(eps):
            ax.plot(t, get(ep), color=colour, lw=0.6, alpha=0.55, label=label if i == 0 else None)

    # fig. 2.7: electrodes of the bottom finger
    fig, axes = plt.subplots(4, 5, figsize=(15, 9), sharex=True)
    for j, ax in enumerate(axes.flat):
        if j >= 19:
            ax.axis("off")
            continue
        ax.axvspan(*span, color="0.9")
        draw(ax, before, lambda ep, j=j: ep.electrodes[:, 1, j] - ep.electrodes[0, 1, j], BEFORE, "first policy")
        draw(ax, after, lambda ep, j=j: ep.electrodes[:, 1, j] - ep.electrodes[0, 1, j], AFTER, "last policy")
        ax.set_title(f"E{j + 1}" + (" (apical tuft)" if 7 <= j + 1 <= 10 else ""), fontsize=9)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"{page} page: electrodes of the bottom finger (shift, counts), {len(before)} rollouts each")
    fig.tight_layout()
    paths.append(_save(fig, folder / "electrodes_bottom.png"))
    # fig. 2.8: P_dc of both fingers
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    for f, ax in enumerate(axes):
        ax.axvspan(*span, color="0.9")
        draw(ax, before, lambda ep, f=f: ep.pdc[:, f] - ep.pdc[0, f], BEFORE, "first policy")
        draw(ax, after, lambda ep, f=f: ep.pdc[:, f] - ep.pdc[0, f], AFTER, "last policy")
        ax.set_title(f"({'ab'[f]}) {FINGERS[f]} finger: P_dc shift (counts)")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    paths.append(_save(fig, folder / "pdc.png"))
    # table 2.1 as a plot: D_markers (the markers' y-z travel, summed) accumulating over time, and its total
    def travel(ep):
        steps = np.linalg.norm(np.diff(np.nan_to_num(ep.binder_yz), axis=0), axis=-1).sum(axis=-1)
        return 1e3 * np.concatenate([[0.0], np.cumsum(steps)])

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [3, 1]})
    draw(ax0, before, travel, BEFORE, "first policy")
    draw(ax0, after, travel, AFTER, "last policy")
    ax0.set_xlabel("time (s)")
    ax0.set_ylabel("D_markers so far (mm)")
    ax0.grid(alpha=0.3)
    ax0.legend(fontsize=8)
    d0 = [ep.binder_displacement_mm for ep in before]
    d1 = [ep.binder_displacement_mm for ep in after]
    ax1.bar([0, 1], [np.mean(d0), np.mean(d1)], yerr=[np.std(d0), np.std(d1)], color=[BEFORE, AFTER], capsize=4)
    ax1.set_xticks([0, 1], ["before", "after"])
    ax1.set_title("D_markers (mm), mean ± sd")
    fig.tight_layout()
    paths.append(_save(fig, folder / "binder_displacement.png"))
    paths.append(plot_paths({"first policy": before, "last policy": after}, folder / "gripper_path.png",
                            {"first policy": BEFORE, "last policy": AFTER}, title=f"{page} page: pinch-point path"))
    return paths


def plot_paths(groups: dict[str, list], path: str | Path, colours: dict[str, str] | None = None, title: str = "") -> Path:
    """The pinch point's path in the y–z plane (mm), one line per rollout, per group."""
    fig, ax = plt.subplots(figsize=(9.0, 4.0))
    for gi, (label, eps) in enumerate(groups.items()):
        colour = (colours or {}).get(label, f"C{gi}")
        for i, ep in enumerate(eps):
            ax.plot(1e3 * ep.pinch[:, 0], 1e3 * ep.pinch[:, 1], color=colour, lw=0.8, alpha=0.6,
                    label=label if i == 0 else None)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("y (mm)")
    ax.set_ylabel("z (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def plot_trace_distributions(groups: dict[str, np.ndarray], channels: Sequence[str], step_s: float,
                             path: str | Path, colours: dict[str, str] | None = None, title: str = "") -> Path:
    """Figs. 2.11 / 2.13: mean ± sd over rollouts of each representation channel, per group of traces
    ``[R, T, C]`` (e.g. nominal on large pages, nominal on small pages, each trial after adaptation)."""
    c = len(channels)
    fig, axes = plt.subplots(1, c, figsize=(4.2 * c, 3.6), squeeze=False)
    for gi, (label, x) in enumerate(groups.items()):
        colour = (colours or {}).get(label, f"C{gi}")
        t = np.arange(x.shape[1]) * step_s
        for ci, ax in enumerate(axes[0]):
            _band(ax, t, x[:, :, ci].mean(0), x[:, :, ci].std(0), colour, label if ci == 0 else None)
    for ci, ax in enumerate(axes[0]):
        ax.set_title(channels[ci])
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_reward_boxes(groups: dict[str, np.ndarray], path: str | Path, title: str = "",
                      channels: Sequence[str] | None = None, colours: dict[str, str] | None = None) -> Path:
    """Figs. 2.9 / 2.14: reward distributions per group as boxes; ``[R]`` per group, or ``[R, C]`` with
    ``channels`` for one panel per channel (eq. 2.22 per component)."""
    labels = list(groups)
    per_channel = channels is not None
    n = len(channels) if per_channel else 1
    fig, axes = plt.subplots(1, n, figsize=(max(4.0, 1.1 * len(labels)) * n, 4.0), squeeze=False)
    for ci, ax in enumerate(axes[0]):
        data = [np.asarray(groups[k])[:, ci] if per_channel else np.asarray(groups[k]).reshape(-1) for k in labels]
        box = ax.boxplot(data, patch_artist=True)
        for patch, k in zip(box["boxes"], labels):
            patch.set_facecolor((colours or {}).get(k, "0.8"))
            patch.set_alpha(0.6)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=8)
        ax.set_title(channels[ci] if per_channel else "reward (eq. 2.22)")
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)
