"""Latent dynamics the planner uses: x_{t+1} ~ N(f(x_t, u_t), diag(σ²(x_t, u_t))) as CasADi Functions.

Legend: ``x`` -> x_t [n_x] (latent, the world model's normalised units), ``u`` -> u_t [n_u] (env action,
m/s), ``mean`` -> μ_pred of eq. 3.10a, ``var`` -> diag Σ(μ̃) of eq. 3.10b (GP variance plus noise),
``jac`` -> ∇μ_pred of eq. 3.10b, the Jacobian of the *full* state map w.r.t. (x, u) [n_x, n_x + n_u].
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ._errors import PlannerConfigError
from ._export import ExportedSVGP, export_svgp


@dataclass
class LatentDynamics:
    """Gaussian one-step latent dynamics for the MPC.

    Attributes:
        n_x, n_u: latent and control dimensions.
        mean: ``(x [n_x], u [n_u]) -> [n_x]`` mean of x_{t+1}.
        var: ``(x, u) -> [n_x]`` variance of x_{t+1} per latent dimension (latent plus noise).
        jac: ``(x, u) -> [n_x, n_x + n_u]`` Jacobian of ``mean``.
        latent_var: ``(x, u) -> [n_x]`` model (epistemic) variance without the noise, or ``None``.
        prior_var: ``[n_x]`` the ceiling of ``latent_var`` far from data (GP prior variance), or ``None``.
        fingerprint: identifies the numbers (keys the compiled-code cache).
    """

    n_x: int
    n_u: int
    mean: ca.Function
    var: ca.Function
    jac: ca.Function
    latent_var: ca.Function | None = None
    prior_var: np.ndarray | None = None
    fingerprint: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("mean", "var", "jac"):
            f = getattr(self, name)
            if f.n_in() != 2 or f.size1_in(0) != self.n_x or f.size1_in(1) != self.n_u:
                raise PlannerConfigError(f"expected a Function of (x [{self.n_x}], u [{self.n_u}]), got {f}",
                                         key=f"dynamics.{name}")
        if self.mean.size_out(0) != (self.n_x, 1) or self.var.size_out(0) != (self.n_x, 1):
            raise PlannerConfigError(f"mean and var must return [{self.n_x}]", key="dynamics")
        if self.jac.size_out(0) != (self.n_x, self.n_x + self.n_u):
            raise PlannerConfigError(f"jac must return [{self.n_x}, {self.n_x + self.n_u}]", key="dynamics.jac")
        if not self.fingerprint:
            h = hashlib.sha256()
            for f in (self.mean, self.var, self.jac):
                h.update(f.serialize().encode())
            self.fingerprint = h.hexdigest()


def gp_dynamics(exported: ExportedSVGP, n_x: int, *, input_shift: Any = None, input_scale: Any = None,
                predicts_increment: bool = True) -> LatentDynamics:
    """Wrap an exported SVGP as latent dynamics (CONTRACTS.md: models -> planning).

    The GP input is ``z = ([x, u] - input_shift) / input_scale``; its output is the increment
    ``x_{t+1} - x_t`` when ``predicts_increment`` (then ``mean = x + gp(z)``), else ``x_{t+1}``.
    """
    n_in = exported.n_in
    n_u = n_in - n_x
    if n_u < 1 or exported.n_out != n_x:
        raise PlannerConfigError(f"an SVGP of {n_in} inputs and {exported.n_out} outputs cannot model {n_x} latent "
                                 "dimensions (inputs must be n_x + n_u, outputs n_x)", key="n_x")
    shift = np.zeros(n_in) if input_shift is None else _vector(input_shift, n_in, "input_shift")
    scale = np.ones(n_in) if input_scale is None else _vector(input_scale, n_in, "input_scale")
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0) or not np.all(np.isfinite(shift)):
        raise PlannerConfigError(f"must be finite and input_scale > 0, got shift {shift}, scale {scale}",
                                 key="input_scale")
    x = ca.MX.sym("x", n_x)
    u = ca.MX.sym("u", n_u)
    z = (ca.vertcat(x, u) - ca.DM(shift)) / ca.DM(scale)
    g_mean = exported.mean(z)
    mean = x + g_mean if predicts_increment else g_mean
    jac = ca.mtimes(exported.jac(z), ca.diag(ca.DM(1.0 / scale)))
    if predicts_increment:
        jac = jac + ca.horzcat(ca.DM.eye(n_x), ca.DM.zeros(n_x, n_u))
    names = ["x", "u"]
    h = hashlib.sha256(exported.fingerprint.encode())
    h.update(shift.tobytes() + scale.tobytes() + bytes([predicts_increment]))
    return LatentDynamics(
        n_x=n_x, n_u=n_u,
        mean=ca.Function("latent_mean", [x, u], [mean], names, ["mean"]),
        var=ca.Function("latent_var", [x, u], [exported.var(z)], names, ["var"]),
        jac=ca.Function("latent_jac", [x, u], [jac], names, ["jac"]),
        latent_var=ca.Function("latent_model_var", [x, u], [exported.latent_var(z)], names, ["latent_var"]),
        prior_var=np.asarray(exported.prior_var, dtype=np.float64).copy(),
        fingerprint=h.hexdigest(),
        meta={"kind": "svgp", "predicts_increment": bool(predicts_increment), **exported.meta},
    )


def latent_gp_dynamics(latent_gp: Any) -> LatentDynamics:
    """Latent dynamics from a ``tactrl.models.LatentSVGP`` (or anything with its attributes): exports float64
    copies of ``.model``/``.likelihood`` (the user's objects are left as they are) and composes
    ``input_shift``, ``input_scale`` and ``predicts_increment`` (CONTRACTS.md)."""
    import copy

    for name in ("model", "likelihood", "input_shift", "input_scale"):
        if not hasattr(latent_gp, name):
            raise PlannerConfigError(f"{type(latent_gp).__name__} has no attribute {name!r} (expected a LatentSVGP)",
                                     key=name)
    shift = _as_numpy(latent_gp.input_shift)
    scale = _as_numpy(latent_gp.input_scale)
    # CONTRACTS.md: the planner exports the float64 model (float32 gpytorch adds a 1e-4 jitter)
    model = copy.deepcopy(latent_gp.model).double()
    likelihood = copy.deepcopy(latent_gp.likelihood).double()
    exported = export_svgp(model, likelihood)
    n_x = int(exported.n_out)
    return gp_dynamics(exported, n_x, input_shift=shift, input_scale=scale,
                       predicts_increment=bool(getattr(latent_gp, "predicts_increment", True)))


def linear_gaussian_dynamics(A: Any, B: Any, c: Any = None, noise_var: Any = None) -> LatentDynamics:
    """x_{t+1} = A x_t + B u_t + c + w,  w ~ N(0, diag(noise_var)): a linear-Gaussian latent system, for which
    the Taylor propagation of eq. 3.10 is exact."""
    A = np.atleast_2d(np.asarray(A, dtype=np.float64))
    B = np.atleast_2d(np.asarray(B, dtype=np.float64))
    n_x, n_u = B.shape
    if A.shape != (n_x, n_x):
        raise PlannerConfigError(f"A must be [{n_x}, {n_x}] for B of shape {list(B.shape)}, got {list(A.shape)}",
                                 key="A")
    c = np.zeros(n_x) if c is None else _vector(c, n_x, "c")
    w = np.zeros(n_x) if noise_var is None else _vector(noise_var, n_x, "noise_var")
    if np.any(w < 0):
        raise PlannerConfigError(f"must be >= 0, got {w}", key="noise_var")
    x = ca.SX.sym("x", n_x)
    u = ca.SX.sym("u", n_u)
    mean = ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u) + ca.DM(c)
    names = ["x", "u"]
    h = hashlib.sha256(b"linear")
    for a in (A, B, c, w):
        h.update(np.ascontiguousarray(a).tobytes())
    return LatentDynamics(
        n_x=n_x, n_u=n_u,
        mean=ca.Function("latent_mean", [x, u], [mean], names, ["mean"]),
        var=ca.Function("latent_var", [x, u], [ca.DM(w) + 0 * x[0]], names, ["var"]),
        jac=ca.Function("latent_jac", [x, u], [ca.DM(np.hstack([A, B])) + 0 * x[0]], names, ["jac"]),
        fingerprint=h.hexdigest(),
        meta={"kind": "linear_gaussian"},
    )


def _vector(v: Any, n: int, key: str) -> np.ndarray:
    a = np.asarray(_as_numpy(v), dtype=np.float64).reshape(-1)
    if a.size == 1 and n > 1:
        a = np.full(n, float(a[0]))
    if a.size != n:
        raise PlannerConfigError(f"expected {n} entries, got {a.size}", key=key)
    return a


def _as_numpy(v: Any) -> np.ndarray:
    if hasattr(v, "detach"):
        v = v.detach().cpu().double().numpy()
    return np.asarray(v, dtype=np.float64)
