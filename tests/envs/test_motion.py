"""Executed motion: the tracking loop's ringing against its closed form, error statistics, the env's record."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tactrl.envs import CableEnv, CableWorldParams
from tactrl.envs._motion import ArmTracking, ArmTrackingParams

CHUNK_S, CHUNKS = 0.01, 20  # the env's defaults: 20 mocap updates per 0.2 s step


def test_when_every_error_is_off_expect_the_command_executed_exactly():
    arm = ArmTracking(ArmTrackingParams(), CHUNK_S, CHUNKS)
    arm.reset(np.random.default_rng(0))
    assert arm.exact
    u = np.array([0.02, -0.01])
    np.testing.assert_array_equal(arm.displacements(u), np.tile(u * CHUNK_S, (CHUNKS, 1)))


def test_ringing_after_a_start_matches_the_damped_oscillator():
    """Only the tracking loop: x(t) = v t - v / w_d exp(-zeta w t) sin(w_d t) for a step of v from rest."""
    f, zeta = 3.0, 0.15
    arm = ArmTracking(ArmTrackingParams(shake_frequency_hz=f, shake_damping_ratio=zeta), CHUNK_S, CHUNKS)
    arm.reset(np.random.default_rng(0))
    u = np.array([0.03, -0.012])
    path = np.cumsum(np.concatenate([arm.displacements(u) for _ in range(5)]), axis=0)  # 1 s
    t = CHUNK_S * np.arange(1, len(path) + 1)[:, None]
    w = 2 * math.pi * f
    wd = w * math.sqrt(1 - zeta**2)
    expected = u * t - u / wd * np.exp(-zeta * w * t) * np.sin(wd * t)
    np.testing.assert_allclose(path, expected, rtol=0, atol=1e-12)  # exact discretisation: rounding only
    # it rings: the executed position overshoots the reference within the first period
    assert (path[:, 0] - u[0] * t[:, 0]).max() > 0.2 * u[0] / wd


def test_when_the_command_stops_expect_the_arm_to_settle_where_it_is():
    arm = ArmTracking(ArmTrackingParams(shake_frequency_hz=3.0, shake_damping_ratio=0.15, gain_std_frac=0.1,
                                        drift_std_frac=0.1, tracking_error_std_frac=0.2), CHUNK_S, CHUNKS)
    arm.reset(np.random.default_rng(1))
    for _ in range(10):
        arm.displacements(np.array([0.03, 0.0]))
    late = [np.abs(arm.displacements(np.zeros(2))).sum() for _ in range(40)]
    # ringing decays as exp(-zeta w t): after 8 s the motion per step is below 1e-9 m
    assert late[0] > 1e-4 and late[-1] < 1e-9


def test_per_episode_errors_have_their_stated_spread():
    p = ArmTrackingParams(gain_std_frac=0.05, heading_std_deg=3.0, drift_std_frac=0.04)
    arm = ArmTracking(p, CHUNK_S, CHUNKS)
    rng = np.random.default_rng(2)
    gains, headings, drifts = [], [], []
    for _ in range(4000):
        arm.reset(rng)
        a = arm.matrix
        headings.append(math.degrees(math.atan2(a[1, 0], a[0, 0])))
        gains.append(np.hypot(a[0, 0], a[1, 0]) - 1.0)
        drifts.append(arm.drift)
    # 4000 draws: the sample std's relative error is ~1/sqrt(8000) ~ 1.1 %; 5 % is > 4 sigma
    assert np.std(gains) == pytest.approx(0.05, rel=0.05)
    assert np.std(headings) == pytest.approx(3.0, rel=0.05)
    assert np.std(np.concatenate(drifts)) == pytest.approx(0.04, rel=0.05)


def test_tracking_error_is_an_ornstein_uhlenbeck_process():
    sigma, tau = 0.1, 1.0
    arm = ArmTracking(ArmTrackingParams(tracking_error_std_frac=sigma, tracking_error_time_s=tau), CHUNK_S, CHUNKS)
    arm.reset(np.random.default_rng(3))
    u = np.array([0.03, 0.0])
    eps = np.concatenate([arm.reference(u) - u for _ in range(4000)]) / 0.03  # [80000, 2]
    # 800 s of a 1 s correlation time: ~800 independent stretches per axis, std error ~ 2.5 %; 8 % is > 3 sigma
    assert eps.std() == pytest.approx(sigma, rel=0.08)
    lag = 20  # one control step
    x = eps[:, 0]
    rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-lag * CHUNK_S / tau), abs=0.05)


def test_executed_motion_is_recorded_and_the_command_kept():
    env = CableEnv(world=CableWorldParams(episode_steps=40), seed=0)
    td = env.reset()
    errs = []
    for _ in range(15):  # 3 s at 2.2 cm/s from d = 0.20 m: inside the workspace, no bound acts
        cmd = torch.tensor([0.02, 0.01])
        td["action"] = cmd.clone()
        out = env.step(td)
        assert torch.equal(out["action"], cmd)
        td = out["next"]
        assert not td["safety", "projected"].item() and not td["safety", "clipped"].item()
        errs.append((td["safety", "applied_action"] - cmd).norm().item())
    # per-episode gain/heading/drift (~5 % each) and the 10 % tracking error at 2.2 cm/s, plus the ringing
    assert np.mean(errs) > 5e-4
