"""Gaussian search distributions: input conversion and checks, closed-form KL and entropy.

Symbols (dissertation §2.4.2): ``mean`` = μ (the current q's mean, b in Abdolmaleki et al. 2015),
``cov`` = Σ (Q there), ``D`` the parameter dimension. Entropies in nats.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._errors import SearchError

_SYMMETRY_RTOL = 1e-8  # |Σ - Σᵀ| <= rtol * max|Σ|: round-off from a user's own products passes, a typo does not


def as_float64(x: Any, key: str) -> np.ndarray:
    """A float64 numpy copy of ``x`` (numpy array, torch tensor, list or scalar)."""
    if hasattr(x, "detach") and hasattr(x, "cpu"):  # torch.Tensor without importing torch here
        x = x.detach().cpu().numpy()
    try:
        arr = np.array(x, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise SearchError(f"expected an array of real numbers, got {type(x).__name__} ({exc})", key=key) from None
    return arr


def check_mean_cov(mean: Any, cov: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked float64 ``(mean [D], cov [D, D], chol [D, D])`` with ``cov = chol @ chol.T``.

    Raises :class:`SearchError` naming ``mean`` or ``cov`` when a shape disagrees, an entry is not
    finite, the covariance is not symmetric or not positive definite.
    """
    mu = as_float64(mean, "mean")
    if mu.ndim != 1 or mu.size == 0:
        raise SearchError(f"expected a vector [D] with D >= 1, got shape {list(mu.shape)}", key="mean")
    bad = np.flatnonzero(~np.isfinite(mu))
    if bad.size:
        raise SearchError(f"entry {int(bad[0])} is not finite ({mu[bad[0]]})", key="mean")
    sigma = as_float64(cov, "cov")
    d = mu.size
    if sigma.shape != (d, d):
        raise SearchError(f"expected shape [{d}, {d}] to match mean [{d}], got {list(sigma.shape)}", key="cov")
    bad_rc = np.argwhere(~np.isfinite(sigma))
    if bad_rc.size:
        i, j = (int(v) for v in bad_rc[0])
        raise SearchError(f"entry [{i}, {j}] is not finite ({sigma[i, j]})", key="cov")
    asym = np.abs(sigma - sigma.T)
    scale = max(float(np.abs(sigma).max()), np.finfo(float).tiny)
    if asym.max() > _SYMMETRY_RTOL * scale:
        i, j = (int(v) for v in np.unravel_index(np.argmax(asym), asym.shape))
        raise SearchError(f"not symmetric: cov[{i}, {j}] = {sigma[i, j]!r} but cov[{j}, {i}] = {sigma[j, i]!r}",
                          key="cov")
    sigma = 0.5 * (sigma + sigma.T)
    try:
        chol = np.linalg.cholesky(sigma)
    except np.linalg.LinAlgError:
        w = np.linalg.eigvalsh(sigma)
        raise SearchError(f"not positive definite: smallest eigenvalue {w[0]:.3g} (largest {w[-1]:.3g})",
                          key="cov") from None
    if not np.all(np.diag(chol) > 0) or not np.all(np.isfinite(chol)):
        raise SearchError("not positive definite (Cholesky factor has a zero pivot)", key="cov")
    return mu, sigma, chol


def gaussian_kl(mean_p: Any, cov_p: Any, mean_q: Any, cov_q: Any) -> float:
    """KL(N(mean_p, cov_p) || N(mean_q, cov_q)) in nats, closed form (eq. 2.8's left side for π = p).

    ``½ [tr(Σ_q⁻¹ Σ_p) + (μ_q − μ_p)ᵀ Σ_q⁻¹ (μ_q − μ_p) − D + ln|Σ_q| − ln|Σ_p|]``.
    """
    mp, sp = np.asarray(mean_p, float), np.asarray(cov_p, float)
    mq, sq = np.asarray(mean_q, float), np.asarray(cov_q, float)
    lq = np.linalg.cholesky(sq)
    lp = np.linalg.cholesky(sp)
    m = np.linalg.solve(lq, mq - mp)
    t = np.linalg.solve(lq, lp)  # Lq⁻¹ Lp: tr(Σq⁻¹ Σp) = ‖Lq⁻¹ Lp‖_F²
    logdet_q = 2.0 * np.log(np.diag(lq)).sum()
    logdet_p = 2.0 * np.log(np.diag(lp)).sum()
    return float(0.5 * (np.sum(t * t) + m @ m - mp.size + logdet_q - logdet_p))


def gaussian_entropy(cov: Any) -> float:
    """Differential entropy ``½ ln|2πe Σ|`` (nats) of a Gaussian with covariance ``cov [D, D]``."""
    s = np.asarray(cov, float)
    sign, logdet = np.linalg.slogdet(s)
    if sign <= 0:
        raise SearchError("covariance is not positive definite", key="cov")
    return float(0.5 * (s.shape[0] * np.log(2.0 * np.pi * np.e) + logdet))


def lower_cholesky_of_factor(factor: np.ndarray) -> np.ndarray | None:
    """The lower Cholesky factor L of ``factor @ factor.T`` (by QR of ``factor.T``, never forming the
    product), or ``None`` if it is singular in float64."""
    r = np.linalg.qr(factor.T, mode="r")
    diag = np.diag(r)
    sign = np.where(diag < 0, -1.0, 1.0)
    chol = (r * sign[:, None]).T
    if not np.all(np.isfinite(chol)) or not np.all(np.abs(diag) > 0):
        return None
    return chol


def entropy_of_chol(chol: np.ndarray) -> float:
    """``½ ln|2πe Σ|`` (nats) for Σ = LLᵀ given its lower Cholesky factor L ``[D, D]``."""
    return float(0.5 * chol.shape[0] * np.log(2.0 * np.pi * np.e) + np.log(np.diag(chol)).sum())


def check_chol(chol: Any, dim: int, key: str = "chol") -> np.ndarray:
    """A checked lower-triangular Cholesky factor ``[D, D]`` with a positive, finite diagonal."""
    c = as_float64(chol, key)
    if c.shape != (dim, dim):
        raise SearchError(f"expected shape [{dim}, {dim}], got {list(c.shape)}", key=key)
    if not np.all(np.isfinite(c)) or np.any(np.triu(c, 1) != 0) or not np.all(np.diag(c) > 0):
        raise SearchError("expected a finite lower-triangular factor with a positive diagonal", key=key)
    return c
