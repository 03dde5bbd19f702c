"""Eq. 2.15–2.20 against hand computations on synthetic traces; binder D; calibration; bad input."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.rewards import (DemoRewardStats, NominalRewardWeights, RewardError, calibrate_nominal_weights,
                            electrode_shift, nominal_reward, pdc_shift)


def synthetic():
    """Four samples; P_dc jumps of 5 / 3 counts (top / bottom), electrodes with known per-step shifts."""
    pdc = np.array([[100.0, 200.0], [105.0, 200.0], [104.0, 203.0], [104.0, 202.0]])  # [n=4, 2]
    e = np.zeros((4, 2, 19))
    e[1, 0, :] = 19.0  # top: every electrode +19 at step 1 -> mean |dE| = 19, then back -> 19 again
    e[2, 0, :] = 0.0
    e[1, 1, 6:10] = [38.0, -38.0, 0.0, 0.0]  # bottom: two tuft electrodes, sum |dE| = 76 -> mean 4
    e[2, 1, 6:10] = [38.0, -38.0, 0.0, 0.0]
    e[3, 1, 6:10] = [0.0, 0.0, 0.0, 0.0]
    # marker y-z tracks [n=4, 3 markers, 2] (m): marker 0 moves 3-4-5 mm then back 5 mm, marker 1 1 mm up only
    markers = np.zeros((4, 3, 2))
    markers[1, 0] = [0.003, 0.004]
    markers[2, 0] = [0.003, 0.004]
    markers[3, 0] = [0.0, 0.0]
    markers[2:, 1] = [0.0, 0.001]
    return pdc, e, markers


def test_the_reward_equals_a_hand_computation():
    pdc, e, markers = synthetic()
    phi = 100.0
    gamma = np.array([5.0, 3.0]) / phi  # eq. 2.17: max |dP_dc| / phi per finger
    lam = np.array([19.0, 4.0]) / phi  # eq. 2.19: max_i (1 / (19 phi)) sum_j |dE_j|
    d_mm = 5.0 + 5.0 + 1.0  # D_markers: y-z travel summed over markers and steps (tactrl.sensors), mm
    w = NominalRewardWeights(alpha=2.0, sigma=3.0, lam=0.5, phi_hz=phi)
    r = nominal_reward(pdc, e, markers, w)
    np.testing.assert_allclose(r.gamma, gamma)
    np.testing.assert_allclose(r.lam, lam)
    assert r.binder_mm == pytest.approx(d_mm)
    assert r.pdc == pytest.approx(-2.0 * gamma.sum() ** 2)  # eq. 2.16
    assert r.electrode == pytest.approx(-3.0 * lam.sum() ** 2)  # eq. 2.18
    assert r.markers == pytest.approx(-0.5 * d_mm)  # eq. 2.20
    assert r.total == pytest.approx(r.pdc + r.electrode + r.markers)  # eq. 2.15
    assert r.total < 0  # every term is a penalty


def test_the_reward_batches_over_rollouts():
    pdc, e, markers = synthetic()
    w = NominalRewardWeights(alpha=1.0, sigma=1.0, lam=1.0)
    batch = nominal_reward(np.stack([pdc, 2 * pdc]), np.stack([e, e]), np.stack([markers, markers]), w)
    one = nominal_reward(2 * pdc, e, markers, w)
    assert batch.total.shape == (2,)
    assert batch.total[1] == pytest.approx(float(one.total))
    np.testing.assert_allclose(pdc_shift(2 * pdc), 2 * pdc_shift(pdc))
    np.testing.assert_allclose(electrode_shift(np.stack([e, e]))[0], electrode_shift(e))


def test_calibration_puts_the_terms_in_the_stated_proportions():
    """alpha, sigma make the warping statistics' tactile terms -1 each; lambda makes the aggressive family's mean
    displacement cost marker_share of the warping tactile sum."""
    warping = DemoRewardStats(gamma_sq=np.array([0.2, 0.4]), lam_sq=np.array([0.1, 0.3]), binder_mm=np.array([5.0, 7.0]))
    aggressive = DemoRewardStats(gamma_sq=np.array([1.0]), lam_sq=np.array([0.2]), binder_mm=np.array([40.0, 50.0]))
    w = calibrate_nominal_weights(warping, aggressive, marker_share=0.25)
    assert w.alpha * 0.3 == pytest.approx(1.0)
    assert w.sigma * 0.2 == pytest.approx(1.0)
    assert w.lam * 45.0 == pytest.approx(0.25 * 2.0)


def test_the_packaged_weights_make_the_tactile_terms_dominate():
    """conf/reward/nominal.yaml: the warping start's tactile penalty outweighs the largest demo binder drag."""
    from pathlib import Path

    from omegaconf import OmegaConf

    cfg = OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "reward" / "nominal.yaml")
    for page in ("small", "large"):
        w = cfg[page]
        assert w.alpha > 0 and w.sigma > 0 and w.lam > 0
        # a 45 mm drag (the aggressive demos) costs about a quarter of the warping start's tactile penalty (2)
        assert w.lam * 45.0 < 0.6


@pytest.mark.parametrize("bad, match", [
    (dict(pdc=np.zeros((4, 3))), "pdc must be"),
    (dict(electrodes=np.zeros((4, 2, 18))), "electrodes must be"),
    (dict(pdc=np.full((4, 2), np.nan)), "pdc must be finite"),
    (dict(markers=np.zeros((4, 3))), "binder_yz must be"),
])
def test_when_traces_are_malformed_expect_an_error_naming_them(bad, match):
    pdc, e, markers = synthetic()
    args = dict(pdc=pdc, electrodes=e, markers=markers) | bad
    with pytest.raises(RewardError, match=match):
        nominal_reward(args["pdc"], args["electrodes"], args["markers"], NominalRewardWeights(1.0, 1.0, 1.0))


def test_when_a_weight_is_negative_expect_an_error_naming_it():
    with pytest.raises(RewardError, match="sigma"):
        NominalRewardWeights(alpha=1.0, sigma=-1.0, lam=1.0)
