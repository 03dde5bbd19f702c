"""MORE's dual and closed-form update against independent references: finite differences of the
dual, an exact bracketed solve, and the update density of eq. 2.11 integrated numerically on a grid."""

import math

import numpy as np
import pytest

from tactrl.search._dual import _bracket, _eta_floor, dual, kl_entropy, solve_dual, update


def _case(rng, dim, positive=False):
    lam = -np.abs(rng.normal(size=dim)) * rng.choice([0.01, 1.0, 10.0])
    if positive:
        lam[0] = abs(lam[0]) + 0.3  # a convex direction: the domain becomes η > 2λ_max
    at = rng.normal(size=dim) * rng.choice([0.1, 1.0, 10.0])
    return at, lam


@pytest.mark.parametrize("positive", [False, True])
def test_dual_gradient_matches_central_differences(positive):
    rng = np.random.default_rng(3)
    for _ in range(10):
        dim = int(rng.integers(1, 31))
        at, lam = _case(rng, dim, positive)
        eps, beta = float(rng.uniform(0.01, 1.0)), float(rng.uniform(0.0, 1.0))
        eta = _eta_floor(lam) + float(rng.uniform(0.1, 50.0))
        omega = float(rng.uniform(0.0, 20.0))
        _, grad = dual(eta, omega, at, lam, eps, beta)
        h = 1e-5 * max(1.0, eta)
        fd_eta = (dual(eta + h, omega, at, lam, eps, beta)[0] - dual(eta - h, omega, at, lam, eps, beta)[0]) / (2 * h)
        ho = 1e-5 * max(1.0, omega)
        lo = max(omega - ho, 0.0)
        fd_om = (dual(eta, omega + ho, at, lam, eps, beta)[0] - dual(eta, lo, at, lam, eps, beta)[0]) / (omega + ho - lo)
        # central differences of a smooth function at step 1e-5 relative: error ~1e-8 relative to |g|
        scale = 1.0 + abs(dual(eta, omega, at, lam, eps, beta)[0]) / max(eta, 1.0)
        assert grad[0] == pytest.approx(fd_eta, rel=1e-5, abs=1e-6 * scale)
        assert grad[1] == pytest.approx(fd_om, rel=1e-5, abs=1e-6 * scale)


def test_lbfgsb_solution_matches_exact_bracketed_solve():
    rng = np.random.default_rng(5)
    for trial in range(20):
        dim = int(rng.integers(1, 31))
        at, lam = _case(rng, dim, positive=trial % 3 == 0)
        eps, beta = 0.1, float(rng.choice([0.0, 0.075, 0.5, 5.0]))
        sol = solve_dual(at, lam, eps, beta)
        assert sol.solver != "failed", sol.log
        eta, omega = _bracket(at, lam, eps, beta, _eta_floor(lam))
        # both meet the active bounds to the acceptance tolerance (1e-6 relative), so the multipliers
        # agree to well under 1e-3 (the dual is strictly convex in η)
        assert sol.eta == pytest.approx(eta, rel=1e-3)
        assert sol.omega == pytest.approx(omega, rel=1e-3, abs=1e-6 * max(1.0, eta))
        assert sol.kl <= eps * (1 + 1e-6)
        assert sol.entropy_change >= -beta * (1 + 1e-6) - 1e-9


def _brute_force_update(mu, cov, big_r, r, eta, omega, grid_n):
    """Mean, covariance and KL(π‖q) of π ∝ q^(η/(η+ω)) exp(R(θ)/(η+ω)) (eq. 2.11) on a grid."""
    dim = mu.size
    std = np.sqrt(np.diag(cov))
    axes = [np.linspace(mu[i] - 12 * std[i], mu[i] + 12 * std[i], grid_n) for i in range(dim)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    prec = np.linalg.inv(cov)
    diff = mesh - mu
    log_q = -0.5 * np.einsum("ni,ij,nj->n", diff, prec, diff) - 0.5 * np.linalg.slogdet(2 * np.pi * cov)[1]
    reward = np.einsum("ni,ij,nj->n", mesh, big_r, mesh) + mesh @ r
    log_p = eta / (eta + omega) * log_q + reward / (eta + omega)
    w = np.exp(log_p - log_p.max())
    w /= w.sum()
    m = w @ mesh
    c = (mesh - m).T @ ((mesh - m) * w[:, None])
    cell = np.prod([ax[1] - ax[0] for ax in axes])
    log_pn = np.log(w / cell)
    kl = float(w @ (log_pn - log_q))
    return m, c, kl


@pytest.mark.parametrize("dim", [1, 2])
def test_closed_form_update_matches_numerical_integral(dim):
    rng = np.random.default_rng(11 + dim)
    mu = rng.normal(size=dim)
    a = rng.normal(size=(dim, dim))
    cov = a @ a.T + 0.5 * np.eye(dim)
    big_r = -0.4 * np.eye(dim) + (0.3 if dim == 2 else 0.0) * np.array([[0, 1], [1, 0]])[:dim, :dim]
    r = rng.normal(size=dim)
    # whitened quantities, as MORE forms them: θ = μ + Lz -> A = LᵀRL, a = Lᵀ(2Rμ + r)
    chol = np.linalg.cholesky(cov)
    big_a = chol.T @ big_r @ chol
    lin = chol.T @ (2 * big_r @ mu + r)
    lam, v = np.linalg.eigh(big_a)
    at = v.T @ lin
    for eps, beta in [(0.1, 0.075), (0.5, 0.0), (0.05, 10.0)]:
        sol = solve_dual(at, lam, eps, beta)
        m_w, g_w = update(sol.eta, sol.omega, at, lam, v)
        mean_new = mu + chol @ m_w
        cov_new = chol @ g_w @ g_w.T @ chol.T
        # the dissertation's eq. 2.12–2.14 in θ coordinates, written out independently
        f_mat = np.linalg.inv(sol.eta * np.linalg.inv(cov) - 2 * big_r)
        f_vec = sol.eta * np.linalg.solve(cov, mu) + r
        np.testing.assert_allclose(mean_new, f_mat @ f_vec, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cov_new, (sol.eta + sol.omega) * f_mat, rtol=1e-9, atol=1e-12)
        m_bf, c_bf, kl_bf = _brute_force_update(mu, cov, big_r, r, sol.eta, sol.omega, 4001 if dim == 1 else 401)
        # a ±12σ grid of 4001 (1-D) / 401² (2-D) points integrates a Gaussian to ~1e-6 relative
        np.testing.assert_allclose(mean_new, m_bf, rtol=1e-4, atol=1e-4 * np.sqrt(cov.max()))
        np.testing.assert_allclose(cov_new, c_bf, rtol=1e-3, atol=1e-4 * cov.max())
        kl, dh = kl_entropy(sol.eta, sol.omega, at, lam)
        assert kl == pytest.approx(kl_bf, rel=1e-3, abs=1e-5)
        assert kl <= eps * (1 + 1e-6)
        assert dh >= -beta - 1e-6


def test_dual_is_infinite_outside_its_domain():
    lam = np.array([0.5, -1.0])
    g, _ = dual(0.9, 0.0, np.ones(2), lam, 0.1, 0.1)  # η < 2λ_max = 1: F not positive definite
    assert g == math.inf
