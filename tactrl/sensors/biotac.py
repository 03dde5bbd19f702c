"""Simulated BioTac (SynTouch): 44 channels per finger from MuJoCo contact forces (dissertation §2.4.3, fig. 2.4).

Per finger and 100 Hz step (dt = 10 ms), from the contacts on the fingertip (point x_c in the sensor frame,
normal force f_c, tangential force g_c) and the total normal force F(t) at the physics rate:

    P_dc = P0 + G_p * F_lp + d_p(t) + alpha_T (T - T_eq) + n          fluid pressure, counts
    F_lp' = (F - F_lp) / tau_p                                         fluid low-pass of F, run at the physics rate
    P_ac[k] = A0 + G_ac * y[k] + n,  y = HP_fc(F(t_k)), k = 1..22       2200 Hz pressure (22 samples / step)
    s_j = sum_c f_c <K(x_j - x)>_c + G_t sum_c (g_c . e_u) (u_j - u_p) / sigma <K(x_j - x)>_c
    E_j = E0_j + S_e tanh(G_e s_j / S_e) + n                           19 impedance electrodes
    T' = (T_eq - T) / tau_T - beta * F / (F + F_half) * (T - T_obj)    core temperature, deg C
    T_dc = T0 + G_T (T - T_eq) + n,   T_ac = A_T + G_Tac * T' + n       temperature and its flux

with K(r) = exp(-|r|^2 / (2 sigma^2)) (skin deformation near electrode j spreads over ~sigma). MuJoCo reports
the vertices of a contact polygon (a flat pad on a page: its 4 corners), not the pressure inside it; the skin
carries each vertex's load along the ray from the patch's centre of pressure x_p to x_c, so <.>_c averages K
over ``patch_samples`` points x = x_p + s (x_c - x_p), s in (0, 1) (total force and centre of pressure kept). HP_fc a first
order high-pass (the P_ac channel is AC-coupled), d_p an Ornstein-Uhlenbeck drift, n white noise, and every
channel quantised to 12-bit counts [0, 4095]. Electrodes 7–10 (1-based, as on the BioTac core) sit on the
apical tuft, the flat pad that meets the page (fig. 2.4b).

Sensor frame (mm): origin at the centre of the apical-tuft skin surface; u distal along the finger axis,
v lateral, w outward normal of the pad (the skin surface is w = 0, the core is at w < 0).

Legend (symbol -> field): P0 -> ``pdc_baseline``, G_p -> ``pdc_counts_per_n``, tau_p -> ``pdc_time_constant_s``,
alpha_T -> ``pdc_counts_per_deg``, A0 -> ``pac_baseline``, G_ac -> ``pac_counts_per_n``, fc -> ``pac_cutoff_hz``,
E0_j -> ``electrode_baseline`` (+ a per-unit offset), G_e -> ``electrode_counts_per_n``, S_e -> ``electrode_span``,
sigma -> ``electrode_kernel_mm``, G_t -> ``electrode_shear_gain``, T_eq -> ``core_temperature_c``,
T_obj -> ``object_temperature_c``, tau_T -> ``thermal_time_constant_s``, beta -> ``contact_cooling_per_s``,
F_half -> ``contact_half_force_n``, T0 -> ``tdc_baseline``, G_T -> ``tdc_counts_per_deg``, A_T -> ``tac_baseline``,
G_Tac -> ``tac_counts_per_deg_per_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NUM_ELECTRODES = 19
PAC_SAMPLES = 22  # 2200 Hz / 100 Hz
CHANNELS = 1 + PAC_SAMPLES + NUM_ELECTRODES + 2  # 44 per finger (§2.4.3)
APICAL_TUFT = (7, 8, 9, 10)  # 1-based electrode numbers on the flat pad (fig. 2.4b)
COUNTS_MAX = 4095

# Electrode centres on the core (u, v, w) in mm, sensor frame (see module docstring); electrode j+1 is row j.
# Approximate BioTac layout: 1–6 and 11–16 in two rows on either flank, 7–10 a diamond on the apical tuft,
# 17–19 around the tip.
ELECTRODES_MM = np.array([
    [-7.0, -5.0, -5.0], [-2.0, -5.5, -5.0], [3.0, -5.0, -5.0],    # 1-3  flank -v, pad side
    [-7.0, -5.5, -8.5], [-2.0, -6.0, -8.5], [3.0, -5.5, -8.5],    # 4-6  flank -v, back row
    [2.5, 0.0, -3.0], [-0.5, -2.5, -3.0], [-0.5, 2.5, -3.0], [-3.5, 0.0, -3.0],  # 7-10 apical tuft
    [-7.0, 5.0, -5.0], [-2.0, 5.5, -5.0], [3.0, 5.0, -5.0],       # 11-13 flank +v, pad side
    [-7.0, 5.5, -8.5], [-2.0, 6.0, -8.5], [3.0, 5.5, -8.5],       # 14-16 flank +v, back row
    [8.0, -2.5, -4.5], [8.0, 2.5, -4.5], [10.5, 0.0, -6.5],       # 17-19 tip
])


@dataclass
class BioTacParams:
    """Channel gains, baselines (12-bit counts), dynamics and noise of one BioTac (units in the names)."""

    pdc_baseline: float = 2000.0
    # fluid pressure ~ F / A_eff with A_eff ~ 2.3 cm^2 (the pad) and 36.5 Pa per count (0-100 kPa in 12 bits):
    # 1 N -> 4.3 kPa -> ~120 counts
    pdc_counts_per_n: float = 120.0
    pdc_time_constant_s: float = 0.005  # fluid + transducer low-pass
    pdc_counts_per_deg: float = 4.0  # the fluid expands as it warms
    pdc_drift_counts_per_sqrt_s: float = 0.5
    pdc_drift_time_constant_s: float = 30.0
    pac_baseline: float = 2048.0
    pac_counts_per_n: float = 150.0
    pac_cutoff_hz: float = 10.0
    electrode_baseline: float = 2800.0
    electrode_unit_spread: float = 150.0  # per-unit, per-electrode baseline offsets (std)
    electrode_counts_per_n: float = 250.0
    electrode_span: float = 1200.0  # saturation headroom above baseline
    electrode_kernel_mm: float = 3.0  # ~ the skin + fluid layer thickness over the core
    electrode_shear_gain: float = 0.5
    patch_samples: int = 4  # points per contact vertex spreading its load over the patch (see electrode_signal)
    core_temperature_c: float = 33.0
    object_temperature_c: float = 24.0
    thermal_time_constant_s: float = 20.0
    contact_cooling_per_s: float = 0.05
    contact_half_force_n: float = 1.0
    tdc_baseline: float = 2400.0
    tdc_counts_per_deg: float = 40.0
    tac_baseline: float = 2048.0
    tac_counts_per_deg_per_s: float = 400.0
    pdc_noise_counts: float = 1.0
    pac_noise_counts: float = 2.0
    electrode_noise_counts: float = 2.0
    tdc_noise_counts: float = 0.5
    tac_noise_counts: float = 2.0
    step_s: float = 0.01  # 100 Hz (§2.4.3)
    quantise: bool = True

    def __post_init__(self) -> None:
        if int(self.patch_samples) < 1:
            raise ValueError(f"BioTacParams.patch_samples must be >= 1, got {self.patch_samples!r}")
        for name in ("pdc_counts_per_n", "pdc_time_constant_s", "pdc_drift_time_constant_s", "pac_counts_per_n",
                     "pac_cutoff_hz", "electrode_counts_per_n", "electrode_span", "electrode_kernel_mm",
                     "thermal_time_constant_s", "contact_half_force_n", "step_s"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"BioTacParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("pdc_drift_counts_per_sqrt_s", "electrode_unit_spread", "contact_cooling_per_s",
                     "pdc_noise_counts", "pac_noise_counts", "electrode_noise_counts", "tdc_noise_counts",
                     "tac_noise_counts", "electrode_shear_gain"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"BioTacParams.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("pdc_baseline", "pac_baseline", "electrode_baseline", "tdc_baseline", "tac_baseline"):
            if not 0 <= float(getattr(self, name)) <= COUNTS_MAX:
                raise ValueError(f"BioTacParams.{name} must be a 12-bit count in [0, {COUNTS_MAX}], got "
                                 f"{getattr(self, name)!r}")


@dataclass
class FingertipContacts:
    """Contacts on ``S`` fingertips, flattened: ``K`` rows, each tagged with its sensor.

    sensor ``[K]`` int in [0, S); position_mm ``[K, 3]`` (u, v, w) in the sensor frame; normal_n ``[K]`` (N, >= 0);
    tangential_n ``[K, 2]`` (N, along u and v).
    """

    sensor: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    position_mm: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    normal_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tangential_n: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def total_normal(self, n_sensors: int) -> np.ndarray:
        return np.bincount(self.sensor, weights=self.normal_n, minlength=n_sensors)[:n_sensors]


@dataclass
class BioTacReading:
    """One 100 Hz sample of ``S`` sensors (counts): pdc ``[S]``, pac ``[S, 22]``, electrodes ``[S, 19]``,
    tdc ``[S]``, tac ``[S]``."""

    pdc: np.ndarray
    pac: np.ndarray
    electrodes: np.ndarray
    tdc: np.ndarray
    tac: np.ndarray

    def channels(self) -> np.ndarray:
        """All 44 channels per sensor ``[S, 44]``: P_dc, P_ac x 22, E1..E19, T_dc, T_ac."""
        return np.concatenate([self.pdc[:, None], self.pac, self.electrodes, self.tdc[:, None], self.tac[:, None]], 1)


class BioTacModel:
    """Batched BioTac model for ``n_sensors`` fingertips with state (filters, drift, temperature).

    Call :meth:`reset` at the start of an episode, then :meth:`step` once per 100 Hz sample with the
    contacts at the sample time and the total normal force per physics substep ``[S, n_sub]``.
    """

    num_electrodes = NUM_ELECTRODES
    pac_samples = PAC_SAMPLES
    channels = CHANNELS

    def __init__(self, params: BioTacParams | None = None, n_sensors: int = 2, seed: int | None = None) -> None:
        if n_sensors < 1:
            raise ValueError(f"n_sensors must be >= 1, got {n_sensors}")
        self.params = params if params is not None else BioTacParams()
        self.n_sensors = int(n_sensors)
        self.electrodes_mm = ELECTRODES_MM.copy()
        p = self.params
        rc = 1.0 / (2 * np.pi * p.pac_cutoff_hz)
        a = rc / (rc + p.step_s / PAC_SAMPLES)
        k = np.arange(PAC_SAMPLES)
        self._pac_decay = a ** (k + 1)  # [22]
        self._pac_kernel = np.tril(a ** (k[:, None] - k[None, :] + 1.0))  # [22, 22]
        self._spread = (np.arange(int(p.patch_samples)) + 0.5) / int(p.patch_samples)  # ray fractions (0, 1)
        self.seed(seed)

    def seed(self, seed: int | None) -> None:
        """Reseed the noise and draw this unit's electrode baseline offsets."""
        self._rng = np.random.default_rng(seed)
        p = self.params
        self.electrode_baseline = p.electrode_baseline + p.electrode_unit_spread * self._rng.standard_normal(
            (self.n_sensors, NUM_ELECTRODES))
        self.electrode_baseline = np.clip(self.electrode_baseline, 0, COUNTS_MAX - p.electrode_span)
        self.reset()

    def reseed_noise(self, seed: int | None) -> None:
        """Reseed the noise only (a new episode), keeping this unit's electrode baselines."""
        self._rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Fingertips at thermal equilibrium, no contact, no drift, filters at rest."""
        s = self.n_sensors
        p = self.params
        self._f_lp = np.zeros(s)
        self._f_prev = np.zeros(s)
        self._hp = np.zeros(s)
        self._drift = np.zeros(s)
        self._temp = np.full(s, p.core_temperature_c)

    # ------------------------------------------------------------------ noise-free pieces
    def electrode_signal(self, contacts: FingertipContacts) -> np.ndarray:
        """Skin-deformation drive s_j ``[S, 19]`` (N-weighted kernel sums)."""
        p = self.params
        out = np.zeros((self.n_sensors, NUM_ELECTRODES))
        if contacts.normal_n.size == 0:
            return out
        # the skin carries each vertex's load along the ray from the patch's centre of pressure to it
        sensor, pos, fn = contacts.sensor, contacts.position_mm, contacts.normal_n
        total = np.bincount(sensor, weights=fn, minlength=self.n_sensors)
        cop = np.stack([np.bincount(sensor, weights=fn * pos[:, i], minlength=self.n_sensors) for i in range(3)], -1)
        cop = cop / np.maximum(total, 1e-12)[:, None]
        c = cop[sensor]  # [K, 3]
        fr = self._spread[None, :, None]
        pts = c[:, None, :] + fr * (pos - c)[:, None, :]  # [K, R, 3]
        rel = self.electrodes_mm[None, None, :, :] - pts[:, :, None, :]  # [K, R, 19, 3]
        k = np.exp(-np.einsum("krji,krji->krj", rel, rel) / (2 * p.electrode_kernel_mm**2)).mean(axis=1)  # [K, 19]
        drive = fn[:, None] * k
        if p.electrode_shear_gain > 0:
            du = (self.electrodes_mm[None, :, 0] - c[:, :1]) / p.electrode_kernel_mm
            drive = drive + p.electrode_shear_gain * contacts.tangential_n[:, :1] * du * k
        np.add.at(out, sensor, drive)
        return out

    def electrodes_from_signal(self, signal: np.ndarray) -> np.ndarray:
        p = self.params
        return self.electrode_baseline + p.electrode_span * np.tanh(p.electrode_counts_per_n * signal / p.electrode_span)

    def baseline(self) -> BioTacReading:
        """Expected reading with no contact at thermal equilibrium (no noise, no drift)."""
        p, s = self.params, self.n_sensors
        return BioTacReading(pdc=np.full(s, p.pdc_baseline), pac=np.full((s, PAC_SAMPLES), p.pac_baseline),
                             electrodes=self.electrode_baseline.copy(), tdc=np.full(s, p.tdc_baseline),
                             tac=np.full(s, p.tac_baseline))

    # ------------------------------------------------------------------ one sample
    def step(self, contacts: FingertipContacts, force_history_n: np.ndarray | None = None,
             noise: bool = True) -> BioTacReading:
        """Advance by ``step_s`` and read all channels.

        Args:
            contacts: the contacts at the sample time.
            force_history_n: ``[S, n_sub]`` total normal force at the physics substeps within the step (the last
                column is the sample time); None: the contacts' total, held over the step.
            noise: add sensor noise and drift (False: the deterministic response, for tests).
        """
        p, s, dt = self.params, self.n_sensors, self.params.step_s
        total = contacts.total_normal(s)
        hist = total[:, None] if force_history_n is None else np.asarray(force_history_n, dtype=np.float64)
        if hist.shape[0] != s:
            raise ValueError(f"force_history_n must have {s} rows (one per sensor), got shape {list(hist.shape)}")
        n_sub = hist.shape[1]
        # P_ac: the force at 22 sample times in (t - dt, t], linear between physics substeps, then high-pass
        t_sub = np.arange(1, n_sub + 1) / n_sub
        t_pac = np.arange(1, PAC_SAMPLES + 1) / PAC_SAMPLES
        xp = np.concatenate([[0.0], t_sub])
        f_pac = np.stack([np.interp(t_pac, xp, np.concatenate([[self._f_prev[i]], hist[i]])) for i in range(s)])
        # y[k] = a (y[k-1] + x[k] - x[k-1])  ->  y = a^(k+1) y0 + sum_i a^(k-i+1) dx_i, as one matrix product
        dx = np.diff(np.concatenate([self._f_prev[:, None], f_pac], axis=1), axis=1)
        y = self._hp[:, None] * self._pac_decay[None, :] + dx @ self._pac_kernel.T
        self._hp = y[:, -1].copy()
        self._f_prev = hist[:, -1].copy()
        # P_dc: the fluid low-pass of the force, run through the substeps (exact first order, zero-order hold)
        a_sub = np.exp(-dt / (n_sub * p.pdc_time_constant_s))
        w = (1 - a_sub) * a_sub ** np.arange(n_sub - 1, -1, -1)
        self._f_lp = self._f_lp * a_sub**n_sub + hist @ w
        f_mean = hist.mean(axis=1)
        # temperature: heater toward T_eq, contact cools toward the object
        cool = p.contact_cooling_per_s * f_mean / (f_mean + p.contact_half_force_n)
        dtemp = (p.core_temperature_c - self._temp) / p.thermal_time_constant_s - cool * (self._temp - p.object_temperature_c)
        self._temp = self._temp + dt * dtemp
        if noise and p.pdc_drift_counts_per_sqrt_s > 0:
            th = p.pdc_drift_time_constant_s
            self._drift = self._drift * np.exp(-dt / th) + p.pdc_drift_counts_per_sqrt_s * np.sqrt(dt) * \
                self._rng.standard_normal(s)
        dtemp_eq = self._temp - p.core_temperature_c
        pdc = p.pdc_baseline + p.pdc_counts_per_n * self._f_lp + p.pdc_counts_per_deg * dtemp_eq + (
            self._drift if noise else 0.0)
        pac = p.pac_baseline + p.pac_counts_per_n * y
        electrodes = self.electrodes_from_signal(self.electrode_signal(contacts))
        tdc = p.tdc_baseline + p.tdc_counts_per_deg * dtemp_eq
        tac = p.tac_baseline + p.tac_counts_per_deg_per_s * dtemp
        if noise:
            r = self._rng
            pdc = pdc + p.pdc_noise_counts * r.standard_normal(s)
            pac = pac + p.pac_noise_counts * r.standard_normal((s, PAC_SAMPLES))
            electrodes = electrodes + p.electrode_noise_counts * r.standard_normal((s, NUM_ELECTRODES))
            tdc = tdc + p.tdc_noise_counts * r.standard_normal(s)
            tac = tac + p.tac_noise_counts * r.standard_normal(s)
        out = BioTacReading(pdc=pdc, pac=pac, electrodes=electrodes, tdc=tdc, tac=tac)
        if p.quantise:
            for name in ("pdc", "pac", "electrodes", "tdc", "tac"):
                setattr(out, name, np.clip(np.round(getattr(out, name)), 0, COUNTS_MAX))
        return out
