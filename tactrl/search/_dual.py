"""MORE's dual over (η, ω) and its closed-form update (dissertation eq. 2.7–2.14; Abdolmaleki et al. 2015).

Everything here runs in the whitened coordinates of the current distribution, where q = N(0, I)
(see ``_surrogate``), and in the eigenbasis of the surrogate's curvature, A = V diag(λ) Vᵀ, ã = Vᵀa.

Symbols:
    ε (``epsilon``)   KL bound of eq. 2.8: KL(π ‖ q) ≤ ε (nats).
    β (``beta``)      entropy-loss bound per update: H(π) ≥ H(q) − β (nats). This is what eq. 2.9
                      (garbled in the dissertation: it bounds −∫π log π from *above*) means here; see
                      ``_more`` for why. The paper's absolute bound is β_abs = H(q) − β.
    η (``eta``)       multiplier of the KL bound; ω (``omega``) multiplier of the entropy bound (the
                      dissertation's γ in eq. 2.11–2.12). Both are in units of the normalised reward.
    F = (ηI − 2A)⁻¹   eq. 2.13 with Σ = I; positive definite iff η > 2 λ_max (η_min).
    f = ηΣ⁻¹μ + r     eq. 2.14; with μ = 0, Σ = I it is the surrogate's linear term a.
    π = N(Ff, (η + ω)F)   eq. 2.12.

The dual (r₀ dropped; with q = N(0, I), ``s = η + ω``, ``d_i = η − 2λ_i``):
    g(η, ω) = ηε + ωβ − ½ωD + ½ Σ ã_i²/d_i + ½ s (D ln s − Σ ln d_i)
which is the paper's ``ηε − ωβ_abs + ½(fᵀFf − η bᵀQ⁻¹b − η ln|2πQ| + s ln|2πsF|)`` after
substituting b = 0, Q = I. Its gradient is the constraints' slack (envelope theorem):
    ∂g/∂η = ε − KL(π ‖ q),     ∂g/∂ω = H(π) − β_abs = β + ΔH,
    ΔH = H(π) − H(q) = ½(D ln s − Σ ln d_i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, minimize

from ._threads import single_blas_thread

_FEAS_RTOL = 1e-6  # a dual solution is accepted when KL <= ε(1 + tol) and ΔH >= -β(1 + tol) - tol·1e-3
_KKT_RTOL = 1e-3  # ... and an active bound is met to 0.1 % (else it is a needlessly short step: retry)


@dataclass
class DualSolution:
    """The solved multipliers, the step's KL and entropy change, and how they were found."""

    eta: float
    omega: float
    kl: float
    entropy_change: float
    solver: str  # "lbfgsb" | "lbfgsb_retry" | "bracket"
    attempts: int
    log: list[str] = field(default_factory=list)


def _d(eta: float, lam: np.ndarray) -> np.ndarray:
    return eta - 2.0 * lam


def dual(eta: float, omega: float, at: np.ndarray, lam: np.ndarray, epsilon: float,
         beta: float) -> tuple[float, np.ndarray]:
    """``(g(η, ω), [∂g/∂η, ∂g/∂ω])``; ``g = +inf`` outside the domain η > 2λ_max, η + ω > 0."""
    d = _d(eta, lam)
    s = eta + omega
    if np.any(d <= 0) or s <= 0:
        return math.inf, np.array([-1.0, -1.0])
    dim = lam.size
    sum_log_d = float(np.log(d).sum())
    quad = float(np.sum(at * at / d))
    g = eta * epsilon + omega * beta - 0.5 * omega * dim + 0.5 * quad + 0.5 * s * (dim * math.log(s) - sum_log_d)
    kl, dh = kl_entropy(eta, omega, at, lam)
    return g, np.array([epsilon - kl, beta + dh])


def kl_entropy(eta: float, omega: float, at: np.ndarray, lam: np.ndarray) -> tuple[float, float]:
    """``(KL(π ‖ q), H(π) − H(q))`` of the update with multipliers (η, ω), q = N(0, I)."""
    d = _d(eta, lam)
    s = eta + omega
    t_minus_1 = (s - d) / d  # eigenvalues of the new covariance minus one
    mean_sq = float(np.sum((at / d) ** 2))
    kl = 0.5 * (float(np.sum(t_minus_1 - np.log1p(t_minus_1))) + mean_sq)
    dh = 0.5 * float(np.sum(np.log1p(t_minus_1)))
    return kl, dh


def update(eta: float, omega: float, at: np.ndarray, lam: np.ndarray,
           v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2.12–2.14 in whitened coordinates: the new mean ``Ff [D]`` and a factor ``G [D, D]`` of the new
    covariance, ``GGᵀ = (η + ω)F`` with F = V diag(1/d) Vᵀ (a factor, so it stays positive definite
    when the covariance has shrunk by many orders of magnitude)."""
    d = _d(eta, lam)
    mean = v @ (at / d)
    return mean, v * np.sqrt((eta + omega) / d)


def _eta_floor(lam: np.ndarray) -> float:
    top = max(float(lam.max()), 0.0)
    return 2.0 * top + 1e-10 * max(1.0, 2.0 * top)


def _omega_star(eta: float, lam: np.ndarray, beta: float) -> float:
    """The ω minimising g for this η: 0 if the entropy bound is slack there, else where ΔH = −β."""
    sum_log_d = float(np.log(_d(eta, lam)).sum())
    s_min = math.exp((sum_log_d - 2.0 * beta) / lam.size)
    return max(0.0, s_min - eta)


def _acceptable(eta: float, omega: float, at: np.ndarray, lam: np.ndarray, epsilon: float, beta: float,
                eta_lo: float) -> tuple[bool, str, float, float]:
    if not (math.isfinite(eta) and math.isfinite(omega)) or eta < eta_lo or omega < 0:
        return False, f"multipliers outside the domain (eta={eta!r}, omega={omega!r})", math.nan, math.nan
    kl, dh = kl_entropy(eta, omega, at, lam)
    if not (math.isfinite(kl) and math.isfinite(dh)):
        return False, "non-finite KL or entropy change", kl, dh
    if kl > epsilon * (1.0 + _FEAS_RTOL):
        return False, f"KL {kl:.6g} exceeds epsilon {epsilon:.6g}", kl, dh
    if dh < -beta * (1.0 + _FEAS_RTOL) - 1e-3 * _FEAS_RTOL:
        return False, f"entropy loss {-dh:.6g} exceeds beta {beta:.6g}", kl, dh
    eta_at_floor = eta <= eta_lo * (1.0 + 1e-6) + 1e-9
    if not eta_at_floor and kl < epsilon * (1.0 - _KKT_RTOL):
        return False, f"KL bound slack ({kl:.6g} < {epsilon:.6g}) with eta > 0: not optimal", kl, dh
    if omega > 1e-9 * max(1.0, eta) and dh > -beta + _KKT_RTOL * max(beta, 1e-3):
        return False, f"entropy bound slack (loss {-dh:.6g} < {beta:.6g}) with omega > 0: not optimal", kl, dh
    return True, "", kl, dh


def _lbfgsb(x0: np.ndarray, at: np.ndarray, lam: np.ndarray, epsilon: float, beta: float,
            eta_lo: float) -> tuple[float, float, str]:
    res = minimize(lambda x: dual(x[0], x[1], at, lam, epsilon, beta), x0, jac=True, method="L-BFGS-B",
                   bounds=[(eta_lo, None), (0.0, None)],
                   options={"maxiter": 500, "ftol": 1e-14, "gtol": 1e-10, "maxcor": 10})
    return float(res.x[0]), float(res.x[1]), f"L-BFGS-B: {res.message} ({res.nit} iterations)"


def _bracket(at: np.ndarray, lam: np.ndarray, epsilon: float, beta: float, eta_lo: float) -> tuple[float, float]:
    """Exact solve: ω*(η) in closed form, then KL(η, ω*(η)) = ε by Brent's method on ln(η − η_min).

    h(η) = min_ω g(η, ω) is convex with h'(η) = ε − KL(η, ω*(η)), so KL decreases in η and the root
    is unique; where KL < ε already at η_min the bound is slack and η sits at its floor.
    """

    def excess(x: float) -> float:
        eta = eta_lo + math.exp(x)
        return kl_entropy(eta, _omega_star(eta, lam, beta), at, lam)[0] - epsilon

    lo, hi = -60.0, 60.0
    if excess(lo) <= 0:
        eta = eta_lo + math.exp(lo)
    else:
        while excess(hi) > 0 and hi < 700:
            hi += 60.0
        x = brentq(excess, lo, hi, xtol=1e-14, rtol=1e-14, maxiter=500)
        eta = eta_lo + math.exp(x)
    return eta, _omega_star(eta, lam, beta)


@single_blas_thread
def solve_dual(at: np.ndarray, lam: np.ndarray, epsilon: float, beta: float) -> DualSolution:
    """Minimise g over η > η_min, ω ≥ 0 with L-BFGS-B and the analytic gradient.

    A solution is accepted when it meets both bounds and is optimal (an active bound met to 0.1 %);
    if not, ω is first replaced by its closed-form optimum ω*(η) for the η found. On failure: one
    retry from another start (η ten times larger, ω = 0), then the exact bracketed solve; each failure is written to the solution's ``log``. If all fail, ``solver == "failed"`` and
    η = ω = NaN (the caller keeps its distribution).
    """
    eta_lo = _eta_floor(lam)
    log: list[str] = []
    scale = float(np.sqrt(np.sum(at * at) / (2.0 * epsilon)))
    starts = [("lbfgsb", np.array([eta_lo + max(scale, 1.0), 1.0])),
              ("lbfgsb_retry", np.array([eta_lo + 10.0 * max(scale, 1.0) + 10.0, 0.0]))]
    attempts = 0
    for name, x0 in starts:
        attempts += 1
        try:
            eta, omega, msg = _lbfgsb(x0, at, lam, epsilon, beta, eta_lo)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            log.append(f"{name} from {x0.tolist()}: raised {exc!r}")
            continue
        ok, why, kl, dh = _acceptable(eta, omega, at, lam, epsilon, beta, eta_lo)
        if ok:
            return DualSolution(eta, omega, kl, dh, name, attempts, log)
        if math.isfinite(eta) and eta >= eta_lo:  # L-BFGS-B resolves ω less finely than η: ω*(η) is exact
            omega_p = _omega_star(eta, lam, beta)
            ok, why_p, kl, dh = _acceptable(eta, omega_p, at, lam, epsilon, beta, eta_lo)
            if ok:
                log.append(f"{name}: {why}; omega polished {omega:.6g} -> {omega_p:.6g}")
                return DualSolution(eta, omega_p, kl, dh, name, attempts, log)
        log.append(f"{name} from {x0.tolist()}: {why} [{msg}]")
    attempts += 1
    try:
        eta, omega = _bracket(at, lam, epsilon, beta, eta_lo)
    except (ValueError, RuntimeError, OverflowError) as exc:
        log.append(f"bracket: raised {exc!r}")
        return DualSolution(math.nan, math.nan, math.nan, math.nan, "failed", attempts, log)
    ok, why, kl, dh = _acceptable(eta, omega, at, lam, epsilon, beta, eta_lo)
    if ok:
        return DualSolution(eta, omega, kl, dh, "bracket", attempts, log)
    log.append(f"bracket: {why}")
    return DualSolution(math.nan, math.nan, kl, dh, "failed", attempts, log)
