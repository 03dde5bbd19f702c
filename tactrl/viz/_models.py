"""Plots of latent world models: learning curves (figs. 3.5, 3.8), latent spaces (figs. 3.7, 3.10), original vs
reconstructed marker fields (figs. 3.6, 3.9) and the open-loop error box plots of fig. 3.11."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ._cable import _save  # noqa: E402

SEED_COLOURS = ("tab:purple", "tab:red", "tab:green", "tab:blue", "tab:orange", "tab:brown")
MODEL_COLOURS = {"static": "tab:orange", "rssm": "tab:blue"}


def plot_training_curves(histories: Mapping[str, Sequence[Mapping[str, float]]],
                         panels: Sequence[tuple[str | Sequence[str], str]], path: str | Path, title: str = "") -> Path:
    """One panel per ``(keys, title)``; each history (one per seed or run, labelled by its key) is a line per key.

    ``histories[label]`` is a list of per-epoch records (``{"epoch": e, "train_recon": ..., "val_open_loop": ...}``);
    records without a key are skipped (validation runs every few epochs).
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for ax, (keys, name) in zip(axes[0], panels):
        keys = [keys] if isinstance(keys, str) else list(keys)
        for i, (label, hist) in enumerate(histories.items()):
            for j, key in enumerate(keys):
                pts = [(r["epoch"], r[key]) for r in hist if key in r and np.isfinite(r[key])]
                if not pts:
                    continue
                e, v = zip(*pts)
                style = ("-", "--", ":")[j % 3]
                lab = label if len(keys) == 1 else f"{label}: {key}"
                ax.plot(e, v, style, color=SEED_COLOURS[i % len(SEED_COLOURS)], lw=1.4, marker=".", label=lab)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_latent_space(latents: np.ndarray, length_m: np.ndarray | None, angle_rad: np.ndarray | None,
                      original: np.ndarray, reconstructed: np.ndarray, path: str | Path, highlight: int = 0,
                      title: str = "") -> Path:
    """Figs. 3.7/3.10: row 1, latents ``[N, 2]`` coloured by the privileged cable angle alpha (deg) and length d
    (cm); row 2, original and reconstructed latent trajectories ``[K, W, 2]`` with trajectory ``highlight``'s start
    (red cross) and end (blue triangle)."""
    z = np.asarray(latents, dtype=float).reshape(-1, 2)
    fig, axes = plt.subplots(2, 2, figsize=(10, 8.6))
    for ax, values, name, scale in ((axes[0, 0], angle_rad, "cable angle alpha (deg)", np.degrees),
                                    (axes[0, 1], length_m, "cable length d (cm)", lambda v: 100 * v)):
        if values is None:
            ax.scatter(z[:, 0], z[:, 1], s=2, c="0.4")
            ax.set_title("latent space (no privileged state in the data)")
        else:
            sc = ax.scatter(z[:, 0], z[:, 1], s=2, c=scale(np.asarray(values, dtype=float).reshape(-1)),
                            cmap="viridis")
            fig.colorbar(sc, ax=ax, label=name)
            ax.set_title(f"latent space coloured by {name.split(' (')[0]}")
    orig, rec = np.asarray(original, dtype=float), np.asarray(reconstructed, dtype=float)
    for ax, trajs, name in ((axes[1, 0], orig, "original (filter) trajectories"),
                            (axes[1, 1], rec, "reconstructed (GP open loop) trajectories")):
        ax.scatter(z[:, 0], z[:, 1], s=1, c="0.85")
        for k in range(trajs.shape[0]):
            ax.plot(trajs[k, :, 0], trajs[k, :, 1], lw=0.6, alpha=0.5, color="tab:gray")
        h = trajs[highlight]
        ax.plot(h[:, 0], h[:, 1], lw=1.8, color="tab:purple")
        ax.plot(h[0, 0], h[0, 1], "x", color="red", ms=10, mew=2, label="start")
        ax.plot(h[-1, 0], h[-1, 1], "^", color="blue", ms=9, label="end")
        ax.set_title(name)
        ax.legend(fontsize=8, loc="best")
    for ax in axes.flat:
        ax.set_xlabel("z1 (normalised)")
        ax.set_ylabel("z2 (normalised)")
        ax.set_aspect("equal", adjustable="datalim")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_field_reconstruction(grid_mm: np.ndarray, original: np.ndarray, mean: np.ndarray, samples: np.ndarray,
                              times_s: Sequence[float], path: str | Path, scale: float = 3.0, title: str = "") -> Path:
    """Figs. 3.6/3.9: original marker fields ``[F, M, 2]`` (row 1) vs fields decoded from the GP's open-loop mean
    ``[F, M, 2]`` (row 2, solid arrows) with fields decoded from ``S`` GP samples ``[S, F, M, 2]`` shaded.
    Arrows are drawn ``scale`` times their length."""
    f = original.shape[0]
    fig, axes = plt.subplots(2, f, figsize=(2.3 * f, 4.9), squeeze=False)
    g = np.asarray(grid_mm, dtype=float)
    for i in range(f):
        top, bottom = axes[0, i], axes[1, i]
        top.quiver(g[:, 0], g[:, 1], original[i, :, 0], original[i, :, 1], angles="xy", scale_units="xy",
                   scale=1.0 / scale, color="k", width=0.006)
        for s in range(samples.shape[0]):
            bottom.quiver(g[:, 0], g[:, 1], samples[s, i, :, 0], samples[s, i, :, 1], angles="xy",
                          scale_units="xy", scale=1.0 / scale, color="tab:blue", alpha=0.12, width=0.006)
        bottom.quiver(g[:, 0], g[:, 1], mean[i, :, 0], mean[i, :, 1], angles="xy", scale_units="xy",
                      scale=1.0 / scale, color="k", width=0.006)
        top.set_title(f"t = {times_s[i]:.2f} s", fontsize=9)
        for ax in (top, bottom):
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
    axes[0, 0].set_ylabel("original")
    axes[1, 0].set_ylabel(f"GP mean (solid)\n{samples.shape[0]} samples (shaded)")
    fig.suptitle(title or f"marker displacement: original vs reconstructed from the latent GP (arrows x{scale:g})",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_open_loop_boxes(errors: Mapping[str, Mapping[int, np.ndarray]], path: str | Path,
                         hold: Mapping[str, Mapping[int, np.ndarray]] | None = None, title: str = "") -> Path:
    """Fig. 3.11: box plots (25th-75th percentile boxes, 1.5 IQR whiskers, blue line at the mean) of open-loop
    latent errors per model and prediction window; ``hold`` adds the hold-last-state baseline's medians."""
    models = list(errors)
    windows = sorted({int(w) for m in models for w in errors[m]})
    fig, ax = plt.subplots(figsize=(2.2 + 1.6 * len(models) * len(windows), 4.4))
    data, labels, pos, colours = [], [], [], []
    for j, w in enumerate(windows):
        for i, m in enumerate(models):
            if w in errors[m]:
                data.append(np.asarray(errors[m][w], dtype=float))
                labels.append(f"{m}\nW={w}")
                pos.append(j * (len(models) + 1) + i)
                colours.append(MODEL_COLOURS.get(m, "0.6"))
    bp = ax.boxplot(data, positions=pos, widths=0.7, patch_artist=True, showfliers=False, showmeans=True,
                    meanline=True, meanprops={"color": "blue", "lw": 1.6, "ls": "-"},
                    medianprops={"color": "k", "lw": 1.0})
    for patch, c in zip(bp["boxes"], colours):
        patch.set_facecolor(c)
        patch.set_alpha(0.45)
    if hold is not None:
        for k, (m, w) in enumerate((m, w) for w in windows for m in models if w in errors[m]):
            if m in hold and w in hold[m]:
                ax.plot(pos[k], float(np.median(hold[m][w])), "kv", ms=6,
                        label="hold-last-state median" if k == 0 else None)
        ax.legend(fontsize=8, loc="upper left")
    ax.set_xticks(pos)
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_ylabel("open-loop latent error (normalised units)")
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title or "original vs reconstructed latent trajectories (blue: mean)")
    fig.tight_layout()
    return _save(fig, path)
