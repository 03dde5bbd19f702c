"""§2.4.6 representations (apical tuft, PCA) and eq. 2.22's trace reward."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.rewards import (TUFT_CHANNELS, ApicalTuftRepresentation, FeatureMoments, PCARepresentation,
                            RepresentationError, fit_representation, representation_from_state_dict, tared_features,
                            trace_reward, tuft_features)


def correlated_features(n=4000, seed=0):
    """10-D features with three strong latent factors, different channel scales and offsets."""
    rng = np.random.default_rng(seed)
    latent = rng.normal(size=(n, 3)) * np.array([5.0, 3.0, 1.5])
    mix = rng.normal(size=(3, 10))
    x = latent @ mix + 0.3 * rng.normal(size=(n, 10))
    return x * np.array([1, 50, 40, 30, 20, 2, 60, 45, 35, 25]) + 1000.0


def test_tuft_features_pick_pdc_and_electrodes_7_to_10_per_finger():
    pdc = np.array([11.0, 22.0])
    e = np.arange(38, dtype=float).reshape(2, 19)
    x = tuft_features(pdc, e)
    assert TUFT_CHANNELS[:5] == ("pdc_top", "e7_top", "e8_top", "e9_top", "e10_top")
    np.testing.assert_array_equal(x, [11, 6, 7, 8, 9, 22, 25, 26, 27, 28])


def test_pca_equals_numpys_svd_of_the_normalised_features():
    """Independent reference: numpy's SVD of the per-channel standardised data matrix."""
    x = correlated_features()
    rep = PCARepresentation.fit(FeatureMoments.of(x))
    z = (x - x.mean(0)) / x.std(0)
    _, sv, vt = np.linalg.svd(z, full_matrices=False)
    ratio = sv**2 / (sv**2).sum()
    np.testing.assert_allclose(rep.explained_variance_ratio, ratio[:3], rtol=1e-8)
    for k in range(3):  # eigenvectors are defined up to sign
        assert abs(abs(rep.components[k] @ vt[k]) - 1.0) < 1e-8
    s = rep(x)
    np.testing.assert_allclose(np.abs(s), np.abs(z @ vt[:3].T), atol=1e-8)
    assert rep.explained_variance == pytest.approx(ratio[:3].sum())


def test_apical_tuft_channels_are_normalised_on_the_fitting_traces():
    x = correlated_features(seed=1)
    rep = ApicalTuftRepresentation.fit(FeatureMoments.of(x))
    s = rep(x)
    assert s.shape == (x.shape[0], 4)
    np.testing.assert_allclose(s.mean(0), 0.0, atol=1e-9)
    np.testing.assert_allclose(s.std(0), 1.0, rtol=1e-9)
    raw_tuft_top = x[:, 1:5].mean(1)
    np.testing.assert_allclose(s[:, 1], (raw_tuft_top - raw_tuft_top.mean()) / raw_tuft_top.std(), atol=1e-9)


def test_moments_accumulate_like_one_batch():
    x = correlated_features(500, seed=2)
    m = FeatureMoments()
    for chunk in np.array_split(x, 7):
        m.add(chunk)
    np.testing.assert_allclose(m.covariance(), np.cov(x.T, bias=True), rtol=1e-8)
    back = FeatureMoments.from_state_dict(m.state_dict())
    np.testing.assert_allclose(back.mean, x.mean(0))


def test_traces_are_tared_to_their_first_sample_and_state_round_trips():
    rng = np.random.default_rng(3)
    pdc = rng.normal(2000, 10, size=(2, 50, 2))
    e = rng.normal(2800, 30, size=(2, 50, 2, 19))
    feats = tared_features(pdc, e)
    assert np.all(feats[:, 0] == 0.0)
    rep = fit_representation("pca", FeatureMoments.of(feats))
    s = rep.traces(pdc, e)
    assert s.shape == (2, 50, 3)
    np.testing.assert_allclose(rep.traces(pdc + 500.0, e - 70.0), s)  # unit offsets vanish
    again = representation_from_state_dict(rep.state_dict())
    np.testing.assert_allclose(again.traces(pdc, e), s)


@pytest.mark.parametrize("name", ["apical", "pca"])
def test_when_traces_have_the_wrong_channel_count_expect_an_error_naming_the_representation(name):
    rep = fit_representation(name, FeatureMoments.of(correlated_features(200)))
    with pytest.raises(RepresentationError, match=f"{name} representation.*10 channels"):
        rep(np.zeros((5, 12)))
    with pytest.raises(RepresentationError, match=f"{name} representation"):
        rep.traces(np.zeros((5, 2)), np.zeros((5, 2, 18)))


def test_when_a_representation_name_is_unknown_expect_an_error():
    with pytest.raises(RepresentationError, match="apical.*pca"):
        fit_representation("tuft", FeatureMoments.of(correlated_features(50)))


def test_the_trace_reward_equals_a_hand_computation():
    nominal = np.array([[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]])
    current = np.array([[0.5, 1.0], [1.0, 0.0], [2.0, 4.0]])
    # eq. 2.22: -(sum over phase samples and channels of the squared differences)
    assert trace_reward(current, nominal) == pytest.approx(-(0.25 + 0.0 + 0.0 + 4.0 + 0.0 + 1.0))
    np.testing.assert_allclose(trace_reward(current, nominal, per_channel=True), [-0.25, -5.0])
    assert trace_reward(nominal, nominal) == 0.0
    batch = trace_reward(np.stack([current, nominal]), nominal)
    np.testing.assert_allclose(batch, [-5.25, 0.0])
    with pytest.raises(RepresentationError, match="match the nominal"):
        trace_reward(current[:, :1], nominal)
