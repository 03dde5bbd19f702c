"""Dynamic Movement Primitives for discrete movements (dissertation §2.4.1, eq. 2.1–2.6), one per joint.

Legend (symbol -> code; one transformation system per joint j, a shared phase):

    tau zdot = alpha_y (beta_y (g - y) - z) + v f(s)      eq. 2.1   alpha_y -> ``alpha_y``, beta_y -> ``beta_y``,
    tau ydot = z                                                     tau -> ``tau_s`` (s), g -> ``goal``, y -> joint (rad)
    f(s) = sum_i Phi_i(s) w_i / sum_i Phi_i(s) * s (g - y0)  eq. 2.2  w_i -> ``weights[j, i]``, y0 -> ``start``
    Phi_i(s) = exp(-(s - c_i)^2 / h_i)                       eq. 2.3  c_i -> ``centres``, h_i -> ``widths``
    tau vdot = -alpha_v v (1 - v / v_max)                    eq. 2.4  alpha_v -> ``alpha_v``, v_max -> ``v_max``, v(0) -> ``v0``
    sdot = -1 / tau,  s(0) = 1                               eq. 2.5
    w = argmin_w sum_s (f_target(s) - f(s))^2                eq. 2.6  (least squares; the text omits the square)

Phase (eq. 2.5 as written, a linear decay): s(t) = 1 - t / tau on [0, tau]. At t = tau the phase reaches 0
and is held there, s(t) = max(0, 1 - t / tau): the forcing term, which carries the factor s, vanishes from
then on and each joint is a critically damped spring (beta_y = alpha_y / 4) settling on its goal. The phase's
range is [0, 1]; kernels are only ever evaluated there.

Gate (eq. 2.4): the text gives no tau; it is divided by tau here, like eq. 2.1 and 2.5, so changing tau stretches
the whole primitive in time. Its closed form v(t) = v_max / (1 + (v_max / v0 - 1) exp(alpha_v t / tau)) is used
(exact, no integration error). With 0 < v0 < v_max the gate stays near v_max, then falls sigmoidally to 0; by
default v0 puts its midpoint at t = tau (``v0 = v_max / (1 + exp(-alpha_v))``), so the gate closes the forcing
term as the phase ends.

Fit (eq. 2.6): from a demonstration y_demo(t) (any rate; derivatives by second-order finite differences),
f_target(t) = (tau^2 ydd - alpha_y (beta_y (g - y) - tau yd)) / v(t) over the samples with s(t) > 0, and per
joint the weights solve the linear least-squares problem with regressors s (g - y0) Phi_i / sum Phi.

Integration: semi-implicit (symplectic) Euler at ``substeps`` sub-steps per control step dt,
h = dt / substeps: z <- z + h (alpha_y (beta_y (g - y) - z) + v f) / tau, then y <- y + h z / tau, with s and
v evaluated at the start of each sub-step. At the defaults (1 ms sub-steps, alpha_y = 25, tau ~ 4 s) the
spring's step h sqrt(alpha_y beta_y) / tau ~ 3e-3 is far inside the scheme's stability bound (2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._kinematics import KinematicsError, PlanarArm, PrimitiveError

JOINT_NAMES = ("J2", "J4", "J6")
LIMIT_MARGIN_RAD = 1e-5  # emitted targets stay this far inside the joint limits (float32 rounding is ~2e-7 rad)


class DMPError(PrimitiveError):
    """A DMP asked for something it cannot do (a goal out of reach or past a joint limit, bad shapes)."""

    def __init__(self, message: str, goal: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.goal = goal


@dataclass
class DMPParams:
    """Constants of the transformation, gating and kernel systems (defaults: the usual discrete DMP)."""

    n_kernels: int = 10  # §2.5.2: ten parameters per joint
    alpha_y: float = 25.0  # spring (eq. 2.1)
    beta_y: float = 6.25  # damping; alpha_y / 4 makes each joint critically damped
    alpha_v: float = 20.0  # gate steepness (eq. 2.4), per unit of t / tau
    v_max: float = 1.0
    v0: float | None = None  # None: the gate's midpoint falls at t = tau (see module docstring)
    width_scale: float = 1.0  # h_i = width_scale * (kernel spacing)^2: neighbouring kernels cross at exp(-1)
    substeps: int = 10  # integration sub-steps per control step

    def __post_init__(self) -> None:
        if int(self.n_kernels) < 1:
            raise ValueError(f"DMPParams.n_kernels must be >= 1, got {self.n_kernels}")
        for name in ("alpha_y", "beta_y", "alpha_v", "v_max", "width_scale"):
            if not (math.isfinite(float(getattr(self, name))) and float(getattr(self, name)) > 0):
                raise ValueError(f"DMPParams.{name} must be finite and > 0, got {getattr(self, name)!r}")
        if self.v0 is not None and not 0 < float(self.v0) < float(self.v_max):
            raise ValueError(f"DMPParams.v0 must lie in (0, v_max = {self.v_max}), got {self.v0}")
        if int(self.substeps) < 1:
            raise ValueError(f"DMPParams.substeps must be >= 1, got {self.substeps}")

    @property
    def gate_start(self) -> float:
        if self.v0 is not None:
            return float(self.v0)
        return float(self.v_max) / (1.0 + math.exp(-float(self.alpha_v)))

    @property
    def centres(self) -> np.ndarray:
        """c_i ``[N]``, evenly spaced over the phase range [0, 1] (s is linear in time, so evenly in time)."""
        return kernel_grid(int(self.n_kernels), float(self.width_scale))[0]

    @property
    def widths(self) -> np.ndarray:
        """h_i ``[N]`` (phase^2)."""
        return kernel_grid(int(self.n_kernels), float(self.width_scale))[1]


def kernel_grid(n: int, width_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` kernel centres evenly over the phase range (1 -> 0) and their widths h = width_scale * spacing^2
    (neighbours cross at exp(-1/width_scale))."""
    if n < 2:
        return np.array([0.5]), np.full(1, float(width_scale))
    return np.linspace(1.0, 0.0, n), np.full(n, float(width_scale) / (n - 1) ** 2)


def gaussian_kernels(s: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Phi_i(s) = exp(-(s - c_i)^2 / h_i) (eq. 2.3): ``s [...]`` -> ``[..., N]``."""
    s = np.asarray(s, dtype=np.float64)[..., None]
    return np.exp(-((s - centres) ** 2) / widths)


class DMP:
    """A 3-joint (any J) discrete DMP: weights ``[J, N]``, start y0 ``[J]``, goal g ``[J]`` (rad), tau (s).

    ``limits [J, 2]`` (rad), when given, are checked against the goal at construction (a :class:`DMPError`
    naming the goal) and bound every emitted target (:meth:`targets` clips and counts).
    """

    def __init__(self, weights: np.ndarray, start: np.ndarray, goal: np.ndarray, tau_s: float,
                 params: DMPParams | None = None, limits: np.ndarray | None = None) -> None:
        self.params = params or DMPParams()
        w = np.array(weights, dtype=np.float64)
        y0 = np.array(start, dtype=np.float64).reshape(-1)
        g = np.array(goal, dtype=np.float64).reshape(-1)
        n = int(self.params.n_kernels)
        if w.ndim != 2 or w.shape[1] != n:
            raise DMPError(f"DMP weights must be [joints, {n}], got {list(w.shape)}")
        if y0.shape != (w.shape[0],) or g.shape != (w.shape[0],):
            raise DMPError(f"DMP start and goal must be [{w.shape[0]}] (one per joint), got {list(y0.shape)} and "
                           f"{list(g.shape)}", g)
        if not (np.isfinite(w).all() and np.isfinite(y0).all()):
            raise DMPError("DMP weights and start must be finite")
        if not np.isfinite(g).all():
            raise DMPError(f"DMP goal {g.tolist()} (rad) is not finite", g)
        if not (math.isfinite(float(tau_s)) and float(tau_s) > 0):
            raise DMPError(f"DMP tau_s must be finite and > 0 (s), got {tau_s!r}")
        self.weights, self.start, self.goal, self.tau_s = w, y0, g, float(tau_s)
        self.limits = None if limits is None else np.asarray(limits, dtype=np.float64).reshape(w.shape[0], 2)
        if self.limits is not None:
            check_goal_in_limits(g, self.limits)
        self.centres, self.widths = self.params.centres, self.params.widths

    # ------------------------------------------------------------------ structure
    @property
    def n_joints(self) -> int:
        return int(self.weights.shape[0])

    @property
    def theta(self) -> np.ndarray:
        """The search parameters ``[J * N]``: joint-major (J2's N weights, then J4's, then J6's)."""
        return self.weights.reshape(-1).copy()

    def with_theta(self, theta: np.ndarray) -> "DMP":
        """The same primitive with weights ``theta [J * N]``."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.weights.size,):
            raise DMPError(f"theta must be [{self.weights.size}] (joints x kernels), got {list(theta.shape)}")
        return DMP(theta.reshape(self.weights.shape), self.start, self.goal, self.tau_s, self.params, self.limits)

    def with_goal(self, goal: np.ndarray) -> "DMP":
        return DMP(self.weights, self.start, goal, self.tau_s, self.params, self.limits)

    def with_start(self, start: np.ndarray) -> "DMP":
        return DMP(self.weights, start, self.goal, self.tau_s, self.params, self.limits)

    def state_dict(self) -> dict:
        """Everything needed to rebuild the primitive (plain lists and floats)."""
        p = self.params
        return {"weights": self.weights.tolist(), "start": self.start.tolist(), "goal": self.goal.tolist(),
                "tau_s": self.tau_s, "limits": None if self.limits is None else self.limits.tolist(),
                "params": {"n_kernels": p.n_kernels, "alpha_y": p.alpha_y, "beta_y": p.beta_y, "alpha_v": p.alpha_v,
                           "v_max": p.v_max, "v0": p.v0, "width_scale": p.width_scale, "substeps": p.substeps}}

    @classmethod
    def from_state_dict(cls, d: dict) -> "DMP":
        return cls(np.asarray(d["weights"]), np.asarray(d["start"]), np.asarray(d["goal"]), float(d["tau_s"]),
                   DMPParams(**d["params"]), None if d.get("limits") is None else np.asarray(d["limits"]))

    # ------------------------------------------------------------------ canonical systems
    def phase(self, t_s: np.ndarray | float) -> np.ndarray:
        """s(t) = max(0, 1 - t / tau) (eq. 2.5), in [0, 1]."""
        return np.clip(1.0 - np.asarray(t_s, dtype=np.float64) / self.tau_s, 0.0, 1.0)

    def gate(self, t_s: np.ndarray | float) -> np.ndarray:
        """v(t) of eq. 2.4 (closed form, time in units of tau)."""
        p = self.params
        x = np.asarray(t_s, dtype=np.float64) / self.tau_s
        ratio = p.v_max / p.gate_start - 1.0
        return p.v_max / (1.0 + ratio * np.exp(np.minimum(p.alpha_v * x, 700.0)))

    def basis(self, t_s: np.ndarray | float) -> np.ndarray:
        """Normalised kernels times the phase, psi_i(t) = Phi_i(s) / sum Phi(s) * s ``[..., N]``."""
        s = self.phase(t_s)
        phi = gaussian_kernels(s, self.centres, self.widths)
        return phi / phi.sum(axis=-1, keepdims=True) * s[..., None]

    def forcing(self, t_s: np.ndarray | float, weights: np.ndarray | None = None) -> np.ndarray:
        """f(s(t)) of eq. 2.2 per joint ``[..., J]`` (``weights [*B, J, N]`` broadcast against ``t``: ``[*B, J]``)."""
        w = self.weights if weights is None else np.asarray(weights, dtype=np.float64)
        return (w @ self.basis(t_s)[..., None])[..., 0] * (self.goal - self.start)

    # ------------------------------------------------------------------ integration
    def integrate(self, steps: int, dt_s: float, weights: np.ndarray | None = None,
                  goal: np.ndarray | None = None, start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Open-loop rollout: positions and velocities at ``t_k = k dt``, k = 0..steps, ``[*B, steps + 1, J]``.

        ``weights [*B, J, N]`` / ``goal [*B, J]`` / ``start [*B, J]`` give a batch of primitives at once (the
        search evaluates many samples); the defaults are this primitive's own.
        """
        stepper = DMPStepper(self, weights=weights, goal=goal, start=start)
        ys, yds = [stepper.y.copy()], [stepper.velocity()]
        for _ in range(int(steps)):
            stepper.advance(dt_s)
            ys.append(stepper.y.copy())
            yds.append(stepper.velocity())
        return np.stack(ys, axis=-2), np.stack(yds, axis=-2)

    def targets(self, steps: int, dt_s: float, weights: np.ndarray | None = None, goal: np.ndarray | None = None,
                start: np.ndarray | None = None) -> tuple[np.ndarray, int]:
        """The env's joint targets for ``steps`` control steps ``[*B, steps, J]`` (rad) and how many were clipped.

        Target k is the primitive at t = (k + 1) dt: the env ramps to it during step k (same lead as
        :class:`~tactrl.primitives.TrajectoryPolicy`). With ``limits``, targets are clipped into them.
        """
        y, _ = self.integrate(steps, dt_s, weights, goal, start)
        return self.clip(y[..., 1:, :])

    def clip(self, q: np.ndarray) -> tuple[np.ndarray, int]:
        """``q`` clipped into the joint limits (when set; 1e-5 rad inside them, so the float32 targets the env
        receives stay inside too) and the number of clipped entries."""
        if self.limits is None:
            return q, 0
        lo, hi = self.limits[:, 0] + LIMIT_MARGIN_RAD, self.limits[:, 1] - LIMIT_MARGIN_RAD
        out = (q < lo) | (q > hi)
        return np.clip(q, lo, hi), int(out.sum())

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(cls, t_s: np.ndarray, joints: np.ndarray, tau_s: float | None = None, params: DMPParams | None = None,
            goal: np.ndarray | None = None, limits: np.ndarray | None = None) -> "DMP":
        """Fit the weights to a demonstration ``joints [T, J]`` at times ``t_s [T]`` by eq. 2.6.

        ``tau_s`` defaults to the demonstration's length; the start is its first sample and the goal its last
        (or ``goal``). Samples with s(t) = 0 (t >= tau) carry no forcing and are left out of the regression.
        """
        params = params or DMPParams()
        t = np.asarray(t_s, dtype=np.float64)
        y = np.asarray(joints, dtype=np.float64)
        if t.ndim != 1 or y.ndim != 2 or y.shape[0] != t.shape[0] or t.shape[0] < 3:
            raise DMPError(f"fit needs t_s [T] and joints [T, J] with T >= 3, got {list(t.shape)}, {list(y.shape)}")
        if not (np.all(np.diff(t) > 0) and np.isfinite(t).all() and np.isfinite(y).all()):
            raise DMPError("fit needs finite joints and strictly increasing times")
        t = t - t[0]
        tau = float(t[-1]) if tau_s is None else float(tau_s)
        g = y[-1] if goal is None else np.asarray(goal, dtype=np.float64)
        dmp = cls(np.zeros((y.shape[1], int(params.n_kernels))), y[0], g, tau, params, limits)
        yd = np.gradient(y, t, axis=0, edge_order=2)
        ydd = np.gradient(yd, t, axis=0, edge_order=2)
        a, b = params.alpha_y, params.beta_y
        f_target = (tau**2 * ydd - a * (b * (g - y) - tau * yd)) / dmp.gate(t)[:, None]  # [T, J]
        keep = dmp.phase(t) > 0
        psi = dmp.basis(t[keep])  # [T', N]
        weights = np.zeros_like(dmp.weights)
        scale = g - y[0]
        for j in range(y.shape[1]):
            if abs(scale[j]) < 1e-9:  # no forcing reaches this joint (eq. 2.2 scales by g - y0)
                continue
            weights[j] = np.linalg.lstsq(psi * scale[j], f_target[keep, j], rcond=None)[0]
        return cls(weights, y[0], g, tau, params, limits)


class DMPStepper:
    """Step-by-step semi-implicit Euler integration of a :class:`DMP` (batched ``[*B, J]``), with an optional
    additive forcing term per step (the perceptual coupling of eq. 2.21 is one)."""

    def __init__(self, dmp: DMP, weights: np.ndarray | None = None, goal: np.ndarray | None = None,
                 start: np.ndarray | None = None) -> None:
        self.dmp = dmp
        self.weights = dmp.weights if weights is None else np.asarray(weights, dtype=np.float64)
        self.goal = dmp.goal if goal is None else np.asarray(goal, dtype=np.float64)
        y0 = dmp.start if start is None else np.asarray(start, dtype=np.float64)
        shape = np.broadcast_shapes(self.weights.shape[:-1], self.goal.shape, y0.shape)
        self.start = np.broadcast_to(y0, shape).copy()
        self.y = self.start.copy()
        self.z = np.zeros(shape)
        self.t = 0.0

    def velocity(self) -> np.ndarray:
        """ydot = z / tau ``[*B, J]`` (rad/s)."""
        return self.z / self.dmp.tau_s

    def forcing(self, t_s: float) -> np.ndarray:
        """f of eq. 2.2 at time ``t_s`` for this stepper's weights, start and goal ``[*B, J]``."""
        psi = self.dmp.basis(t_s)  # [N]
        return (self.weights @ psi) * (self.goal - self.start)

    def advance(self, dt_s: float, extra_forcing: np.ndarray | None = None) -> np.ndarray:
        """Integrate ``dt_s`` seconds (``substeps`` sub-steps); ``extra_forcing [*B, J]`` is added to f and held
        over the step. Returns y ``[*B, J]`` at the end of the step."""
        d = self.dmp
        p = d.params
        n = int(p.substeps)
        h = float(dt_s) / n
        a, b, tau = p.alpha_y, p.beta_y, d.tau_s
        for _ in range(n):
            f = self.forcing(self.t)
            if extra_forcing is not None:
                f = f + extra_forcing
            v = d.gate(self.t)
            self.z = self.z + h * (a * (b * (self.goal - self.y) - self.z) + v * f) / tau
            self.y = self.y + h * self.z / tau
            self.t += h
        return self.y


def check_goal_in_limits(goal: np.ndarray, limits: np.ndarray) -> None:
    """:class:`DMPError` naming the goal and the joint when ``goal [J]`` (rad) lies past ``limits [J, 2]``."""
    g = np.asarray(goal, dtype=np.float64).reshape(-1)
    lim = np.asarray(limits, dtype=np.float64)
    for j, value in enumerate(g):
        if not lim[j, 0] <= value <= lim[j, 1]:
            name = JOINT_NAMES[j] if j < len(JOINT_NAMES) else f"joint {j}"
            raise DMPError(
                f"DMP goal {np.round(g, 4).tolist()} (rad) is outside the arm's joint limits: {name} = "
                f"{math.degrees(value):.1f} deg, allowed [{math.degrees(lim[j, 0]):.0f}, "
                f"{math.degrees(lim[j, 1]):.0f}] deg", g)


def cartesian_goal(arm: PlanarArm, y_goal_m: float, z_goal_m: float, phi_goal_rad: float) -> np.ndarray:
    """§2.5.4: goal (y, z) at a fixed approach direction -> goal joints ``[3]`` (rad) by IK, or a
    :class:`DMPError` naming the goal when the arm cannot reach it (out of reach or past a joint limit)."""
    try:
        return arm.goal_to_joints(float(y_goal_m), float(z_goal_m), float(phi_goal_rad))
    except KinematicsError as err:
        raise DMPError(f"DMP goal (y, z) = ({y_goal_m:.4f}, {z_goal_m:.4f}) m at phi = {phi_goal_rad:.3f} rad is "
                       f"not reachable: {err}", np.array([y_goal_m, z_goal_m, phi_goal_rad])) from err
