"""Simulated GelSight marker field: 130 markers displaced by shear, twist and dilation of the gel.

The gel couples the pad (on the finger) and the grasped rig. Its in-plane deflection comes from the
physics (the rig's compliant joints in MuJoCo); this module turns that deflection into the marker
displacement field a tracker would report, in the spirit of the FOTS / Taxim marker models, over a
contact patch whose size, position and shape follow the load (so the field is not a linear image of
the force):

    u_i = u_shear + u_twist + u_dilation + n_i(t)

Contact patch (the rig's crowned grip face pressed into the gel; Hertz theory, and the Mindlin
tangential and Lubkin torsional stiffnesses of a Hertz contact, K. L. Johnson, "Contact Mechanics",
1985, ch. 4 and ch. 7):

    a   = a0 (N / N0)^(1/3)                        Hertz contact radius under normal load N
    z_N = z0 (N / N0)^(2/3)                        Hertz indentation (z0 = N0 / k_n at the grip force)
    k_s = k_s0 (a / a0),   k_t = k_t0 (a / a0)^3   tangential (Mindlin, 8 G* a) and torsional
                                                   (Lubkin, 16 G a^3 / 3) contact stiffness
    e   = (a/2) tanh(|P| / (N a/2)) P / |P|        centre of pressure: P is the first moment of the
                                                   pad's pressure (N mm) the pull's tilt puts on it,
                                                   e = P / N for small tilts; it saturates inside the
                                                   patch (a pressure centre at the rim means lift-off)
    eps = kappa_e |e| / a                          the pressed edge lengthens the patch along e:
                                                   semi-axes a (1 + eps) along e, a / (1 + eps) across

For a marker at pad position p_i (mm), patch centre c' = c + e (c: where the rig sits on the gel,
moved only by slip), Delta_i = p_i - c', its elliptical radius
rho_i = sqrt((Delta_i . e_par / (1 + eps))^2 + (Delta_i . e_perp (1 + eps))^2) and o_i = max(rho_i - a, 0):

    u_shear    = delta * w(o_i; lambda_s a / a0)                   delta: gel tangential deflection (mm)
    u_twist    = (R(theta) - I) Delta_i * w(o_i; lambda_t a / a0)   theta: gel twist about c' (rad)
    u_dilation = g * z * Delta_i / a * exp(-rho_i^2 / (2 (lambda_n a / a0)^2))   z: normal indentation (mm)
    w(o; lambda) = exp(-o^2 / (2 lambda^2))                        rigid inside the patch, decaying out

(decay lengths scale with the patch, as the far field of a loaded patch scales with its radius).
The observation is the field minus the baseline field at the slack pose (§3.4.2), so what the
tracker reports changes with the patch, not only with delta.

Gel viscoelasticity: a standard linear solid (Zener) per deformation mode -- an equilibrium spring
k_inf in parallel with a Maxwell arm (spring k_1 = r_1 k_inf, dashpot of relaxation time tau):

    F = k_inf x + k_1 (x - x_v),   dx_v/dt = (x - x_v) / tau          (x: deflection, x_v: dashpot)

so a held deflection relaxes its force from (1 + r_1) k_inf x to k_inf x with time tau, and a held
force creeps the deflection from F / ((1 + r_1) k_inf) to F / k_inf with retardation time
tau_c = tau (1 + r_1). The tangential and twist modes live in the MuJoCo joints (the env moves their
spring reference, see tactrl.envs.CableEnv); the normal mode is the indentation state here:
z = r z_fast + (1 - r) z_slow, r = 1 / (1 + r_1), z_fast -> z_N with the Kelvin-Voigt time
eta_n / k_n, z_slow -> z_N with tau_c (quasi-linear viscoelasticity: the Hertz law creeps as a whole).

Tracking noise n_i(t) = eps_i(t) + A * sin(2 pi f t + phi_i) e_i (white Gaussian per marker plus the
slow oscillation markers show at rest, dissertation §3.5), optional dropout (a lost marker repeats
its last tracked value). Friction: a tangential gel force beyond mu * N makes the rig slip
(:func:`coulomb_slip`), which relaxes the field.

Legend (symbol -> name here): delta -> ``shear_mm``, theta -> ``twist_rad``, z -> ``indentation_mm``,
c -> ``centre_mm``, a0 -> ``contact_radius_mm``, N0 -> ``grip_force_n``, N -> ``normal_force_n``,
P -> ``pressure_moment_nmm``, kappa_e -> ``elongation_per_shift``, lambda_s/t/n -> ``*_decay_mm``,
g -> ``dilation_gain``, k_s0 / k_t0 / k_n -> ``*_stiffness_*``, r_1 -> ``relaxation_ratio``,
tau -> ``relaxation_time_s``, A -> ``oscillation_amplitude_mm``, f -> ``oscillation_frequency_hz``,
mu -> ``friction_coefficient``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class GelSightParams:
    """Parameters of the gel, its contact with the rig and of the marker tracker (units in the names).

    Sources: §3.4.2 fixes the marker count (130, a 260-D field) and the baseline protocol; the rest are
    chosen for a GelSight-like silicone pad and say so below (the dissertation gives no gel data).
    """

    rows: int = 10  # §3.4.2: 10 x 13 = 130 markers
    cols: int = 13
    spacing_mm: float = 1.5  # 19.5 x 15 mm marker array, a wedge GelSight's pad
    contact_radius_mm: float = 3.0  # a0: Hertz patch radius at the grip force (the rig's crowned face)
    shear_decay_mm: float = 5.0  # lambda_s at a0: far-field decay of shear (gel ~2-3 thicknesses)
    twist_decay_mm: float = 6.0  # lambda_t at a0
    dilation_decay_mm: float = 4.0  # lambda_n at a0
    dilation_gain: float = 0.3  # g: radial marker spread per unit indentation / radius
    # gel mechanics (the tangential/twist ones are written into the MuJoCo joints); k_s0 and k_t0 are the
    # relaxed (equilibrium) stiffnesses at the grip force. Mindlin's tangential stiffness of a Hertz patch,
    # 8 G a / (2 - nu), with a = 3 mm and G ~ 0.15-0.3 MPa for a soft silicone gel gives 2400-4800 N/m; a
    # thin gel on its rigid backing is stiffer: 5000 N/m (1 mm marker shear at 5 N held, 0.67 mm at once).
    shear_stiffness_n_per_m: float = 5000.0
    shear_damping_ns_per_m: float = 20.0
    # the two pads' resistance to the rig turning in the grasp: the 20 mm cable offset turns it by up to
    # ~6 deg at the workspace's 6 N (rotational slip of the rig in the grasp is not modelled)
    twist_stiffness_nm_per_rad: float = 1.0
    twist_damping_nms_per_rad: float = 0.005
    normal_stiffness_n_per_mm: float = 20.0  # k_n: z0 = 15 N / 20 N/mm = 0.75 mm at the grip force
    normal_damping_ns_per_mm: float = 0.5  # Kelvin-Voigt part of the normal response (25 ms)
    grip_force_n: float = 15.0  # N0: the parallel gripper's squeeze
    friction_coefficient: float = 1.0  # silicone on a printed rig: mu ~ 1
    # contact-dependent patch (module legend); False gives the fixed patch of radius a0 and fixed z0
    load_dependent_patch: bool = True  # Hertz a ~ N^(1/3), z ~ N^(2/3), stiffness ~ a (shear), a^3 (twist)
    elongation_per_shift: float = 1.0  # kappa_e: a tilted crowned face: patch aspect 1 + |e| / a
    # viscoelasticity (standard linear solid, module legend). Soft silicones carry an equilibrium stress
    # plus an overstress that relaxes; 1/3 of the instantaneous stiffness relaxing (r_1 = 0.5) over
    # tau = 0.3 s -- comparable to the 0.2 s control step, so the field lags and creeps between frames.
    # r_1 = 0 gives a purely elastic gel.
    relaxation_ratio: float = 0.5  # r_1 = k_1 / k_inf (dimensionless)
    relaxation_time_s: float = 0.3  # tau of the Maxwell arm; creep time tau_c = tau (1 + r_1) = 0.45 s
    # tracker
    noise_std_mm: float = 0.01  # per-marker tracking noise (RGB thresholding, §3.5)
    oscillation_amplitude_mm: float = 0.015  # slow marker oscillation at rest (§3.5)
    oscillation_frequency_hz: float = 0.1
    dropout_prob: float = 0.0
    baseline_frames: int = 10  # §3.4.2: baseline = mean of frames at the slack pose

    def __post_init__(self) -> None:
        positive = (
            "spacing_mm", "contact_radius_mm", "shear_decay_mm", "twist_decay_mm", "dilation_decay_mm",
            "shear_stiffness_n_per_m", "twist_stiffness_nm_per_rad", "normal_stiffness_n_per_mm",
            "normal_damping_ns_per_mm", "grip_force_n", "relaxation_time_s",
        )
        for name in positive:
            _require(name, _finite(getattr(self, name)) and getattr(self, name) > 0, "> 0 (finite)")
        for name in ("rows", "cols", "baseline_frames"):
            _require(name, int(getattr(self, name)) >= 1, ">= 1 (an integer count)")
        for name in ("shear_damping_ns_per_m", "twist_damping_nms_per_rad",
                     "friction_coefficient", "noise_std_mm", "oscillation_amplitude_mm",
                     "oscillation_frequency_hz", "dilation_gain", "elongation_per_shift", "relaxation_ratio"):
            _require(name, _finite(getattr(self, name)) and getattr(self, name) >= 0, ">= 0 (finite)")
        _require("dropout_prob", 0.0 <= self.dropout_prob < 1.0, "in [0, 1)")
        _require("load_dependent_patch", isinstance(self.load_dependent_patch, bool), "a bool")

    @property
    def num_markers(self) -> int:
        return int(self.rows) * int(self.cols)

    @property
    def indentation_mm(self) -> float:
        """Steady normal indentation z0 = N0 / k_n under the grip force (mm)."""
        return self.grip_force_n / self.normal_stiffness_n_per_mm

    @property
    def normal_time_constant_s(self) -> float:
        """Kelvin-Voigt time of the normal response eta_n / k_n (s)."""
        return self.normal_damping_ns_per_mm / self.normal_stiffness_n_per_mm

    @property
    def creep_time_s(self) -> float:
        """Retardation time of the standard linear solid under a held load, tau (1 + r_1) (s)."""
        return self.relaxation_time_s * (1.0 + self.relaxation_ratio)

    @property
    def instant_fraction(self) -> float:
        """r = k_inf / (k_inf + k_1): the share of the relaxed deflection reached at once under a step load."""
        return 1.0 / (1.0 + self.relaxation_ratio)

    def load_scale(self, normal_force_n: np.ndarray | float) -> np.ndarray:
        """``(N / N0)^(1/3)`` = a / a0 (1 where the patch is not load-dependent), same shape as N."""
        n = np.maximum(np.asarray(normal_force_n, dtype=np.float64), 1e-9)
        if not self.load_dependent_patch:
            return np.ones_like(n)
        return np.cbrt(n / self.grip_force_n)

    def indentation_at(self, normal_force_n: np.ndarray | float) -> np.ndarray:
        """Relaxed Hertz indentation z_N = z0 (N / N0)^(2/3) (mm)."""
        return self.indentation_mm * self.load_scale(normal_force_n) ** 2


def _finite(value) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _require(field: str, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"GelSightParams.{field} must be {expected}")


def _rows(x: np.ndarray, batch: int) -> np.ndarray:
    """``x`` with ``batch`` rows (a single row is repeated); other mismatches are an error."""
    if x.shape[0] == batch:
        return x
    if x.shape[0] == 1:
        return np.repeat(x, batch, axis=0)
    raise ValueError(f"GelSightModel: got {x.shape[0]} rows where the batch has {batch}")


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
        deflection_m: ``[..., 2]`` elastic tangential deflection (m), i.e. force / stiffness.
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


@dataclass
class ContactPatch:
    """The contact patch on the pad, batched: where, how large and how elongated (module legend).

    ``centre_mm [B, 2]`` (c' = c + e), ``radius_mm [B]`` (a), ``axis [B, 2]`` (unit vector along e),
    ``elongation [B]`` (eps >= 0), ``scale [B]`` (a / a0: the decay lengths scale with it).
    """

    centre_mm: np.ndarray
    radius_mm: np.ndarray
    axis: np.ndarray
    elongation: np.ndarray
    scale: np.ndarray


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
        self._mx = self.markers_mm[None, :, 0].copy()  # [1, M]
        self._my = self.markers_mm[None, :, 1].copy()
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

    def contact_patch(
        self,
        normal_force_n: np.ndarray | float,
        pressure_moment_nmm: np.ndarray | None = None,
        centre_mm: np.ndarray | None = None,
    ) -> ContactPatch:
        """The patch under normal load ``N [B]`` (N) and pressure moment ``P [B, 2]`` (N mm), at ``c [B, 2]`` (mm).

        ``P`` is the first moment of the pad's pressure about ``c`` (a vector in the pad plane pointing
        where the pressure centre moves); None or zero leaves the patch centred on ``c``.
        """
        p = self.params
        n = np.asarray(normal_force_n, dtype=np.float64).reshape(-1)
        moment = None if pressure_moment_nmm is None else np.asarray(pressure_moment_nmm, dtype=np.float64).reshape(-1, 2)
        centre = None if centre_mm is None else np.asarray(centre_mm, dtype=np.float64).reshape(-1, 2)
        batch = max(n.shape[0], 1 if moment is None else moment.shape[0], 1 if centre is None else centre.shape[0])
        n = _rows(n, batch)
        moment = np.zeros((batch, 2)) if moment is None else _rows(moment, batch)
        centre = np.zeros((batch, 2)) if centre is None else _rows(centre, batch)
        scale = p.load_scale(n)
        radius = p.contact_radius_mm * scale
        mag = np.sqrt(moment[:, 0] ** 2 + moment[:, 1] ** 2)
        half = 0.5 * radius
        shift = half * np.tanh(mag / (np.maximum(n, 1e-9) * half))
        axis = np.empty((batch, 2))
        safe = mag > 0
        axis[:, 0] = np.where(safe, moment[:, 0] / np.where(safe, mag, 1.0), 1.0)
        axis[:, 1] = np.where(safe, moment[:, 1] / np.where(safe, mag, 1.0), 0.0)
        return ContactPatch(centre_mm=centre + shift[:, None] * axis, radius_mm=radius, axis=axis,
                            elongation=p.elongation_per_shift * shift / radius, scale=scale)

    def _default_patch(self, centre_mm: np.ndarray | None, batch: int) -> ContactPatch:
        centre = np.zeros((batch, 2)) if centre_mm is None else _rows(
            np.asarray(centre_mm, dtype=np.float64).reshape(-1, 2), batch)
        return ContactPatch(centre, np.full(batch, self.params.contact_radius_mm), np.tile([1.0, 0.0], (batch, 1)),
                            np.zeros(batch), np.ones(batch))

    def field(
        self,
        shear_mm: np.ndarray,
        twist_rad: np.ndarray,
        indentation_mm: np.ndarray,
        centre_mm: np.ndarray | None = None,
        patch: ContactPatch | None = None,
    ) -> np.ndarray:
        """Noise-free marker displacement field ``[B, M, 2]`` (mm).

        Args:
            shear_mm: ``[B, 2]`` gel tangential deflection at the patch (mm, pad frame).
            twist_rad: ``[B]`` gel twist about the patch centre (rad, counter-clockwise).
            indentation_mm: ``[B]`` normal indentation (mm).
            centre_mm: ``[B, 2]`` contact-patch centre on the pad (mm); pad centre if None. Ignored
                when ``patch`` is given.
            patch: the load-dependent patch (:meth:`contact_patch`); None: a round patch of radius a0.
        """
        p = self.params
        shear = np.asarray(shear_mm, dtype=np.float64).reshape(-1, 2)
        batch = shear.shape[0]
        twist = _rows(np.asarray(twist_rad, dtype=np.float64).reshape(-1), batch)[:, None]
        depth = _rows(np.asarray(indentation_mm, dtype=np.float64).reshape(-1), batch)
        if patch is None:
            patch = self._default_patch(centre_mm, batch)
        dx, dy, w_shear, w_twist, w_dil = self._kernels(patch, batch)
        c1, s = np.cos(twist) - 1.0, np.sin(twist)
        dil = (p.dilation_gain * depth / _rows(np.asarray(patch.radius_mm, dtype=np.float64).reshape(-1), batch))[:, None]
        dil = dil * w_dil
        out = np.empty((batch, dx.shape[1], 2))
        out[..., 0] = shear[:, :1] * w_shear + (c1 * dx - s * dy) * w_twist + dil * dx
        out[..., 1] = shear[:, 1:] * w_shear + (s * dx + c1 * dy) * w_twist + dil * dy
        return out

    def _kernels(self, patch: ContactPatch, batch: int) -> tuple[np.ndarray, ...]:
        """Marker offsets from the patch centre ``dx, dy [B, M]`` (mm) and the weights ``[B, M]`` of shear,
        twist, dilation.

        Cached per patch: with a fixed patch it only moves when the rig slips, so a step reuses them.
        """
        p = self.params
        centre = _rows(np.asarray(patch.centre_mm, dtype=np.float64).reshape(-1, 2), batch)
        radius = _rows(np.asarray(patch.radius_mm, dtype=np.float64).reshape(-1), batch)
        axis = _rows(np.asarray(patch.axis, dtype=np.float64).reshape(-1, 2), batch)
        elong = _rows(np.asarray(patch.elongation, dtype=np.float64).reshape(-1), batch)
        scale = _rows(np.asarray(patch.scale, dtype=np.float64).reshape(-1), batch)
        key = centre.tobytes() + radius.tobytes() + axis.tobytes() + elong.tobytes() + scale.tobytes()
        if self._kernel_cache is not None and self._kernel_cache[0] == key:
            return self._kernel_cache[1]
        dx = self._mx - centre[:, :1]
        dy = self._my - centre[:, 1:]
        ax, ay = axis[:, :1], axis[:, 1:]
        stretch = (1.0 + elong)[:, None]
        along = (dx * ax + dy * ay) / stretch
        across = (dy * ax - dx * ay) * stretch
        rho2 = along * along + across * across
        outside = np.maximum(np.sqrt(rho2) - radius[:, None], 0.0)
        outside *= outside
        inv = (-0.5 / scale**2)[:, None]
        kernels = (dx, dy, np.exp(outside * (inv / p.shear_decay_mm**2)), np.exp(outside * (inv / p.twist_decay_mm**2)),
                   np.exp(rho2 * (inv / p.dilation_decay_mm**2)))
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
        t = _rows(np.asarray(time_s, dtype=np.float64).reshape(-1), batch)
        osc = p.oscillation_amplitude_mm * np.sin((2 * np.pi * p.oscillation_frequency_hz) * t[:, None] + self._phase)
        out = osc[..., None] * self._direction
        if p.noise_std_mm > 0:
            out += self._rng.normal(0.0, p.noise_std_mm, size=(batch, m, 2))
        return out

    def observe(
        self,
        shear_mm: np.ndarray,
        twist_rad: np.ndarray,
        indentation_mm: np.ndarray,
        centre_mm: np.ndarray | None,
        time_s: np.ndarray | float,
        patch: ContactPatch | None = None,
    ) -> np.ndarray:
        """Tracked marker positions minus their rest grid: field + noise, with dropout ``[B, M, 2]``."""
        frame = self.field(shear_mm, twist_rad, indentation_mm, centre_mm, patch) + self.noise(time_s)
        p = self.params
        if p.dropout_prob > 0 and self._last is not None:
            lost = self._rng.random(frame.shape[:2]) < p.dropout_prob
            frame = np.where(lost[..., None], self._last, frame)
        self._last = frame
        return frame
