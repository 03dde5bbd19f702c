"""GelSight marker model: field patterns, noise statistics, slip, parameter checks."""

import numpy as np
import pytest

from tactrl.sensors import GelSightModel, GelSightParams, coulomb_slip, marker_grid_mm


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z component of the cross product of planar vectors ``[N, 2]``."""
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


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
    tangential = _cross(rel[keep], u[keep]) / r[keep]  # + for counter-clockwise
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
    tangential = _cross(rel[keep], u[keep]) / r[keep]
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


def test_hertz_patch_radius_and_indentation_follow_the_load():
    p = quiet()
    model = GelSightModel(p)
    loads = np.array([7.5, 15.0, 30.0, 60.0])
    patch = model.contact_patch(loads)
    # Hertz: a ~ N^(1/3), z ~ N^(2/3), equal to a0, z0 at the grip force
    np.testing.assert_allclose(patch.radius_mm, p.contact_radius_mm * (loads / p.grip_force_n) ** (1 / 3), rtol=1e-12)
    np.testing.assert_allclose(p.indentation_at(loads), p.indentation_mm * (loads / p.grip_force_n) ** (2 / 3),
                               rtol=1e-12)
    np.testing.assert_allclose(patch.centre_mm, 0.0)
    fixed = GelSightModel(quiet(load_dependent_patch=False)).contact_patch(loads)
    np.testing.assert_allclose(fixed.radius_mm, p.contact_radius_mm)


def test_pressure_centre_is_moment_over_load_and_stays_inside_the_patch():
    model = GelSightModel(quiet())
    n = 15.0
    small = model.contact_patch(n, np.array([[0.03, -0.04]]))  # P / N = 3.3 um
    # e = (a/2) tanh(|P| / (N a/2)) -> P / N for small tilts (relative error ~ (e / (a/2))^2 / 3 ~ 1e-6)
    np.testing.assert_allclose(small.centre_mm[0], np.array([0.03, -0.04]) / n, rtol=1e-5)
    big = model.contact_patch(n, np.array([[600.0, 0.0]]))
    a = big.radius_mm[0]
    assert 0.49 * a < big.centre_mm[0, 0] <= 0.5 * a and big.centre_mm[0, 1] == 0.0
    np.testing.assert_allclose(big.axis[0], [1.0, 0.0])
    assert big.elongation[0] == pytest.approx(model.params.elongation_per_shift * big.centre_mm[0, 0] / a)


def test_elongated_patch_moves_rigidly_further_along_its_axis_than_across():
    model = GelSightModel(quiet(elongation_per_shift=2.0))
    patch = model.contact_patch(15.0, np.array([[0.0, 30.0]]))  # pull along +y: shift 1.1 mm, eps 0.8
    eps, a = patch.elongation[0], patch.radius_mm[0]
    assert eps > 0.5
    u = model.field(np.array([[0.4, 0.0]]), 0.0, 0.0, patch=patch)[0]
    rel = model.markers_mm - patch.centre_mm[0]
    along, across = np.abs(rel[:, 1]), np.abs(rel[:, 0])
    rigid = np.isclose(u[:, 0], 0.4, rtol=0, atol=1e-12)  # markers inside the patch move with the rig
    assert rigid.any()
    # the rigid region reaches a (1 + eps) along the axis and only a / (1 + eps) across it
    assert along[rigid].max() > a
    assert across[rigid].max() < a / (1 + eps) + 1e-9


def test_field_shape_changes_with_the_load_not_only_its_scale():
    model = GelSightModel(quiet())
    shear = np.array([[0.5, 0.2]])
    light = model.field(shear, 0.01, 0.75, patch=model.contact_patch(15.0, np.array([[3.0, 1.2]])))[0].ravel()
    heavy = model.field(shear, 0.01, 0.75, patch=model.contact_patch(25.0, np.array([[18.0, 7.2]])))[0].ravel()
    scale = heavy @ light / (light @ light)
    residual = np.linalg.norm(heavy - scale * light) / np.linalg.norm(heavy)
    assert residual > 0.1  # the patch grew and moved: no rescaling of the light field explains the heavy one
    # without a load-dependent patch or a pressure moment the same deflection gives the same field
    flat = GelSightModel(quiet(load_dependent_patch=False))
    f1 = flat.field(shear, 0.01, 0.75, patch=flat.contact_patch(15.0))
    f2 = flat.field(shear, 0.01, 0.75, patch=flat.contact_patch(25.0))
    np.testing.assert_allclose(f1, f2)
    np.testing.assert_allclose(f1, flat.field(shear, 0.01, 0.75), atol=1e-15)  # = the default round patch


def test_decay_lengths_grow_with_the_patch():
    model = GelSightModel(quiet())
    shear = np.array([[0.5, 0.0]])
    far = np.linalg.norm(model.markers_mm, axis=-1) > 8.0
    u_small = model.field(shear, 0.0, 0.0, patch=model.contact_patch(15.0))[0]
    u_big = model.field(shear, 0.0, 0.0, patch=model.contact_patch(40.0))[0]
    assert np.all(np.linalg.norm(u_big[far], axis=-1) > np.linalg.norm(u_small[far], axis=-1))


def test_standard_linear_solid_creep_and_instant_fraction():
    p = GelSightParams(relaxation_ratio=0.5, relaxation_time_s=0.3)
    # under a held load the deflection jumps to 1 / (1 + r1) of its relaxed value and creeps with tau (1 + r1)
    assert p.instant_fraction == pytest.approx(2 / 3)
    assert p.creep_time_s == pytest.approx(0.45)
    assert GelSightParams(relaxation_ratio=0.0).instant_fraction == 1.0
