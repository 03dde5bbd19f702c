"""Policy search benchmarks (issue 9, search half): MORE update time, surrogate quality, and reward vs
evaluations of MORE and CMA-ES on standard test functions, same budget, same seeds, same start.

    python tools/bench/policy_search.py                                  # everything, default sizes
    python tools/bench/policy_search.py --only update_time --update-dim 30
    python tools/bench/policy_search.py --only curves --functions rosenbrock --dims 10 30 --seeds 0 1 2
    python tools/bench/policy_search.py --import mypkg.page_objective --functions page_flip --dims 30

Figures (one JSON line per measurement, DESIGN §8; never asserts):
* ``more_update_ms``: wall time of one MORE update (surrogate fit + dual + closed-form update) at
  ``--update-dim`` (30 = the DMP weights), median and p95 over a run's updates, per pool size, and its
  process (CPU) time, which a loaded shared machine inflates less; the reference measured in the same
  run is pycma's ``tell`` at the same dimension (and the ratio). Goal: <= 50 ms.
* ``more_surrogate_r2``: held-out R² (on fresh samples of the current distribution) of the surrogate
  variants, all fitted to the same pools along a MORE run: full quadratic with leave-one-out ridge
  (the default), diagonal curvature, a fixed ridge, and the linear model, for pools of 40 and 100.
* ``reward_vs_evaluations``: one line per (function, dim, algorithm, seed): the cost (= -reward,
  lower is better) of the distribution mean and the mean cost of the last 40 evaluations, at the end
  and along the way (``curve``: [evaluations, last-40 mean cost, cost at the mean]).
* ``reward_vs_evaluations_summary``: per (function, dim, algorithm) the median over seeds of the
  final cost at the mean, with CMA-ES measured in the same run as the reference and the ratio.

Objectives are pluggable: :func:`register_objective` adds a factory ``(dim, seed) -> Objective``
(e.g. the page task: a batch of DMP weight vectors -> rollout rewards); ``--import MODULE`` imports a
module that registers more before the run. An objective with ``cheap_mean=False`` is not evaluated
at the distribution mean (a page rollout costs as much as a sample; its curve uses the batch means).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from tactrl.search import CMAES, MORE
from tactrl.search._surrogate import fit_whitened, normalise_rewards  # the bench measures the room's own fit


@dataclass
class Objective:
    """A black-box objective: ``reward(x [n, D]) -> [n]`` (higher is better) and its start."""

    name: str
    dim: int
    reward: Callable[[np.ndarray], np.ndarray]
    x0: np.ndarray
    cov0: np.ndarray
    cheap_mean: bool = True  # evaluating the distribution mean is free (test functions) or not (rollouts)
    close: Callable[[], None] = field(default=lambda: None)


OBJECTIVES: dict[str, Callable[[int, int], Objective]] = {}


def register_objective(name: str) -> Callable[[Callable[[int, int], Objective]], Callable[[int, int], Objective]]:
    """Decorator: register a factory ``(dim, seed) -> Objective`` under ``name``."""

    def deco(factory: Callable[[int, int], Objective]) -> Callable[[int, int], Objective]:
        OBJECTIVES[name] = factory
        return factory

    return deco


def _rotation(dim: int, seed: int = 12345) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(dim, dim)))
    return q * np.sign(np.diag(r))


@register_objective("sphere")
def sphere(dim: int, seed: int) -> Objective:
    """f = Σ x², start 2·1, σ₀ = 1."""
    return Objective("sphere", dim, lambda x: -np.sum(x * x, axis=1), np.full(dim, 2.0), np.eye(dim))


@register_objective("ellipsoid")
def ellipsoid(dim: int, seed: int) -> Objective:
    """Rotated ellipsoid, condition 1e4: f = Σ 10^(4(i-1)/(D-1)) y_i², y = Qx (Q fixed), start 2·1."""
    q = _rotation(dim)
    h = np.logspace(0.0, 4.0, dim) if dim > 1 else np.ones(1)

    def reward(x: np.ndarray) -> np.ndarray:
        y = x @ q.T
        return -np.sum(h * y * y, axis=1)

    return Objective("ellipsoid", dim, reward, np.full(dim, 2.0), np.eye(dim))


@register_objective("rosenbrock")
def rosenbrock(dim: int, seed: int) -> Objective:
    """f = Σ 100 (x_{i+1} − x_i²)² + (1 − x_i)², start 0, σ₀ = 0.5."""

    def reward(x: np.ndarray) -> np.ndarray:
        return -np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)

    return Objective("rosenbrock", dim, reward, np.zeros(dim), 0.25 * np.eye(dim))


@register_objective("rastrigin")
def rastrigin(dim: int, seed: int) -> Objective:
    """f = 10 D + Σ (x² − 10 cos 2πx), start 3·1, σ₀ = 2 (multimodal)."""

    def reward(x: np.ndarray) -> np.ndarray:
        return -(10.0 * dim + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x), axis=1))

    return Objective("rastrigin", dim, reward, np.full(dim, 3.0), 4.0 * np.eye(dim))


# ---- algorithms: same start (x0, cov0), same seed -----------------------------------------------
ALGORITHMS: dict[str, Callable[[Objective, int], Any]] = {
    "more": lambda obj, seed: MORE(obj.x0, obj.cov0, seed=seed),  # §2.5.2: ε 0.1, β 0.075, 40 then 5
    "more_full": lambda obj, seed: MORE(obj.x0, obj.cov0, surrogate="full", seed=seed),
    "more_diagonal": lambda obj, seed: MORE(obj.x0, obj.cov0, surrogate="diagonal", seed=seed),
    "more_pool100": lambda obj, seed: MORE(obj.x0, obj.cov0, pool_size=100, seed=seed),
    "more_constrain": lambda obj, seed: MORE(obj.x0, obj.cov0, curvature="constrain", seed=seed),
    "more_rank": lambda obj, seed: MORE(obj.x0, obj.cov0, reward_transform="rank", seed=seed),
    "more_isotropic": lambda obj, seed: MORE(obj.x0, obj.cov0, surrogate="isotropic", seed=seed),
    "cmaes": lambda obj, seed: CMAES(obj.x0, obj.cov0, seed=seed),
}


def emit(row: dict[str, Any]) -> dict[str, Any]:
    print(json.dumps(row), flush=True)
    return row


def run_search(search: Any, obj: Objective, budget: int, points: int = 20) -> dict[str, Any]:
    """Ask/tell until ``budget`` evaluations; the learning curve at ~``points`` evenly spaced counts."""
    marks = set(np.linspace(0, budget, points + 1).astype(int)[1:].tolist())
    recent: list[float] = []
    curve = []
    t0 = time.perf_counter()
    next_mark = min(marks)
    while search.n_told < budget:
        x = search.ask()
        x = x[: budget - search.n_told]
        r = obj.reward(x)
        search.tell(x, r)
        recent = (recent + (-r).tolist())[-40:]
        if search.n_told >= next_mark:
            at_mean = float(-obj.reward(search.mean[None])[0]) if obj.cheap_mean else math.nan
            curve.append([search.n_told, float(np.mean(recent)), at_mean])
            later = [m for m in marks if m > search.n_told]
            next_mark = min(later) if later else budget + 1
    wall = time.perf_counter() - t0
    final_mean = float(-obj.reward(search.mean[None])[0]) if obj.cheap_mean else math.nan
    return {"final_cost_at_mean": final_mean, "final_cost_last40": float(np.mean(recent)), "curve": curve,
            "wall_s": round(wall, 3), "updates": search.n_updates}


def bench_curves(functions: list[str], dims: list[int], seeds: list[int], algorithms: list[str],
                 budget_per_dim: int, plot_dir: Path | None) -> list[dict[str, Any]]:
    rows = []
    bar = tqdm(total=len(functions) * len(dims) * len(seeds) * len(algorithms), desc="searches", unit="run",
               leave=False)
    for fname in functions:
        for dim in dims:
            budget = budget_per_dim * dim
            finals: dict[str, list[float]] = {a: [] for a in algorithms}
            curves: dict[str, list[list[list[float]]]] = {a: [] for a in algorithms}
            for seed in seeds:
                for alg in algorithms:
                    obj = OBJECTIVES[fname](dim, seed)
                    try:
                        res = run_search(ALGORITHMS[alg](obj, seed), obj, budget)
                    finally:
                        obj.close()
                        bar.update(1)
                    finals[alg].append(res["final_cost_at_mean"] if obj.cheap_mean else res["final_cost_last40"])
                    curves[alg].append(res["curve"])
                    rows.append(emit({"figure": "reward_vs_evaluations", "function": fname, "dim": dim,
                                      "algorithm": alg, "seed": seed, "budget": budget,
                                      "unit": "cost (= -reward, lower is better)", **res}))
            ref = float(np.median(finals["cmaes"])) if "cmaes" in finals else math.nan
            for alg in algorithms:
                med = float(np.median(finals[alg]))
                rows.append(emit({"figure": "reward_vs_evaluations_summary", "function": fname, "dim": dim,
                                  "algorithm": alg, "budget": budget, "seeds": seeds,
                                  "median_final_cost": med, "finals": finals[alg],
                                  "unit": "cost at the distribution mean (lower is better)",
                                  "reference": "cmaes", "reference_value": ref,
                                  "ratio_to_reference": med / ref if ref and ref > 0 else math.nan}))
            if plot_dir is not None:
                _plot(plot_dir / f"{fname}_{dim}d.png", f"{fname} {dim}-D", curves)
    bar.close()
    return rows


def _plot(path: Path, title: str, curves: dict[str, list[list[list[float]]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    for alg, runs in curves.items():
        for i, c in enumerate(runs):
            c = np.asarray(c)
            col = 2 if np.all(np.isfinite(c[:, 2])) else 1
            ax.semilogy(c[:, 0], np.maximum(c[:, col], 1e-300), color=f"C{list(curves).index(alg)}", alpha=0.7,
                        label=alg if i == 0 else None)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("cost at the mean (log)")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bench_update_time(dim: int, updates: int, pools: list[int], seed: int = 0) -> list[dict[str, Any]]:
    """MORE update time at ``dim`` on the rotated ellipsoid, pycma's tell as the reference."""
    rows = []
    obj = OBJECTIVES["ellipsoid"](dim, seed)
    cma = CMAES(obj.x0, obj.cov0, seed=seed)
    cma_ms = []
    for _ in range(updates):
        x = cma.ask()
        t = time.perf_counter()
        cma.tell(x, obj.reward(x))
        cma_ms.append(1e3 * (time.perf_counter() - t))
    ref = float(np.median(cma_ms))
    for pool in pools:
        search = MORE(obj.x0, obj.cov0, initial_pool=min(40, pool), pool_size=pool, seed=seed)
        cpu_ms = []  # process time: what the update costs without the other jobs on a shared machine
        while search.n_updates < updates:
            x = search.ask()
            r = obj.reward(x)
            t = time.process_time()
            if search.tell(x, r) is not None:
                cpu_ms.append(1e3 * (time.process_time() - t))
        h = search.history
        ms = np.array([r["update_ms"] for r in h])
        rows.append(emit({
            "figure": "more_update_ms", "dim": dim, "pool": pool, "updates": len(h), "unit": "ms",
            "median_ms": round(float(np.median(ms)), 3), "p95_ms": round(float(np.percentile(ms, 95)), 3),
            "max_ms": round(float(ms.max()), 3),
            "median_cpu_ms": round(float(np.median(cpu_ms)), 3), "p95_cpu_ms": round(float(np.percentile(cpu_ms, 95)), 3),
            "median_fit_ms": round(float(np.median([r["fit_ms"] for r in h])), 3),
            "median_dual_ms": round(float(np.median([r["dual_ms"] for r in h])), 3),
            "dual_retries": int(sum(r["attempts"] > 1 for r in h)),
            "dual_solvers": sorted({r["solver"] for r in h}),
            "goal": "<= 50 ms", "reference": "cmaes_tell_ms", "reference_value": round(ref, 3),
            "ratio_to_reference": round(float(np.median(ms)) / ref, 2),
        }))
    return rows


def _linear_fit_r2(z_tr, y_tr, z_te, y_te) -> float:
    phi = np.concatenate([np.ones((len(z_tr), 1)), z_tr], axis=1)
    w, *_ = np.linalg.lstsq(phi, y_tr, rcond=None)
    pred = np.concatenate([np.ones((len(z_te), 1)), z_te], axis=1) @ w
    return float(1 - np.sum((y_te - pred) ** 2) / np.sum((y_te - y_te.mean()) ** 2))


def bench_surrogate(functions: list[str], dim: int, seed: int, updates_at: list[int],
                    pools: list[int], held_out: int = 500) -> list[dict[str, Any]]:
    """Held-out R² of surrogate variants on pools taken along a default MORE run."""
    rows = []
    variants = {"full_loo": dict(model="full", ridge=None), "diagonal_loo": dict(model="diagonal", ridge=None),
                "isotropic_loo": dict(model="isotropic", ridge=None), "auto_loo": dict(model="auto", ridge=None),
                "full_ridge1": dict(model="full", ridge=1.0)}
    for fname in functions:
        obj = OBJECTIVES[fname](dim, seed)
        if not obj.cheap_mean:
            continue
        search = MORE(obj.x0, obj.cov0, seed=seed)
        told_x, told_r = [], []
        rng = np.random.default_rng(seed + 999)
        for target in sorted(updates_at):
            while search.n_updates < target:
                x = search.ask()
                r = obj.reward(x)
                told_x.append(x)
                told_r.append(r)
                search.tell(x, r)
            all_x, all_r = np.concatenate(told_x), np.concatenate(told_r)
            mean, chol = search.mean, np.linalg.cholesky(search.cov)
            z_te = rng.standard_normal((held_out, dim))
            r_te = obj.reward(mean + z_te @ chol.T)
            for pool in pools:
                if pool > len(all_r):
                    continue
                x_tr, r_tr = all_x[-pool:], all_r[-pool:]
                z_tr = np.linalg.solve(chol, (x_tr - mean).T).T
                mu_r, sd_r = r_tr.mean(), r_tr.std()
                y_tr = normalise_rewards(r_tr, "standardize")
                y_te = (r_te - mu_r) / sd_r
                row = {"figure": "more_surrogate_r2", "function": fname, "dim": dim, "pool": int(len(r_tr)),
                       "after_updates": target, "held_out": held_out, "unit": "R² on held-out samples of q",
                       "coefficients_full": 1 + dim + dim * (dim + 1) // 2}
                for name, kw in variants.items():
                    fit = fit_whitened(z_tr, y_tr, **kw)
                    pred = fit(z_te)
                    row[name] = round(float(1 - np.sum((y_te - pred) ** 2) / np.sum((y_te - y_te.mean()) ** 2)), 4)
                    if name == "auto_loo":
                        row["auto_choice"] = fit.model
                    if name == "full_loo":
                        row["full_loo_in_sample_r2"] = round(fit.r2, 4)
                        row["full_loo_loo_r2"] = round(fit.loo_r2, 4)
                row["linear_ls"] = round(_linear_fit_r2(z_tr, y_tr, z_te, y_te), 4)
                row["reference"] = "full_loo"
                rows.append(emit(row))
        obj.close()
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=["update_time", "surrogate", "curves"], nargs="*", default=None)
    ap.add_argument("--import", dest="imports", nargs="*", default=[], help="modules that register objectives")
    ap.add_argument("--functions", nargs="*", default=["sphere", "ellipsoid", "rosenbrock", "rastrigin"])
    ap.add_argument("--dims", type=int, nargs="*", default=[10, 30])
    ap.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--algorithms", nargs="*", default=["more", "cmaes"], choices=sorted(ALGORITHMS))
    ap.add_argument("--budget-per-dim", type=int, default=100, help="evaluations per dimension (same for all)")
    ap.add_argument("--update-dim", type=int, default=30)
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--pools", type=int, nargs="*", default=[40, 100])
    ap.add_argument("--surrogate-dim", type=int, default=30)
    ap.add_argument("--surrogate-at", type=int, nargs="*", default=[1, 50, 200])
    ap.add_argument("--plot-dir", type=Path, default=None, help="save reward-vs-evaluations plots here")
    args = ap.parse_args(argv)
    for module in args.imports:
        importlib.import_module(module)
    unknown = [f for f in args.functions if f not in OBJECTIVES]
    if unknown:
        ap.error(f"--functions: unknown objective(s) {unknown}; registered: {sorted(OBJECTIVES)}")
    only = set(args.only or ["update_time", "surrogate", "curves"])
    rows: list[dict[str, Any]] = []
    if "update_time" in only:
        rows += bench_update_time(args.update_dim, args.updates, args.pools)
    if "surrogate" in only:
        rows += bench_surrogate(args.functions, args.surrogate_dim, args.seeds[0], args.surrogate_at, args.pools)
    if "curves" in only:
        rows += bench_curves(args.functions, args.dims, args.seeds, args.algorithms, args.budget_per_dim,
                             args.plot_dir)
    return rows


if __name__ == "__main__":
    main()
