"""Simulated GelSight marker field: 130 markers displaced by shear, twist and dilation of the gel.

The gel couples the pad (on the finger) and the grasped rig. Its in-plane deflection comes from the
physics (the rig's compliant joints in MuJoCo); this module turns that deflection into the marker
displacement field a tracker would report, in the spirit of the FOTS / Taxim marker models:

    u_i = u_shear + u_twist + u_dilation + n_i(t)

with, for a marker at pad position p_i (mm) and contact-patch centre c (mm), r_i = |p_i - c|,

    u_shear    = delta * w(r_i; a, lambda_s)                      delta: gel tangential deflection (mm)
    u_twist    = (R(theta) - I)(p_i - c) * w(r_i; a, lambda_t)     theta: gel twist about c (rad)
    u_dilation = g * z * (p_i - c) / a * exp(-r_i^2 / (2 lambda_n^2))   z: normal indentation (mm)
    w(r; a, lambda) = exp(-max(r - a, 0)^2 / (2 lambda^2))         rigid inside the patch, decaying out

and tracking noise n_i(t) = eps_i(t) + A * sin(2 pi f t + phi_i) e_i (white Gaussian per marker plus
the slow oscillation markers show at rest, dissertation §3.5), optional dropout (a lost marker
repeats its last tracked value). Friction: a tangential gel force beyond mu * N makes the rig slip
(:func:`coulomb_slip`), which relaxes the field.

Legend (symbol -> name here): delta -> ``shear_mm``, theta -> ``twist_rad``, z -> ``indentation_mm``,
c -> ``centre_mm``, a -> ``contact_radius_mm``, lambda_s/t/n -> ``*_decay_mm``, g -> ``dilation_gain``,
A -> ``oscillation_amplitude_mm``, f -> ``oscillation_frequency_hz``, mu -> ``friction_coefficient``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class GelSightParams:
    """Parameters of the gel and of the marker tracker (units in the names)."""

    rows: int = 10
    cols: int = 13
    spacing_mm: float = 1.5
    contact_radius_mm: float = 3.0
    shear_decay_mm: float = 5.0
    twist_decay_mm: float = 6.0
    dilation_decay_mm: float = 4.0
    dilation_gain: float = 0.3
    # gel mechanics (the tangential/twist ones are written into the MuJoCo joints)
    shear_stiffness_n_per_m: float = 8000.0
    shear_damping_ns_per_m: float = 20.0
    twist_stiffness_nm_per_rad: float = 2.0
    twist_damping_nms_per_rad: float = 0.005
    normal_stiffness_n_per_mm: float = 20.0
    normal_damping_ns_per_mm: float = 0.5
    grip_force_n: float = 15.0
    friction_coefficient: float = 1.0
    # tracker
    noise_std_mm: float = 0.01
    oscillation_amplitude_mm: float = 0.015
    oscillation_frequency_hz: float = 0.1
    dropout_prob: float = 0.0
    baseline_frames: int = 10

    def __post_init__(self) -> None:
        positive = (
            "spacing_mm", "contact_radius_mm", "shear_decay_mm", "twist_decay_mm", "dilation_decay_mm",
            "shear_stiffness_n_per_m", "twist_stiffness_nm_per_rad", "normal_stiffness_n_per_mm",
            "normal_damping_ns_per_mm",
        )
        for name in positive:
            _require(name, getattr(self, name) > 0, "> 0")
        for name in ("rows", "cols", "baseline_frames"):
            _require(name, int(getattr(self, name)) >= 1, ">= 1 (an integer count)")
        for name in ("shear_damping_ns_per_m", "twist_damping_nms_per_rad", "grip_force_n",
                     "friction_coefficient", "noise_std_mm", "oscillation_amplitude_mm",
                     "oscillation_frequency_hz", "dilation_gain"):
            _require(name, getattr(self, name) >= 0, ">= 0")
        _require("dropout_prob", 0.0 <= self.dropout_prob < 1.0, "in [0, 1)")

    @property
    def num_markers(self) -> int:
        return int(self.rows) * int(self.cols)

    @property
    def indentation_mm(self) -> float:
        """Steady normal indentation z = N / k_n under the grip force (mm)."""
        return self.grip_force_n / self.normal_stiffness_n_per_mm

    @property
    def normal_time_constant_s(self) -> float:
        return self.normal_damping_ns_per_mm / self.normal_stiffness_n_per_mm


def _require(field: str, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"GelSightParams.{field} must be {expected}")


def marker_grid_mm(rows: int, cols: int, spacing_mm: float) -> np.ndarray:
    """Regular marker grid centred on the pad, row-major, ``[rows*cols, 2]`` (x, y) in mm."""
    xs = (np.arange(cols) - (cols - 1) / 2) * spacing_mm
    ys = (np.arange(rows) - (rows - 1) / 2) * spacing_mm
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def coulomb_slip(
    deflection_m: np.ndarray, stiffness_n_per_m: float, normal_force_n: float, friction_coefficient: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return-map a tangential gel deflection onto the friction cone |k * delta| <= mu * N.

    Args:
        deflection_m: ``[..., 2]`` elastic tangential deflection (m).
    Returns:
        ``(elastic [..., 2], slip [..., 2])`` with ``elastic + slip == deflection_m``; ``slip`` is
        zero inside the cone.
    """
    deflection_m = np.asarray(deflection_m, dtype=np.float64)
    limit = friction_coefficient * normal_force_n / stiffness_n_per_m
    norm = np.linalg.norm(deflection_m, axis=-1, keepdims=True)
    scale = np.where(norm > limit, limit / np.maximum(norm, 1e-300), 1.0)
    elastic = deflection_m * scale
    return elastic, deflection_m - elastic


class GelSightModel:
    """Batched marker-field model with stateful tracking noise.

    Shapes: ``B`` fields at once; markers ``[B, M, 2]`` (mm), ``M = rows * cols`` (130 by default).
    ``field`` is deterministic; ``observe`` adds the tracker's noise and dropout, keeping per-marker
    oscillation phases and the last tracked frame (call ``reset`` at the start of an episode).
    """

    def __init__(self, params: GelSightParams | None = None, seed: int | None = None) -> None:
        self.params = params if params is not None else GelSightParams()
        p = self.params
        self.markers_mm = marker_grid_mm(int(p.rows), int(p.cols), p.spacing_mm)
        self._rng = np.random.default_rng(seed)
        self._phase: np.ndarray | None = None
        self._direction: np.ndarray | None = None
        self._last: np.ndarray | None = None
        self._kernel_cache: tuple[bytes, tuple[np.ndarray, ...]] | None = None

    @property
    def num_markers(self) -> int:
        return self.markers_mm.shape[0]

    def seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def field(
        self,
        shear_mm: np.ndarray,
        twist_rad: np.ndarray,
        indentation_mm: np.ndarray,
        centre_mm: np.ndarray | None = None,
    ) -> np.ndarray:
        """Noise-free marker displacement field ``[B, M, 2]`` (mm).

        Args:
            shear_mm: ``[B, 2]`` gel tangential deflection at the patch (mm, pad frame).
            twist_rad: ``[B]`` gel twist about the patch centre (rad, counter-clockwise).
            indentation_mm: ``[B]`` normal indentation (mm).
            centre_mm: ``[B, 2]`` contact-patch centre on the pad (mm); pad centre if None.
        """
        p = self.params
        shear = np.atleast_2d(np.asarray(shear_mm, dtype=np.float64))
        batch = shear.shape[0]
        twist = np.broadcast_to(np.asarray(twist_rad, dtype=np.float64), (batch,))
        depth = np.broadcast_to(np.asarray(indentation_mm, dtype=np.float64), (batch,))
        rel, w_shear, w_twist, w_dil = self._kernels(centre_mm, batch)
        c, s = np.cos(twist)[:, None], np.sin(twist)[:, None]
        rot_minus_i = np.stack([(c - 1) * rel[..., 0] - s * rel[..., 1],
                                s * rel[..., 0] + (c - 1) * rel[..., 1]], axis=-1)
        out = shear[:, None, :] * w_shear
        out += rot_minus_i * w_twist
        out += (p.dilation_gain * depth / p.contact_radius_mm)[:, None, None] * rel * w_dil
        return out

    def _kernels(self, centre_mm: np.ndarray | None, batch: int) -> tuple[np.ndarray, ...]:
        """``rel [B, M, 2]`` and the weights ``w [B, M, 1]`` of shear, twist, dilation for the patch centres.

        Cached per centre: the patch only moves when the rig slips, so a step usually reuses them.
        """
        p = self.params
        centre = np.zeros((batch, 2)) if centre_mm is None else np.broadcast_to(
            np.asarray(centre_mm, dtype=np.float64), (batch, 2))
        key = centre.tobytes()
        if self._kernel_cache is not None and self._kernel_cache[0] == key:
            return self._kernel_cache[1]
        rel = self.markers_mm[None, :, :] - centre[:, None, :]
        r2 = np.einsum("bmi,bmi->bm", rel, rel)
        outside2 = np.maximum(np.sqrt(r2) - p.contact_radius_mm, 0.0) ** 2
        kernels = (rel, np.exp(-outside2 / (2 * p.shear_decay_mm**2))[..., None],
                   np.exp(-outside2 / (2 * p.twist_decay_mm**2))[..., None],
                   np.exp(-r2 / (2 * p.dilation_decay_mm**2))[..., None])
        self._kernel_cache = (key, kernels)
        return kernels

    def reset(self, batch: int = 1) -> None:
        """Draw per-marker oscillation phases/directions for ``batch`` sensors; forget dropout state."""
        m = self.num_markers
        self._phase = self._rng.uniform(0.0, 2 * np.pi, size=(batch, m))
        angle = self._rng.uniform(0.0, 2 * np.pi, size=(batch, m))
        self._direction = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        self._last = None

    def noise(self, time_s: np.ndarray | float) -> np.ndarray:
        """Tracker noise ``[B, M, 2]`` (mm) at sim time ``time_s`` (``[B]`` or scalar)."""
        if self._phase is None:
            raise RuntimeError("GelSightModel.reset(batch) must be called before noise/observe")
        p = self.params
        batch, m = self._phase.shape
        t = np.broadcast_to(np.asarray(time_s, dtype=np.float64), (batch,))
        osc = p.oscillation_amplitude_mm * np.sin(2 * np.pi * p.oscillation_frequency_hz * t[:, None] + self._phase)
        out = osc[..., None] * self._direction
        if p.noise_std_mm > 0:
            out = out + self._rng.normal(0.0, p.noise_std_mm, size=(batch, m, 2))
        return out

    def observe(
        self,
        shear_mm: np.ndarray,
        twist_rad: np.ndarray,
        indentation_mm: np.ndarray,
        centre_mm: np.ndarray | None,
        time_s: np.ndarray | float,
    ) -> np.ndarray:
        """Tracked marker positions minus their rest grid: field + noise, with dropout ``[B, M, 2]``."""
        frame = self.field(shear_mm, twist_rad, indentation_mm, centre_mm) + self.noise(time_s)
        p = self.params
        if p.dropout_prob > 0 and self._last is not None:
            lost = self._rng.random(frame.shape[:2]) < p.dropout_prob
            frame = np.where(lost[..., None], self._last, frame)
        self._last = frame
        return frame
