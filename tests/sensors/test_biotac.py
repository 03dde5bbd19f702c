"""BioTac model: 44 channels, baselines with no contact, monotone pressure/electrodes, P_ac, temperature."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.sensors import APICAL_TUFT, BioTacModel, BioTacParams, FingertipContacts
from tactrl.sensors.biotac import CHANNELS, COUNTS_MAX

TUFT = [j - 1 for j in APICAL_TUFT]


def pad_contact(force_n: float, sensor: int = 0, at_mm=(0.0, 0.0, 0.0)) -> FingertipContacts:
    """Four contact points around ``at_mm`` on the pad sharing ``force_n``."""
    offs = np.array([[2.0, 2.0, 0.0], [2.0, -2.0, 0.0], [-2.0, 2.0, 0.0], [-2.0, -2.0, 0.0]])
    return FingertipContacts(sensor=np.full(4, sensor), position_mm=np.asarray(at_mm) + offs,
                             normal_n=np.full(4, force_n / 4), tangential_n=np.zeros((4, 2)))


def settle(model: BioTacModel, contacts: FingertipContacts, steps: int = 30, noise: bool = False):
    for _ in range(steps):
        r = model.step(contacts, noise=noise)
    return r


def test_reading_has_44_channels_per_finger_in_12_bit_counts():
    model = BioTacModel(n_sensors=2, seed=0)
    r = model.step(pad_contact(2.0))
    assert CHANNELS == 44  # §2.4.3: 44 signals per finger
    ch = r.channels()
    assert ch.shape == (2, 44)
    assert r.pac.shape == (2, 22) and r.electrodes.shape == (2, 19)
    assert np.all(ch >= 0) and np.all(ch <= COUNTS_MAX) and np.all(ch == np.round(ch))


def test_when_nothing_touches_expect_the_baseline():
    model = BioTacModel(n_sensors=2, seed=1)
    base = model.baseline()
    r = settle(model, FingertipContacts(), noise=False)
    for name in ("pdc", "pac", "electrodes", "tdc", "tac"):
        np.testing.assert_allclose(getattr(r, name), np.round(getattr(base, name)), atol=0.5)
    # with noise: within 5 sigma of the baseline (5 sigma: a false alarm in ~1e-6 of the 88 channels)
    p = model.params
    noisy = settle(model, FingertipContacts(), steps=5, noise=True)
    assert np.all(np.abs(noisy.pdc - p.pdc_baseline) < 5 * p.pdc_noise_counts + 1 + 3 * p.pdc_drift_counts_per_sqrt_s)
    assert np.all(np.abs(noisy.electrodes - model.electrode_baseline) < 5 * p.electrode_noise_counts + 1)


def test_pressure_and_tuft_electrodes_rise_monotonically_with_pinch_force():
    forces = np.linspace(0.0, 6.0, 13)
    pdc, tuft = [], []
    for f in forces:
        model = BioTacModel(n_sensors=1, seed=0)
        r = settle(model, pad_contact(f))
        pdc.append(r.pdc[0])
        tuft.append(r.electrodes[0, TUFT].mean())
    assert np.all(np.diff(pdc) > 0) and np.all(np.diff(tuft) > 0)
    p = BioTacParams()
    assert pdc[2] - pdc[0] == pytest.approx(p.pdc_counts_per_n * forces[2], abs=1.0)  # linear in F below saturation


def test_apical_tuft_electrodes_feel_the_pad_more_than_the_flanks():
    model = BioTacModel(n_sensors=1, seed=0)
    base = model.electrode_baseline[0]
    shift = settle(model, pad_contact(2.0)).electrodes[0] - base
    flank = [j for j in range(19) if j not in TUFT]
    assert shift[TUFT].min() > 3 * shift[flank].max()  # electrodes 7–10 meet the page (fig. 2.4b)


def test_electrode_nearest_the_contact_responds_most():
    model = BioTacModel(n_sensors=1, seed=0)
    e7 = model.electrodes_mm[6]
    sig = model.electrode_signal(FingertipContacts(sensor=np.zeros(1, int), position_mm=np.array([[e7[0], e7[1], 0.0]]),
                                                   normal_n=np.ones(1), tangential_n=np.zeros((1, 2))))
    assert int(np.argmax(sig[0])) == 6


def test_pac_spikes_on_a_force_change_and_decays_to_baseline():
    p = BioTacParams(pac_noise_counts=0.0)
    model = BioTacModel(p, n_sensors=1, seed=0)
    settle(model, FingertipContacts())
    hist = np.full((1, 20), 2.0)
    r = model.step(pad_contact(2.0), hist, noise=False)  # 0 -> 2 N step at the start of the sample
    assert r.pac.max() - p.pac_baseline > 0.8 * p.pac_counts_per_n * 2.0
    r = settle(model, pad_contact(2.0), steps=100)  # 1 s at 2 N: the AC-coupled channel forgets it
    assert np.abs(r.pac - p.pac_baseline).max() <= 1.0


def test_contact_cools_the_core_and_tac_reads_the_flux():
    p = BioTacParams()
    model = BioTacModel(p, n_sensors=1, seed=0)
    r = settle(model, pad_contact(3.0), steps=200)
    assert r.tdc[0] < p.tdc_baseline - 5  # a colder page draws heat
    assert r.tac[0] < p.tac_baseline  # negative flux while cooling


def test_sensors_in_a_batch_are_independent():
    model = BioTacModel(n_sensors=2, seed=0)
    r = settle(model, pad_contact(3.0, sensor=1))
    assert r.pdc[0] == pytest.approx(model.params.pdc_baseline, abs=0.5)
    assert r.pdc[1] > model.params.pdc_baseline + 100


def test_same_seed_same_noise():
    a, b = BioTacModel(seed=5), BioTacModel(seed=5)
    for _ in range(3):
        ra, rb = a.step(pad_contact(1.0)), b.step(pad_contact(1.0))
    np.testing.assert_array_equal(ra.channels(), rb.channels())


def test_when_a_gain_is_not_positive_expect_error_naming_the_field():
    with pytest.raises(ValueError, match="pdc_counts_per_n"):
        BioTacParams(pdc_counts_per_n=0.0)
    with pytest.raises(ValueError, match="pdc_baseline"):
        BioTacParams(pdc_baseline=5000.0)


def test_when_force_history_has_the_wrong_rows_expect_value_error():
    model = BioTacModel(n_sensors=2)
    with pytest.raises(ValueError, match="force_history_n"):
        model.step(FingertipContacts(), np.zeros((3, 20)))


def test_pac_and_pdc_filters_equal_the_sample_by_sample_recursions():
    """The precomputed filter matrices against an independent reference: np.interp to the 2200 Hz sample times,
    then y[k] = a (y[k-1] + x[k] - x[k-1]) one sample at a time (P_ac), and the exact first-order low-pass
    F_lp <- F + (F_lp - F) exp(-h / tau) run substep by substep (P_dc)."""
    p = BioTacParams(quantise=False)
    model = BioTacModel(p, n_sensors=2, seed=0)
    model.reset(loaded_force_n=np.array([1.0, 2.0]))
    rng = np.random.default_rng(3)
    n_sub = 20
    rc = 1.0 / (2 * np.pi * p.pac_cutoff_hz)
    a = rc / (rc + p.step_s / 22)
    y, f_prev = np.zeros(2), np.array([1.0, 2.0])
    f_lp = f_prev.copy()
    decay = np.exp(-p.step_s / n_sub / p.pdc_time_constant_s)
    for _ in range(15):
        hist = np.abs(f_prev[:, None] + rng.normal(0, 0.3, size=(2, n_sub)).cumsum(axis=1))
        r = model.step(FingertipContacts(), hist, noise=False)
        t_sub = np.arange(n_sub + 1) / n_sub
        for s in range(2):
            x = np.interp(np.arange(1, 23) / 22, t_sub, np.concatenate([[f_prev[s]], hist[s]]))
            prev, ys = f_prev[s], []
            for xk in x:
                y[s] = a * (y[s] + xk - prev)
                prev = xk
                ys.append(y[s])
            np.testing.assert_allclose(r.pac[s], p.pac_baseline + p.pac_counts_per_n * np.array(ys), rtol=0, atol=1e-9)
            for fk in hist[s]:
                f_lp[s] = fk + (f_lp[s] - fk) * decay
        f_prev = hist[:, -1].copy()
        dtemp = model._temp - p.core_temperature_c
        np.testing.assert_allclose(r.pdc, p.pdc_baseline + p.pdc_counts_per_n * f_lp + p.pdc_counts_per_deg * dtemp,
                                   rtol=0, atol=1e-9)


def test_electrode_signal_equals_the_per_contact_kernel_sum():
    """s_j against a direct double loop over contacts and patch samples (module docstring)."""
    p = BioTacParams()
    model = BioTacModel(p, n_sensors=2, seed=0)
    rng = np.random.default_rng(1)
    c = FingertipContacts(sensor=np.array([0, 0, 1, 1, 1]), position_mm=rng.normal(0, 3, size=(5, 3)),
                          normal_n=rng.uniform(0.1, 2, size=5), tangential_n=rng.normal(0, 0.5, size=(5, 2)))
    want = np.zeros((2, 19))
    for s in range(2):
        rows = np.flatnonzero(c.sensor == s)
        cop = (c.normal_n[rows, None] * c.position_mm[rows]).sum(0) / c.normal_n[rows].sum()
        for i in rows:
            for j in range(19):
                k = np.mean([np.exp(-np.sum((model.electrodes_mm[j] - (cop + f * (c.position_mm[i] - cop))) ** 2)
                                    / (2 * p.electrode_kernel_mm**2)) for f in (np.arange(4) + 0.5) / 4])
                du = (model.electrodes_mm[j, 0] - cop[0]) / p.electrode_kernel_mm
                want[s, j] += c.normal_n[i] * k + p.electrode_shear_gain * c.tangential_n[i, 0] * du * k
    np.testing.assert_allclose(model.electrode_signal(c), want, rtol=1e-10, atol=1e-12)
