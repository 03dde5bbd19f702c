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

    @classmethod
    def from_channels(cls, ch: np.ndarray) -> "BioTacReading":
        """Views of ``ch`` ``[S, 44]`` (:meth:`channels` order) as a reading."""
        a = PAC_SAMPLES
        return cls(pdc=ch[:, 0], pac=ch[:, 1:1 + a], electrodes=ch[:, 1 + a:1 + a + NUM_ELECTRODES], tdc=ch[:, -2],
                   tac=ch[:, -1])


class BioTacModel:
    """Batched BioTac model for ``n_sensors`` fingertips with state (filters, drift, temperature).

    Call :meth:`reset` at the start of an episode, then :meth:`step` once per 100 Hz sample with the
    contacts at the sample time and the total normal force per physics substep ``[S, n_sub]``. One step costs a
    few tens of microseconds: the linear filters are precomputed per ``n_sub`` as matrices (P_ac's interpolation
    to 2200 Hz and its high-pass, P_dc's zero-order-hold low-pass) and all 44 channels are noised and quantised
    as one ``[S, 44]`` array.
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
        self._electrode_sq = (self.electrodes_mm**2).sum(axis=1)  # [19]
        self._sensor_ids = np.arange(self.n_sensors)[:, None]
        self._electrodes_t2 = 2.0 * self.electrodes_mm.T  # [3, 19]
        self._electrodes_u = self.electrodes_mm[None, :, 0]  # [1, 19]
        p = self.params
        rc = 1.0 / (2 * np.pi * p.pac_cutoff_hz)
        a = rc / (rc + p.step_s / PAC_SAMPLES)
        k = np.arange(PAC_SAMPLES)
        self._pac_a = a
        self._pac_decay = a ** (k + 1)  # [22]
        self._pac_kernel = np.tril(a ** (k[:, None] - k[None, :] + 1.0))  # [22, 22]
        self._spread = (np.arange(int(p.patch_samples)) + 0.5) / int(p.patch_samples)  # ray fractions (0, 1)
        self._spread_col = self._spread[None, :, None]
        self._filters: dict[int, tuple[np.ndarray, float, np.ndarray]] = {}
        self._drift_decay = float(np.exp(-p.step_s / p.pdc_drift_time_constant_s))  # Ornstein-Uhlenbeck, exact
        self._drift_gain = p.pdc_drift_counts_per_sqrt_s * float(np.sqrt(p.step_s))
        # per-channel noise std of the [S, 44] channel block (P_dc, P_ac x 22, E x 19, T_dc, T_ac)
        self._noise_std = np.concatenate([[p.pdc_noise_counts], np.full(PAC_SAMPLES, p.pac_noise_counts),
                                          np.full(NUM_ELECTRODES, p.electrode_noise_counts),
                                          [p.tdc_noise_counts, p.tac_noise_counts]])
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

    def reset(self, loaded_force_n: np.ndarray | None = None) -> None:
        """Fingertips at thermal equilibrium, no drift, filters at rest: unloaded, or (``loaded_force_n`` ``[S]``, N)
        with a grip that has already settled, so the fluid sits at its loaded pressure and P_ac at rest."""
        s = self.n_sensors
        p = self.params
        force = np.zeros(s) if loaded_force_n is None else np.asarray(loaded_force_n, dtype=np.float64).reshape(s)
        self._f_lp = force.copy()
        self._f_prev = force.copy()
        self._hp = np.zeros(s)
        self._drift = np.zeros(s)
        self._temp = np.full(s, p.core_temperature_c)

    # ------------------------------------------------------------------ linear filters
    def _filter_matrices(self, n_sub: int) -> tuple[np.ndarray, float, np.ndarray]:
        """For ``n_sub`` physics substeps per sample: ``G [n_sub+1, 22]`` with y = hp a^(k+1) + [F_prev, F] @ G
        (linear interpolation to the 22 P_ac sample times in (t - dt, t], then the high-pass recursion
        y[k] = a (y[k-1] + x[k] - x[k-1])), P_dc's per-step decay a_sub^n_sub and its substep weights ``w [n_sub]``."""
        hit = self._filters.get(n_sub)
        if hit is not None:
            return hit
        xp = np.concatenate([[0.0], np.arange(1, n_sub + 1) / n_sub])
        t_pac = np.arange(1, PAC_SAMPLES + 1) / PAC_SAMPLES
        interp = np.stack([np.interp(t_pac, xp, np.eye(n_sub + 1)[i]) for i in range(n_sub + 1)])  # [n+1, 22]
        prev = np.concatenate([np.eye(n_sub + 1)[:, :1], interp[:, :-1]], axis=1)  # x[k-1], x[-1] = F_prev
        g = (interp - prev) @ self._pac_kernel.T
        a_sub = float(np.exp(-self.params.step_s / (n_sub * self.params.pdc_time_constant_s)))
        w = (1 - a_sub) * a_sub ** np.arange(n_sub - 1, -1, -1)
        self._filters[n_sub] = (g, a_sub**n_sub, w)
        return self._filters[n_sub]

    # ------------------------------------------------------------------ noise-free pieces
    def electrode_signal(self, contacts: FingertipContacts) -> np.ndarray:
        """Skin-deformation drive s_j ``[S, 19]`` (N-weighted kernel sums)."""
        p = self.params
        if contacts.normal_n.size == 0:
            return np.zeros((self.n_sensors, NUM_ELECTRODES))
        # the skin carries each vertex's load along the ray from the patch's centre of pressure to it
        sensor, pos, fn = contacts.sensor, contacts.position_mm, contacts.normal_n
        onehot = (sensor == self._sensor_ids).astype(np.float64)  # [S, K]
        fpos = np.empty((len(fn), 4))
        fpos[:, 0] = fn
        np.multiply(fn[:, None], pos, out=fpos[:, 1:])
        sums = onehot @ fpos  # [S, 4]: total force, moment
        cop = sums[:, 1:] / np.maximum(sums[:, :1], 1e-12)
        c = cop[sensor]  # [K, 3]
        pts = (c[:, None, :] + self._spread_col * (pos - c)[:, None, :]).reshape(-1, 3)  # [K*R, 3]
        # -|x_j - x|^2 / (2 sigma^2) = (2 x_j.x - |x_j|^2 - |x|^2) / (2 sigma^2), for all electrodes j at once
        d2 = pts @ self._electrodes_t2
        d2 -= (pts * pts).sum(axis=1)[:, None]
        d2 -= self._electrode_sq
        d2 *= 0.5 / p.electrode_kernel_mm**2
        np.exp(d2, out=d2)
        k = d2.reshape(len(fn), -1, NUM_ELECTRODES).sum(axis=1)
        k *= 1.0 / len(self._spread)  # the mean over the patch samples
        weight = fn[:, None]
        if p.electrode_shear_gain > 0:
            du = self._electrodes_u - c[:, :1]  # [K, 19]
            du *= p.electrode_shear_gain / p.electrode_kernel_mm
            du *= contacts.tangential_n[:, :1]
            weight = du + weight
        k *= weight
        return onehot @ k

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

        Returns: the reading; its five fields are views of one ``[S, 44]`` array in :meth:`BioTacReading.channels`
        order (a new array each step).
        """
        p, s, dt = self.params, self.n_sensors, self.params.step_s
        if force_history_n is None:
            hist = contacts.total_normal(s)[:, None]
        else:
            hist = force_history_n
            if type(hist) is not np.ndarray or hist.dtype != np.float64:
                hist = np.asarray(hist, dtype=np.float64)
            if hist.ndim != 2 or hist.shape[0] != s:
                raise ValueError(f"force_history_n must have {s} rows (one per sensor), got shape {list(hist.shape)}")
        n_sub = hist.shape[1]
        g, decay_lp, w = self._filters.get(n_sub) or self._filter_matrices(n_sub)
        out = np.empty((s, CHANNELS))
        # P_ac: the force at 22 sample times in (t - dt, t], linear between substeps, then high-pass (one product)
        x = np.empty((s, n_sub + 1))
        x[:, 0] = self._f_prev
        x[:, 1:] = hist
        y = out[:, 1:1 + PAC_SAMPLES]
        np.matmul(x, g, out=y)
        y += np.multiply.outer(self._hp, self._pac_decay)
        self._hp = y[:, -1].copy()
        self._f_prev = hist[:, -1].copy()
        # P_dc: the fluid low-pass of the force, run through the substeps (exact first order, zero-order hold)
        self._f_lp = self._f_lp * decay_lp + hist @ w
        f_mean = hist.sum(axis=1) / n_sub
        # temperature: heater toward T_eq, contact cools toward the object
        cool = p.contact_cooling_per_s * f_mean / (f_mean + p.contact_half_force_n)
        temp = self._temp
        dtemp = (p.core_temperature_c - temp) / p.thermal_time_constant_s - cool * (temp - p.object_temperature_c)
        self._temp = temp = temp + dt * dtemp
        r = self._rng
        if noise and p.pdc_drift_counts_per_sqrt_s > 0:
            self._drift = self._drift * self._drift_decay + self._drift_gain * r.standard_normal(s)
        dtemp_eq = temp - p.core_temperature_c
        pdc = p.pdc_counts_per_n * self._f_lp
        pdc += p.pdc_baseline
        pdc += p.pdc_counts_per_deg * dtemp_eq
        if noise:
            pdc += self._drift
        out[:, 0] = pdc
        y *= p.pac_counts_per_n
        y += p.pac_baseline
        out[:, 1 + PAC_SAMPLES:1 + PAC_SAMPLES + NUM_ELECTRODES] = self.electrodes_from_signal(
            self.electrode_signal(contacts))
        out[:, -2] = p.tdc_counts_per_deg * dtemp_eq + p.tdc_baseline
        out[:, -1] = p.tac_counts_per_deg_per_s * dtemp + p.tac_baseline
        if noise:
            out += self._noise_std * r.standard_normal((s, CHANNELS))
        if p.quantise:
            np.rint(out, out=out)
            np.maximum(out, 0.0, out=out)
            np.minimum(out, COUNTS_MAX, out=out)
        return BioTacReading.from_channels(out)
