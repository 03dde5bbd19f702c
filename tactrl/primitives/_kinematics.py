"""Planar kinematics of the page-flipping arm: joints J2, J4, J6 of a JACO-class 7-DOF arm in the y–z plane.

Legend (dissertation §2.5.1, §2.5.4): q = (q1, q2, q3) -> joints J2 (shoulder), J4 (elbow), J6 (wrist), rad;
L1, L2, L3 -> ``link_lengths_m`` (shoulder->elbow, elbow->wrist, wrist->pinch point), m;
s = (y_s, z_s) -> ``shoulder_yz_m``, the J2 axis in the world y–z plane; p = (y, z) -> the pinch point
(between the two fingertips), m; phi -> the gripper's approach direction, rad from +y toward +z.

All joint axes point along +x, so a positive angle turns +y toward +z. With a_1 = q1, a_2 = q1 + q2,
a_3 = q1 + q2 + q3 = phi and u(a) = (cos a, sin a):

    p = s + L1 u(a_1) + L2 u(a_2) + L3 u(a_3)                       (forward kinematics)

Inverse kinematics for (y, z, phi): the wrist w = p - L3 u(phi), then the two-link solution

    cos q2 = (|w - s|^2 - L1^2 - L2^2) / (2 L1 L2),   q2 = elbow * acos(.)
    q1 = atan2(w - s) - atan2(L2 sin q2, L1 + L2 cos q2),   q3 = phi - q1 - q2

``elbow = +1`` puts the elbow on the clockwise side of the shoulder->wrist line, which is "up" while the
arm reaches back over the binder from the robot's side (+y). §2.5.4's goal transform, (y_g, z_g) at a fixed
gripper height z_g and a fixed final orientation, is :meth:`PlanarArm.goal_to_joints`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# JACO2 7-DOF (spherical wrist) link lengths from Kinova's DH table: D3 + D2 (shoulder->elbow) = 0.2050 +
# 0.2050, D4 + D5 (elbow->wrist J6) = 0.2073 + 0.1038; wrist J6 -> pinch point = D6 + D7 = 0.1038 + 0.1600
# (D7 reaches the KG-3 gripper's tool frame, which sits between the fingertips).
JACO_LINKS_M: tuple[float, float, float] = (0.4100, 0.3111, 0.2638)
# Joint limits in this module's convention (rad). JACO2: J2 in [47, 313] deg about upright, J4 in [30, 330] deg
# and J6 in [65, 295] deg about straight -> q1 in [-43, 223] deg, q2 in [-150, 150] deg, q3 in [-115, 115] deg.
JACO_LIMITS_DEG: tuple[tuple[float, float], ...] = ((-43.0, 223.0), (-150.0, 150.0), (-115.0, 115.0))


class PrimitiveError(ValueError):
    """Root of the primitives room's errors: bad input to kinematics, DMPs or perceptual coupling."""


class KinematicsError(PrimitiveError):
    """A pose the arm cannot reach (out of the annulus, or past a joint limit); carries the offending pose."""

    def __init__(self, message: str, pose: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.pose = pose


@dataclass
class PlanarArm:
    """A 3-joint planar arm (rad, m). Vectorised: poses ``[..., 3]`` = (y, z, phi), joints ``[..., 3]``."""

    link_lengths_m: list[float] = field(default_factory=lambda: list(JACO_LINKS_M))
    shoulder_yz_m: list[float] = field(default_factory=lambda: [0.52, 0.30])
    limits_deg: list[list[float]] = field(default_factory=lambda: [list(r) for r in JACO_LIMITS_DEG])
    elbow: int = 1

    def __post_init__(self) -> None:
        if len(self.link_lengths_m) != 3 or not all(float(v) > 0 for v in self.link_lengths_m):
            raise ValueError(f"PlanarArm.link_lengths_m must be 3 positive lengths (m), got {self.link_lengths_m}")
        if len(self.shoulder_yz_m) != 2:
            raise ValueError(f"PlanarArm.shoulder_yz_m must be (y, z) in m, got {self.shoulder_yz_m}")
        if len(self.limits_deg) != 3 or not all(len(r) == 2 and float(r[0]) < float(r[1]) for r in self.limits_deg):
            raise ValueError(f"PlanarArm.limits_deg must be 3 (low, high) pairs with low < high, got {self.limits_deg}")
        if self.elbow not in (-1, 1):
            raise ValueError(f"PlanarArm.elbow must be +1 or -1, got {self.elbow}")

    @property
    def lengths(self) -> np.ndarray:
        return np.asarray(self.link_lengths_m, dtype=np.float64)

    @property
    def shoulder(self) -> np.ndarray:
        return np.asarray(self.shoulder_yz_m, dtype=np.float64)

    @property
    def limits(self) -> np.ndarray:
        """``[3, 2]`` joint limits (rad)."""
        return np.radians(np.asarray(self.limits_deg, dtype=np.float64))

    # ------------------------------------------------------------------ forward
    def fk(self, q: np.ndarray) -> np.ndarray:
        """Pinch-point pose ``[..., 3]`` = (y, z, phi) of joint angles ``q [..., 3]`` (rad)."""
        q = np.asarray(q, dtype=np.float64)
        a = np.cumsum(q, axis=-1)
        l1, l2, l3 = self.lengths
        y = self.shoulder[0] + l1 * np.cos(a[..., 0]) + l2 * np.cos(a[..., 1]) + l3 * np.cos(a[..., 2])
        z = self.shoulder[1] + l1 * np.sin(a[..., 0]) + l2 * np.sin(a[..., 1]) + l3 * np.sin(a[..., 2])
        return np.stack([y, z, a[..., 2]], axis=-1)

    def points(self, q: np.ndarray) -> np.ndarray:
        """Shoulder, elbow, wrist and pinch point ``[..., 4, 2]`` (m), for plots."""
        q = np.asarray(q, dtype=np.float64)
        a = np.cumsum(q, axis=-1)
        steps = self.lengths * np.stack([np.cos(a), np.sin(a)], axis=-1).swapaxes(-1, -2)  # [..., 2, 3]
        pts = self.shoulder[..., :, None] + np.concatenate(
            [np.zeros(steps.shape[:-1] + (1,)), np.cumsum(steps, axis=-1)], axis=-1)
        return pts.swapaxes(-1, -2)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """d(y, z, phi)/dq ``[..., 3, 3]``."""
        q = np.asarray(q, dtype=np.float64)
        a = np.cumsum(q, axis=-1)
        ls = self.lengths
        dy = -ls * np.sin(a)  # d y / d a_k
        dz = ls * np.cos(a)
        # a_k depends on q_j for j <= k: dp/dq_j = sum_{k >= j} dp/da_k
        jy = np.flip(np.cumsum(np.flip(dy, -1), -1), -1)
        jz = np.flip(np.cumsum(np.flip(dz, -1), -1), -1)
        jphi = np.ones_like(q)
        return np.stack([jy, jz, jphi], axis=-2)

    # ------------------------------------------------------------------ inverse
    def ik(self, pose: np.ndarray, check_limits: bool = True) -> np.ndarray:
        """Joint angles ``[..., 3]`` (rad) reaching ``pose [..., 3]`` = (y, z, phi); closed form.

        Raises :class:`KinematicsError` for a wrist outside the reachable annulus or, with
        ``check_limits``, a solution past a joint limit. ``q3`` is wrapped to (-pi, pi].
        """
        pose = np.asarray(pose, dtype=np.float64)
        l1, l2, l3 = self.lengths
        phi = pose[..., 2]
        wy = pose[..., 0] - l3 * np.cos(phi) - self.shoulder[0]
        wz = pose[..., 1] - l3 * np.sin(phi) - self.shoulder[1]
        r2 = wy**2 + wz**2
        c2 = (r2 - l1**2 - l2**2) / (2 * l1 * l2)
        bad = ~(np.abs(c2) <= 1.0)
        if np.any(bad):
            first = np.argwhere(np.atleast_1d(bad))[0]
            raise KinematicsError(
                f"pose {np.atleast_2d(pose)[tuple(first)] if pose.ndim > 1 else pose} is out of reach: wrist at "
                f"{math.sqrt(float(np.atleast_1d(r2)[tuple(first)])):.4f} m from the shoulder, reachable "
                f"[{abs(l1 - l2):.4f}, {l1 + l2:.4f}] m", pose)
        q2 = self.elbow * np.arccos(np.clip(c2, -1.0, 1.0))
        q1 = np.arctan2(wz, wy) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        lo, hi = self.limits[0]
        # put q1 in the limit window when a 2*pi shift does it
        q1 = np.where(q1 < lo, q1 + 2 * np.pi, q1)
        q1 = np.where(q1 > hi, q1 - 2 * np.pi, q1)
        q3 = np.angle(np.exp(1j * (phi - q1 - q2)))
        q = np.stack([q1, q2, q3], axis=-1)
        if check_limits:
            self.check_limits(q)
        return q

    def check_limits(self, q: np.ndarray, tol: float = 1e-9) -> None:
        """:class:`KinematicsError` naming the first joint past its limit."""
        q = np.asarray(q, dtype=np.float64)
        lim = self.limits
        for j, name in enumerate(("J2", "J4", "J6")):
            v = q[..., j]
            out = (v < lim[j, 0] - tol) | (v > lim[j, 1] + tol)
            if np.any(out):
                worst = float(np.atleast_1d(v)[np.atleast_1d(out)][0])
                raise KinematicsError(
                    f"{name} = {math.degrees(worst):.1f} deg is past its limit "
                    f"[{math.degrees(lim[j, 0]):.0f}, {math.degrees(lim[j, 1]):.0f}] deg", q)

    def within_limits(self, q: np.ndarray) -> np.ndarray:
        """Boolean ``[...]``: every joint inside its limits."""
        q = np.asarray(q, dtype=np.float64)
        lim = self.limits
        return np.all((q >= lim[:, 0]) & (q <= lim[:, 1]), axis=-1)

    def goal_to_joints(self, y_goal_m: float | np.ndarray, z_goal_m: float, phi_goal_rad: float) -> np.ndarray:
        """§2.5.4: a goal y-coordinate at the fixed gripper height ``z_goal_m`` (and a fixed final approach
        direction) -> goal joint angles ``[..., 3]`` (rad). ``y_goal_m`` may be an array of sampled goals."""
        y = np.asarray(y_goal_m, dtype=np.float64)
        pose = np.stack(np.broadcast_arrays(y, np.full_like(y, z_goal_m), np.full_like(y, phi_goal_rad)), axis=-1)
        return self.ik(pose)
