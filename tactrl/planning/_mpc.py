"""Receding-horizon chance-constrained MPC over latent dynamics (dissertation eq. 3.11–3.15, §3.4.6).

Legend: ``x`` -> μ_0^x = q(o_0) (the filtered latent), ``goal`` -> x_g, ``reference`` -> x_r of eq. 3.11
(default: the goal), ``K`` -> the feedback gain of eq. 3.11, ``plan.mean`` -> μ_{0:N}, ``plan.cov`` ->
Σ_{0:N}, ``plan.v`` -> v_{0:N−1}, ``plan.u`` -> u_i = K(μ_i − x_r) + v_i, ``plan.tightening`` -> the
eq. 3.14 back-off c·sqrt(K_j Σ_i K_jᵀ).

Control bounds: the cable env bounds the speed, ‖u‖ ≤ ``max_speed_m_per_s``; the chance constraints of
eq. 3.14 need a polytope, so the planner uses the largest box inside that disc, |u_j| ≤ max_speed/√n_u
(or an explicit ``u_lower``/``u_upper``). Every command leaves the planner finite and inside the box.

Solvers: ``fast`` takes one Gauss-Newton SQP step per control step from the shifted primal-dual plan
(the real-time iteration; an episode's first solve iterates ``cold_iter`` sqpmethod steps from a mean
rollout); ``exact`` runs IPOPT with the exact Hessian, warm-started from the shifted plan with a small,
adaptive barrier parameter.

Failures: a solve that fails (status mapped in ``_solver.STATUS_MAP``; infeasible tightening; non-finite
values) applies the previous plan shifted by one step (``FALLBACK``); after ``max_failures`` consecutive
failures, or with no plan to fall back on, the command is zero velocity (``SAFE_STOP``).

Deviations from eq. 3.15, each a setting: the cost adds the terminal term of eq. 3.1a (``terminal_weight``
= 1; 0 gives eq. 3.15, whose v_{N−1} is then free), and the chance constraints use Φ⁻¹ of the Boole level
per half-space (see ``_ocp``).
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from ._compile import compile_functions
from ._dynamics import LatentDynamics
from ._errors import PlannerConfigError
from ._ocp import OCP, Layout, _unvech_np, build_ocp, quantile, split_report
from ._params import MPCParams
from ._solver import NLPSolver, RTISolver

log = logging.getLogger(__name__)


class PlanStatus(IntEnum):
    """What happened at a control step (the value is what ``("plan","status")`` holds)."""

    SOLVED = 0  # the NLP converged
    ITERATION_LIMIT = 1  # a finite, feasible iterate at the iteration limit (the real-time iteration's normal case)
    FOLLOWING = 2  # receding="plan": executing the stored plan, no solve at this step
    FALLBACK = 3  # the solve failed: the previous plan, shifted, is applied
    SAFE_STOP = 4  # max_failures consecutive failures, or nothing to fall back on: zero velocity


@dataclass
class Plan:
    """One MPC plan (numpy float64). Shapes: N = horizon."""

    mean: np.ndarray  # [N+1, n_x] μ_{0:N}
    cov: np.ndarray  # [N+1, n_x, n_x] Σ_{0:N}
    v: np.ndarray  # [N, n_u] feedforward, m/s
    u: np.ndarray  # [N, n_u] nominal controls K(μ_i − x_r) + v_i, m/s
    tightening: np.ndarray  # [N, n_u] eq. 3.14 back-off, m/s
    status: PlanStatus
    reason: str = ""
    solver_status: str = ""
    iterations: int = 0
    solve_ms: float = 0.0  # the whole control step: covariance propagation, NLP, checks
    nlp_ms: float = 0.0
    cost: float = float("nan")
    goal_var: np.ndarray | None = None  # GP latent variance at (x_g, u = 0), per latent dim
    goal_uncertain: bool = False
    defect: float = 0.0  # largest shooting gap |μ_{i+1} − f(μ_i, u_i)| left by the solver (latent units)
    clipped: bool = False  # the control law asked for more than the box at this step (the command was clipped)

    @property
    def ok(self) -> bool:
        return self.status in (PlanStatus.SOLVED, PlanStatus.ITERATION_LIMIT, PlanStatus.FOLLOWING)


@dataclass
class _Memory:
    w: np.ndarray | None = None  # last accepted solution (stage-wise w)
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    lin: tuple[np.ndarray, np.ndarray] | None = None  # (var, jac) along the last accepted plan
    t_next: np.ndarray | None = None  # [n_u, N] tightening along that plan shifted by one, from Σ_0 = 0
    plan: Plan | None = None
    age: int = 0  # control steps since `plan` was made
    failures: int = 0
    goal: np.ndarray | None = None
    goal_info: tuple[np.ndarray | None, bool] = (None, False)


@dataclass
class ControlStats:
    steps: int = 0
    solves: int = 0
    failures: int = 0
    fallbacks: int = 0
    safe_stops: int = 0
    reasons: dict[str, int] = field(default_factory=dict)


class ChanceConstrainedMPC:
    """The planner of eq. 3.15 in ``exact`` or ``fast`` (zero-order) mode, with warm starts and fallbacks.

    Args:
        dynamics: :class:`LatentDynamics` (e.g. from :func:`latent_gp_dynamics`).
        params: :class:`MPCParams` or a mapping of its fields.
    """

    def __init__(self, dynamics: LatentDynamics, params: MPCParams | dict | None = None) -> None:
        self.params = p = MPCParams.from_mapping(params or {})
        self.dynamics = dyn = dynamics
        nx, nu = dyn.n_x, dyn.n_u
        self.n_x, self.n_u, self.N = nx, nu, p.horizon
        self.K = self._gain(p.feedback_gain, nx, nu)
        self.q = _per_dim(p.state_weight, nx, "planner.state_weight")
        self.r = _per_dim(p.control_weight, nu, "planner.control_weight")
        lo, hi = self._box(p, nu)
        self.u_lower, self.u_upper = lo, hi
        self.u_scale = (hi - lo) / 2
        self.c = quantile(p.p_u, nu)
        t0 = time.perf_counter()
        self.ocp: OCP = build_ocp(dyn, p, self.u_scale)
        tag = f"mpc_{p.mode}_{dyn.fingerprint[:10]}"
        # warm solver: the real-time iteration (fast) or IPOPT started from the shifted primal-dual plan; cold
        # solver: an episode's first solve, iterated further from a flat guess (the compiled library is shared)
        if p.real_time_iteration:
            self.cold_solver = NLPSolver(self.ocp, p, name=f"mpc_{p.mode}_cold", tag=tag, max_iter=p.cold_iter)
        elif p.resolved_solver == "ipopt":
            self.cold_solver = NLPSolver(self.ocp, p, name=f"mpc_{p.mode}_cold", tag=tag)
        if p.resolved_solver == "rti":
            self.solver = RTISolver(self.ocp, p, self.cold_solver, tag=tag)
        else:
            self.solver = NLPSolver(self.ocp, p, name=f"mpc_{p.mode}", tag=tag, warm_start=True)
        if not (p.real_time_iteration or p.resolved_solver == "ipopt"):
            self.cold_solver = self.solver
        self._linearise, self._recurse, self._report = self.ocp.linearise, self.ocp.recurse, self.ocp.report
        self.compile_info = dict(self.solver.compile_info or self.cold_solver.compile_info or {})
        if p.jit:
            fns, info = compile_functions([self.ocp.linearise, self.ocp.recurse, self.ocp.report], tag=f"{tag}_prop",
                                          flags=p.jit_flags, cache_dir=p.cache_dir)
            self._linearise, self._recurse, self._report = fns["mpc_linearise"], fns["mpc_recurse"], fns["mpc_report"]
            self.compile_info["propagation"] = info
        self.build_s = time.perf_counter() - t0
        self.layout: Layout = self.ocp.layout
        self._templates()
        self._mem = _Memory()
        self.stats = ControlStats()

    # ---- configuration ---------------------------------------------------------------------------------
    def _templates(self) -> None:
        """Index arrays and bound vectors reused at every step (the control loop runs at up to 500 Hz)."""
        lay, N = self.layout, self.N
        self._i_mu0 = lay.w_rows("mu", 0)
        self._i_s0 = lay.w_rows("s", 0) if lay.n_s else None
        self._rows_u = lay.g_rows("u").reshape(N, self.n_u)
        self._lbx = np.full(lay.n_w, -np.inf)
        self._ubx = np.full(lay.n_w, np.inf)
        self._lbg = np.zeros(lay.n_g)
        self._ubg = np.zeros(lay.n_g)
        if lay.n_s:  # exact: u + τ ≤ ub, u − τ ≥ lb, τ² − c²σ² ≥ 0, τ ≥ 0
            self._rows_lo = lay.g_rows("u_lo").reshape(N, self.n_u)
            self._rows_h = lay.g_rows("h").reshape(N, self.n_u)
            self._lbg[self._rows_u] = -np.inf
            self._ubg[self._rows_lo] = np.inf
            self._ubg[self._rows_h] = np.inf
            self._i_tau = np.stack([lay.w_rows("tau", i) for i in range(N)])
            self._lbx[self._i_tau] = 0.0
        self._rows_gap = lay.g_rows("gap_mu")
        self._shift_w: dict[int, np.ndarray] = {}
        self._shift_g: dict[int, np.ndarray] = {}

    def _shifted_w(self, a: np.ndarray, k: int) -> np.ndarray:
        if k not in self._shift_w:
            self._shift_w[k] = self.layout.shift_index_w(k)
        return a[self._shift_w[k]]

    def _shifted_g(self, a: np.ndarray, k: int) -> np.ndarray:
        if k not in self._shift_g:
            self._shift_g[k] = self.layout.shift_index_g(k)
        return a[self._shift_g[k]]

    @staticmethod
    def _gain(K: Any, nx: int, nu: int) -> np.ndarray:
        if K is None:
            return np.zeros((nu, nx))
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (nu, nx) or not np.all(np.isfinite(K)):
            raise PlannerConfigError(f"must be a finite [{nu}][{nx}] matrix (n_u x n_x), got shape {list(K.shape)}",
                                     key="planner.feedback_gain")
        return K

    @staticmethod
    def _box(p: MPCParams, nu: int) -> tuple[np.ndarray, np.ndarray]:
        if p.u_lower is not None:
            lo, hi = np.asarray(p.u_lower, dtype=np.float64), np.asarray(p.u_upper, dtype=np.float64)
            if lo.shape != (nu,):
                raise PlannerConfigError(f"needs {nu} entries (one per control), got {lo.size}", key="planner.u_lower")
            return lo, hi
        half = float(p.max_speed_m_per_s) / np.sqrt(nu)  # the largest box inside the speed disc
        return np.full(nu, -half), np.full(nu, half)

    def set_control_bounds(self, lower: Any, upper: Any) -> None:
        """Replace the control box (m/s) at run time, e.g. a slower speed limit. Bounds that leave no feasible
        control are accepted and make every solve fail (then the fallback and the safe stop apply)."""
        lo = np.asarray(lower, dtype=np.float64).reshape(self.n_u)
        hi = np.asarray(upper, dtype=np.float64).reshape(self.n_u)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise PlannerConfigError("control bounds must be finite", key="u_bounds")
        self.u_lower, self.u_upper = lo, hi

    def reset(self) -> None:
        """Forget the warm start, the stored plan and the failure count (a new episode)."""
        self._mem = _Memory()

    def fork(self) -> ChanceConstrainedMPC:
        """A planner sharing this one's problem and (compiled) solvers, with its own warm start, failure count
        and statistics (one per env of a batched env)."""
        other = copy.copy(self)
        other._mem = _Memory()
        other.stats = ControlStats()
        other.u_lower, other.u_upper = self.u_lower.copy(), self.u_upper.copy()
        return other

    @property
    def last_plan(self) -> Plan | None:
        return self._mem.plan

    # ---- one solve ---------------------------------------------------------------------------------------
    def _pvec(self, goal: np.ndarray, ref: np.ndarray) -> np.ndarray:
        key = (goal.tobytes(), ref.tobytes())
        if getattr(self, "_p_key", None) != key:
            P = self.ocp.params
            extra = {"c": self.c} if P.exact else {}
            self._p_val = P.join(x_g=goal, x_r=ref, q=self.q, r=self.r, w_N=self.params.terminal_weight, K=self.K,
                                 **extra)
            self._p_key = key
        return self._p_val

    def _initial_guess(self, x0: np.ndarray, s0: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Without a warm start: the mean rollout under the feedback law with v = 0 (no shooting defects), and
        its covariances; falls back to a constant trajectory where the model gives no finite rollout."""
        lay, N = self.layout, self.N
        ct = np.zeros((lay.n_c, N))
        mu = np.asarray(self.ocp.rollout(x0, ct[:self.n_u], p))
        if not np.all(np.isfinite(mu)):
            mu = np.repeat(x0[:, None], N + 1, axis=1)
        s = None
        if lay.n_s:
            S = split_report(self._report(mu, ct[:self.n_u], p, s0, self.c), lay)[0]
            s = (S if np.all(np.isfinite(S)) else np.repeat(s0[:, None], N + 1, axis=1)) / self.ocp.sigma_scale
        return lay.join_w(mu, s, ct)

    def solve(self, x0: Any, goal: Any, *, sigma0: Any = None, reference: Any = None) -> Plan:
        """Solve once from latent ``x0`` [n_x] towards ``goal`` [n_x] (warm-started from the previous solution,
        shifted by the steps applied since). Returns a :class:`Plan`; a failed solve has ``ok == False`` and
        leaves the warm start untouched."""
        t0 = time.perf_counter()
        x0 = np.asarray(x0, dtype=np.float64).reshape(self.n_x)
        goal = self._check_goal(goal)
        ref = goal if reference is None else np.asarray(reference, dtype=np.float64).reshape(self.n_x)
        nx, N, lay = self.n_x, self.N, self.layout
        S0 = np.zeros((nx, nx)) if sigma0 is None else np.asarray(sigma0, dtype=np.float64).reshape(nx, nx)
        s0 = _vech_np(S0)
        goal_var, goal_flag = self._goal_info(goal)
        fail = lambda reason, raw="", it=0, nlp_ms=0.0: self._failed_plan(  # noqa: E731
            x0, reason, raw, it, nlp_ms, t0, goal_var, goal_flag)
        if not np.all(np.isfinite(x0)) or not np.all(np.isfinite(S0)):
            return fail("non_finite_state")
        p = self._pvec(goal, ref)
        m = self._mem
        # a plan run to its end (receding="plan") leaves nothing to shift: solve cold from the rollout guess
        warm = m.w is not None and m.age < N
        if warm:
            k = min(m.age, N)
            w0, lam_x0, lam_g0 = self._shifted_w(m.w, k), self._shifted_w(m.lam_x, k), self._shifted_g(m.lam_g, k)
        else:
            w0, lam_x0, lam_g0 = self._initial_guess(x0, s0, p), None, None
        lbx, ubx, lbg, ubg = self._lbx.copy(), self._ubx.copy(), self._lbg.copy(), self._ubg.copy()
        lbx[self._i_mu0] = ubx[self._i_mu0] = x0
        lo, hi = self.u_lower, self.u_upper
        if np.any(lo > hi):
            return fail("infeasible_bounds")
        if lay.n_s:
            lbx[self._i_s0] = ubx[self._i_s0] = s0 / self.ocp.sigma_scale
            ubg[self._rows_u] = hi / self.u_scale
            lbg[self._rows_lo] = lo / self.u_scale
            # τ² ≥ c² KΣKᵀ has a zero gradient at τ = 0; where KΣKᵀ is 0 by construction (no feedback, or stage 0
            # with Σ_0 = 0) the back-off is 0: fix τ there and drop the row (it would stall the interior point)
            if not np.any(self.K):
                ubx[self._i_tau] = 0.0
                lbg[self._rows_h] = -np.inf
            elif not np.any(S0):
                ubx[self._i_tau[0]] = 0.0
                lbg[self._rows_h[0]] = -np.inf
        else:
            # zero-order: Σ and the tightening along the previous plan, shifted (or along the initial guess)
            if warm and m.age == 1 and m.t_next is not None and not np.any(S0):
                t = m.t_next.T  # the common case: computed by the last plan's covariance report
            else:
                if warm and m.lin is not None:
                    V, J = (_shift_cols(a, m.age) for a in m.lin)
                else:
                    mu_bar, _, ct_bar = lay.split_w(w0)
                    V, J, _ = (np.asarray(a) for a in self._linearise(mu_bar, ct_bar[:self.n_u], p))
                t = np.asarray(self._recurse(s0, V, J, p, self.c)[1]).T  # [N, n_u]
            if not np.all(np.isfinite(t)):
                return fail("non_finite_model")
            lo_t, hi_t = lo + t, hi - t
            if np.any(lo_t > hi_t):
                return fail("infeasible_tightening")
            lbg[self._rows_u] = lo_t / self.u_scale
            ubg[self._rows_u] = hi_t / self.u_scale
        solver = self.solver if warm else self.cold_solver
        # the guess inside the bounds: the fixed initial state (lbx = ubx = the filtered latent) then holds at every
        # iterate, also after a damped SQP step ending at the iteration limit, and RTI linearises at the current state
        w0 = np.clip(w0, lbx, ubx)
        res = solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_x0=lam_x0, lam_g0=lam_g0)
        self.stats.solves += 1
        if res.verdict == "fail":
            return fail(res.reason, res.raw_status, res.iterations, res.nlp_ms)
        if not (np.all(np.isfinite(res.w)) and np.isfinite(res.f)):
            return fail("non_finite_solution", res.raw_status, res.iterations, res.nlp_ms)
        # the real-time iteration's defects (warm steps, and its cold warm-up) are closed by the next steps
        ok, why, defect = self._feasible(res.g, lbg, ubg, converged=res.verdict == "ok",
                                         rti=self.params.real_time_iteration)
        if not ok:
            return fail(why, res.raw_status, res.iterations, res.nlp_ms)
        mu, _, ct = lay.split_w(res.w)
        vt = ct[:self.n_u]
        S, t, trq, U, V, J, t_next = split_report(self._report(mu, vt, p, s0, self.c), lay)
        if not (np.all(np.isfinite(V)) and np.all(np.isfinite(J)) and np.all(np.isfinite(S))):
            return fail("non_finite_model", res.raw_status, res.iterations, res.nlp_ms)
        cost = float(res.f) + (float(trq) if not lay.n_s else 0.0)
        plan = Plan(mean=mu.T.copy(), cov=_unvech_np(S, nx), v=(vt * self.u_scale[:, None]).T.copy(), u=U.T.copy(),
                    tightening=t.T.copy(),
                    status=PlanStatus.SOLVED if res.verdict == "ok" else PlanStatus.ITERATION_LIMIT,
                    reason=res.reason, solver_status=res.raw_status, iterations=res.iterations,
                    solve_ms=1e3 * (time.perf_counter() - t0), nlp_ms=res.nlp_ms, cost=cost, goal_var=goal_var,
                    goal_uncertain=goal_flag, defect=defect)
        m.w, m.lam_x, m.lam_g, m.lin, m.plan, m.age = res.w, res.lam_x, res.lam_g, (V, J), plan, 0
        m.t_next = t_next
        return plan

    def _feasible(self, g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, *, converged: bool, rti: bool
                  ) -> tuple[bool, str, float]:
        """Accept a solution: a converged one meets the solver's tolerance; an iteration-limited one is trusted up
        to 1e-2 latent units of shooting defect, except in the real-time iteration, whose defects the next
        steps close (they are reported in ``Plan.defect``). The first control must respect its bounds."""
        gap = g[self._rows_gap]
        defect = float(np.max(np.abs(gap), initial=0.0))
        ru = self._rows_u[0] if not self.layout.n_s else np.concatenate([self._rows_u[0], self._rows_lo[0]])
        first_u = np.maximum(lbg[ru] - g[ru], 0) + np.maximum(g[ru] - ubg[ru], 0)
        if not (converged or rti) and defect > 1e-2:
            return False, "not_converged", defect
        if float(np.max(first_u)) > 1e-3:  # scaled units: 0.1 % of the box half-width
            return False, "infeasible", defect
        return True, "", defect

    def _failed_plan(self, x0, reason, raw, iterations, nlp_ms, t0, goal_var, goal_flag) -> Plan:
        N, nx, nu = self.N, self.n_x, self.n_u
        xs = np.where(np.isfinite(x0), x0, 0.0)
        return Plan(mean=np.repeat(xs[None], N + 1, axis=0), cov=np.zeros((N + 1, nx, nx)), v=np.zeros((N, nu)),
                    u=np.zeros((N, nu)), tightening=np.zeros((N, nu)), status=PlanStatus.FALLBACK, reason=reason,
                    solver_status=raw, iterations=iterations, solve_ms=1e3 * (time.perf_counter() - t0),
                    nlp_ms=nlp_ms, goal_var=goal_var, goal_uncertain=goal_flag)

    # ---- goal --------------------------------------------------------------------------------------------
    def _check_goal(self, goal: Any) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.shape != (self.n_x,) or not np.all(np.isfinite(g)):
            raise PlannerConfigError(f"must be a finite latent vector of {self.n_x} entries, got {goal!r}", key="goal")
        return g

    def _goal_info(self, goal: np.ndarray) -> tuple[np.ndarray | None, bool]:
        m = self._mem
        if m.goal is not None and np.array_equal(m.goal, goal):
            return m.goal_info
        lv, prior = self.dynamics.latent_var, self.dynamics.prior_var
        info: tuple[np.ndarray | None, bool] = (None, False)
        if lv is not None and prior is not None:
            gv = np.asarray(lv(goal, np.zeros(self.n_u)), dtype=np.float64).reshape(-1)
            flag = bool(np.any(gv > self.params.goal_var_ratio * prior))
            info = (gv, flag)
            if flag:
                log.warning("goal %s lies outside the latent region the GP saw: latent variance %s exceeds %.2f of "
                            "the prior %s", np.round(goal, 4).tolist(), np.round(gv, 6).tolist(),
                            self.params.goal_var_ratio, np.round(prior, 6).tolist())
        if m.goal is not None and not np.array_equal(m.goal, goal):
            m.plan, m.age = None, 0  # a new goal: the stored plan no longer applies (the warm start still helps)
        m.goal, m.goal_info = goal.copy(), info
        return info

    # ---- the control law ---------------------------------------------------------------------------------
    def control(self, x: Any, goal: Any, *, sigma0: Any = None, reference: Any = None) -> tuple[np.ndarray, Plan]:
        """One control step from the filtered latent ``x`` [n_x]: returns ``(u [n_u] m/s, plan)``.

        ``receding="first"`` solves every step and applies u_0; ``receding="plan"`` solves, then follows the
        plan for N steps with u_k = K(x_k − x_r) + v_k before solving again (§3.4.6). The command is always
        finite and inside the control box.
        """
        t0 = time.perf_counter()
        goal = self._check_goal(goal)
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if x.shape != (self.n_x,):
            raise PlannerConfigError(f"must be a latent vector of {self.n_x} entries, got shape {list(x.shape)}", key="x")
        ref = goal if reference is None else np.asarray(reference, dtype=np.float64).reshape(self.n_x)
        m = self._mem
        self.stats.steps += 1
        self._goal_info(goal)
        follow = (self.params.receding == "plan" and m.plan is not None and 0 < m.age < self.N
                  and np.array_equal(m.goal, goal) and np.all(np.isfinite(x)))
        if follow:
            k = m.age
            plan = _replace(m.plan, status=PlanStatus.FOLLOWING, reason="following", iterations=0, nlp_ms=0.0)
            u = self.K @ (x - ref) + m.plan.v[k]
        else:
            if self.params.sigma0 == "zero":
                sigma0 = None
            plan = self.solve(x, goal, sigma0=sigma0, reference=reference)
            if plan.ok:
                m.failures = 0
                u = plan.u[0]
            else:
                m.failures += 1
                self.stats.failures += 1
                self.stats.reasons[plan.reason] = self.stats.reasons.get(plan.reason, 0) + 1
                prev = m.plan
                k = m.age  # the previous plan's entry for this step
                if prev is not None and m.failures < self.params.max_failures and k < self.N and np.all(np.isfinite(x)):
                    self.stats.fallbacks += 1
                    u = self.K @ (x - ref) + prev.v[k]
                    plan = _shifted(prev, k, status=PlanStatus.FALLBACK, reason=plan.reason,
                                    solver_status=plan.solver_status)
                    log.warning("MPC solve failed (%s, %s): applying the previous plan shifted by %d",
                                plan.reason, plan.solver_status, k)
                else:
                    self.stats.safe_stops += 1
                    u = np.zeros(self.n_u)
                    plan = _replace(plan, status=PlanStatus.SAFE_STOP)
                    log.warning("MPC safe stop after %d consecutive failures (%s, %s): zero velocity", m.failures,
                                plan.reason, plan.solver_status)
        m.age += 1
        u, plan.clipped = self._guard(u)
        plan.solve_ms = 1e3 * (time.perf_counter() - t0)
        return u, plan

    def _guard(self, u: np.ndarray) -> tuple[np.ndarray, bool]:
        u = np.asarray(u, dtype=np.float64).reshape(self.n_u)
        if not np.all(np.isfinite(u)):
            log.warning("MPC command %s is not finite: zero velocity", u)
            return np.zeros(self.n_u), True
        lo = np.minimum(self.u_lower, self.u_upper)  # bounds made infeasible at run time still bound the command
        hi = np.maximum(self.u_lower, self.u_upper)
        c = np.clip(u, lo, hi)
        return c, bool(np.any(np.abs(c - u) > 1e-12))


def _replace(plan: Plan, **kw: Any) -> Plan:
    d = dict(plan.__dict__)
    d.update(kw)
    return Plan(**d)


def _shifted(plan: Plan, k: int, **kw: Any) -> Plan:
    """The plan k steps on, padded with its last entries (what the fallback applies)."""
    def sh(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a[k:], np.repeat(a[-1:], k, axis=0)])
    return _replace(plan, mean=sh(plan.mean), cov=sh(plan.cov), v=sh(plan.v), u=sh(plan.u),
                    tightening=sh(plan.tightening), iterations=0, nlp_ms=0.0, **kw)


def _shift_cols(a: np.ndarray, k: int) -> np.ndarray:
    if k == 0:
        return a
    return np.concatenate([a[:, k:], np.repeat(a[:, -1:], k, axis=1)], axis=1)


def _per_dim(w: list[float], n: int, key: str) -> np.ndarray:
    a = np.asarray(w, dtype=np.float64)
    if a.size == 1:
        return np.full(n, float(a[0]))
    if a.size != n:
        raise PlannerConfigError(f"needs 1 or {n} entries, got {a.size}", key=key)
    return a


def _vech_np(S: np.ndarray) -> np.ndarray:
    n = S.shape[0]
    return np.array([S[i, j] for j in range(n) for i in range(j, n)])

