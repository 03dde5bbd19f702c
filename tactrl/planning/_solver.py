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
        self.kind = params.resolved_solver
        self.max_iter = int(max_iter or params.resolved_max_iter)
        self.compile_info: dict[str, Any] | None = None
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
        oracle = ca.Function(f"{tag}_nlp", [x, p], [ocp.nlp["f"], ocp.nlp["g"]], ["x", "p"], ["f", "g"])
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
