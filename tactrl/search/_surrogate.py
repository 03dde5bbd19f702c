"""The quadratic reward surrogate of MORE (dissertation §2.4.2, R(θ) ≈ θᵀRθ + θᵀr + r₀ before eq. 2.12).

Symbols: θ a parameter vector (a sample), μ, Σ = LLᵀ the current search distribution q, z = L⁻¹(θ − μ)
the whitened sample, y the normalised reward. In whitened coordinates the surrogate is
``ỹ(z) = zᵀAz + aᵀz + a₀``; in θ coordinates (the paper's) ``R = L⁻ᵀAL⁻¹``, ``r = L⁻ᵀa − 2Rμ``,
``r₀ = μᵀRμ − aᵀL⁻¹μ + a₀``.

The regression (why it looks the way it does):

* **Whitening.** The fit runs in the coordinates of the current distribution, z = L⁻¹(θ − μ), so the
  samples of the current q are N(0, I), the features are of order one whatever the parameters' units,
  and one penalty fits all coordinates. MORE's dual and update then run in the same coordinates
  (q = N(0, I) there), which keeps them well conditioned, and map back by θ = μ + Lz.
* **Ridge with rotation-invariant penalty.**
  ``min ‖y − a₀ − aᵀz − zᵀAz‖² + λ_a‖a‖² + λ_A‖A‖_F²``, intercept free. ‖A‖_F² (not the sum of squared monomial coefficients) is the penalty of an isotropic
  Gaussian prior on the symmetric matrix A: it does not depend on how the whitened axes are rotated.
  It is solved in its dual (kernel) form with the kernel ``ρ zᵀz' + (zᵀz')²`` (ρ = λ_A/λ_a; the
  squared dot product is exactly the inner product of the quadratic monomials under that penalty),
  so the cost is O(n²D + nD²) for n samples, never forming the D(D+1)/2 quadratic features:
  ``β = (K_c + λ_A I)⁻¹ y_c``, ``a = ρ Zᵀβ``, ``A = Zᵀ diag(β) Z``.
* **Underdetermined pools, and the structure of A.** A full quadratic in D = 30 has
  1 + 30 + 465 = 496 coefficients against the §2.5.2 pool of 40 samples. The penalty makes the fit
  well posed; its strength (λ_A on a log grid relative to the kernel's mean eigenvalue, ρ on a short
  grid) is chosen by the exact leave-one-out error of the linear smoother (``e_i / (1 − H_ii)``),
  one n×n eigendecomposition per ρ. Measured (``tools/bench/policy_search.py``, figures
  ``more_surrogate_r2`` and ``reward_vs_evaluations``): at D = 30 with 40 samples a full A shrunk by
  ridge still predicts fresh samples of q worse than their mean (held-out R² < 0) and the search
  drifts (Rosenbrock-30 ends worse than it starts), while the same regression with fewer curvature
  coefficients does not. So the curvature *structure* is chosen too: ``model="auto"`` (the default)
  fits a full A, a diagonal A (D coefficients) and an isotropic A = cI (one coefficient, kernel
  ‖z‖²‖z'‖²/D) and keeps the one with the smallest leave-one-out error. Measured with the §2.5.2
  pool (40): it keeps the isotropic A in ~70 % of updates (rotated ellipsoid, 10-D: 132 isotropic,
  33 full, 28 diagonal of 193; 30-D: 451 / 32 / 110 of 593), and on the same budget and seeds it
  beats the full A on every function and dimension measured (sphere-30: 1e-15 vs 13; Rosenbrock-30: 32 vs 784;
  ellipsoid-10: 3.1 vs 4.7, where CMA-ES reaches 14); with a pool that determines the quadratic
  (n ≥ 1 + D + D(D+1)/2) the full A wins and is exact on a quadratic.
* **Relation to the original paper.** Abdolmaleki et al. (2015) fit the full quadratic after a
  supervised Bayesian dimensionality reduction: θ is projected by random matrices W to a small space,
  each projected quadratic is fitted by Bayesian linear regression, and the models are averaged with
  weights from their marginal likelihoods. That is a low-rank prior on A with an evidence-weighted
  model average; here the priors are Gaussian on A in whitened space (full, diagonal or isotropic),
  with the structure and the scale chosen by leave-one-out error instead of the evidence. Both shrink
  the curvature coefficients that 40 samples cannot determine; the ridge form is deterministic (no
  random projections), exact when the pool determines the quadratic (noise-free recovery with
  ``ridge=0``), and fast enough for the 50 ms update budget (12 n×n eigendecompositions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri

from ._errors import SearchError
from ._threads import single_blas_thread

_STRUCTURES = ("full", "diagonal", "isotropic")
MODELS = (*_STRUCTURES, "auto")
REWARD_TRANSFORMS = ("standardize", "rank")
_RHO_GRID = (1.0, 10.0, 100.0, 1000.0)  # λ_A / λ_a: the linear term is at most as penalised as A
_LAMBDA_GRID_REL = np.logspace(-8.0, 3.0, 34)  # λ_A relative to the centred kernel's mean eigenvalue


@dataclass
class QuadraticFit:
    """A fitted surrogate, in whitened coordinates (``A [D, D]``, ``a [D]``, ``a0``) and its statistics.

    ``r2`` is the in-sample coefficient of determination, ``loo_r2`` the leave-one-out one (the
    honest figure for an underdetermined pool), both of the normalised rewards; ``ridge`` is λ_A,
    ``ridge_ratio`` ρ = λ_A / λ_a; ``n`` the number of samples fitted.
    """

    A: np.ndarray
    a: np.ndarray
    a0: float
    r2: float
    loo_r2: float
    ridge: float
    ridge_ratio: float
    n: int
    model: str

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Surrogate value at whitened points ``z [n, D]`` -> ``[n]``."""
        z = np.atleast_2d(z)
        return np.einsum("ni,ij,nj->n", z, self.A, z) + z @ self.a + self.a0

    def in_parameter_space(self, mean: np.ndarray, chol: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(R [D, D], r [D], r0)`` of ``R(θ) ≈ θᵀRθ + θᵀr + r₀`` for θ = mean + chol @ z (§2.4.2)."""
        linv = np.linalg.inv(chol)
        big_r = linv.T @ self.A @ linv
        big_r = 0.5 * (big_r + big_r.T)
        la = linv.T @ self.a
        r = la - 2.0 * big_r @ mean
        r0 = float(mean @ big_r @ mean - la @ mean + self.a0)
        return big_r, r, r0


def _average_ranks(r: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``r [n]``, ties sharing their average rank (scipy.stats.rankdata's default)."""
    ranks = np.empty(r.size)
    ranks[np.argsort(r, kind="mergesort")] = np.arange(1, r.size + 1)
    _, inverse, counts = np.unique(r, return_inverse=True, return_counts=True)
    return (np.bincount(inverse, weights=ranks) / counts)[inverse]


def normalise_rewards(rewards: np.ndarray, how: str) -> np.ndarray | None:
    """Rewards ``[n]`` -> zero-mean, unit-variance targets ``[n]``; ``None`` when all are equal.

    ``standardize``: (R − mean) / std — keeps the reward's shape, so an update is invariant to its
    affine rescaling. ``rank``: normal scores Φ⁻¹((rank − ½)/n) of the ranks (ties averaged), then
    standardised — invariant to any monotone transform of the reward (as CMA-ES is), so a few rewards
    orders of magnitude below the rest cannot dominate the fit.
    """
    r = np.asarray(rewards, float)
    if how == "standardize":
        y = r - r.mean()
    elif how == "rank":
        y = ndtri((_average_ranks(r) - 0.5) / r.size)
        y = y - y.mean()
    else:
        raise SearchError(f"expected one of {REWARD_TRANSFORMS}, got {how!r}", key="reward_transform")
    std = float(np.sqrt(np.mean(y * y)))
    scale = max(float(np.max(np.abs(r))), 1.0) if how == "standardize" else 1.0
    if std <= 1e-12 * scale:
        return None
    return y / std


def _kernels(z: np.ndarray, model: str) -> tuple[np.ndarray, np.ndarray]:
    """(linear kernel, curvature kernel) ``[n, n]``: the inner products of the features under the penalty."""
    gram = z @ z.T
    if model == "full":
        return gram, gram * gram  # (zᵀz')²: inner product of the quadratic monomials under ‖A‖_F
    if model == "diagonal":
        z2 = z * z
        return gram, z2 @ z2.T
    sq = np.sum(z * z, axis=1)  # isotropic A = cI: feature ‖z‖²/√D, ‖A‖_F² = D c²
    return gram, np.outer(sq, sq) / z.shape[1]


def _curvature(z: np.ndarray, beta: np.ndarray, model: str) -> np.ndarray:
    """A ``[D, D]`` from the dual coefficients β ``[n]``: Σ_i β_i ∂⟨φ(z_i), ·⟩ for each structure."""
    if model == "full":
        big_a = (z.T * beta) @ z
        return 0.5 * (big_a + big_a.T)
    if model == "diagonal":
        return np.diag((z * z).T @ beta)
    return np.eye(z.shape[1]) * float(np.sum(z * z, axis=1) @ beta) / z.shape[1]


def _centre(k: np.ndarray) -> np.ndarray:
    kc = k - k.mean(axis=0, keepdims=True)
    return kc - kc.mean(axis=1, keepdims=True)


def _fit_structure(z: np.ndarray, y: np.ndarray, model: str, ridge: float | None) -> tuple[float, QuadraticFit]:
    n, _ = z.shape
    yc = y - y.mean()
    syy = float(yc @ yc)
    k_lin, k_quad = _kernels(z, model)
    best = None
    rhos = _RHO_GRID if ridge is None else (1.0,)
    for rho in rhos:
        kc = _centre(rho * k_lin + k_quad)
        s, u = np.linalg.eigh(0.5 * (kc + kc.T))
        s = np.clip(s, 0.0, None)
        uy = u.T @ yc
        u2 = u * u
        mean_s = max(float(s.sum()) / n, np.finfo(float).tiny)
        lams = _LAMBDA_GRID_REL * mean_s if ridge is None else np.array([float(ridge)])
        if np.all(lams > 0):
            shrink = s[None, :] / (s[None, :] + lams[:, None])  # [L, n]
            inv = 1.0 / (s[None, :] + lams[:, None])
        else:  # ridge=0: pseudo-inverse, the minimum-norm least-squares solution
            keep = s > 1e-10 * max(float(s.max()), 1e-300)
            shrink = keep[None, :].astype(float)
            inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)[None, :]
        resid = yc[None, :] - (shrink * uy[None, :]) @ u.T  # [L, n]
        lev = 1.0 / n + shrink @ u2.T  # hat-matrix diagonal H_ii, intercept included
        loo = resid / np.clip(1.0 - lev, 1e-12, None)
        loo_mse = np.mean(loo * loo, axis=1)
        i = int(np.argmin(loo_mse))
        if best is None or loo_mse[i] < best[0]:
            best = (float(loo_mse[i]), rho, float(lams[i]), u @ (inv[i] * uy), float(resid[i] @ resid[i]))
    loo_mse, rho, lam, beta, rss = best
    a = rho * (z.T @ beta)
    big_a = _curvature(z, beta, model)
    fitted_wo_const = np.einsum("ni,ij,nj->n", z, big_a, z) + z @ a
    a0 = float(np.mean(y - fitted_wo_const))
    r2 = 1.0 - rss / syy if syy > 0 else float("nan")
    loo_r2 = 1.0 - n * loo_mse / syy if syy > 0 else float("nan")
    return loo_mse, QuadraticFit(A=big_a, a=a, a0=a0, r2=float(r2), loo_r2=float(loo_r2), ridge=lam,
                                 ridge_ratio=rho, n=n, model=model)


@single_blas_thread
def fit_whitened(z: np.ndarray, y: np.ndarray, *, model: str = "auto", ridge: float | None = None) -> QuadraticFit:
    """Fit ``y ≈ zᵀAz + aᵀz + a₀`` to whitened samples ``z [n, D]`` and targets ``y [n]``.

    ``model``: ``full`` A, ``diagonal`` A, ``isotropic`` A = cI, or ``auto`` (the structure with the
    smallest leave-one-out error). ``ridge=None`` chooses (λ_A, ρ) by leave-one-out error; a float
    fixes λ_A = λ_a = ridge (``0``: minimum-norm least squares, exact when the samples determine the
    quadratic).
    """
    if model not in MODELS:
        raise SearchError(f"expected one of {MODELS}, got {model!r}", key="surrogate")
    z = np.asarray(z, float)
    y = np.asarray(y, float)
    structures = _STRUCTURES if model == "auto" else (model,)
    fits = [_fit_structure(z, y, m, ridge) for m in structures]
    return min(fits, key=lambda f: f[0])[1]


@single_blas_thread
def fit_quadratic(samples: np.ndarray, rewards: np.ndarray, mean: np.ndarray, cov: np.ndarray, *,
                  model: str = "auto", ridge: float | None = None) -> QuadraticFit:
    """Fit the surrogate to ``samples [n, D]`` and raw ``rewards [n]`` in the coordinates of N(mean, cov).

    The rewards are used as given (no normalisation); the fit is in whitened coordinates, see
    :meth:`QuadraticFit.in_parameter_space` for the paper's (R, r, r₀).
    """
    chol = np.linalg.cholesky(np.asarray(cov, float))
    z = np.linalg.solve(chol, (np.asarray(samples, float) - np.asarray(mean, float)).T).T
    return fit_whitened(z, np.asarray(rewards, float), model=model, ridge=ridge)
