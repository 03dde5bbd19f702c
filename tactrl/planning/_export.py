"""A trained gpytorch SVGP as CasADi Functions (dissertation §3.3.1, eq. 3.3, 3.5–3.6).

Legend (one entry per output l; gpytorch 1.15, whitened ``VariationalStrategy``):

=====================  ==========================================================================
code                   paper / gpytorch
=====================  ==========================================================================
``z``                  GP input row x̂ = (x, u) [n_in] (after any affine input map of the caller)
``Z[l]``               inducing inputs x_m [m, n_in] (eq. 3.7)
``lengthscale[l]``     ℓ_l [n_in], W_l = diag(ℓ_l⁻²) of eq. 3.3 (one shared ℓ without ARD)
``outputscale[l]``     σ²_f,l of eq. 3.3
``noise[l]``           σ²_n,l of eq. 3.3 (likelihood noise, per output)
``constant[l]``        prior mean m^l(·) (ConstantMean; 0 for ZeroMean)
``jitter``             gpytorch's ``variational_cholesky_jitter`` (1e-6 float64, 1e-4 float32)
``L[l]``               chol(k(Z,Z) + jitter·I), by linear_operator's ``psd_safe_cholesky``
``alpha[l]``           L⁻ᵀ m_l, m_l the whitened variational mean
``R[l]``               a factor of the whitened variational covariance, R Rᵀ = S_l
=====================  ==========================================================================

    mean_l(z)       = c_l + k_zZ α_l                                   (Ψ, eq. 3.6a)
    latent_var_l(z) = σ²_f,l + jitter + ‖Rᵀ v‖² − ‖v‖²,  v = L⁻¹ k_Zz   (Ω, eq. 3.6b)
    var_l(z)        = latent_var_l(z) + σ²_n,l

The variance is k_zz + k_zZ B k_Zz with B = L⁻ᵀ(S − I)L⁻¹ kept whole (no low-rank truncation), but
evaluated in factored form: with learned, clustered inducing points K_ZZ is ill-conditioned (cond
~1e8), B's entries reach ~1e5 and the quadratic form k B k loses ~1e-8 to cancellation, while the
factored form stays at ~1e-12 of gpytorch (measured on a 200-point model, see tests/planning).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ._errors import PlannerError, UnsupportedModelError

_FORMAT = "tactrl.planning.ExportedSVGP/1"


@dataclass(frozen=True)
class SVGPParameters:
    """The numbers an exported SVGP is made of (float64 numpy arrays, one leading entry per output)."""

    inducing_points: np.ndarray  # [n_out, m, n_in]
    lengthscale: np.ndarray  # [n_out, n_in]
    outputscale: np.ndarray  # [n_out]
    constant: np.ndarray  # [n_out]
    noise: np.ndarray  # [n_out]
    jitter: float
    chol_kzz: np.ndarray  # [n_out, m, m] lower triangular
    alpha: np.ndarray  # [n_out, m]
    chol_s: np.ndarray  # [n_out, m, m]
    variational_mean: np.ndarray  # [n_out, m] (whitened m)

    @property
    def n_out(self) -> int:
        return int(self.inducing_points.shape[0])

    @property
    def num_inducing(self) -> int:
        return int(self.inducing_points.shape[1])

    @property
    def n_in(self) -> int:
        return int(self.inducing_points.shape[2])

    def fingerprint(self) -> str:
        h = hashlib.sha256(_FORMAT.encode())
        for name in ("inducing_points", "lengthscale", "outputscale", "constant", "noise", "chol_kzz", "alpha",
                     "chol_s"):
            a = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            h.update(name.encode())
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
        h.update(repr(float(self.jitter)).encode())
        return h.hexdigest()


@dataclass
class ExportedSVGP:
    """An SVGP as CasADi Functions of one input row, float64; runs without torch once saved.

    Attributes:
        mean: ``z [n_in] -> [n_out]`` predictive mean.
        var: ``z [n_in] -> [n_out]`` predictive variance, latent plus likelihood noise.
        latent_var: ``z [n_in] -> [n_out]`` latent variance only (what gpytorch's ``model(z).variance`` gives).
        jac: ``z [n_in] -> [n_out, n_in]`` Jacobian of ``mean``.
        prior_var: ``[n_out]`` latent variance far from the data (σ²_f + jitter): the ceiling of ``latent_var``.
        noise: ``[n_out]`` likelihood noise variance.
        fingerprint: sha256 of every parameter (keys the compiled-code cache).
        meta: what was exported (types, sizes).
    """

    mean: ca.Function
    var: ca.Function
    latent_var: ca.Function
    jac: ca.Function
    prior_var: np.ndarray
    noise: np.ndarray
    fingerprint: str
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_in(self) -> int:
        return int(self.mean.size1_in(0))

    @property
    def n_out(self) -> int:
        return int(self.mean.size1_out(0))

    @property
    def num_inducing(self) -> int:
        return int(self.meta.get("num_inducing", 0))

    @classmethod
    def from_parameters(cls, p: SVGPParameters, meta: dict[str, Any] | None = None) -> ExportedSVGP:
        """Build the Functions from :class:`SVGPParameters` (MX graphs with constant matrices: compact to
        store, fast in CasADi's VM and in generated C; ``Function.expand()`` gives the SX form)."""
        z = ca.MX.sym("z", p.n_in)
        means, lvars = [], []
        for l in range(p.n_out):
            zs = z / ca.DM(p.lengthscale[l])
            zz = ca.DM(p.inducing_points[l] / p.lengthscale[l][None, :])
            diff = ca.repmat(zs.T, p.num_inducing, 1) - zz
            k = p.outputscale[l] * ca.exp(-0.5 * ca.sum2(diff * diff))  # k(Z, z) [m]
            means.append(p.constant[l] + ca.dot(ca.DM(p.alpha[l]), k))
            linv = np.linalg.solve(p.chol_kzz[l], np.eye(p.num_inducing))  # L⁻¹, lower triangular
            v = ca.mtimes(_lower(linv), k)
            w = ca.mtimes(_lower(p.chol_s[l]).T, v)
            lvars.append(p.outputscale[l] + p.jitter + ca.sumsqr(w) - ca.sumsqr(v))
        mean = ca.vertcat(*means)
        lvar = ca.vertcat(*lvars)
        noise = np.asarray(p.noise, dtype=np.float64)
        opts = {"cse": True}
        f_mean = ca.Function("svgp_mean", [z], [mean], ["z"], ["mean"], opts)
        f_lvar = ca.Function("svgp_latent_var", [z], [lvar], ["z"], ["latent_var"], opts)
        f_var = ca.Function("svgp_var", [z], [lvar + ca.DM(noise)], ["z"], ["var"], opts)
        f_jac = ca.Function("svgp_jac", [z], [ca.jacobian(mean, z)], ["z"], ["jac"], opts)
        info = {"num_inducing": p.num_inducing, "n_in": p.n_in, "n_out": p.n_out, "jitter": p.jitter}
        info.update(meta or {})
        return cls(mean=f_mean, var=f_var, latent_var=f_lvar, jac=f_jac,
                   prior_var=np.asarray(p.outputscale + p.jitter, dtype=np.float64), noise=noise,
                   fingerprint=p.fingerprint(), meta=info)

    # ---- CasADi serialisation -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike, *, overwrite: bool = False) -> Path:
        """Write one CasADi-serialised file (atomically). An existing file is kept unless ``overwrite``."""
        path = Path(path)
        if path.exists() and not overwrite:
            raise PlannerError(f"{path} exists; pass overwrite=True to replace it", status="exists", path=str(path))
        header = json.dumps({"format": _FORMAT, "fingerprint": self.fingerprint, "meta": self.meta,
                             "prior_var": self.prior_var.tolist(), "noise": self.noise.tolist()})
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        os.close(fd)
        try:
            s = ca.FileSerializer(tmp)
            s.pack(header)
            for f in (self.mean, self.var, self.latent_var, self.jac):
                s.pack(f)
            del s  # flushes and closes the file
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> ExportedSVGP:
        """Read a file written by :meth:`save` (no torch needed)."""
        path = Path(path)
        if not path.is_file():
            raise PlannerError(f"{path}: no such file", status="missing_file", path=str(path))
        try:
            d = ca.FileDeserializer(str(path))
            header = json.loads(d.unpack())
            if header.get("format") != _FORMAT:
                raise ValueError(f"format {header.get('format')!r}, expected {_FORMAT!r}")
            fns = [d.unpack() for _ in range(4)]
        except Exception as e:  # noqa: BLE001 - any failure here is a bad file
            raise PlannerError(f"{path}: not an exported SVGP ({e})", status="bad_file", path=str(path)) from e
        if not all(isinstance(f, ca.Function) for f in fns):
            raise PlannerError(f"{path}: not an exported SVGP (expected 4 Functions)", status="bad_file",
                               path=str(path))
        return cls(mean=fns[0], var=fns[1], latent_var=fns[2], jac=fns[3],
                   prior_var=np.asarray(header["prior_var"], dtype=np.float64),
                   noise=np.asarray(header["noise"], dtype=np.float64),
                   fingerprint=str(header["fingerprint"]), meta=dict(header.get("meta", {})))


def _lower(a: np.ndarray) -> ca.DM:
    """A lower-triangular numpy matrix as a sparse CasADi DM (half the multiplications of a dense one)."""
    n = a.shape[0]
    sp = ca.Sparsity.lower(n)
    rows, cols = np.tril_indices(n)
    order = np.lexsort((rows, cols))  # CasADi stores column-major
    return ca.DM(sp, np.ascontiguousarray(a[rows[order], cols[order]]))


# ---- gpytorch -> parameters ---------------------------------------------------------------------------------
def export_svgp(model: Any, likelihood: Any, *, verify: bool = True) -> ExportedSVGP:
    """Export a trained gpytorch SVGP and its Gaussian likelihood to CasADi.

    Supported: ``ApproximateGP`` with a whitened ``VariationalStrategy`` (alone: one output, or batched:
    one output per batch entry) or an ``IndependentMultitaskVariationalStrategy`` over one; any number of
    inducing points, inputs and outputs; ``ConstantMean`` / ``ZeroMean``; ``ScaleKernel(RBFKernel)`` with
    or without ARD; ``GaussianLikelihood`` or ``MultitaskGaussianLikelihood(rank=0)``. Anything else
    raises :class:`UnsupportedModelError` naming what it found.

    Args:
        model: the gpytorch model (float64 recommended: float32 models use gpytorch's 1e-4 jitter).
        likelihood: its likelihood.
        verify: compare the export with ``likelihood(model(z))`` at probe inputs and raise if they differ
            (catches a ``forward`` that does more than ``MVN(mean_module(z), covar_module(z))``).

    Returns:
        :class:`ExportedSVGP` whose ``mean``/``var``/``jac`` take one input row ``z [n_in]``.
    """
    params, meta = svgp_parameters(model, likelihood)
    exported = ExportedSVGP.from_parameters(params, meta)
    if verify:
        _verify(model, likelihood, exported, params)
    return exported


def svgp_parameters(model: Any, likelihood: Any) -> tuple[SVGPParameters, dict[str, Any]]:
    """Read the export's parameters out of a gpytorch model (see :func:`export_svgp` for what is supported)."""
    import gpytorch
    import torch
    from linear_operator.utils.cholesky import psd_safe_cholesky

    from gpytorch.variational import IndependentMultitaskVariationalStrategy, VariationalStrategy

    if not isinstance(model, gpytorch.models.ApproximateGP):
        raise UnsupportedModelError(f"expected a gpytorch ApproximateGP, found {type(model).__name__}",
                                    found=type(model).__name__)
    strategy = model.variational_strategy
    num_tasks: int | None = None
    if type(strategy) is IndependentMultitaskVariationalStrategy:
        base = strategy.base_variational_strategy
        num_tasks = int(strategy.num_tasks)
    else:
        base = strategy
    if type(base) is not VariationalStrategy:
        what = type(base).__name__
        hint = " (the export needs the whitened VariationalStrategy)" if "Unwhitened" in what else ""
        outer = f" inside {type(strategy).__name__}" if base is not strategy else ""
        raise UnsupportedModelError(f"unsupported variational strategy {what}{outer}{hint}; supported: "
                                    "VariationalStrategy, IndependentMultitaskVariationalStrategy over it",
                                    found=what)
    if not bool(base.updated_strategy.item()):
        raise UnsupportedModelError("VariationalStrategy.updated_strategy is False (a pre-whitening checkpoint); "
                                    "evaluate the model once so gpytorch whitens it, then export",
                                    found="VariationalStrategy(updated_strategy=False)")
    if not bool(base.variational_params_initialized.item()):
        raise UnsupportedModelError("the variational parameters were never initialised (the model was never "
                                    "evaluated): gpytorch would overwrite them at the first call; train or "
                                    "evaluate the model once before exporting",
                                    found="VariationalStrategy(variational_params_initialized=0)")

    with torch.no_grad():
        Z = base.inducing_points.detach().to(torch.float64)
        batch = tuple(Z.shape[:-2])
        if len(batch) > 1:
            raise UnsupportedModelError(f"inducing points with batch shape {list(batch)}: at most one batch "
                                        "dimension (one GP per output) is supported", found=f"batch {list(batch)}")
        b = batch[0] if batch else 1
        if num_tasks is not None:
            task_dim = int(strategy.task_dim)
            if batch and task_dim not in (-1, 0):
                raise UnsupportedModelError(f"task_dim={task_dim}: only the batch dimension can be the task "
                                            "dimension", found=f"task_dim={task_dim}")
            if batch and b != num_tasks:
                raise UnsupportedModelError(f"{num_tasks} tasks over a batch of {b} GPs", found=f"batch {b}")
            n_out = num_tasks
        else:
            n_out = b
        m, n_in = int(Z.shape[-2]), int(Z.shape[-1])
        Zb = Z.reshape(-1, m, n_in).expand(n_out, m, n_in)

        # mean
        mean_module = model.mean_module
        if type(mean_module) is gpytorch.means.ConstantMean:
            constant = _per_output(mean_module.constant.detach(), n_out, "mean_module.constant")
        elif type(mean_module) is gpytorch.means.ZeroMean:
            constant = np.zeros(n_out)
        else:
            raise UnsupportedModelError(f"unsupported mean {type(mean_module).__name__}; supported: "
                                        "ConstantMean, ZeroMean", found=type(mean_module).__name__)

        # kernel
        kernel = model.covar_module
        if type(kernel) is not gpytorch.kernels.ScaleKernel:
            raise UnsupportedModelError(f"unsupported kernel {_kernel_name(kernel)}; supported: "
                                        "ScaleKernel(RBFKernel)", found=_kernel_name(kernel))
        rbf = kernel.base_kernel
        if type(rbf) is not gpytorch.kernels.RBFKernel:
            raise UnsupportedModelError(f"unsupported kernel {_kernel_name(kernel)}; supported: "
                                        "ScaleKernel(RBFKernel)", found=_kernel_name(kernel))
        for k in (kernel, rbf):
            if k.active_dims is not None:
                raise UnsupportedModelError(f"{type(k).__name__}.active_dims={k.active_dims.tolist()}: kernels "
                                            "over a subset of the inputs are not supported",
                                            found=f"{type(k).__name__}(active_dims=...)")
        ls = rbf.lengthscale.detach().to(torch.float64)  # [*batch, 1, n_in or 1]
        ls = ls.reshape(-1, ls.shape[-1]).numpy()
        if ls.shape[0] not in (1, n_out) or ls.shape[1] not in (1, n_in):
            raise UnsupportedModelError(f"lengthscale of shape {list(rbf.lengthscale.shape)} for {n_out} outputs "
                                        f"of {n_in} inputs", found=f"lengthscale {list(rbf.lengthscale.shape)}")
        lengthscale = np.ascontiguousarray(np.broadcast_to(ls, (n_out, n_in)))
        outputscale = _per_output(kernel.outputscale.detach(), n_out, "covar_module.outputscale")

        # variational distribution q(u) = N(m, S), whitened
        q = base.variational_distribution
        vmean = q.mean.detach().to(torch.float64).reshape(-1, m).expand(n_out, m)
        S = q.covariance_matrix.detach().to(torch.float64).reshape(-1, m, m).expand(n_out, m, m)
        jitter = float(base.jitter_val)

        # K_ZZ exactly as VariationalStrategy.forward forms it
        kzz = kernel(Z).to_dense().to(torch.float64).reshape(-1, m, m)
        L = psd_safe_cholesky(kzz + jitter * torch.eye(m, dtype=torch.float64)).expand(n_out, m, m)
        alpha = torch.linalg.solve_triangular(L.mT, vmean.unsqueeze(-1), upper=True).squeeze(-1)
        chol_s = _factor(S)

        noise = _likelihood_noise(likelihood, n_out, multitask=num_tasks is not None)

    params = SVGPParameters(
        inducing_points=Zb.numpy().copy(), lengthscale=lengthscale, outputscale=outputscale,
        constant=constant, noise=noise, jitter=jitter, chol_kzz=L.numpy().copy(), alpha=alpha.numpy().copy(),
        chol_s=chol_s, variational_mean=vmean.numpy().copy())
    meta = {"strategy": type(strategy).__name__, "kernel": _kernel_name(kernel),
            "ard": int(rbf.lengthscale.shape[-1]) > 1, "mean": type(mean_module).__name__,
            "likelihood": type(likelihood).__name__, "model_dtype": str(base.inducing_points.dtype)}
    return params, meta


def _per_output(t: Any, n_out: int, name: str) -> np.ndarray:
    a = t.double().reshape(-1).numpy()
    if a.size == 1:
        return np.full(n_out, float(a[0]))
    if a.size != n_out:
        raise UnsupportedModelError(f"{name} has {a.size} entries for {n_out} outputs", found=f"{name} {a.size}")
    return a.copy()


def _factor(S: Any) -> np.ndarray:
    """Lower-triangular R with R Rᵀ = S per output: Cholesky, or for a singular S (a delta distribution,
    a collapsed direction) the R factor of a QR of (U·sqrt(Λ))ᵀ, which gives the same R Rᵀ."""
    import torch

    R, info = torch.linalg.cholesky_ex(S)
    out = R.numpy().copy()
    for l in np.flatnonzero(info.numpy()):
        lam, U = np.linalg.eigh(S[l].numpy())
        a = U * np.sqrt(np.clip(lam, 0.0, None))
        out[l] = np.linalg.qr(a.T, mode="r").T
    return out


def _likelihood_noise(likelihood: Any, n_out: int, *, multitask: bool) -> np.ndarray:
    import gpytorch

    lt = type(likelihood)
    if lt is gpytorch.likelihoods.MultitaskGaussianLikelihood:
        if int(likelihood.rank) != 0:
            raise UnsupportedModelError(f"MultitaskGaussianLikelihood(rank={likelihood.rank}) correlates the "
                                        "tasks' noise; the export needs independent noise (rank=0)",
                                        found=f"MultitaskGaussianLikelihood(rank={likelihood.rank})")
        if int(likelihood.num_tasks) != n_out:
            raise UnsupportedModelError(f"likelihood has {likelihood.num_tasks} tasks, the model {n_out} outputs",
                                        found=f"MultitaskGaussianLikelihood(num_tasks={likelihood.num_tasks})")
        noise = np.zeros(n_out)
        if likelihood.has_task_noise:
            noise = noise + _per_output(likelihood.task_noises.detach(), n_out, "likelihood.task_noises")
        if likelihood.has_global_noise:
            noise = noise + _per_output(likelihood.noise.detach(), n_out, "likelihood.noise")
        return noise
    if lt is gpytorch.likelihoods.GaussianLikelihood:
        if multitask:
            raise UnsupportedModelError("GaussianLikelihood with an IndependentMultitaskVariationalStrategy; use "
                                        "MultitaskGaussianLikelihood(num_tasks=..., rank=0)",
                                        found="GaussianLikelihood")
        return _per_output(likelihood.noise.detach(), n_out, "likelihood.noise")
    raise UnsupportedModelError(f"unsupported likelihood {lt.__name__}; supported: GaussianLikelihood, "
                                "MultitaskGaussianLikelihood(rank=0)", found=lt.__name__)


def _kernel_name(k: Any) -> str:
    inner = getattr(k, "base_kernel", None)
    return f"{type(k).__name__}({_kernel_name(inner)})" if inner is not None else type(k).__name__


def per_point(model: Any, values: Any) -> np.ndarray:
    """A gpytorch SVGP's mean or variance at n points -> float64 ``[n, n_out]``: an
    ``IndependentMultitaskVariationalStrategy`` gives ``[n, n_out]``, a batched ``VariationalStrategy`` (one GP
    per output) ``[n_out, n]``, an unbatched one ``[n]``."""
    import torch

    v = values.detach().to(torch.float64)
    if hasattr(model.variational_strategy, "base_variational_strategy") or v.dim() < 2:
        return v.reshape(v.shape[0], -1).numpy()
    return v.reshape(-1, v.shape[-1]).T.numpy()


def _verify(model: Any, likelihood: Any, exported: ExportedSVGP, p: SVGPParameters) -> None:
    """Compare with gpytorch at the inducing points of output 0 and points between them (eval mode)."""
    import torch

    rng = np.random.default_rng(0)
    Z0 = p.inducing_points[0]
    k = min(len(Z0), 16)
    probe = np.concatenate([Z0[:k], Z0[:k] + rng.normal(scale=0.5, size=(k, p.n_in)) * p.lengthscale[0]])
    was = (model.training, likelihood.training)
    model.eval()
    likelihood.eval()
    try:
        strategy = model.variational_strategy
        dtype = getattr(strategy, "base_variational_strategy", strategy).inducing_points.dtype
        with torch.no_grad():
            out = likelihood(model(torch.as_tensor(probe, dtype=dtype)))
            g_mean, g_var = per_point(model, out.mean), per_point(model, out.variance)
    finally:
        model.train(was[0])
        likelihood.train(was[1])
    e_mean = np.asarray(exported.mean.map(len(probe))(probe.T)).T
    e_var = np.asarray(exported.var.map(len(probe))(probe.T)).T
    scale = max(1.0, float(np.max(np.abs(g_mean))), float(np.max(p.outputscale)))
    tol = (1e-7 if dtype == torch.float64 else 1e-3) * scale
    err = max(float(np.max(np.abs(e_mean - g_mean))), float(np.max(np.abs(e_var - g_var))))
    if not np.isfinite(err) or err > tol:
        raise UnsupportedModelError(
            f"the export differs from likelihood(model(z)) by {err:.3g} (> {tol:.1g}): the model's forward "
            "must be MultivariateNormal(mean_module(z), covar_module(z)) of its raw input",
            found=f"{type(model).__name__}.forward")
