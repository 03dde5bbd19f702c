"""GelSight marker model: field patterns, noise statistics, slip, parameter checks."""

import numpy as np
import pytest

from tactrl.sensors import GelSightModel, GelSightParams, coulomb_slip, marker_grid_mm


def quiet(**kw) -> GelSightParams:
    return GelSightParams(noise_std_mm=0.0, oscillation_amplitude_mm=0.0, **kw)


def test_grid_has_130_markers_centred_on_the_pad():
    grid = marker_grid_mm(10, 13, 1.5)
    assert grid.shape == (130, 2)
    np.testing.assert_allclose(grid.mean(axis=0), 0.0, atol=1e-12)
    assert GelSightModel().num_markers == 130


def test_pure_shear_gives_a_field_along_the_load_decaying_with_distance():
    model = GelSightModel(quiet())
    load = np.array([[0.3, -0.4]])  # mm
    u = model.field(load, 0.0, 0.0)[0]
    mag = np.linalg.norm(u, axis=-1)
    cos = (u @ load[0]) / (mag * np.linalg.norm(load))
    assert np.all(cos > 1 - 1e-9)  # every arrow points along the load
    r = np.linalg.norm(model.markers_mm, axis=-1)
    inside = r <= model.params.contact_radius_mm
    np.testing.assert_allclose(mag[inside], 0.5)  # the patch moves rigidly with the rig
    order = np.argsort(r)
    assert np.all(np.diff(mag[order]) <= 1e-12)  # monotone decay away from the patch


def test_twist_gives_a_rotational_field():
    model = GelSightModel(quiet())
    u = model.field(np.zeros((1, 2)), 0.05, 0.0)[0]
    rel = model.markers_mm
    r = np.linalg.norm(rel, axis=-1)
    keep = r > 1e-6
    tangential = np.cross(rel[keep], u[keep]) / r[keep]  # + for counter-clockwise
    radial = np.einsum("ij,ij->i", rel[keep], u[keep]) / r[keep]
    assert np.all(tangential > 0)
    # for a small rotation the radial part is second order: |radial| ~ theta/2 |tangential|
    assert np.all(np.abs(radial) <= 0.05 * np.abs(tangential))


def test_normal_load_gives_a_radial_outward_field():
    model = GelSightModel(quiet())
    u = model.field(np.zeros((1, 2)), 0.0, 0.8)[0]
    rel = model.markers_mm
    r = np.linalg.norm(rel, axis=-1)
    keep = r > 1e-6
    radial = np.einsum("ij,ij->i", rel[keep], u[keep]) / r[keep]
    tangential = np.cross(rel[keep], u[keep]) / r[keep]
    assert np.all(radial > 0)
    np.testing.assert_allclose(tangential, 0.0, atol=1e-12)


def test_field_is_shifted_with_the_contact_centre():
    model = GelSightModel(quiet())
    centred = model.field(np.array([[0.4, 0.0]]), 0.0, 0.0)[0]
    shifted = model.field(np.array([[0.4, 0.0]]), 0.0, 0.0, centre_mm=np.array([[3.0, 0.0]]))[0]
    peak_c = model.markers_mm[np.argmax(np.linalg.norm(centred, axis=-1))]
    right = model.markers_mm[:, 0] > 2.0
    assert np.linalg.norm(shifted[right], axis=-1).mean() > np.linalg.norm(centred[right], axis=-1).mean()
    assert abs(peak_c[0]) < 2.0


def test_gaussian_tracking_noise_matches_its_std():
    model = GelSightModel(GelSightParams(noise_std_mm=0.02, oscillation_amplitude_mm=0.0), seed=1)
    model.reset(64)
    noise = np.stack([model.noise(0.2 * k) for k in range(50)])  # [50, 64, 130, 2]
    # 832k samples: the sample std's relative error is ~1/sqrt(2n) ~ 0.08 %; 2 % is ~25 sigma
    assert noise.std() == pytest.approx(0.02, rel=0.02)
    assert abs(noise.mean()) < 1e-3 * 0.02 * 10


def test_oscillation_at_rest_has_its_amplitude_and_frequency():
    p = GelSightParams(noise_std_mm=0.0, oscillation_amplitude_mm=0.015, oscillation_frequency_hz=0.1)
    model = GelSightModel(p, seed=2)
    model.reset(1)
    t = np.arange(0, 100, 0.2)  # 10 periods at 5 Hz
    x = np.stack([model.noise(tk)[0] for tk in t])  # [T, 130, 2]
    amp = np.linalg.norm(x, axis=-1).max(axis=0)
    # 50 samples per period: the sampled peak is within cos(pi/50) = 0.998 of the true amplitude
    np.testing.assert_allclose(amp, 0.015, rtol=3e-3)
    spectrum = np.abs(np.fft.rfft(x[:, :, 0], axis=0)).sum(axis=1)
    freqs = np.fft.rfftfreq(len(t), d=0.2)
    assert freqs[np.argmax(spectrum[1:]) + 1] == pytest.approx(0.1, abs=1e-9)


def test_dropout_repeats_the_last_tracked_value_at_its_rate():
    model = GelSightModel(GelSightParams(noise_std_mm=0.05, oscillation_amplitude_mm=0.0, dropout_prob=0.3), seed=3)
    model.reset(16)
    zero = np.zeros((16, 2))
    prev = model.observe(zero, 0.0, 0.0, None, 0.0)
    same = []
    for k in range(1, 40):
        cur = model.observe(zero, 0.0, 0.0, None, 0.2 * k)
        same.append(np.all(cur == prev, axis=-1))
        prev = cur
    # 16*130*39 = 81k Bernoulli(0.3) draws: std of the rate ~ 0.0016
    assert np.mean(same) == pytest.approx(0.3, abs=0.01)


def test_coulomb_slip_projects_onto_the_friction_cone():
    k, mu, n = 8000.0, 0.5, 10.0
    inside = np.array([1e-4, -2e-4])
    el, slip = coulomb_slip(inside, k, n, mu)
    np.testing.assert_array_equal(el, inside)
    np.testing.assert_array_equal(slip, 0.0)
    outside = np.array([3e-3, 4e-3])
    el, slip = coulomb_slip(outside, k, n, mu)
    assert np.linalg.norm(k * el) == pytest.approx(mu * n)
    np.testing.assert_allclose(el / np.linalg.norm(el), outside / np.linalg.norm(outside))
    np.testing.assert_allclose(el + slip, outside)


@pytest.mark.parametrize(
    "field,value",
    [("shear_stiffness_n_per_m", 0.0), ("normal_stiffness_n_per_mm", -1.0), ("rows", 0), ("cols", 0),
     ("dropout_prob", 1.0), ("noise_std_mm", -0.1)],
)
def test_when_parameter_invalid_expect_error_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        GelSightParams(**{field: value})


def test_when_observe_before_reset_expect_clear_error():
    with pytest.raises(RuntimeError, match="reset"):
        GelSightModel().observe(np.zeros((1, 2)), 0.0, 0.0, None, 0.0)
