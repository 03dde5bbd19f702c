"""The optimal-control problems of eq. 3.15 in CasADi: multiple shooting, stage-wise layout.

Legend (dissertation §3.3.2–3.3.3):

==================  ===========================================================================
code                paper
==================  ===========================================================================
``mu[i]``           μ_i^x, mean latent state at stage i (eq. 3.15), ``mu[0] = q(o_0)``
``S[i]`` / ``s[i]`` Σ_i^x and its lower-triangle vector vech(Σ_i) (scaled by ``sigma_scale``)
``vt[i]``           v_i / u_scale, the feedforward control (eq. 3.11), dimensionless
``tau[i]``          τ_i / u_scale, the back-off of eq. 3.14 as a decision variable (``exact``)
``K``, ``x_r``      feedback gain and reference of u_i = K(μ_i − x_r) + v_i (eq. 3.11)
``x_g``, ``Q``      goal and state weight of the cost (eq. 3.13)
``A``               J_x + J_u K, so that J Σ̃ Jᵀ = A Σ Aᵀ for Σ̃ of eq. 3.12
``c``               Φ⁻¹(1 − (1 − p_u)/(2 n_u)): Boole's inequality over the 2 n_u half-spaces of the box
``t[i]``            c·sqrt(K_j Σ_i K_jᵀ), the tightening of eq. 3.14 per control j
==================  ===========================================================================

Propagation (eq. 3.10, 3.12): Σ_{i+1} = diag σ²(μ_i, u_i) + A_i Σ_i A_iᵀ, A_i = ∂μ_pred/∂x + ∂μ_pred/∂u · K.

Chance constraints (eq. 3.14): lb_j + t_ij ≤ u_ij ≤ ub_j − t_ij. We use Φ⁻¹ of the per-half-space level
(eq. 3.14's √2 belongs to the erf form, Φ⁻¹(δ) = √2 erf⁻¹(2δ − 1)). In ``exact`` mode the square root
of K Σ Kᵀ has an unbounded derivative at 0 and no value once an iterate makes Σ indefinite, so a back-off
variable τ_ij ≥ 0 per control carries it, with the smooth, exactly equivalent constraints

    u_ij + τ_ij ≤ ub_j,    u_ij − τ_ij ≥ lb_j,    τ_ij² − c² K_j Σ_i K_jᵀ ≥ 0,    τ_ij ≥ 0

(τ ≥ 0 and τ² ≥ c²σ² is τ ≥ cσ). The tempting single form (ub − u)² ≥ c²σ² with u ≤ ub is equivalent
too, but its spurious branch u ≥ ub + cσ makes the feasible set fall apart around an infeasible start
(IPOPT then lands in restoration) and its gradient vanishes at u = ub.

``exact``: μ, Σ and v are all decision variables; J and σ² depend on them (the dissertation's NLP).
``fast`` (zero-order, Lahr et al. 2023): only μ and v are decision variables; Σ and t are evaluated
along the previous, shifted plan and enter the bounds as numbers, re-linearised every step.

Cost: Σ_{i=1}^{N} w_i (‖μ_i − x_g‖²_Q + tr(Q Σ_i)) + Σ_{i=0}^{N−1} ‖u_i / u_scale‖²_R,
w_i = 1 and w_N = ``terminal_weight`` (eq. 3.1a's l_f; 0 gives eq. 3.15's sum to N − 1; the i = 0 term is
a constant). In ``fast`` mode tr(QΣ) is a constant of the NLP and is reported, not optimised.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from statistics import NormalDist

from ._dynamics import LatentDynamics
from ._params import MPCParams


def vech_index(n: int) -> list[tuple[int, int]]:
    """(row, col) of vech: the lower triangle, column by column."""
    return [(i, j) for j in range(n) for i in range(j, n)]


def _unvech(s, n: int, sym=ca.SX):
    S = sym.zeros(n, n)
    for k, (i, j) in enumerate(vech_index(n)):
        S[i, j] = s[k]
        if i != j:
            S[j, i] = s[k]
    return S


def _unvech_np(s: np.ndarray, n: int) -> np.ndarray:
    """vech columns [n_s, T] -> symmetric matrices [T, n, n]."""
    s = np.asarray(s, dtype=np.float64)
    out = np.zeros((s.shape[1], n, n))
    for k, (i, j) in enumerate(vech_index(n)):
        out[:, i, j] = s[k]
        out[:, j, i] = s[k]
    return out


def _vech(S, n: int):
    return ca.vertcat(*[S[i, j] for (i, j) in vech_index(n)])


def quantile(p_u: float, n_u: int) -> float:
    """c of eq. 3.14 for a joint box probability p_u (Boole: each of 2 n_u half-spaces gets (1 − p_u)/(2 n_u))."""
    return float(NormalDist().inv_cdf(1.0 - (1.0 - p_u) / (2 * n_u)))


@dataclass
class Layout:
    """Index bookkeeping of the stage-wise decision vector w and constraint vector g."""

    n_x: int
    n_u: int
    N: int
    exact: bool

    @property
    def n_s(self) -> int:
        return self.n_x * (self.n_x + 1) // 2 if self.exact else 0

    @property
    def n_c(self) -> int:  # control-part rows per stage: vt (and tau in exact mode)
        return 2 * self.n_u if self.exact else self.n_u

    @property
    def stage_w(self) -> int:  # [mu, s, vt, tau]
        return self.n_x + self.n_s + self.n_c

    @property
    def final_w(self) -> int:  # [mu, s]
        return self.n_x + self.n_s

    @property
    def n_w(self) -> int:
        return self.N * self.stage_w + self.final_w

    @property
    def stage_g(self) -> int:  # [gap mu, gap s, u/u_scale (+ tau), (u/u_scale − tau, tau² − c²σ²/u_scale²)]
        return self.n_x + self.n_s + self.n_u + (2 * self.n_u if self.exact else 0)

    @property
    def n_g(self) -> int:
        return self.N * self.stage_g

    def split_w(self, w):
        """w -> (mu [n_x, N+1], s [n_s, N+1] or None, ctrl [n_c, N]) for CasADi or numpy w; ctrl is vt, with tau
        below it in exact mode."""
        nx, ns, nu, N = self.n_x, self.n_s, self.n_u, self.N
        if isinstance(w, np.ndarray):
            st = w[: N * self.stage_w].reshape(N, self.stage_w).T
            fin = w[N * self.stage_w:]
            mu = np.concatenate([st[:nx], fin[:nx, None]], axis=1)
            s = np.concatenate([st[nx:nx + ns], fin[nx:, None]], axis=1) if ns else None
            return mu, s, st[nx + ns:]
        st = ca.reshape(w[: N * self.stage_w], self.stage_w, N)
        fin = w[N * self.stage_w:]
        mu = ca.horzcat(st[:nx, :], fin[:nx])
        s = ca.horzcat(st[nx:nx + ns, :], fin[nx:]) if ns else None
        return mu, s, st[nx + ns:, :]

    def join_w(self, mu: np.ndarray, s: np.ndarray | None, ctrl: np.ndarray) -> np.ndarray:
        parts = [mu[:, :self.N]] + ([s[:, :self.N]] if self.n_s else []) + [ctrl]
        st = np.concatenate(parts, axis=0).T.reshape(-1)
        fin = np.concatenate([mu[:, self.N]] + ([s[:, self.N]] if self.n_s else []))
        return np.concatenate([st, fin])

    def shift_index_w(self, k: int) -> np.ndarray:
        """Indices i with shift_w applied k times == w[i] (one gather instead of k reshapes)."""
        return _shift_index(self, k, self.n_w, self.shift_w)

    def shift_index_g(self, k: int) -> np.ndarray:
        return _shift_index(self, k, self.n_g, self.shift_g)

    def shift_w(self, w: np.ndarray) -> np.ndarray:
        """The plan one stage later: stages 1..N−1, then the last stage repeated from the final state."""
        mu, s, vt = self.split_w(w)
        mu2 = np.concatenate([mu[:, 1:], mu[:, -1:]], axis=1)
        s2 = None if s is None else np.concatenate([s[:, 1:], s[:, -1:]], axis=1)
        vt2 = np.concatenate([vt[:, 1:], vt[:, -1:]], axis=1)
        return self.join_w(mu2, s2, vt2)

    def shift_g(self, lam: np.ndarray) -> np.ndarray:
        st = lam.reshape(self.N, self.stage_g)
        return np.concatenate([st[1:], st[-1:]]).reshape(-1)

    def g_rows(self, part: str) -> np.ndarray:
        """Row indices of one constraint block over all stages: gap_mu, gap_s, u (exact: u + tau), u_lo
        (exact: u − tau), h (exact: tau² − c²σ²)."""
        nx, ns, nu = self.n_x, self.n_s, self.n_u
        offs = {"gap_mu": (0, nx), "gap_s": (nx, ns), "u": (nx + ns, nu), "u_lo": (nx + ns + nu, nu),
                "h": (nx + ns + 2 * nu, nu)}
        o, n = offs[part]
        return (np.arange(self.N)[:, None] * self.stage_g + o + np.arange(n)[None, :]).reshape(-1)

    def w_rows(self, part: str, stage: int) -> np.ndarray:
        nx, ns = self.n_x, self.n_s
        base = stage * self.stage_w
        o, n = {"mu": (0, nx), "s": (nx, ns), "vt": (nx + ns, self.n_u), "tau": (nx + ns + self.n_u, self.n_u)}[part]
        return base + o + np.arange(n)


def split_report(a: np.ndarray, lay: Layout) -> tuple[np.ndarray, ...]:
    """The stacked output of ``report`` -> (vech Σ [n_s, N+1], t [n_u, N], trq, u [n_u, N], var [n_x, N], jac,
    t_next [n_u, N])."""
    nx, nu, N = lay.n_x, lay.n_u, lay.N
    ns = nx * (nx + 1) // 2
    a = np.asarray(a, dtype=np.float64).reshape(-1)
    sizes = [ns * (N + 1), nu * N, 1, nu * N, nx * N, nx * (nx + nu) * N, nu * N]
    parts = np.split(a, np.cumsum(sizes)[:-1])
    shapes = [(N + 1, ns), (N, nu), None, (N, nu), (N, nx), (N, nx * (nx + nu)), (N, nu)]
    return tuple(parts[i][0] if shapes[i] is None else parts[i].reshape(shapes[i]).T for i in range(7))


def _shift_index(lay: Layout, k: int, n: int, shift) -> np.ndarray:
    idx = np.arange(n, dtype=np.float64)
    for _ in range(k):
        idx = shift(idx)
    return idx.astype(np.int64)


@dataclass
class ParamLayout:
    """The NLP parameter vector p = [x_g, x_r, q, r, w_N, vec K, (c)]."""

    n_x: int
    n_u: int
    exact: bool

    @property
    def size(self) -> int:
        return 3 * self.n_x + self.n_u + 1 + self.n_u * self.n_x + (1 if self.exact else 0)

    def split(self, p):
        nx, nu = self.n_x, self.n_u
        o = 0
        out = {}
        for name, n in [("x_g", nx), ("x_r", nx), ("q", nx), ("r", nu), ("w_N", 1), ("K", nu * nx)] + (
                [("c", 1)] if self.exact else []):
            out[name] = p[o:o + n]
            o += n
        out["K"] = ca.reshape(out["K"], nu, nx) if not isinstance(p, np.ndarray) else out["K"].reshape(nx, nu).T
        return out

    def join(self, *, x_g, x_r, q, r, w_N, K, c=None) -> np.ndarray:
        parts = [x_g, x_r, q, r, [w_N], np.asarray(K, dtype=np.float64).T.reshape(-1)]
        if self.exact:
            parts += [[c]]
        return np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1) for a in parts])


@dataclass
class OCP:
    """What the solver needs: the NLP, its layout, an optional constant Hessian, and (fast) the propagation."""

    nlp: dict
    layout: Layout
    params: ParamLayout
    u_scale: np.ndarray
    sigma_scale: float
    gn_hessian: ca.Function | None
    linearise: ca.Function  # (mu [n_x, N+1], vt [n_u, N], p) -> (var [n_x, N], jac, u [n_u, N])
    recurse: ca.Function  # (vech Σ0, var, jac, p, c) -> (vech Σ [n_s, N+1], t [n_u, N], tr(QΣ) cost)
    report: ca.Function  # (mu, vt, p, vech Σ0, c) -> (vech Σ, t, tr(QΣ), u, var, jac): both, along a new plan
    rollout: ca.Function  # (x0, vt [n_u, N], p) -> mu [n_x, N+1]: the mean dynamics under the control law
    stage: ca.Function


def build_ocp(dyn: LatentDynamics, params: MPCParams, u_scale: np.ndarray, *, expand_variance: bool = False) -> OCP:
    """Build the NLP of ``params.mode``. ``expand_variance`` writes the GP variance as SX scalar operations
    instead of MX matrix products: ~2 m² n_x lines of straight-line code per stage and far more in its
    Hessian (measured, m = 100: gcc -O1 had not finished the exact-mode library after 25 minutes), so the
    default keeps it in MX, compiled as loops over constant arrays."""
    exact = params.mode == "exact"
    nx, nu, N = dyn.n_x, dyn.n_u, params.horizon
    lay = Layout(nx, nu, N, exact)
    par = ParamLayout(nx, nu, exact)
    # the mean and its Jacobian cost O(m n_in) scalar operations: SX is fastest, in the VM and compiled; the
    # variance costs O(m²) in dense products: MX keeps them as matrix operations
    mean_f, jac_f = _sx(dyn.mean), _sx(dyn.jac)
    var_f = _sx(dyn.var) if expand_variance else dyn.var
    usc = ca.DM(u_scale)
    # a typical one-step variance sets the scale of the Σ variables (keeps the NLP well scaled)
    sigma_scale = float(max(np.max(np.asarray(dyn.var(np.zeros(nx), np.zeros(nu)))), 1e-12)) * max(N, 1)

    # ---- stage function -------------------------------------------------------------------------------------
    Sym = ca.MX if (exact and not var_f.is_a("SXFunction")) else ca.SX
    mu = Sym.sym("mu", nx)
    vt = Sym.sym("vt", nu)
    Kv = Sym.sym("K", nu * nx)
    xr = Sym.sym("x_r", nx)
    K = ca.reshape(Kv, nu, nx)
    u = ca.mtimes(K, mu - xr) + usc * vt
    if exact:
        s = Sym.sym("s", lay.n_s)
        tau = Sym.sym("tau", nu)
        c = Sym.sym("c")
        Sig = _unvech(s * sigma_scale, nx, Sym)
        J = jac_f(mu, u)
        A = J[:, :nx] + ca.mtimes(J[:, nx:], K)
        S_next = ca.diag(var_f(mu, u)) + ca.mtimes([A, Sig, A.T])
        su2 = ca.diag(ca.mtimes([K, Sig, K.T]))
        h = tau ** 2 - c ** 2 * su2 / usc ** 2
        stage = ca.Function("mpc_stage", [mu, s, vt, tau, Kv, xr, c],
                            [mean_f(mu, u), _vech(S_next, nx) / sigma_scale, u / usc + tau, u / usc - tau, h],
                            ["mu", "s", "vt", "tau", "K", "x_r", "c"], ["mu_next", "s_next", "u_up", "u_lo", "h"])
    else:
        stage = ca.Function("mpc_stage", [mu, vt, Kv, xr], [mean_f(mu, u), u / usc],
                            ["mu", "vt", "K", "x_r"], ["mu_next", "u"])

    # ---- NLP over the horizon (MX over the mapped stage function) -----------------------------------------
    w = ca.MX.sym("w", lay.n_w)
    p = ca.MX.sym("p", par.size)
    P = par.split(p)
    MU, SS, CT = lay.split_w(w)
    VT = CT[:nu, :]
    stages = stage.map(N, "serial")
    rep = lambda a: ca.repmat(a, 1, N)  # noqa: E731
    if exact:
        mu_n, s_n, UP, LO, H = stages(MU[:, :N], SS[:, :N], VT, CT[nu:, :], rep(ca.vec(P["K"])), rep(P["x_r"]),
                                      rep(P["c"]))
        G = ca.vertcat(MU[:, 1:] - mu_n, SS[:, 1:] - s_n, UP, LO, H)
    else:
        mu_n, U = stages(MU[:, :N], VT, rep(ca.vec(P["K"])), rep(P["x_r"]))
        G = ca.vertcat(MU[:, 1:] - mu_n, U)
    g = ca.vec(G)
    # the cost's controls are linear in (μ, v): build them directly, not through the stage map (cheap gradient)
    U_cost = ca.mtimes(P["K"], MU[:, :N] - ca.repmat(P["x_r"], 1, N)) / ca.repmat(usc, 1, N) + VT
    f = _cost(MU, SS, U_cost, P, lay, sigma_scale, ca.MX)
    nlp = {"x": w, "p": p, "f": f, "g": g}

    gn = None
    if params.resolved_hessian == "gauss-newton":
        ws = ca.SX.sym("w", lay.n_w)
        ps = ca.SX.sym("p", par.size)
        Ps = par.split(ps)
        MUs, SSs, CTs = lay.split_w(ws)
        Us = ca.mtimes(Ps["K"], MUs[:, :N] - ca.repmat(Ps["x_r"], 1, N)) / ca.repmat(usc, 1, N) + CTs[:nu, :]
        fs = _cost(MUs, SSs, Us, Ps, lay, sigma_scale, ca.SX)
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", lay.n_g)
        H = lam_f * ca.hessian(fs, ws)[0]
        # sqpmethod takes the full symmetric matrix, IPOPT its upper triangle
        H = ca.triu(H) if params.resolved_solver == "ipopt" else H
        gn = ca.Function("nlp_hess_l", [ws, ps, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"],
                         ["triu_hess_gamma_x_x" if params.resolved_solver == "ipopt" else "hess_gamma_x_x"])

    # the propagation keeps the variance as MX matrix products: compiled, loops over constant arrays beat
    # 40k lines of straight-line SX (measured: same speed, a quarter of the compile time)
    linearise, recurse, report = _propagation(dyn, lay, par, u_scale, mean_f, dyn.var, jac_f)
    # a dynamically feasible initial guess for a solve without a warm start
    xs, vs, ps = ca.SX.sym("x", nx), ca.SX.sym("vt", nu), ca.SX.sym("p", par.size)
    Pr = par.split(ps)
    step = ca.Function("mean_step", [xs, vs, ps], [mean_f(xs, ca.mtimes(Pr["K"], xs - Pr["x_r"]) + usc * vs)])
    x0m, vtm, pm = ca.MX.sym("x0", nx), ca.MX.sym("vt", nu, N), ca.MX.sym("p", par.size)
    traj = step.mapaccum("mean_rollout", N)(x0m, vtm, ca.repmat(pm, 1, N))
    rollout = ca.Function("mpc_rollout", [x0m, vtm, pm], [ca.horzcat(x0m, traj)], ["x0", "vt", "p"], ["mu"])
    return OCP(nlp=nlp, layout=lay, params=par, u_scale=np.asarray(u_scale, dtype=np.float64),
               sigma_scale=sigma_scale if exact else 1.0, gn_hessian=gn, linearise=linearise, recurse=recurse,
               report=report, rollout=rollout, stage=stage)


def _sx(f: ca.Function) -> ca.Function:
    """The SX form of a Function where it has one (MX graphs of plain operations expand)."""
    if f.is_a("SXFunction"):
        return f
    try:
        return f.expand()
    except RuntimeError:
        return f


def _cost(MU, SS, U, P, lay: Layout, sigma_scale: float, Sym):
    N = lay.N
    q = P["q"]
    d = MU[:, 1:] - ca.repmat(P["x_g"], 1, N)
    weights = ca.horzcat(Sym.ones(1, N - 1), P["w_N"]) if N > 1 else P["w_N"]
    per_stage = ca.sum1(ca.repmat(q, 1, N) * d ** 2)
    if SS is not None:
        diag_rows = [k for k, (i, j) in enumerate(vech_index(lay.n_x)) if i == j]
        tr = ca.sum1(ca.repmat(q, 1, N) * SS[diag_rows, 1:]) * sigma_scale
        per_stage = per_stage + tr
    cost = ca.sum2(per_stage * weights)
    cost = cost + ca.sum2(ca.sum1(ca.repmat(P["r"], 1, N) * U ** 2))
    return cost


def _propagation(dyn: LatentDynamics, lay: Layout, par: ParamLayout, u_scale, mean_f, var_f, jac_f
                 ) -> tuple[ca.Function, ca.Function, ca.Function]:
    """Σ and the tightening along a given plan (eq. 3.10b, 3.12, 3.14), in two parts: ``linearise`` evaluates
    σ² and J at every stage of a plan (the costly part: one batched call per control step) and ``recurse``
    runs Σ_{i+1} = diag σ²_i + A_i Σ_i A_iᵀ from Σ_0 (cheap), so the zero-order step can reuse the values of
    the previous plan shifted by one stage.

    ``linearise(mu [n_x, N+1], vt [n_u, N], p) -> (var [n_x, N], jac [n_x (n_x+n_u), N], u [n_u, N] m/s)``;
    ``recurse(vech Σ0, var, jac, p, c) -> (vech Σ [n_s, N+1], t [n_u, N] m/s, Σ w_i tr(QΣ_i))``.
    """
    nx, nu, N = lay.n_x, lay.n_u, lay.N
    ns = nx * (nx + 1) // 2
    usc = ca.DM(u_scale)
    s = ca.SX.sym("s", ns)
    v = ca.SX.sym("var", nx)
    Jv = ca.SX.sym("J", nx * (nx + nu))
    Kv = ca.SX.sym("K", nu * nx)
    K = ca.reshape(Kv, nu, nx)
    J = ca.reshape(Jv, nx, nx + nu)
    Sig = _unvech(s, nx)
    A = J[:, :nx] + ca.mtimes(J[:, nx:], K)
    s_next = _vech(ca.diag(v) + ca.mtimes([A, Sig, A.T]), nx)
    su2 = ca.diag(ca.mtimes([K, Sig, K.T]))
    step = ca.Function("cov_step", [s, v, Jv, Kv], [s_next, su2])
    acc = step.mapaccum("cov_acc", N)

    mu = ca.MX.sym("mu", nx, N + 1)
    vt = ca.MX.sym("vt", nu, N)
    p = ca.MX.sym("p", par.size)
    P = par.split(p)
    U = ca.mtimes(P["K"], mu[:, :N] - ca.repmat(P["x_r"], 1, N)) + ca.repmat(usc, 1, N) * vt
    V = var_f.map(N)(mu[:, :N], U)
    Jall = jac_f.map(N)(mu[:, :N], U)  # [n_x, (n_x + n_u) N]
    Jcols = ca.reshape(Jall, nx * (nx + nu), N)
    linearise = ca.Function("mpc_linearise", [mu, vt, p], [V, Jcols, U], ["mu", "vt", "p"], ["var", "jac", "u"])

    s0 = ca.MX.sym("s0", ns)
    Vs = ca.MX.sym("var", nx, N)
    Js = ca.MX.sym("jac", nx * (nx + nu), N)
    c = ca.MX.sym("c")
    S_next, SU2 = acc(s0, Vs, Js, ca.repmat(ca.vec(P["K"]), 1, N))
    S_all = ca.horzcat(s0, S_next)
    t = c * ca.sqrt(ca.fmax(SU2, 0))
    diag_rows = [k for k, (i, j) in enumerate(vech_index(nx)) if i == j]
    weights = ca.horzcat(ca.MX.ones(1, N - 1), P["w_N"]) if N > 1 else P["w_N"]
    trq = ca.sum2(ca.sum1(ca.repmat(P["q"], 1, N) * S_all[diag_rows, 1:]) * weights)
    recurse = ca.Function("mpc_recurse", [s0, Vs, Js, p, c], [S_all, t, trq],
                          ["s0", "var", "jac", "p", "c"], ["s", "t", "trq"])
    # both at once along a new plan (one call per control step)
    V1, J1, U1 = linearise(mu, vt, p)
    S1, t1, q1 = recurse(s0, V1, J1, p, c)
    # the next step's zero-order tightening (plan shifted by one stage, Σ_0 = 0) in the same call
    shift = lambda a: ca.horzcat(a[:, 1:], a[:, -1]) if N > 1 else a  # noqa: E731
    _, t_next, _ = recurse(ca.MX.zeros(ns), shift(V1), shift(J1), p, c)
    # one stacked output: a single conversion per call in the control loop (split by ``split_report``)
    report = ca.Function("mpc_report", [mu, vt, p, s0, c],
                         [ca.vertcat(ca.vec(S1), ca.vec(t1), q1, ca.vec(U1), ca.vec(V1), ca.vec(J1), ca.vec(t_next))],
                         ["mu", "vt", "p", "s0", "c"], ["stacked"])
    return linearise, recurse, report
