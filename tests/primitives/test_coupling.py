"""Perceptual coupling (eq. 2.21): the term, its kernels, and the closed-loop policy against the open-loop DMP."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactrl.primitives import (DMP, CouplingParams, CoupledDMPPolicy, DMPError, DMPPolicy, NominalTraces,
                               PerceptualCoupling)

DT = 0.01


def primitive(seed=0):
    rng = np.random.default_rng(seed)
    return DMP(rng.normal(0, 20, (3, 10)), [0.1, 0.2, 0.3], [0.6, -0.1, 0.9], tau_s=1.0)


def nominal_for(dmp, steps, channels=2, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(steps + 1) * DT
    traces = np.cumsum(rng.normal(0, 0.1, (steps + 1, channels)), axis=0)
    traces -= traces[0]  # tared, like the representation traces of a rollout
    return NominalTraces(traces, dmp.phase(t))


def drive(policy, pdc_per_step, steps):
    """Call the policy as env.rollout would: time k dt with the touch of sample k; returns the actions [steps, 3]."""
    out = []
    for k in range(steps):
        td = {"time": torch.tensor([k * DT], dtype=torch.float64), "pdc": torch.tensor(pdc_per_step[k], dtype=torch.float64),
              "el": torch.zeros(2, 19)}
        out.append(policy.module(td["time"], td["pdc"], td["el"]).numpy())
    return np.array(out)


def test_the_coupling_term_equals_a_hand_computation():
    """One joint, one channel, three kernels at c = (1, 0.5, 0), h = 0.25 (spacing^2)."""
    nominal = NominalTraces(np.array([[2.0], [1.0], [0.0]]), np.array([1.0, 0.5, 0.0]))
    w = np.array([[[1.0, -2.0, 3.0]]])
    c = PerceptualCoupling(w, nominal, CouplingParams(n_kernels=3))
    s, current = 0.6, np.array([0.5])
    phi = np.exp(-((s - np.array([1.0, 0.5, 0.0])) ** 2) / 0.25)  # eq. 2.3's Gaussian (eq. 2.21 read with a minus)
    s_nom = 1.0 + (s - 0.5) / 0.5 * (2.0 - 1.0)  # linear in phase between the samples at 0.5 and 1.0
    expected = float(w[0, 0] @ phi) * (s_nom - 0.5) * s
    assert c.term(s, current) == pytest.approx([expected])
    assert c.term(0.0, current) == pytest.approx([0.0])  # the factor s: no coupling once the phase has ended


def test_the_kernels_are_gaussian_not_growing():
    """Eq. 2.21 prints exp(+(s - c)^2 / h); read as eq. 2.3's kernel it peaks at its centre and decays."""
    nominal = NominalTraces(np.ones((2, 1)), np.array([1.0, 0.0]))
    c = PerceptualCoupling(np.array([[[0.0, 1.0, 0.0]]]), nominal)
    values = [abs(c.term(s, np.zeros(1))[0] / s) for s in (0.5, 0.7, 0.9)]
    assert values[0] > values[1] > values[2]


def test_the_coupling_vanishes_when_the_traces_match_the_nominal():
    """Random coupling weights, but the touch reproduces the nominal traces sample by sample: the closed-loop
    targets equal the open-loop DMP's (to float32)."""
    dmp = primitive()
    steps = 120
    nominal = nominal_for(dmp, steps)
    coupling = PerceptualCoupling(np.random.default_rng(5).normal(0, 50, (3, 2, 3)), nominal)
    policy = CoupledDMPPolicy(dmp, coupling, sense=lambda p, e: p, step_s=DT)
    tare = np.array([2000.0, 2100.0])
    touch = tare + nominal.traces  # sense(touch - tare) = S_nom at every sample
    actions = drive(policy, touch, steps)
    np.testing.assert_allclose(actions, DMPPolicy(dmp, steps, DT).targets, rtol=0, atol=1e-6)


def test_zero_weights_leave_the_nominal_dmp_unchanged_and_weights_act_otherwise():
    dmp = primitive(2)
    steps = 80
    nominal = nominal_for(dmp, steps)
    touch = np.random.default_rng(3).normal(0, 5, (steps + 1, 2))
    zero = CoupledDMPPolicy(dmp, PerceptualCoupling.zeros(3, nominal), sense=lambda p, e: p, step_s=DT)
    open_loop = DMPPolicy(dmp, steps, DT).targets
    np.testing.assert_allclose(drive(zero, touch, steps), open_loop, atol=1e-6)
    some = CoupledDMPPolicy(dmp, PerceptualCoupling(np.full((3, 2, 3), 100.0), nominal), sense=lambda p, e: p, step_s=DT)
    assert np.abs(drive(some, touch, steps) - open_loop).max() > 1e-3
    # a new episode (time 0 again) starts from the primitive's start with a fresh tare
    again = drive(some, touch, steps)
    np.testing.assert_allclose(again, drive(some, touch, steps), atol=0)


def test_theta_round_trips_joint_major():
    nominal = nominal_for(primitive(), 10, channels=3)
    c = PerceptualCoupling.zeros(3, nominal)
    theta = np.arange(27.0)
    back = c.with_theta(theta)
    assert back.weights[1, 0, 0] == 9.0 and back.weights[0, 2, 1] == 7.0
    np.testing.assert_array_equal(back.theta, theta)


def test_when_shapes_disagree_expect_clear_errors():
    nominal = nominal_for(primitive(), 10, channels=3)
    with pytest.raises(DMPError, match=r"\[joints, 3 channels, 3 kernels\]"):
        PerceptualCoupling(np.zeros((3, 4, 3)), nominal)
    c = PerceptualCoupling.zeros(3, nominal)
    with pytest.raises(DMPError, match=r"current sensing channels must be \[3\]"):
        c.term(0.5, np.zeros(4))
    with pytest.raises(DMPError, match="coupling theta"):
        c.with_theta(np.zeros(26))
    with pytest.raises(DMPError, match="non-increasing"):
        NominalTraces(np.zeros((3, 1)), np.array([0.0, 0.5, 1.0]))
