"""The quadratic surrogate: exact recovery without noise, leave-one-out error against brute-force
refits, the paper's (R, r, r₀) form, reward normalisation."""

import numpy as np
import pytest

from tactrl.search import fit_quadratic
from tactrl.search._surrogate import fit_whitened, normalise_rewards


def _quadratic(rng, dim):
    b = rng.normal(size=(dim, dim))
    return 0.5 * (b + b.T), rng.normal(size=dim), float(rng.normal())


@pytest.mark.parametrize("dim", [1, 3, 6])
def test_when_noise_free_expect_exact_recovery_in_parameter_space(dim):
    rng = np.random.default_rng(dim)
    big_r, r, r0 = _quadratic(rng, dim)
    mean = rng.normal(size=dim)
    a = rng.normal(size=(dim, dim))
    cov = a @ a.T + 0.1 * np.eye(dim)
    n_coef = 1 + dim + dim * (dim + 1) // 2
    theta = rng.multivariate_normal(mean, cov, size=3 * n_coef)
    y = np.einsum("ni,ij,nj->n", theta, big_r, theta) + theta @ r + r0
    fit = fit_quadratic(theta, y, mean, cov, ridge=0.0)
    got_r, got_lin, got_r0 = fit.in_parameter_space(mean, np.linalg.cholesky(cov))
    # minimum-norm least squares on an exactly determined quadratic: exact up to float64 round-off
    np.testing.assert_allclose(got_r, big_r, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(got_lin, r, rtol=1e-7, atol=1e-8)
    assert got_r0 == pytest.approx(r0, rel=1e-7, abs=1e-8)
    assert fit.r2 == pytest.approx(1.0, abs=1e-10)
    # the leave-one-out choice of the penalty picks a vanishing one here: recovery to 1e-5 of the scale
    auto = fit_quadratic(theta, y, mean, cov)
    got_r, got_lin, _ = auto.in_parameter_space(mean, np.linalg.cholesky(cov))
    scale = np.abs(big_r).max() + np.abs(r).max()
    np.testing.assert_allclose(got_r, big_r, atol=1e-5 * scale)
    np.testing.assert_allclose(got_lin, r, atol=1e-5 * scale)
    assert auto.loo_r2 > 1 - 1e-8


@pytest.mark.parametrize("model", ["full", "diagonal"])
def test_leave_one_out_error_matches_brute_force_refits(model):
    rng = np.random.default_rng(7)
    dim, n = 5, 18  # fewer samples than the 21 coefficients of the full quadratic: the penalty matters
    z = rng.normal(size=(n, dim))
    y = rng.normal(size=n)
    y = (y - y.mean()) / y.std()
    fit = fit_whitened(z, y, model=model)
    # refit with the chosen penalty n times, each without one sample, and predict it
    errors = []
    for i in range(n):
        keep = np.arange(n) != i
        sub = _fixed_penalty_fit(z[keep], y[keep], model, fit.ridge, fit.ridge_ratio)
        errors.append(y[i] - sub(z[i : i + 1])[0])
    loo_r2 = 1 - np.mean(np.square(errors)) / np.mean((y - y.mean()) ** 2)
    assert fit.loo_r2 == pytest.approx(loo_r2, rel=1e-8, abs=1e-10)


def _fixed_penalty_fit(z, y, model, lam, rho):
    """Primal ridge on explicit monomials, intercept free: an independent solver for the same problem."""
    n, dim = z.shape
    cols, pen = [z], [np.full(dim, lam / rho)]
    if model == "full":
        iu = np.triu_indices(dim)
        scale = np.where(iu[0] == iu[1], 1.0, np.sqrt(2.0))  # ‖A‖_F² = Σ (monomial coefficient)²
        cols.append(z[:, iu[0]] * z[:, iu[1]] * scale)
        pen.append(np.full(iu[0].size, lam))
    else:
        cols.append(z * z)
        pen.append(np.full(dim, lam))
    phi = np.concatenate(cols, axis=1)
    pm, ym = phi.mean(axis=0), y.mean()
    pc = phi - pm
    w = np.linalg.solve(pc.T @ pc + np.diag(np.concatenate(pen)), pc.T @ (y - ym))
    b = ym - pm @ w

    def predict(zq):
        cq = [zq]
        if model == "full":
            cq.append(zq[:, iu[0]] * zq[:, iu[1]] * scale)
        else:
            cq.append(zq * zq)
        return np.concatenate(cq, axis=1) @ w + b

    return predict


def test_normalised_rewards_are_invariant_to_affine_and_monotone_maps():
    rng = np.random.default_rng(2)
    r = rng.normal(size=30)
    y = normalise_rewards(r, "standardize")
    np.testing.assert_allclose(y, normalise_rewards(1e6 * r - 3e4, "standardize"), atol=1e-9)
    assert y.mean() == pytest.approx(0, abs=1e-12) and y.std() == pytest.approx(1)
    yr = normalise_rewards(r, "rank")
    np.testing.assert_allclose(yr, normalise_rewards(np.exp(5 * r), "rank"), atol=1e-12)
    assert normalise_rewards(np.full(10, 3.0), "standardize") is None


def test_rank_transform_averages_ties_like_scipy():
    from scipy.stats import rankdata

    from tactrl.search._surrogate import _average_ranks

    r = np.array([3.0, 1.0, 3.0, -2.0, 1.0, 1.0, 7.0])
    np.testing.assert_array_equal(_average_ranks(r), rankdata(r))
