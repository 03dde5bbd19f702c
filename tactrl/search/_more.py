"""MORE: Model-based Relative Entropy stochastic search (dissertation §2.4.2, eq. 2.7–2.14, §2.5.2).

Symbols (paper -> code): θ -> a row of ``samples``; q = N(μ, Σ) -> (``mean``, ``cov``) before an update,
π -> after; R_θ -> ``rewards``; ε -> ``epsilon`` (eq. 2.8); β -> ``beta`` (eq. 2.9, see below); η, ω
(the dissertation's γ) -> ``eta``, ``omega`` (eq. 2.11); R, r, r₀ -> the quadratic surrogate
(``_surrogate``); F, f -> eq. 2.13–2.14 (``_dual``).

**What β bounds.** Eq. 2.9 as printed (−∫π log π ≤ β) bounds the entropy from *above*, which would
force the distribution to shrink at once and is not MORE's constraint. MORE bounds the entropy from
below, H(π) ≥ β_abs, with β_abs either the γ-schedule γ(H(q) − H₀) + H₀ of Abdolmaleki et al. (which
needs a minimum entropy H₀ in the parameters' own units) or a fixed loss per update. Here
``beta`` is the **entropy loss per update in nats**: H(π) ≥ H(q) − β. Reasons: (i) an entropy
*difference* does not depend on the parameters' units or scale (an absolute entropy of 30 DMP weights
does), so β = 0.075 means the same thing for any task; (ii) with ε = 0.1 it keeps the covariance
shrinking by at most a factor e^(−2β/D) in determinant-root per update, the "risk-averse" behaviour
the dissertation describes in §2.5.3; (iii) it needs no extra constant. β = 0.075 of §2.5.2 then lets
an update lose at most 0.075 nats (in 30-D, 0.25 % of each standard deviation on average).

**Pool and schedule (§2.5.2).** MORE keeps its own sample pool: the first update happens once
``initial_pool`` (40) samples have been told, each later one once ``samples_per_update`` (5) new
samples have been told; the pool keeps the ``pool_size`` (40) most recent samples (first in, first
out), so each update reuses 35 samples drawn from earlier distributions, without importance weights
(the surrogate is fitted in the current distribution's coordinates; old samples only inform the
regression). ``ask()`` with no count returns as many samples as the next update waits for; a caller
that wants to drive the schedule itself reads ``pool`` and calls :meth:`MORE.update`.

**Reward normalisation.** The pool's rewards are standardised (or rank-transformed) before every fit,
so η, ω are in units of the normalised reward and the update is invariant to an affine rescaling of the
rewards (which here range over orders of magnitude).

**Curvature.** ``curvature="project"`` (default) clips the fitted curvature's positive eigenvalues to
zero (R negative semi-definite in whitened space, so F is positive definite for every η > 0; a
direction the surrogate calls convex gets a plain gradient step, no variance blow-up from spurious
curvature of an underdetermined fit); ``"constrain"`` keeps them and restricts η > 2λ_max (the
dissertation's "η needs to be restricted such that F is positive definite").
"""

from __future__ import annotations

import copy
import logging
import math
import time
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from . import _validate as check
from ._base import SearchBase
from ._dual import solve_dual, update as closed_form_update
from ._errors import SearchError
from ._gaussian import check_chol, check_mean_cov, entropy_of_chol, lower_cholesky_of_factor
from ._threads import single_blas_thread
from ._surrogate import MODELS, REWARD_TRANSFORMS, fit_whitened, normalise_rewards

log = logging.getLogger("tactrl.search")

CURVATURE = ("project", "constrain")



def more_config(*, dim: int, epsilon: Any = 0.1, beta: Any = 0.075, initial_pool: Any = 40,
                samples_per_update: Any = 5, pool_size: Any = 40, surrogate: Any = "auto", ridge: Any = None,
                reward_transform: Any = "standardize", curvature: Any = "project",
                seed: Any = None) -> dict[str, Any]:
    """The checked ``config`` mapping of a :class:`MORE` (each failure names its key)."""
    cfg = {
        "algorithm": "MORE",
        "dim": check.integer(dim, "dim", low=1),
        "epsilon": check.real(epsilon, "epsilon", low=0.0, low_open=True),
        "beta": check.real(beta, "beta", low=0.0),
        "initial_pool": check.integer(initial_pool, "initial_pool", low=2),
        "samples_per_update": check.integer(samples_per_update, "samples_per_update", low=1),
        "pool_size": check.integer(pool_size, "pool_size", low=2),
        "surrogate": check.choice(surrogate, "surrogate", MODELS),
        "ridge": None if ridge is None else check.real(ridge, "ridge", low=0.0),
        "reward_transform": check.choice(reward_transform, "reward_transform", REWARD_TRANSFORMS),
        "curvature": check.choice(curvature, "curvature", CURVATURE),
        "seed": check.seed(seed),
    }
    if cfg["pool_size"] < cfg["initial_pool"]:
        raise SearchError(f"expected >= initial_pool ({cfg['initial_pool']}), got {cfg['pool_size']}",
                          key="pool_size")
    return cfg


class MORE(SearchBase):
    """Gaussian search distribution N(mean, cov) refined by MORE, ask/tell, maximising reward.

    Args:
        mean: initial mean μ ``[D]`` (numpy array, torch tensor or list; float64 inside).
        cov: initial covariance Σ ``[D, D]``, symmetric positive definite.
        epsilon: KL bound ε per update, nats (§2.5.2: 0.1).
        beta: entropy-loss bound β per update, nats: H(π) ≥ H(q) − β (§2.5.2: 0.075).
        initial_pool: samples told before the first update (§2.5.2: 40).
        samples_per_update: new samples per later update (§2.5.2: 5).
        pool_size: most recent samples kept for the surrogate fit (the §2.5.2 buffer: 40).
        surrogate: curvature structure, ``"auto"`` (chosen per update by leave-one-out error among
            ``"full"``, ``"diagonal"``, ``"isotropic"``) or one of those (``_surrogate``).
        ridge: ``None`` chooses the penalty by leave-one-out error; a float fixes it (``_surrogate``).
        reward_transform: ``"standardize"`` or ``"rank"`` (``_surrogate.normalise_rewards``).
        curvature: ``"project"`` or ``"constrain"`` (module docstring).
        seed: seed of the sampler (``None``: drawn from OS entropy, kept in the checkpoint as
            ``seed_used``; a search made with ``seed=None`` resumes any checkpoint's random state).

    ``tell`` returns the update record when it triggered an update (else ``None``); the same record
    is ``last_update`` and the last entry of ``history``. Its keys: ``update``, ``evaluations``,
    ``pool``, ``kl``, ``entropy_change``, ``entropy``, ``eta``, ``omega``, ``r2``, ``loo_r2`` (of the
    normalised pool rewards), ``ridge``, ``ridge_ratio``, ``surrogate`` (the structure fitted),
    ``curvature_max``, ``positive_curvatures`` (before projection), ``solver``, ``attempts``,
    ``reward_mean``, ``reward_std``, ``reward_max`` (raw rewards of the pool), ``update_ms`` (of which
    ``fit_ms`` the surrogate, ``dual_ms`` the dual), ``skipped`` (a reason, or ``None``).
    """

    def __init__(self, mean: Any, cov: Any, epsilon: float = 0.1, beta: float = 0.075, *,
                 initial_pool: int = 40, samples_per_update: int = 5, pool_size: int = 40,
                 surrogate: str = "auto", ridge: float | None = None, reward_transform: str = "standardize",
                 curvature: str = "project", seed: int | None = None) -> None:
        mu, sigma, chol = check_mean_cov(mean, cov)
        self._config = more_config(dim=mu.size, epsilon=epsilon, beta=beta, initial_pool=initial_pool,
                                   samples_per_update=samples_per_update, pool_size=pool_size,
                                   surrogate=surrogate, ridge=ridge, reward_transform=reward_transform,
                                   curvature=curvature, seed=seed)
        self._initial_mean, self._initial_cov = mu.copy(), sigma.copy()
        self._mean = mu
        self._set_chol(chol)
        self._seed = check.draw_seed(self._config["seed"])
        self._rng = np.random.Generator(np.random.PCG64(self._seed))
        d = mu.size
        self._pool_x = np.empty((0, d))
        self._pool_r = np.empty(0)
        self._pending = 0  # samples told since the last update (or since the start)
        self._told = 0
        self._updates = 0
        self._history: list[dict[str, Any]] = []

    def _set_chol(self, chol: np.ndarray) -> None:
        """The state is (μ, L); Σ = LLᵀ is derived, so samples and resumes depend on L alone. L is kept
        C-contiguous whatever its source (the QR update yields a Fortran-ordered transpose, a checkpoint's
        copy is C-ordered): numpy's BLAS sums ``L @ x`` in a layout-dependent order, so a resumed search
        would otherwise drift from an uninterrupted one by an ulp per update, amplified by later ones."""
        self._chol = np.ascontiguousarray(chol)
        cov = self._chol @ self._chol.T
        self._cov = 0.5 * (cov + cov.T)

    # ---- distribution -------------------------------------------------------------------------
    @property
    def mean(self) -> np.ndarray:
        """Current mean μ ``[D]`` (a copy)."""
        return self._mean.copy()

    @property
    def cov(self) -> np.ndarray:
        """Current covariance Σ ``[D, D]`` (a copy)."""
        return self._cov.copy()

    @property
    def pool(self) -> tuple[np.ndarray, np.ndarray]:
        """The sample pool ``(samples [n, D], rewards [n])``, oldest first (copies)."""
        return self._pool_x.copy(), self._pool_r.copy()

    def samples_until_update(self) -> int:
        """How many more samples the next update waits for under the §2.5.2 schedule."""
        if not self._history:
            return max(self._config["initial_pool"] - self._told, 1)
        return max(self._config["samples_per_update"] - self._pending, 1)

    # ---- ask / tell ---------------------------------------------------------------------------
    def ask(self, n: int | None = None) -> np.ndarray:
        """``n`` samples θ ~ N(μ, Σ) as float64 ``[n, D]`` (``None``: :meth:`samples_until_update`)."""
        n = self.samples_until_update() if n is None else check.integer(n, "n", low=1)
        eps = self._rng.standard_normal((n, self.dim))
        return self._mean[None, :] + eps @ self._chol.T

    def tell(self, samples: Any, rewards: Any) -> dict[str, Any] | None:
        """Add evaluated ``samples [n, D]`` with their ``rewards [n]`` (higher is better) to the pool;
        update the distribution when the schedule says so and return that update's record."""
        x, r = check.batch(samples, rewards, self.dim)
        self._pool_x = np.concatenate([self._pool_x, x])[-self._config["pool_size"]:]
        self._pool_r = np.concatenate([self._pool_r, r])[-self._config["pool_size"]:]
        self._told += x.shape[0]
        self._pending += x.shape[0]
        first = not self._history
        due = (self._told >= self._config["initial_pool"]) if first else \
            (self._pending >= self._config["samples_per_update"])
        return self.update() if due else None

    # ---- the update ---------------------------------------------------------------------------
    @single_blas_thread
    def update(self) -> dict[str, Any]:
        """One MORE update on the current pool (the schedule calls it from :meth:`tell`)."""
        t0 = time.perf_counter()
        cfg = self._config
        x, r_raw = self._pool_x, self._pool_r
        n = x.shape[0]
        rec: dict[str, Any] = {
            "update": self._updates + 1, "evaluations": self._told, "pool": n,
            "kl": 0.0, "entropy_change": 0.0, "entropy": entropy_of_chol(self._chol),
            "eta": math.nan, "omega": math.nan, "r2": math.nan, "loo_r2": math.nan,
            "ridge": math.nan, "ridge_ratio": math.nan, "surrogate": None,
            "curvature_max": math.nan, "positive_curvatures": 0,
            "solver": "none", "attempts": 0,
            "reward_mean": float(r_raw.mean()) if n else math.nan,
            "reward_std": float(r_raw.std()) if n else math.nan,
            "reward_max": float(r_raw.max()) if n else math.nan,
            "update_ms": math.nan, "fit_ms": math.nan, "dual_ms": math.nan, "skipped": None,
        }
        self._pending = 0
        y = normalise_rewards(r_raw, cfg["reward_transform"]) if n >= 2 else None
        if y is None:
            rec["skipped"] = "fewer than two samples" if n < 2 else "all rewards in the pool are equal"
            return self._finish(rec, t0)
        z = np.linalg.solve(self._chol, (x - self._mean).T).T  # whitened samples [n, D]
        t_fit = time.perf_counter()
        fit = fit_whitened(z, y, model=cfg["surrogate"], ridge=cfg["ridge"])
        rec["fit_ms"] = 1e3 * (time.perf_counter() - t_fit)
        rec.update(r2=fit.r2, loo_r2=fit.loo_r2, ridge=fit.ridge, ridge_ratio=fit.ridge_ratio, surrogate=fit.model)
        lam, v = np.linalg.eigh(fit.A)
        rec["curvature_max"] = float(lam[-1])
        rec["positive_curvatures"] = int(np.sum(lam > 0))
        if cfg["curvature"] == "project":
            lam = np.minimum(lam, 0.0)
        at = v.T @ fit.a
        t_dual = time.perf_counter()
        sol = solve_dual(at, lam, cfg["epsilon"], cfg["beta"])
        rec["dual_ms"] = 1e3 * (time.perf_counter() - t_dual)
        rec.update(solver=sol.solver, attempts=sol.attempts)
        for line in sol.log:
            log.info("MORE update %d: dual %s", rec["update"], line)
        if sol.solver == "failed":
            rec["skipped"] = "dual failed: " + "; ".join(sol.log)
            warnings.warn(f"MORE update {rec['update']}: the dual could not be solved; the distribution is"
                          f" kept ({'; '.join(sol.log)})", RuntimeWarning, stacklevel=3)
            return self._finish(rec, t0)
        m_w, factor_w = closed_form_update(sol.eta, sol.omega, at, lam, v)
        new_chol = lower_cholesky_of_factor(self._chol @ factor_w)
        if new_chol is None:
            rec["skipped"] = "updated covariance lost positive definiteness in float64"
            warnings.warn(f"MORE update {rec['update']}: {rec['skipped']}; the distribution is kept",
                          RuntimeWarning, stacklevel=3)
            return self._finish(rec, t0)
        self._mean = self._mean + self._chol @ m_w
        self._set_chol(new_chol)
        rec.update(kl=sol.kl, entropy_change=sol.entropy_change, entropy=entropy_of_chol(new_chol),
                   eta=sol.eta, omega=sol.omega)
        return self._finish(rec, t0)

    def _finish(self, rec: dict[str, Any], t0: float) -> dict[str, Any]:
        self._updates += 1
        rec["update_ms"] = 1e3 * (time.perf_counter() - t0)
        self._history.append(rec)
        return dict(rec)

    # ---- checkpoints --------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly: plain Python and numpy arrays (``pickle`` it, or
        ``torch.save`` it and load with ``torch.load(..., weights_only=False)``)."""
        return {
            **self._state_header(),
            "mean": self._mean.copy(), "cov": self._cov.copy(), "chol": self._chol.copy(),
            "pool_samples": self._pool_x.copy(), "pool_rewards": self._pool_r.copy(), "pending": self._pending,
            "rng": copy.deepcopy(self._rng.bit_generator.state),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict`; fails naming the key when the checkpoint's config (or initial
        distribution) differs from this search's, leaving this search unchanged."""
        self._check_state(state)
        mean = np.array(state["mean"], dtype=float)
        if mean.shape != (self.dim,) or not np.all(np.isfinite(mean)):
            raise SearchError(f"expected a finite vector [{self.dim}], got shape {list(mean.shape)}", key="mean")
        chol = check_chol(state["chol"], self.dim)
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = copy.deepcopy(state["rng"])
        pool_x = np.array(state["pool_samples"], dtype=float).reshape(-1, self.dim)
        pool_r = np.array(state["pool_rewards"], dtype=float).reshape(-1)
        self._mean = mean
        self._set_chol(chol)
        self._rng = rng
        self._pool_x, self._pool_r = pool_x, pool_r
        self._pending = int(state["pending"])
        self._load_header(state)
