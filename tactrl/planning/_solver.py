"""One CasADi ``nlpsol`` per planner (sqpmethod or IPOPT), optionally compiled, with its status mapped."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ._compile import compile_functions
from ._ocp import OCP
from ._params import MPCParams

log = logging.getLogger(__name__)

# solver return statuses -> (usable iterate?, tactrl reason). "check" means: usable if the iterate is
# finite and feasible (the real-time iteration stops after max_iter SQP steps by design).
STATUS_MAP: dict[str, tuple[str, str]] = {
    # sqpmethod
    "Solve_Succeeded": ("ok", "converged"),
    "Maximum_Iterations_Exceeded": ("check", "iteration_limit"),
    "Search_Direction_Becomes_Too_Small": ("check", "small_step"),
    "QP_FAILED": ("fail", "qp_failed"),
    "LINESEARCH_FAILED": ("check", "linesearch_failed"),
    "NONFINITE": ("fail", "non_finite"),
    "NO_STATUS": ("fail", "solver_error"),
    # IPOPT
    "Solved_To_Acceptable_Level": ("ok", "converged_acceptable"),
    "Feasible_Point_Found": ("check", "feasible_point"),
    "Maximum_CpuTime_Exceeded": ("check", "time_limit"),
    "Maximum_WallTime_Exceeded": ("check", "time_limit"),
    "Infeasible_Problem_Detected": ("fail", "infeasible"),
    "Restoration_Failed": ("fail", "restoration_failed"),
    "Error_In_Step_Computation": ("fail", "step_failed"),
    "Not_Enough_Degrees_Of_Freedom": ("fail", "infeasible"),
    "Invalid_Problem_Definition": ("fail", "bad_problem"),
    "Invalid_Option": ("fail", "bad_option"),
    "Invalid_Number_Detected": ("fail", "non_finite"),
    "Diverging_Iterates": ("fail", "diverging"),
    "User_Requested_Stop": ("fail", "stopped"),
    "Unrecoverable_Exception": ("fail", "solver_error"),
    "NonIpopt_Exception_Thrown": ("fail", "solver_error"),
    "Insufficient_Memory": ("fail", "solver_error"),
    "Internal_Error": ("fail", "solver_error"),
}


@dataclass
class SolveResult:
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    f: float
    g: np.ndarray
    raw_status: str
    verdict: str  # "ok" | "check" | "fail"
    reason: str
    iterations: int
    nlp_ms: float


def _qp_options(qpsol: str) -> dict:
    quiet = {
        "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
        "qpoases": {"printLevel": "none"},
        "osqp": {"osqp": {"verbose": False}},
        "hpipm": {"hpipm": {"iter_max": 100}},
    }.get(qpsol, {})
    return {**quiet, "error_on_fail": False}


class NLPSolver:
    """Creates the solver for an :class:`OCP` and calls it; ``compile_info`` says what ``jit`` did."""

    def __init__(self, ocp: OCP, params: MPCParams, *, name: str = "mpc", tag: str = "mpc",
                 max_iter: int | None = None, warm_start: bool = False) -> None:
        self.params = params
        self.kind = "sqp" if params.resolved_solver == "rti" else params.resolved_solver  # rti's cold solves
        self.max_iter = int(max_iter or params.resolved_max_iter)
        self.compile_info: dict[str, Any] | None = None
        self.oracle = ca.Function(f"{tag}_nlp", [ocp.nlp["x"], ocp.nlp["p"]], [ocp.nlp["f"], ocp.nlp["g"]],
                                  ["x", "p"], ["f", "g"])
        plugin, opts = self._options(ocp, params, warm_start)
        t0 = time.perf_counter()
        base = ca.nlpsol(name, plugin, ocp.nlp, opts)
        # the exact-mode NLP stays in CasADi's VM: compiled, its Hessian (MX products of the GP variance) ran no
        # faster (28 vs 25 ms per call, m = 100) after a 17-minute gcc run; the fast mode gains ~5x
        if params.jit and params.mode == "fast":
            base = self._compiled(base, ocp, plugin, opts, name, tag)
        self.build_s = time.perf_counter() - t0
        self.solver = base

    def _options(self, ocp: OCP, params: MPCParams, warm_start: bool = False) -> tuple[str, dict]:
        common = {"print_time": False, "calc_lam_p": False, "error_on_fail": False}
        hess = params.resolved_hessian
        if self.kind == "sqp":
            n_iter = self.max_iter
            opts = {**common, "qpsol": params.qpsol, "qpsol_options": _qp_options(params.qpsol),
                    "max_iter": n_iter, "tol_pr": params.tol, "tol_du": params.tol, "print_header": False,
                    "print_iteration": False, "print_status": False,
                    # a real-time iteration takes the full step from the shifted warm start
                    "max_iter_ls": 0 if n_iter == 1 else 3}
            if hess == "gauss-newton":
                opts["hess_lag"] = ocp.gn_hessian
            elif hess == "limited-memory":
                opts["hessian_approximation"] = "limited-memory"
            else:
                opts["convexify_strategy"] = "eigen-clip"
            return "sqpmethod", opts
        ipopt = {"print_level": 0, "sb": "yes", "tol": params.tol, "max_iter": self.max_iter,
                 "acceptable_tol": max(params.tol * 100, 1e-6)}
        if warm_start:
            # start from the shifted primal-dual solution with a small barrier parameter, updated adaptively:
            # 4-5 iterations instead of 15-24 from the same warm start (measured, 100-point GP, N = 25)
            ipopt.update({"warm_start_init_point": "yes", "mu_init": 1e-6, "mu_strategy": "adaptive",
                          "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6,
                          "warm_start_slack_bound_push": 1e-6})
        opts = {**common, "ipopt": ipopt}
        if hess == "limited-memory":
            ipopt["hessian_approximation"] = "limited-memory"
        elif hess == "gauss-newton":
            opts["hess_lag"] = ocp.gn_hessian
        return "ipopt", opts

    def _compiled(self, base: ca.Function, ocp: OCP, plugin: str, opts: dict, name: str, tag: str) -> ca.Function:
        """Compile the oracle and the derivative functions the solver calls; rebuild the solver on them."""
        x, p = ocp.nlp["x"], ocp.nlp["p"]
        oracle = self.oracle
        if plugin == "sqpmethod":
            derivs = {"jac_fg": base.get_function("nlp_jac_fg")}
        else:
            derivs = {"grad_f": base.get_function("nlp_grad_f"), "jac_g": base.get_function("nlp_jac_g")}
        if "hessian_approximation" not in opts and opts.get("ipopt", {}).get("hessian_approximation") is None:
            derivs["hess_lag"] = opts.get("hess_lag") or base.get_function("nlp_hess_l")
        compiled, info = compile_functions([oracle, *derivs.values()], tag=tag, flags=self.params.jit_flags,
                                           cache_dir=self.params.cache_dir)
        self.compile_info = info
        F = compiled[oracle.name()]
        self.oracle = F
        fx, gx = F(x, p)
        new_opts = {k: v for k, v in opts.items() if k != "hess_lag"}
        new_opts["no_nlp_grad"] = True  # the oracle is compiled: no AD through it (lam_p is not asked for)
        for k, f in derivs.items():
            new_opts[k] = compiled[f.name()]
        return ca.nlpsol(name, plugin, {"x": x, "p": p, "f": fx, "g": gx}, new_opts)

    def __call__(self, *, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                 ubg: np.ndarray, lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> SolveResult:
        args = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        t0 = time.perf_counter()
        try:
            r = self.solver(**args)
        except RuntimeError as e:  # evaluation errors (NaN in a Function with regularity checks, ...)
            ms = 1e3 * (time.perf_counter() - t0)
            n = len(x0)
            return SolveResult(np.full(n, np.nan), np.zeros(n), np.zeros(len(lbg)), np.nan,
                               np.full(len(lbg), np.nan), f"exception: {str(e).splitlines()[-1][:200]}", "fail",
                               "solver_error", 0, ms)
        ms = 1e3 * (time.perf_counter() - t0)
        try:
            stats = self.solver.stats()
            raw = str(stats.get("return_status", "unknown"))
            iters = int(stats.get("iter_count", 0))
        except RuntimeError:  # sqpmethod (exact Hessian) can stop mid-iteration leaving no status string
            raw, iters = "NO_STATUS", 0
        verdict, reason = STATUS_MAP.get(raw, ("fail", f"unknown:{raw}"))
        return SolveResult(
            w=np.asarray(r["x"], dtype=np.float64).reshape(-1),
            lam_x=np.asarray(r["lam_x"], dtype=np.float64).reshape(-1),
            lam_g=np.asarray(r["lam_g"], dtype=np.float64).reshape(-1),
            f=float(r["f"]), g=np.asarray(r["g"], dtype=np.float64).reshape(-1),
            raw_status=raw, verdict=verdict, reason=reason, iterations=iters, nlp_ms=ms)


class RTISolver:
    """One Gauss-Newton SQP step per control step (the real-time iteration, Diehl et al.): linearise once at
    the shifted warm start, solve the QP with CasADi's conic solver, take the full step.

    It is sqpmethod with ``max_iter=1`` (it uses that solver's own Jacobian function, compiled with it) minus
    the evaluations at the new iterate that sqpmethod spends on its convergence test. The cost is quadratic,
    so its value there is exact from the QP; the constraints are reported linearised (the control rows are
    linear, hence exact), and ``SolveResult.g``'s shooting gaps are those of the warm start, which this step
    closes to first order. The Gauss-Newton Hessian depends on the parameters only: evaluated once per
    parameter vector.
    """

    def __init__(self, ocp: OCP, params: MPCParams, base: NLPSolver, *, tag: str = "mpc") -> None:
        if base.kind != "sqp" or ocp.gn_hessian is None:
            raise ValueError("RTISolver needs an sqpmethod NLPSolver with the Gauss-Newton Hessian")
        self.params = params
        self.kind = "rti"
        self.compile_info = base.compile_info
        self.jac_fg = base.solver.get_function("nlp_jac_fg")
        self.hess = base.solver.get_function("nlp_hess_l") if params.jit else ocp.gn_hessian
        self.qp = ca.conic(f"{tag}_rti_qp", params.qpsol,
                           {"h": self.hess.sparsity_out(0), "a": self.jac_fg.sparsity_out(3)}, _qp_options(params.qpsol))
        self._lam_g0 = np.zeros(ocp.layout.n_g)
        self._H: tuple[bytes, Any] | None = None
        self._gap_rows = np.zeros(ocp.layout.n_g, dtype=bool)
        self._gap_rows[ocp.layout.g_rows("gap_mu")] = True

    def __call__(self, *, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                 ubg: np.ndarray, lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> SolveResult:
        t0 = time.perf_counter()
        n = len(x0)
        try:
            if self._H is None or self._H[0] != p.tobytes():
                self._H = (p.tobytes(), self.hess(x0, p, 1.0, self._lam_g0))
            f0, grad, g0, J = self.jac_fg(x0, p)
            g0 = np.asarray(g0, dtype=np.float64).reshape(-1)
            args = {"h": self._H[1], "g": grad, "a": J, "lba": lbg - g0, "uba": ubg - g0, "lbx": lbx - x0,
                    "ubx": ubx - x0}
            if lam_x0 is not None:
                args["lam_x0"] = lam_x0
            if lam_g0 is not None:
                args["lam_a0"] = lam_g0
            r = self.qp(**args)
            st = self.qp.stats()
            dx = np.asarray(r["x"], dtype=np.float64).reshape(-1)
            w = x0 + dx
            f = float(f0) + float(r["cost"])  # the QP model of a quadratic cost is the cost
            g_lin = g0 + np.asarray(ca.mtimes(J, ca.DM(dx)), dtype=np.float64).reshape(-1)
            g = np.where(self._gap_rows, g0, g_lin)
        except RuntimeError as e:
            ms = 1e3 * (time.perf_counter() - t0)
            return SolveResult(np.full(n, np.nan), np.zeros(n), np.zeros(len(lbg)), np.nan,
                               np.full(len(lbg), np.nan), f"exception: {str(e).splitlines()[-1][:200]}", "fail",
                               "solver_error", 0, ms)
        ok = bool(st.get("success", False))
        return SolveResult(
            w=w, lam_x=np.asarray(r["lam_x"], dtype=np.float64).reshape(-1),
            lam_g=np.asarray(r["lam_a"], dtype=np.float64).reshape(-1), f=f, g=g,
            raw_status=str(st.get("return_status", "")),
            verdict="check" if ok else "fail", reason="real_time_iteration" if ok else "qp_failed", iterations=1,
            nlp_ms=1e3 * (time.perf_counter() - t0))
