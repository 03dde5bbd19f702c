"""Page-flipping demonstrations of dissertation §2.4.3: Cartesian pinch paths -> 50 Hz joint trajectories by IK.

They stand in for kinesthetic teaching (§2.5.2 records joint angles at 50 Hz). Paths are in the world y–z
plane around the spine point c (m); theta is the angle of the pinch point about the spine (rad, 0 = page
flat toward +y); s(t) = 10 tau^3 - 15 tau^4 + 6 tau^5 (minimum jerk, tau = t / T):

- semi-circular: p = c + r u(theta_end s), r ~ the grasp radius (page width - grasp inset), T ~ 4 s.
- warping (the low, flat kind of §2.4.3): p = c + (r cos theta, b sin theta), b = r * flatness with
  flatness in [0.25, 0.4]: mostly horizontal, so the page must buckle and snap through as it goes over.
- aggressive: a yank of (+40 mm out, +50 mm up) in 0.4 s (the prototype's measured yank) that pulls the page
  taut, then a semi-circle about the spine at the yanked (too large) radius, which drags the binder.

The gripper's approach direction turns with the flip, phi = pi + kappa * theta (kappa ~ 0.5: from pointing
at the spine to pointing down), within the JACO wrist's range. Variability per demonstration: radius,
end angle, duration, kappa, and a smooth wobble sum_k a_k sin(k pi s), a_k ~ N(0, wobble_mm), that vanishes
at both ends (a human never repeats a path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._kinematics import PlanarArm

FAMILIES = ("semi_circular", "warping", "aggressive")


@dataclass
class FlipGeometry:
    """Where the page is: spine point c (m, world y–z), page width (m), grasp inset from the free edge (m)."""

    spine_yz_m: tuple[float, float]
    page_width_m: float
    grasp_inset_m: float = 0.010

    @property
    def grasp_radius_m(self) -> float:
        return self.page_width_m - self.grasp_inset_m

    @property
    def home_pose(self) -> np.ndarray:
        """Pinch pose (y, z, phi) at home: the page flat, gripped ``grasp_inset_m`` from its edge."""
        return np.array([self.spine_yz_m[0] + self.grasp_radius_m, self.spine_yz_m[1], math.pi])


@dataclass
class DemoParams:
    """Ranges the demonstrations are drawn from (uniform), units in the names."""

    rate_hz: float = 50.0  # §2.5.2: kinesthetic demonstrations recorded at 50 Hz
    duration_s: tuple[float, float] = (3.6, 4.4)  # issue 3 prototype: 4 s flips
    hold_s: float = 1.0  # keep holding the page at the end
    end_angle_deg: tuple[float, float] = (164.0, 172.0)
    radius_scale: tuple[float, float] = (0.93, 0.97)  # semi-circle radius / grasp radius: §2.4.3 "~ page width"
    kappa: tuple[float, float] = (0.45, 0.55)
    warp_flatness: tuple[float, float] = (0.25, 0.40)  # b / r of the warping ellipse
    yank_out_mm: tuple[float, float] = (35.0, 45.0)
    yank_up_mm: tuple[float, float] = (45.0, 55.0)
    yank_s: tuple[float, float] = (0.35, 0.45)
    wobble_mm: float = 1.5

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"DemoParams.rate_hz must be > 0, got {self.rate_hz}")
        if self.hold_s < 0 or self.wobble_mm < 0:
            raise ValueError("DemoParams.hold_s and DemoParams.wobble_mm must be >= 0")
        for name in ("duration_s", "end_angle_deg", "radius_scale", "kappa", "warp_flatness", "yank_out_mm",
                     "yank_up_mm", "yank_s"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"DemoParams.{name} must be a (low, high) range with low <= high, got {(lo, hi)}")
        if not 0 < self.duration_s[0]:
            raise ValueError(f"DemoParams.duration_s must be > 0, got {self.duration_s}")


@dataclass
class Demonstration:
    """One demonstration: times ``[T]`` (s), pinch poses ``[T, 3]`` (y, z m; phi rad), joints ``[T, 3]`` (rad)."""

    family: str
    t_s: np.ndarray
    poses: np.ndarray
    joints: np.ndarray
    move_s: float  # duration of the movement (then held until t_s[-1])

    @property
    def rate_hz(self) -> float:
        return 1.0 / float(self.t_s[1] - self.t_s[0])


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] (clipped outside)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def _u(a: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _draw(rng: np.random.Generator, rng_range: tuple[float, float]) -> float:
    lo, hi = rng_range
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def flip_path(family: str, geom: FlipGeometry, rng: np.random.Generator,
              params: DemoParams | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Cartesian pinch path of one demonstration: ``(t [T] s, poses [T, 3], move_s)`` at ``rate_hz``."""
    p = params or DemoParams()
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    T = _draw(rng, p.duration_s)
    n_move = int(round(T * p.rate_hz))
    n_hold = int(round(p.hold_s * p.rate_hz))
    t = np.arange(n_move + n_hold + 1) / p.rate_hz
    s = min_jerk(t / T)
    c = np.asarray(geom.spine_yz_m, dtype=np.float64)
    r0 = geom.grasp_radius_m
    theta_end = math.radians(_draw(rng, p.end_angle_deg))
    kappa = _draw(rng, p.kappa)
    if family == "semi_circular":
        r = r0 * _draw(rng, p.radius_scale)
        theta = theta_end * s
        # start exactly at home: blend the radius in from the grasp radius
        xy = c + (r0 + (r - r0) * min_jerk(t / (0.25 * T)))[:, None] * _u(theta)
    elif family == "warping":
        b = r0 * _draw(rng, p.warp_flatness)
        theta = theta_end * s
        xy = c + np.stack([r0 * np.cos(theta), b * np.sin(theta)], axis=-1)
    else:  # aggressive
        t_y = _draw(rng, p.yank_s)
        yank = np.array([_draw(rng, p.yank_out_mm), _draw(rng, p.yank_up_mm)]) * 1e-3
        p1 = np.array([c[0] + r0, c[1]]) + yank
        r1 = float(np.hypot(*(p1 - c)))
        th1 = float(math.atan2(p1[1] - c[1], p1[0] - c[0]))
        r = r0 * _draw(rng, p.radius_scale)
        s_y = min_jerk(t / t_y)
        s_f = min_jerk((t - t_y) / max(T - t_y, 1e-6))
        theta_f = th1 + (theta_end - th1) * s_f
        # after the yank the radius relaxes back to a normal flip's over the first half of the flip
        r_f = r1 + (r - r1) * min_jerk((t - t_y) / (0.5 * max(T - t_y, 1e-6)))
        home = np.array([c[0] + r0, c[1]])
        xy = np.where((t < t_y)[:, None], home + s_y[:, None] * yank, c + r_f[:, None] * _u(theta_f))
        theta = np.where(t < t_y, s_y * th1, theta_f)
    if p.wobble_mm > 0:
        k = np.arange(1, 4)
        a = rng.normal(0.0, p.wobble_mm * 1e-3, size=(2, 3))
        xy = xy + (np.sin(np.pi * np.outer(s, k)) @ a.T)
    phi = math.pi + kappa * theta
    return t, np.concatenate([xy, phi[:, None]], axis=-1), float(T)


def make_demonstration(family: str, geom: FlipGeometry, arm: PlanarArm, rng: np.random.Generator,
                       params: DemoParams | None = None) -> Demonstration:
    """A demonstration of ``family`` as a joint trajectory (IK of every 50 Hz pose, continuous branch)."""
    t, poses, move_s = flip_path(family, geom, rng, params)
    q = arm.ik(poses)
    q[:, 2] = np.unwrap(q[:, 2])
    arm.check_limits(q)
    return Demonstration(family=family, t_s=t, poses=poses, joints=q, move_s=move_s)


def make_demonstrations(family: str, n: int, geom: FlipGeometry, arm: PlanarArm, seed: int | None = None,
                        params: DemoParams | None = None) -> list[Demonstration]:
    """``n`` demonstrations of one family, reproducible under ``seed``."""
    rng = np.random.default_rng(seed)
    return [make_demonstration(family, geom, arm, rng, params) for _ in range(n)]
