"""export_svgp against gpytorch itself (the reference), finite differences and autograd."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gpytorch
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tactrl.planning import ExportedSVGP, PlannerError, UnsupportedModelError, export_svgp
from tactrl.planning.testing import ContractSVGP, SyntheticLatentGP, fit_svgp, make_svgp

TOL = 1e-9  # the bound: export equals gpytorch to 1e-9 (float64 models)


def _gpytorch(model, likelihood, z):
    with torch.no_grad():
        lat = model(torch.as_tensor(z))
        out = likelihood(lat)
    n = len(z)
    if isinstance(model.variational_strategy, gpytorch.variational.IndependentMultitaskVariationalStrategy):
        return out.mean.reshape(n, -1).numpy(), out.variance.reshape(n, -1).numpy(), lat.variance.reshape(n, -1).numpy()
    # a batched VariationalStrategy (one GP per output, no multitask wrapper): [n_out, n]
    return tuple(v.reshape(-1, n).T.numpy() for v in (out.mean, out.variance, lat.variance))


def _exported(e: ExportedSVGP, z):
    n = len(z)
    return (np.asarray(e.mean.map(n)(z.T)).T, np.asarray(e.var.map(n)(z.T)).T,
            np.asarray(e.latent_var.map(n)(z.T)).T)


def _assert_matches(model, likelihood, e, z, tol=TOL):
    gm, gv, gl = _gpytorch(model, likelihood, z)
    em, ev, el = _exported(e, z)
    np.testing.assert_allclose(em, gm, rtol=0, atol=tol)
    np.testing.assert_allclose(ev, gv, rtol=0, atol=tol)
    np.testing.assert_allclose(el, gl, rtol=0, atol=tol)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n_in=st.integers(1, 5), n_out=st.integers(1, 3), m=st.integers(1, 40), ard=st.booleans(),
       mean=st.sampled_from(["constant", "zero"]), multitask=st.booleans(), seed=st.integers(0, 10_000))
def test_export_equals_gpytorch_on_random_models(n_in, n_out, m, ard, mean, multitask, seed):
    # multitask=False with n_out > 1: a batched VariationalStrategy, gpytorch's outputs [n_out, n]
    model, likelihood = make_svgp(n_in, n_out, m, ard=ard, mean=mean, multitask=multitask, seed=seed)
    e = export_svgp(model, likelihood)
    assert (e.n_in, e.n_out, e.num_inducing) == (n_in, n_out, m)
    z = np.random.default_rng(seed).uniform(-3, 3, size=(23, n_in))
    _assert_matches(model, likelihood, e, z)
    # far from every inducing point the latent variance is the prior's (σ²_f + jitter)
    far = np.full((1, n_in), 1e3)
    np.testing.assert_allclose(_exported(e, far)[2][0], e.prior_var, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_export_verifies_a_batched_strategy_without_a_multitask_wrapper(dtype):
    # gpytorch gives [n_out, n] for one GP per output without IndependentMultitaskVariationalStrategy; the
    # export's own check read it as [n, n_out] and refused the model (a reviewer's reproducer)
    model, likelihood = make_svgp(3, 2, 8, multitask=False, seed=123, dtype=dtype)
    e = export_svgp(model, likelihood)  # verify=True compares with gpytorch
    z = np.random.default_rng(5).normal(size=(6, 3)).astype(np.float64 if dtype == torch.float64 else np.float32)
    _assert_matches(model, likelihood, e, z, tol=TOL if dtype == torch.float64 else 1e-5)
    if dtype == torch.float64:  # the synthetic latent GP's predict reads the same layout (x: 2-D, u: 1-D)
        mean, var = SyntheticLatentGP(model, likelihood, np.zeros(3), np.ones(3)).predict(z[:, :2], z[:, 2:])
        em, ev, _ = _exported(e, z)
        np.testing.assert_allclose(mean, z[:, :2] + em, rtol=0, atol=TOL)
        np.testing.assert_allclose(var, ev, rtol=0, atol=TOL)


def test_export_equals_gpytorch_on_a_trained_model():
    # a trained model: inducing points moved by the ELBO, S shrunk well below I, learned lengthscales
    rng = np.random.default_rng(1)
    z = rng.uniform(-1, 1, size=(300, 3))
    y = np.stack([np.sin(2 * z[:, 0]) * z[:, 1], np.cos(z[:, 2]) + 0.3 * z[:, 0]], axis=1)
    y += rng.normal(scale=0.05, size=y.shape)
    model, likelihood = fit_svgp(z, y, 25, iterations=60, lr=0.05, seed=0)
    e = export_svgp(model, likelihood)
    zt = rng.uniform(-1.5, 1.5, size=(40, 3))
    _assert_matches(model, likelihood, e, zt)


def test_export_stays_exact_when_kzz_is_ill_conditioned():
    # 200 inducing points packed in the unit cube with long lengthscales: cond(K_ZZ) ~ 1e8. The whole-matrix
    # quadratic form k B k loses ~1e-8 here; the factored form must still meet 1e-9.
    model, likelihood = make_svgp(4, 2, 200, seed=3, inducing_points=torch.rand(2, 200, 4,
                                                                                generator=torch.Generator().manual_seed(0)),
                                  lengthscale=torch.tensor([[[1.0, 2.0, 1.5, 3.0]], [[0.7, 1.0, 2.0, 1.0]]]),
                                  outputscale=torch.tensor([2.0, 0.5]))
    e = export_svgp(model, likelihood)
    z = np.random.default_rng(0).uniform(-0.2, 1.2, size=(50, 4))
    _assert_matches(model, likelihood, e, z)


@pytest.mark.parametrize("ard", [True, False])
def test_jacobian_matches_finite_differences_and_autograd(ard):
    model, likelihood = make_svgp(4, 2, 30, ard=ard, seed=5)
    e = export_svgp(model, likelihood)
    rng = np.random.default_rng(2)
    for z in rng.uniform(-2, 2, size=(5, 4)):
        J = np.asarray(e.jac(z))
        h = 1e-6
        fd = np.stack([(np.asarray(e.mean(z + h * d)) - np.asarray(e.mean(z - h * d))).ravel() / (2 * h)
                       for d in np.eye(4)], axis=1)
        # central differences: truncation ~h² |f'''| + rounding ~eps/h, both < 1e-8 here
        np.testing.assert_allclose(J, fd, rtol=0, atol=1e-7)
        zt = torch.as_tensor(z[None], dtype=torch.float64)
        auto = torch.autograd.functional.jacobian(lambda x: likelihood(model(x)).mean.reshape(-1), zt)
        np.testing.assert_allclose(J, auto.reshape(2, 4).numpy(), rtol=0, atol=1e-9)


def test_float32_model_exports_with_its_own_jitter():
    model, likelihood = make_svgp(3, 2, 15, seed=7, dtype=torch.float32)
    e = export_svgp(model, likelihood)
    assert e.meta["jitter"] == pytest.approx(1e-4)  # gpytorch's float32 variational jitter
    z = np.random.default_rng(0).uniform(-2, 2, size=(10, 3)).astype(np.float32)
    gm, gv, _ = _gpytorch(model, likelihood, z)
    em, ev, _ = _exported(e, z.astype(np.float64))
    np.testing.assert_allclose(em, gm, atol=1e-4)  # float32 arithmetic in gpytorch, float64 in the export
    np.testing.assert_allclose(ev, gv, atol=1e-4)


def test_save_load_roundtrip_and_no_overwrite(tmp_path):
    model, likelihood = make_svgp(4, 2, 12, seed=11)
    e = export_svgp(model, likelihood)
    path = e.save(tmp_path / "gp.casadi")
    with pytest.raises(PlannerError) as err:
        e.save(path)
    assert err.value.status == "exists"
    e2 = ExportedSVGP.load(path)
    z = np.random.default_rng(0).normal(size=(7, 4))
    for a, b in zip(_exported(e, z), _exported(e2, z)):
        np.testing.assert_array_equal(a, b)
    assert e2.fingerprint == e.fingerprint and e2.meta == e.meta
    np.testing.assert_array_equal(e2.prior_var, e.prior_var)
    bad = tmp_path / "bad.casadi"
    bad.write_text("not casadi")
    with pytest.raises(PlannerError) as err:
        ExportedSVGP.load(bad)
    assert err.value.status == "bad_file" and "bad.casadi" in str(err.value)


def test_a_saved_export_plans_without_torch(tmp_path):
    model, likelihood = make_svgp(4, 2, 10, seed=4)
    path = export_svgp(model, likelihood).save(tmp_path / "gp.casadi")
    code = textwrap.dedent(f"""
        import sys
        sys.modules["torch"] = None  # any torch import now fails
        import numpy as np
        from tactrl.planning import ExportedSVGP, ChanceConstrainedMPC, gp_dynamics
        e = ExportedSVGP.load({str(path)!r})
        mpc = ChanceConstrainedMPC(gp_dynamics(e, 2), {{"horizon": 5}})
        u, plan = mpc.control(np.zeros(2), np.array([0.3, -0.2]))
        assert np.all(np.isfinite(u)) and plan.ok, plan
        print("ok")
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip().endswith("ok"), res.stderr


# ---- what the export refuses, naming what it found ---------------------------------------------------------
def _model_with(strategy_cls=None, kernel=None, mean=None, n_in=2, m=5):
    class M(gpytorch.models.ApproximateGP):
        def __init__(self):
            Z = torch.rand(m, n_in, dtype=torch.float64)
            q = gpytorch.variational.CholeskyVariationalDistribution(m)
            cls = strategy_cls or gpytorch.variational.VariationalStrategy
            super().__init__(cls(self, Z, q, learn_inducing_locations=True))
            self.mean_module = mean or gpytorch.means.ConstantMean()
            self.covar_module = kernel or gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel())

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))

    model = M().double()
    model(torch.zeros(1, n_in, dtype=torch.float64))
    model.eval()
    return model, gpytorch.likelihoods.GaussianLikelihood().double()


@pytest.mark.parametrize("build, found", [
    (lambda: _model_with(strategy_cls=gpytorch.variational.UnwhitenedVariationalStrategy),
     "UnwhitenedVariationalStrategy"),
    (lambda: _model_with(kernel=gpytorch.kernels.ScaleKernel(gpytorch.kernels.MaternKernel())),
     "ScaleKernel(MaternKernel)"),
    (lambda: _model_with(kernel=gpytorch.kernels.RBFKernel()), "RBFKernel"),
    (lambda: _model_with(mean=gpytorch.means.LinearMean(2)), "LinearMean"),
])
def test_when_model_is_unsupported_expect_error_naming_it(build, found):
    model, likelihood = build()
    with pytest.raises(UnsupportedModelError) as err:
        export_svgp(model, likelihood)
    assert err.value.found == found and found in str(err.value)


def test_when_likelihood_correlates_tasks_expect_error_naming_the_rank():
    model, _ = make_svgp(3, 2, 5, seed=0)
    lik = gpytorch.likelihoods.MultitaskGaussianLikelihood(num_tasks=2, rank=1).double()
    with pytest.raises(UnsupportedModelError) as err:
        export_svgp(model, lik)
    assert "rank=1" in err.value.found


def test_when_likelihood_is_not_gaussian_expect_error_naming_it():
    model, _ = _model_with()
    lik = gpytorch.likelihoods.FixedNoiseGaussianLikelihood(noise=torch.ones(3, dtype=torch.float64))
    with pytest.raises(UnsupportedModelError) as err:
        export_svgp(model, lik)
    assert err.value.found == "FixedNoiseGaussianLikelihood"


def test_when_variational_parameters_were_never_initialised_expect_error():
    Z = torch.rand(2, 4, 3, dtype=torch.float64)
    model = ContractSVGP(Z, torch.Size([2]), 3, n_out=2).double()
    lik = gpytorch.likelihoods.MultitaskGaussianLikelihood(num_tasks=2, rank=0).double()
    with pytest.raises(UnsupportedModelError, match="never initialised"):
        export_svgp(model, lik)


def test_when_forward_does_more_than_mean_and_kernel_expect_the_check_to_refuse():
    class Scaled(ContractSVGP):
        def forward(self, x):
            return super().forward(2.0 * x)

    model, lik = make_svgp(3, 2, 6, seed=2)
    model.__class__ = Scaled
    with pytest.raises(UnsupportedModelError, match="forward"):
        export_svgp(model, lik)


def test_latent_gp_dynamics_composes_the_input_map_and_the_increment():
    from tactrl.planning import latent_gp_dynamics
    from tactrl.planning.testing import SyntheticLatentGP

    model, lik = make_svgp(4, 2, 12, seed=8, dtype=torch.float32)
    shift, scale = np.array([0.1, -0.2, 0.0, 0.0]), np.array([1.0, 2.0, 0.05, 0.05])
    lgp = SyntheticLatentGP(model, lik, shift, scale, predicts_increment=True)
    dyn = latent_gp_dynamics(lgp)
    assert next(model.parameters()).dtype == torch.float32  # the caller's model is left in float32
    m64, l64 = model.double(), lik.double()
    x, u = np.array([0.3, -0.4]), np.array([0.01, -0.02])
    z = ((np.concatenate([x, u]) - shift) / scale)[None]
    gm, gv, _ = _gpytorch(m64, l64, z)
    np.testing.assert_allclose(np.asarray(dyn.mean(x, u)).ravel(), x + gm[0], atol=1e-9)
    np.testing.assert_allclose(np.asarray(dyn.var(x, u)).ravel(), gv[0], atol=1e-9)
    # d(x + g(z))/d[x, u] = [I 0] + ∂g/∂z diag(1/scale)
    h = 1e-6
    fd = np.stack([(np.asarray(dyn.mean(*np.split(np.concatenate([x, u]) + h * d, [2]))) -
                    np.asarray(dyn.mean(*np.split(np.concatenate([x, u]) - h * d, [2])))).ravel() / (2 * h)
                   for d in np.eye(4)], axis=1)
    np.testing.assert_allclose(np.asarray(dyn.jac(x, u)), fd, atol=1e-6)
