"""Planner settings (``conf/planner/mpc.yaml``), checked at construction with the offending key named."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from ._errors import PlannerConfigError

MODES = ("fast", "exact")
RECEDING = ("first", "plan")
SOLVERS = ("rti", "sqp", "ipopt")
HESSIANS = ("gauss-newton", "exact", "limited-memory")
SIGMA0 = ("zero", "filter")


@dataclass
class MPCParams:
    """Chance-constrained MPC of eq. 3.15 (dissertation §3.3.3, §3.4.6).

    Units: latent quantities in the world model's normalised latent units, controls in m/s.
    """

    horizon: int = 25  # N, §3.4.6: 25 datapoints
    mode: str = "fast"  # "exact": eq. 3.15 as written (Σ decision variables); "fast": zero-order (Lahr et al. 2023)
    receding: str = "first"  # "first": apply u_0 and re-plan every step; "plan": run the whole plan (§3.4.6)
    p_u: float = 0.95  # Pr(u_i in U) >= p_u (eq. 3.1d); §3.3.3 gives no value
    state_weight: list[float] = field(default_factory=lambda: [1.0])  # diag Q of eq. 3.13 (one value: all dims)
    terminal_weight: float = 1.0  # l_f of eq. 3.1a as a multiple of Q; 0 gives eq. 3.15's sum to N-1
    control_weight: list[float] = field(default_factory=lambda: [0.0])  # diag R on u/u_max; eq. 3.13 has none
    feedback_gain: Any = None  # K of eq. 3.11, [n_u][n_x] m/s per latent unit; None: 0 (Any: OmegaConf is strict on nested lists)
    max_speed_m_per_s: float = 0.05  # CableWorldParams.max_speed_m_per_s; box |u_j| <= max_speed / sqrt(n_u)
    u_lower: list[float] | None = None  # explicit box (m/s), instead of the inscribed square
    u_upper: list[float] | None = None
    sigma0: str = "zero"  # Σ_0: "zero" (eq. 3.15) or "filter" (the encoder's covariance)
    max_failures: int = 3  # consecutive failed solves before the safe stop (zero velocity)
    solver: str | None = None  # "rti" | "sqp" | "ipopt"; None: fast -> rti, exact -> ipopt
    hessian: str | None = None  # "gauss-newton" | "exact" | "limited-memory"; None: fast GN, exact exact
    max_iter: int | None = None  # None: fast 1 (real-time iteration), exact 100
    cold_iter: int = 30  # SQP iterations of a solve without a warm start (the first of an episode)
    tol: float = 1e-6
    qpsol: str = "qrqp"  # the QP solver of sqpmethod
    jit: bool = False  # compile to C, cached by a hash of the code: the fast NLP and both modes' propagation
    jit_flags: list[str] = field(default_factory=lambda: ["-O1"])
    cache_dir: str | None = None  # None: $TACTRL_CACHE or ~/.cache/tactrl
    goal_var_ratio: float = 0.5  # flag a goal whose GP latent variance exceeds this fraction of the prior's

    def __post_init__(self) -> None:
        _check_int(self, "horizon", 1)
        _check_choice(self, "mode", MODES)
        _check_choice(self, "receding", RECEDING)
        if not 0.5 < float(self.p_u) < 1.0:
            raise PlannerConfigError(f"must lie in (0.5, 1), got {self.p_u!r}", key="planner.p_u")
        self.state_weight = _check_weights(self.state_weight, "planner.state_weight")
        self.control_weight = _check_weights(self.control_weight, "planner.control_weight")
        if not math.isfinite(float(self.terminal_weight)) or float(self.terminal_weight) < 0:
            raise PlannerConfigError(f"must be finite and >= 0, got {self.terminal_weight!r}",
                                     key="planner.terminal_weight")
        if self.feedback_gain is not None:
            rows = [list(map(float, r)) for r in self.feedback_gain]
            if not rows or len({len(r) for r in rows}) != 1 or not all(math.isfinite(v) for r in rows for v in r):
                raise PlannerConfigError(f"must be a finite [n_u][n_x] matrix, got {self.feedback_gain!r}",
                                         key="planner.feedback_gain")
            self.feedback_gain = rows
        if not float(self.max_speed_m_per_s) > 0 or not math.isfinite(float(self.max_speed_m_per_s)):
            raise PlannerConfigError(f"must be finite and > 0, got {self.max_speed_m_per_s!r}",
                                     key="planner.max_speed_m_per_s")
        if (self.u_lower is None) != (self.u_upper is None):
            raise PlannerConfigError("give both u_lower and u_upper, or neither", key="planner.u_lower")
        if self.u_lower is not None:
            lo, hi = list(map(float, self.u_lower)), list(map(float, self.u_upper))
            if len(lo) != len(hi) or not all(math.isfinite(a) and math.isfinite(b) and a < b for a, b in zip(lo, hi)):
                raise PlannerConfigError(f"u_lower < u_upper elementwise, finite, same length: got {lo}, {hi}",
                                         key="planner.u_upper")
            self.u_lower, self.u_upper = lo, hi
        _check_choice(self, "sigma0", SIGMA0)
        _check_int(self, "max_failures", 1)
        if self.solver is not None:
            _check_choice(self, "solver", SOLVERS)
        if self.hessian is not None:
            _check_choice(self, "hessian", HESSIANS)
        if self.resolved_solver == "rti" and (self.mode != "fast" or self.resolved_hessian != "gauss-newton"):
            raise PlannerConfigError("the real-time iteration needs mode=fast and hessian=gauss-newton (a constant "
                                     f"Hessian), got mode={self.mode!r}, hessian={self.resolved_hessian!r}",
                                     key="planner.solver")
        if self.max_iter is not None:
            _check_int(self, "max_iter", 1)
        _check_int(self, "cold_iter", 1)
        if not 0 < float(self.tol) < 1:
            raise PlannerConfigError(f"must lie in (0, 1), got {self.tol!r}", key="planner.tol")
        if not isinstance(self.qpsol, str) or not self.qpsol:
            raise PlannerConfigError(f"must name a CasADi conic plugin, got {self.qpsol!r}", key="planner.qpsol")
        if not isinstance(self.jit, bool):
            raise PlannerConfigError(f"must be a bool, got {self.jit!r}", key="planner.jit")
        self.jit_flags = [str(f) for f in self.jit_flags]
        if not 0 < float(self.goal_var_ratio) <= 1:
            raise PlannerConfigError(f"must lie in (0, 1], got {self.goal_var_ratio!r}", key="planner.goal_var_ratio")

    @property
    def resolved_solver(self) -> str:
        return self.solver or ("rti" if self.mode == "fast" else "ipopt")

    @property
    def resolved_hessian(self) -> str:
        return self.hessian or ("gauss-newton" if self.mode == "fast" else "exact")

    @property
    def resolved_max_iter(self) -> int:
        return int(self.max_iter) if self.max_iter is not None else (1 if self.mode == "fast" else 100)

    @property
    def real_time_iteration(self) -> bool:
        """A few SQP steps per control step from the shifted warm start (defects closed over the next steps)."""
        return self.resolved_solver == "rti" or (self.resolved_solver == "sqp" and self.resolved_max_iter <= 3)

    @classmethod
    def from_mapping(cls, cfg: Any) -> MPCParams:
        """From a dict / OmegaConf node; an unknown key fails naming it."""
        return settings_from_mapping(cls, cfg, "planner")


def settings_from_mapping(cls: type, cfg: Any, section: str) -> Any:
    """``cls(**cfg)`` for a settings dataclass (``cfg`` a dict / OmegaConf node, or already a ``cls``); an
    unknown key fails naming ``<section>.<key>``."""
    if isinstance(cfg, cls):
        return cfg
    d = dict(cfg)
    names = {f.name for f in fields(cls)}
    for k in d:
        if k not in names:
            raise PlannerConfigError(f"unknown {section} setting (known: {sorted(names)})", key=f"{section}.{k}")
    return cls(**{k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()})


def _check_int(p: MPCParams, name: str, lo: int) -> None:
    v = getattr(p, name)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise PlannerConfigError(f"must be an integer >= {lo}, got {v!r}", key=f"planner.{name}")


def _check_choice(p: MPCParams, name: str, choices: tuple[str, ...]) -> None:
    v = getattr(p, name)
    if v not in choices:
        raise PlannerConfigError(f"must be one of {list(choices)}, got {v!r}", key=f"planner.{name}")


def _check_weights(w: Any, key: str) -> list[float]:
    vals = [float(w)] if isinstance(w, (int, float)) else [float(v) for v in w]
    if not vals or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise PlannerConfigError(f"must be finite, >= 0 and non-empty, got {w!r}", key=key)
    return vals
