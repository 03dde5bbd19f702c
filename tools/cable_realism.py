"""How hard is the cable world? The figures of tactrl/assets/cable/README.md ("Realism"), reproduced.

    python tools/cable_realism.py [--grid-d 7] [--grid-alpha 9] [--episodes 12] [--test-episodes 4]
                                  [--steps 450] [--seed 0] [--out outputs/cable_realism]

Measured on the world as configured (defaults = conf/env/cable.yaml), with the sensor's and the arm's
noise off ("noise-free": tracking noise, marker oscillation, dropout and executed-motion errors all 0)
unless a figure says "noisy":

- ``pca_top2``: share of the noise-free field's variance in its first two principal components, over a
  d x alpha grid of rest poses (d levels = tension levels) plus sector-policy episodes (§3.4.2);
- ``decode_r2``: R^2 of (d, alpha) decoded from the noise-free field on held-out episodes by a linear
  map (ridge), by k-NN (k = 5) and by a small MLP, trained on other episodes, and by a linear map from
  the field's first two principal components (``linear_pca2``: the best a linear 2-D latent can do) and
  a k-NN on those same two numbers (``knn_pca2``);
- ``decode_r2_resolvable_linear`` / ``_knn``: noise-free, a linear (least-squares) and a k-NN decode from the
  same input, the principal components whose std exceeds the tracker's noise (what a tracker resolves);
  the decode plot also shows the linear decode's R^2 against the number of components it is given;
- ``decode_r2_noisy``: the same ridge and k-NN decodes with the default noise on;
- ``knn_r2_noisy``: k-NN R^2 of (d, alpha, tension) with the default noise on (held-out episodes);
- ``alpha_resolution``: 260-D distance between the rest fields of neighbouring alpha grid points at the
  lowest d (the lowest tensions), per 10 deg: the worst pair and the mean;
- ``history``: the same pose reached from a smaller and from a larger d: the fields' distance on arrival
  and after a hold, and how much the field moves after a stop (the gel's creep).

Prints one JSON line per figure; writes plots (PCA spectrum, decodes, alpha resolution, creep) under --out.
The functions are imported by tests/envs/test_cable_realism.py on small sizes. It runs on older versions
of the world too (options a version lacks are skipped), which is how the README's "before" column was made.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from tactrl.envs import CableEnv, CableWorldParams
from tactrl.policies import RandomSectorPolicy
from tactrl.sensors import GelSightParams

QUIET_GEL = {"noise_std_mm": 0.0, "oscillation_amplitude_mm": 0.0, "dropout_prob": 0.0}
QUIET_WORLD = {"motion_gain_std_frac": 0.0, "motion_heading_std_deg": 0.0, "motion_drift_std_frac": 0.0,
               "motion_tracking_std_frac": 0.0, "motion_shake_frequency_hz": 0.0}


def _known(cls, values: dict) -> dict:
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in values.items() if k in names}


def make_env(quiet: bool, steps: int = 450, seed: int = 0, world: dict | None = None,
             gelsight: dict | None = None) -> CableEnv:
    """A CableEnv with the defaults, ``world``/``gelsight`` overrides, and (``quiet``) every noise source off."""
    w = dict(QUIET_WORLD if quiet else {}, episode_steps=steps, **(world or {}))
    g = dict(QUIET_GEL if quiet else {}, **(gelsight or {}))
    return CableEnv(world=_known(CableWorldParams, w), gelsight=_known(GelSightParams, g), seed=seed)


def rest_grid(env: CableEnv, n_d: int, n_alpha: int, hold_s: float = 4.0) -> dict[str, np.ndarray]:
    """Rest fields over a d x alpha grid of the workspace: ``fields [n_d, n_alpha, 260]`` (mm),
    ``state [n_d, n_alpha, 3]`` (d m, alpha rad, tension N), ``d_m [n_d]``, ``alpha_deg [n_alpha]``.

    Each pose is reached by :meth:`CableEnv.place_grasp` and held ``hold_s`` (>> the gel's creep time).
    """
    env.reset()
    w = env.world
    d_values = np.linspace(w.d_min_m, w.d_max_m, n_d)
    a_values = np.linspace(w.alpha_min_deg, w.alpha_max_deg, n_alpha)
    fields = np.zeros((n_d, n_alpha, 2 * env.sensor.num_markers))
    state = np.zeros((n_d, n_alpha, 3))
    for i, d in enumerate(d_values):
        for j, a in enumerate(a_values):
            env.place_grasp(float(d), math.radians(a), seconds=hold_s)
            fields[i, j] = env.tactile_frame().reshape(-1)
            state[i, j] = env.cable_state()
    return {"fields": fields, "state": state, "d_m": d_values, "alpha_deg": a_values}


def rollouts(env: CableEnv, episodes: int, steps: int, policy_seed: int = 0) -> dict[str, np.ndarray]:
    """§3.4.2 sector-policy episodes: ``fields [E, T, 260]``, ``state [E, T, 3]``, ``action``/``applied`` ``[E, T, 2]``,
    ``bounded [E, T]`` (the workspace or speed bound acted)."""
    policy = RandomSectorPolicy(seed=policy_seed)
    tds = torch.stack([env.rollout(steps, policy, break_when_any_done=False) for _ in range(episodes)])
    nxt = tds["next"]
    state = torch.cat([nxt["state", "cable_length"], nxt["state", "cable_angle"], nxt["state", "cable_tension"]], -1)
    return {"fields": nxt["observation"].double().numpy(), "state": state.double().numpy(),
            "action": tds["action"].double().numpy(), "applied": nxt["safety", "applied_action"].double().numpy(),
            "bounded": (nxt["safety", "projected"] | nxt["safety", "clipped"])[..., 0].numpy()}


def _one_blas_thread():
    """BLAS on one thread for these small (D = 260) problems: threads only spin against each other on a busy
    2-core machine (measured 10x slower there). threadpoolctl where installed, else nothing."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def _principal_axes(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (descending) and eigenvectors ``[D, D]`` of the scatter matrix of the centred rows of ``x``.

    Through the D x D scatter matrix rather than an SVD of the N x D data: the same numbers, and far
    cheaper where a multi-threaded BLAS competes for two busy cores.
    """
    xc = x - x.mean(0)
    with _one_blas_thread():
        evals, evecs = np.linalg.eigh(xc.T @ xc)
    return np.maximum(evals[::-1], 0.0), evecs[:, ::-1]


def pca_fractions(fields: np.ndarray) -> np.ndarray:
    """Share of variance per principal component of ``fields [..., D]`` (centred), descending ``[D]``."""
    evals, _ = _principal_axes(fields.reshape(-1, fields.shape[-1]))
    return evals / evals.sum()


def r2_score(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Coefficient of determination per output column ``[K]``."""
    return 1 - ((pred - target) ** 2).sum(0) / ((target - target.mean(0)) ** 2).sum(0)


RIDGE_LAMBDAS = 10.0 ** np.arange(-8, 1)  # relative to the mean eigenvalue of the training Gram matrix


def _ridge_fit(x, y, rel_lambdas):
    """Ridge weights for each relative lambda: ``(mu_x, mu_y, [W_l [D, K]])`` via one eigendecomposition."""
    mu_x, mu_y = x.mean(0), y.mean(0)
    xc = x - mu_x
    with _one_blas_thread():
        evals, evecs = np.linalg.eigh(xc.T @ xc)
        vty = evecs.T @ (xc.T @ (y - mu_y))
    evals = np.maximum(evals, 0.0)
    mean_eig = evals.sum() / x.shape[1]
    return mu_x, mu_y, [evecs @ (vty / (evals + lam * mean_eig)[:, None]) for lam in rel_lambdas]


def ridge_r2(x_tr, y_tr, x_te, y_te, rel_lambda: float | None = None, groups: np.ndarray | None = None) -> np.ndarray:
    """Linear decode (ridge with intercept) R^2 ``[K]`` on the test rows (see :func:`ridge_predict`)."""
    return r2_score(ridge_predict(x_tr, y_tr, x_te, rel_lambda, groups), y_te)


def ridge_predict(x_tr, y_tr, x_te, rel_lambda: float | None = None, groups: np.ndarray | None = None) -> np.ndarray:
    """Linear decode (ridge with intercept) of the test rows ``[N_te, K]``.

    ``rel_lambda`` (relative to the mean eigenvalue of the training Gram matrix) fixed, or chosen from
    ``RIDGE_LAMBDAS`` by cross-validation over ``groups`` (one group per training episode; default: 4
    contiguous blocks), so the linear decode is as good as a linear decode gets on these data.
    """
    if rel_lambda is None:
        if groups is None:
            groups = np.arange(len(x_tr)) * 4 // len(x_tr)
        err = np.zeros(len(RIDGE_LAMBDAS))
        for g in np.unique(groups):
            fold = groups == g
            mu_x, mu_y, ws = _ridge_fit(x_tr[~fold], y_tr[~fold], RIDGE_LAMBDAS)
            scale = y_tr.std(0) + 1e-12
            err += [(((((x_tr[fold] - mu_x) @ w + mu_y) - y_tr[fold]) / scale) ** 2).sum() for w in ws]
        rel_lambda = float(RIDGE_LAMBDAS[int(np.argmin(err))])
    mu_x, mu_y, (w,) = _ridge_fit(x_tr, y_tr, [rel_lambda])
    return (x_te - mu_x) @ w + mu_y


def knn_r2(x_tr, y_tr, x_te, y_te, k: int = 5) -> np.ndarray:
    """k-nearest-neighbour decode (Euclidean in the raw field, mean of the k targets) R^2 ``[K]``."""
    xt, xr = torch.as_tensor(x_te), torch.as_tensor(x_tr)
    idx = torch.cdist(xt, xr).topk(k, largest=False).indices.numpy()
    return r2_score(y_tr[idx].mean(1), y_te)


def mlp_r2(x_tr, y_tr, x_te, y_te, hidden: int = 128, epochs: int = 400, seed: int = 0) -> np.ndarray:
    """A small MLP (260 -> 128 -> 128 -> K, full-batch Adam on standardised data) R^2 ``[K]``."""
    torch.manual_seed(seed)
    mx, sx = x_tr.mean(0), x_tr.std(0) + 1e-9
    my, sy = y_tr.mean(0), y_tr.std(0) + 1e-12
    xt = torch.as_tensor((x_tr - mx) / sx, dtype=torch.float32)
    yt = torch.as_tensor((y_tr - my) / sy, dtype=torch.float32)
    net = torch.nn.Sequential(torch.nn.Linear(xt.shape[1], hidden), torch.nn.SiLU(), torch.nn.Linear(hidden, hidden),
                              torch.nn.SiLU(), torch.nn.Linear(hidden, yt.shape[1]))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3, weight_decay=1e-5)
    for _ in range(epochs):
        opt.zero_grad()
        loss = torch.nn.functional.mse_loss(net(xt), yt)
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred = net(torch.as_tensor((x_te - mx) / sx, dtype=torch.float32)).double().numpy() * sy + my
    return r2_score(pred, y_te)


def alpha_resolution(grid: dict[str, np.ndarray], row: int = 0) -> dict[str, float]:
    """260-D field distance (mm) between neighbouring alpha grid points at grid row ``row``, per 10 deg."""
    step_deg = float(np.diff(grid["alpha_deg"]).mean())
    dist = np.linalg.norm(np.diff(grid["fields"][row], axis=0), axis=-1) / step_deg * 10.0
    return {"worst_mm_per_10deg": float(dist.min()), "mean_mm_per_10deg": float(dist.mean()),
            "d_m": float(grid["d_m"][row]), "tension_n": [float(grid["state"][row, :, 2].min()),
                                                        float(grid["state"][row, :, 2].max())]}


def history(env: CableEnv, d_m: float = 0.26, alpha_deg: float = 20.0, steps: int = 6, speed_m_per_s: float = 0.03,
            hold_steps: int = 20) -> dict[str, float]:
    """The same pose reached from below and from above in d at ``speed`` (env steps): field distances (mm, 260-D).

    ``on_arrival_mm``: the two fields on arrival; ``after_hold_mm``: after ``hold_steps`` steps of zero
    command; ``creep_after_stop_mm``: how far each field moved during the hold (mean of the two).
    Use an env with exact motion (``make_env(quiet=True)``) so both arrive at the same pose.
    """
    a = math.radians(alpha_deg)
    offset = speed_m_per_s * steps * env.world.step_s
    radial = torch.tensor([math.cos(a), math.sin(a)], dtype=torch.float32) * speed_m_per_s
    out = []
    for start, sign in ((d_m - offset, 1.0), (d_m + offset, -1.0)):
        env.reset()
        env.place_grasp(start, a, seconds=6.0)
        for _ in range(steps):
            env.step(TensorDict({"action": sign * radial}, batch_size=[]))
        arrive = env.tactile_frame().reshape(-1)
        for _ in range(hold_steps):
            env.step(TensorDict({"action": torch.zeros(2)}, batch_size=[]))
        out.append((arrive, env.tactile_frame().reshape(-1), env.cable_state()))
    (a_lo, h_lo, s_lo), (a_hi, h_hi, s_hi) = out
    return {"on_arrival_mm": float(np.linalg.norm(a_lo - a_hi)), "after_hold_mm": float(np.linalg.norm(h_lo - h_hi)),
            "creep_after_stop_mm": float(0.5 * (np.linalg.norm(h_lo - a_lo) + np.linalg.norm(h_hi - a_hi))),
            "pose_gap_mm": float(1e3 * abs(s_lo[0] - s_hi[0]))}


def linear_pca2_r2(x_tr, y_tr, x_te, y_te) -> np.ndarray:
    """Linear decode from the first two principal components of the training fields (a linear 2-D latent) R^2."""
    mu = x_tr.mean(0)
    _, axes = _principal_axes(x_tr)
    return ridge_r2((x_tr - mu) @ axes[:, :2], y_tr, (x_te - mu) @ axes[:, :2], y_te)


def resolvable_components(x_tr: np.ndarray, noise_std_mm: float) -> int:
    """How many principal components of the training fields ``[N, D]`` have a std above the tracker noise (mm).

    Those are the directions a tracker with per-coordinate noise ``noise_std_mm`` resolves; the rest carry
    less signal per frame than one noise draw.
    """
    evals, _ = _principal_axes(x_tr)
    return int((np.sqrt(evals / len(x_tr)) > noise_std_mm).sum())


def subspace_r2(x_tr, y_tr, x_te, y_te, k: int) -> dict[str, np.ndarray]:
    """Linear (least squares) and k-NN decodes R^2 ``[K]`` from the same input: the first ``k`` principal
    components of the training fields (the noise-free field restricted to what a tracker resolves)."""
    mu = x_tr.mean(0)
    _, axes = _principal_axes(x_tr)
    p_tr, p_te = (x_tr - mu) @ axes[:, :k], (x_te - mu) @ axes[:, :k]
    return {"linear": ridge_r2(p_tr, y_tr, p_te, y_te, rel_lambda=1e-10), "knn": knn_r2(p_tr, y_tr, p_te, y_te)}


def linear_r2_by_components(x_tr, y_tr, x_te, y_te, ks) -> tuple[np.ndarray, np.ndarray]:
    """Linear decode R^2 ``[len(ks), K]`` from the first k principal components, and their stds ``[len(ks)]`` (mm)."""
    mu = x_tr.mean(0)
    evals, axes = _principal_axes(x_tr)
    p_tr, p_te = (x_tr - mu) @ axes, (x_te - mu) @ axes
    r2 = np.stack([ridge_r2(p_tr[:, :k], y_tr, p_te[:, :k], y_te, rel_lambda=1e-10) for k in ks])
    return r2, np.sqrt(evals[np.asarray(ks) - 1] / len(x_tr))


def decode_split(train: dict, test: dict, keys: int = 2) -> tuple[np.ndarray, ...]:
    """Flatten episodes into (x_tr, y_tr, x_te, y_te); ``keys`` state columns (2: d, alpha; 3: + tension)."""
    def flat(r):
        return r["fields"].reshape(-1, r["fields"].shape[-1]), r["state"][..., :keys].reshape(-1, keys)
    return (*flat(train), *flat(test))


def episode_groups(train: dict) -> np.ndarray:
    """The training episode of each flattened row ``[E * T]`` (for cross-validating the ridge by episode)."""
    e, t = train["fields"].shape[:2]
    return np.repeat(np.arange(e), t)


def measure(n_d: int, n_alpha: int, episodes: int, test_episodes: int, steps: int, seed: int,
            mlp: bool = True) -> dict:
    """Every figure of the module docstring, as one dict (and the raw data under ``"_data"``)."""
    quiet = make_env(True, steps, seed)
    grid = rest_grid(quiet, n_d, n_alpha)
    train = rollouts(make_env(True, steps, seed), episodes, steps, policy_seed=seed)
    test = rollouts(make_env(True, steps, seed + 1000), test_episodes, steps, policy_seed=seed + 1000)
    pca = pca_fractions(np.concatenate([grid["fields"].reshape(-1, grid["fields"].shape[-1]),
                                        train["fields"].reshape(-1, train["fields"].shape[-1])]))
    split = decode_split(train, test)
    groups = episode_groups(train)
    decode = {"ridge": ridge_r2(*split, groups=groups), "knn": knn_r2(*split), "linear_pca2": linear_pca2_r2(*split),
              "knn_pca2": subspace_r2(*split, 2)["knn"]}
    if mlp:
        decode["mlp"] = mlp_r2(*split)
    noise_std = GelSightParams().noise_std_mm
    k_res = resolvable_components(split[0], noise_std)
    resolvable = {"components": k_res, "noise_std_mm": noise_std, **subspace_r2(*split, k_res)}
    ks = np.unique(np.r_[np.arange(1, 13), np.geomspace(13, split[0].shape[1], 8).astype(int)])
    by_k, std_k = linear_r2_by_components(*split, ks)
    noisy_train = rollouts(make_env(False, steps, seed), episodes, steps, policy_seed=seed)
    noisy_test = rollouts(make_env(False, steps, seed + 1000), test_episodes, steps, policy_seed=seed + 1000)
    noisy = decode_split(noisy_train, noisy_test, keys=3)
    knn_noisy = knn_r2(*noisy)
    decode_noisy = {"ridge": ridge_r2(*noisy, groups=episode_groups(noisy_train))[:2], "knn": knn_noisy[:2]}
    return {
        "pca": pca, "decode": decode, "decode_resolvable": resolvable, "decode_noisy": decode_noisy,
        "knn_noisy": knn_noisy, "linear_by_components": {"k": ks, "r2": by_k, "std_mm": std_k},
        "alpha_resolution": alpha_resolution(grid),
        "alpha_resolution_by_d": [alpha_resolution(grid, i) for i in range(n_d)],
        "history": history(make_env(True, steps, seed)),
        "executed_vs_command": _executed_vs_command(noisy_train),
        "_data": {"grid": grid, "train": train, "test": test, "noisy_train": noisy_train},
    }


def _executed_vs_command(r: dict) -> dict[str, float]:
    err = r["applied"] - r["action"]
    return {"rms_m_per_s": float(np.sqrt((err**2).sum(-1).mean())),
            "command_rms_m_per_s": float(np.sqrt((r["action"] ** 2).sum(-1).mean()))}


def _plots(res: dict, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 4, figsize=(17, 3.6))
    k = np.arange(1, 11)
    ax[0].semilogy(k, res["pca"][:10], "o-")
    ax[0].set(xlabel="principal component", ylabel="share of variance", title="noise-free field (grid + episodes)")
    rows = res["alpha_resolution_by_d"]
    ax[1].plot([r["d_m"] for r in rows], [r["worst_mm_per_10deg"] for r in rows], "o-", label="worst pair")
    ax[1].plot([r["d_m"] for r in rows], [r["mean_mm_per_10deg"] for r in rows], "s-", label="mean")
    ax[1].set(xlabel="d (m)", ylabel="||Δ field|| per 10° (mm)", title="alpha resolution")
    ax[1].legend()
    grid = res["_data"]["grid"]
    im = ax[2].imshow(np.linalg.norm(grid["fields"].reshape(*grid["fields"].shape[:2], -1, 2), axis=-1).max(-1),
                      origin="lower", aspect="auto",
                      extent=[grid["alpha_deg"][0], grid["alpha_deg"][-1], grid["d_m"][0], grid["d_m"][-1]])
    fig.colorbar(im, ax=ax[2], label="mm")
    ax[2].set(xlabel="alpha (deg)", ylabel="d (m)", title="largest marker displacement at rest")
    noisy = res["_data"]["noisy_train"]
    n = min(150, noisy["action"].shape[1])
    t = 0.2 * np.arange(1, n + 1)
    ax[3].step(t, 1e3 * noisy["action"][0, :n, 0], "--", where="post", label="commanded")
    ax[3].step(t, 1e3 * noisy["applied"][0, :n, 0], "-", where="post", label="executed")
    for k in np.flatnonzero(noisy["bounded"][0, :n]):
        ax[3].axvspan(t[k] - 0.2, t[k], color="0.85", lw=0)
    ax[3].set(xlabel="t (s)", ylabel="v_x (mm/s)", title="noisy episode (grey: a bound acted)")
    ax[3].legend()
    fig.tight_layout()
    fig.savefig(out / "realism_field.png", dpi=120)
    plt.close(fig)

    test = res["_data"]["test"]
    train = res["_data"]["train"]
    x_tr, y_tr, x_te, y_te = decode_split(train, test)
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    lin = ridge_predict(x_tr, y_tr, x_te, groups=episode_groups(train))
    idx = torch.cdist(torch.as_tensor(x_te), torch.as_tensor(x_tr)).topk(5, largest=False).indices.numpy()
    knn = y_tr[idx].mean(1)
    for i, (name, scale) in enumerate((("d (m)", 1.0), ("alpha (deg)", 180 / math.pi))):
        ax[i].plot(y_te[:, i] * scale, lin[:, i] * scale, ".", ms=2, label="ridge")
        ax[i].plot(y_te[:, i] * scale, knn[:, i] * scale, ".", ms=2, label="k-NN")
        ax[i].set(xlabel=f"true {name}", ylabel=f"decoded {name}")
        ax[i].legend()
    by_k = res["linear_by_components"]
    for i, name in enumerate(("d", "alpha")):
        ax[2].semilogx(by_k["k"], np.maximum(by_k["r2"][:, i], -0.5), "o-", ms=3, label=f"linear, {name}")
    ax[2].axvline(res["decode_resolvable"]["components"] + 0.5, color="0.5", ls=":",
                  label=f"components with std > tracker noise ({res['decode_resolvable']['noise_std_mm']} mm)")
    ax[2].set(xlabel="first k principal components", ylabel="R^2 (held out; clipped at -0.5)",
              title="linear decode from k components")
    ax[2].legend(fontsize=7)
    fig.suptitle("held-out episodes, noise-free field")
    fig.tight_layout()
    fig.savefig(out / "realism_decode.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid-d", type=int, default=7)
    ap.add_argument("--grid-alpha", type=int, default=9)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--test-episodes", type=int, default=4)
    ap.add_argument("--steps", type=int, default=450)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-mlp", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("outputs/cable_realism"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    res = measure(args.grid_d, args.grid_alpha, args.episodes, args.test_episodes, args.steps, args.seed,
                  mlp=not args.no_mlp)
    rows = [
        {"figure": "pca_top2", "value": round(float(res["pca"][:2].sum()), 5), "unit": "share of variance",
         "components": [round(float(v), 6) for v in res["pca"][:4]], "goal": "< 0.99"},
        *({"figure": f"decode_r2_{name}", "d": round(float(r2[0]), 4), "alpha": round(float(r2[1]), 4),
           "unit": "R^2 on held-out episodes, noise-free"} for name, r2 in res["decode"].items()),
        *({"figure": f"decode_r2_resolvable_{name}", "d": round(float(res["decode_resolvable"][name][0]), 4),
           "alpha": round(float(res["decode_resolvable"][name][1]), 4),
           "components": res["decode_resolvable"]["components"],
           "unit": "R^2 on held-out episodes, noise-free, from the principal components above the tracker noise"}
          for name in ("linear", "knn")),
        *({"figure": f"decode_r2_{name}_noisy", "d": round(float(r2[0]), 4), "alpha": round(float(r2[1]), 4),
           "unit": "R^2 on held-out episodes, default noise"} for name, r2 in res["decode_noisy"].items()),
        {"figure": "knn_r2_noisy", "d": round(float(res["knn_noisy"][0]), 4),
         "alpha": round(float(res["knn_noisy"][1]), 4), "tension": round(float(res["knn_noisy"][2]), 4),
         "unit": "R^2 on held-out episodes, default noise", "goal": ">= 0.9"},
        {"figure": "alpha_resolution", **{k: (round(v, 4) if isinstance(v, float) else v)
                                          for k, v in res["alpha_resolution"].items()},
         "unit": "mm (260-D) per 10 deg at the lowest d", "reference": "0.11 (before, worst pair)"},
        {"figure": "history", **{k: round(v, 4) for k, v in res["history"].items()}, "unit": "mm (260-D)"},
        {"figure": "executed_vs_command", **{k: round(v, 5) for k, v in res["executed_vs_command"].items()},
         "unit": "m/s (RMS over noisy episodes)"},
    ]
    for row in rows:
        print(json.dumps(row))
    _plots(res, args.out)
    print(json.dumps({"figure": "wall_s", "value": round(time.perf_counter() - t0, 1), "plots": str(args.out)}),
          file=sys.stderr)


if __name__ == "__main__":
    main()
