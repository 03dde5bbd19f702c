"""Executed gripper motion: what a tendon-driven arm does with a Cartesian velocity command.

Dissertation §3.4.6 (discussion of fig. 3.13) and §3.5: the WAM arm's movements are noisy and it shakes
when the low-level controller engages, so the motion executed differs from the command. Per control
step the command ``u`` (m/s, already clipped to the speed bound) becomes a reference velocity, and the
gripper follows the reference through an under-damped second-order tracking loop:

    v_ref(t) = A u + |u| (b + eps(t))                      reference velocity (m/s)
    A = R(phi) diag(1 + g_x, 1 + g_y)                      per-episode gain and heading error
    eps(t): Ornstein-Uhlenbeck, std sigma_e, time tau_e     low-frequency tracking error
    e = r - x,   e'' + 2 zeta omega e' + omega^2 e = r''    tracking error of the position x against the
                                                           reference r = integral of v_ref (r' = v_ref)

so every jump of ``v_ref`` (the arm starting, stopping or turning) sets the error ringing at
``omega_d = omega sqrt(1 - zeta^2)`` with decay ``zeta omega``: for a step of ``dv`` from rest,
``e(t) = dv / omega_d exp(-zeta omega t) sin(omega_d t)``. The errors scale with the commanded speed
(b, eps) or come from changes of the command (the ringing): a gripper commanded to stop holds still once
the ringing has died out. The reference is integrated in ``chunks`` pieces per control step (the env's
mocap updates); ``v_ref`` is constant within a piece, the ringing is integrated exactly (matrix
exponential), so the discrete model has no step-size error of its own.

Legend (symbol -> name here): u -> ``command``, g_x, g_y -> ``gain_error``, phi -> ``heading_error_rad``,
b -> ``drift``, eps -> ``tracking``, sigma_e -> ``tracking_error_std_frac``, tau_e ->
``tracking_error_time_s``, omega = 2 pi f -> ``shake_frequency_hz``, zeta -> ``shake_damping_ratio``,
(e, e') -> ``_ring`` ``[2 (e, e'), 2 (x, y)]``.

All randomness comes from the generator handed to :meth:`ArmTracking.reset` (the episode's own), so a
replayed episode executes the same motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArmTrackingParams:
    """The executed-motion error model (see the module legend); all zero: the command is executed exactly."""

    gain_std_frac: float = 0.0  # std of g_x, g_y (per episode)
    heading_std_deg: float = 0.0  # std of phi (per episode)
    drift_std_frac: float = 0.0  # std of each component of b (per episode), fraction of |u|
    tracking_error_std_frac: float = 0.0  # stationary std of each component of eps, fraction of |u|
    tracking_error_time_s: float = 1.0  # tau_e
    shake_frequency_hz: float = 0.0  # f = omega / 2 pi of the tracking loop; 0: ideal tracking (no ringing)
    shake_damping_ratio: float = 0.15  # zeta in (0, 1)


class ArmTracking:
    """Per-episode executed-motion model: ``displacements(command, step_s)`` -> ``[chunks, 2]`` (m)."""

    def __init__(self, params: ArmTrackingParams, chunk_s: float, chunks: int) -> None:
        self.params = params
        self.chunk_s = float(chunk_s)
        self.chunks = int(chunks)
        p = params
        # OU over one chunk: eps_k = rho eps_{k-1} + sqrt(1 - rho^2) sigma xi_k, as matrices over a step
        rho = math.exp(-self.chunk_s / p.tracking_error_time_s)
        k = np.arange(self.chunks)
        self._ou_carry = rho ** (k + 1)  # [C]: weight of the previous step's last eps
        lag = k[:, None] - k[None, :]
        self._ou_mix = np.where(lag >= 0, rho ** np.maximum(lag, 0), 0.0) * math.sqrt(1 - rho**2)  # [C, C]
        self._shaking = p.shake_frequency_hz > 0
        if self._shaking:
            w = 2 * math.pi * p.shake_frequency_hz
            z = p.shake_damping_ratio
            phi = _damped_oscillator_transition(w, z, self.chunk_s)  # [2, 2] on (e, e')
            powers = [np.eye(2)]
            for _ in range(self.chunks):
                powers.append(phi @ powers[-1])
            pw = np.stack(powers)  # [C+1, 2, 2]
            # state after chunk k (k = 0..C-1) = phi^(k+1) s0 + sum_{j<=k} phi^(k+1-j) [0, dv_j]
            self._e_from_state = pw[1:, 0, :]  # [C, 2]: e after chunk k from (e, e') at the step's start
            self._e_from_kick = np.zeros((self.chunks, self.chunks))  # [C, C]: e after chunk k from dv_j
            for kk in range(self.chunks):
                for j in range(kk + 1):
                    self._e_from_kick[kk, j] = pw[kk + 1 - j][0, 1]
            self._end_from_state = pw[self.chunks]  # [2, 2]: (e, e') at the step's end
            self._end_from_kick = np.stack([pw[self.chunks - j][:, 1] for j in range(self.chunks)], axis=1)  # [2, C]
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        """Draw this episode's gain, heading and drift errors; the arm starts at rest with no ringing."""
        p = self.params
        gains = 1.0 + p.gain_std_frac * rng.standard_normal(2)
        phi = math.radians(p.heading_std_deg) * float(rng.standard_normal())
        c, s = math.cos(phi), math.sin(phi)
        self.matrix = np.array([[c, -s], [s, c]]) @ np.diag(gains)  # A
        self.drift = p.drift_std_frac * rng.standard_normal(2)  # b
        self.tracking = p.tracking_error_std_frac * rng.standard_normal(2)  # eps, stationary start
        self._rng = rng
        self._ring = np.zeros((2, 2))  # (e, e') x (x, y)
        self._last_ref = np.zeros(2)

    @property
    def exact(self) -> bool:
        """True when the model executes commands exactly (every error term off)."""
        p = self.params
        return not self._shaking and p.gain_std_frac == 0 and p.heading_std_deg == 0 and p.drift_std_frac == 0 \
            and p.tracking_error_std_frac == 0

    def reference(self, command: np.ndarray) -> np.ndarray:
        """Reference velocity of each chunk ``[C, 2]`` (m/s) for command ``[2]``; advances the OU error."""
        p = self.params
        speed = math.sqrt(float(command[0]) ** 2 + float(command[1]) ** 2)
        base = self.matrix @ command + speed * self.drift
        if p.tracking_error_std_frac == 0:
            return np.tile(base, (self.chunks, 1))
        xi = self._rng.standard_normal((self.chunks, 2))
        eps = np.outer(self._ou_carry, self.tracking)
        eps += self._ou_mix @ xi * p.tracking_error_std_frac
        self.tracking = eps[-1].copy()
        eps *= speed
        eps += base
        return eps

    def displacements(self, command: np.ndarray) -> np.ndarray:
        """Executed displacement of each chunk ``[C, 2]`` (m) for the (already speed-clipped) command ``[2]``."""
        ref = self.reference(np.asarray(command, dtype=np.float64))
        last = self._last_ref
        self._last_ref = ref[-1].copy()
        if not self._shaking:
            return ref * self.chunk_s
        jumps = ref.copy()  # dv at each chunk start
        jumps[1:] -= ref[:-1]
        jumps[0] -= last
        errors = np.empty((self.chunks + 1, 2))  # e before/after each chunk
        errors[0] = self._ring[0]
        errors[1:] = self._e_from_state @ self._ring + self._e_from_kick @ jumps
        self._ring = self._end_from_state @ self._ring + self._end_from_kick @ jumps
        # x' = r' - e'  =>  dx over a chunk = v_ref dt - (e_end - e_start)
        out = ref * self.chunk_s
        out -= errors[1:]
        out += errors[:-1]
        return out


def _damped_oscillator_transition(omega: float, zeta: float, dt: float) -> np.ndarray:
    """exp([[0, 1], [-omega^2, -2 zeta omega]] dt) for 0 < zeta < 1 (closed form), ``[2, 2]``."""
    wd = omega * math.sqrt(1 - zeta**2)
    decay = math.exp(-zeta * omega * dt)
    c, s = math.cos(wd * dt), math.sin(wd * dt)
    return decay * np.array([[c + zeta * omega / wd * s, s / wd],
                             [-omega**2 / wd * s, c - zeta * omega / wd * s]])
