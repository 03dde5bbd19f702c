"""DMPs of eq. 2.1–2.6: fit and reproduce demonstrations, converge to goals, integrate correctly, fail on bad goals."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp

from tactrl.envs import PageFlipEnv, PageWorldParams
from tactrl.primitives import (DMP, DMPError, DMPParams, DMPPolicy, DMPStepper, FlipGeometry, cartesian_goal,
                               make_demonstrations)


def geometry(page: str):
    w = PageWorldParams(page=page)
    return FlipGeometry(w.spine_yz_m, w.page_width_m, w.grasp_inset_m), w.arm


def resample(t_src, y_src, t):
    return np.stack([np.interp(t, t_src, y_src[:, j]) for j in range(y_src.shape[1])], axis=-1)


@pytest.mark.parametrize("page", ["small", "large"])
def test_a_dmp_fitted_to_a_warping_demonstration_reproduces_it(page):
    """10 kernels per joint over a ~4 s flip: the warping path is a minimum-jerk ellipse plus three smooth wobble
    harmonics, features no shorter than ~1.3 s, while the kernels sit tau / 9 ~ 0.45 s apart; what is left is the
    end of the movement, where eq. 2.2's factor s silences the forcing and the spring alone lands the joint.
    Measured over these seeds: <= 0.025 deg RMSE per joint and <= 0.4 mm of pinch-point error. Bounds: 0.1 deg and
    1 mm (4x and 2.5x margins: a human-scale 1 mm is far below what the page feels)."""
    geom, arm = geometry(page)
    for demo in make_demonstrations("warping", 4, geom, arm, seed=11):
        dmp = DMP.fit(demo.t_s, demo.joints, tau_s=demo.move_s, limits=arm.limits)
        assert dmp.weights.shape == (3, 10) and dmp.theta.shape == (30,)  # §2.5.2: 30 parameters
        dt = 0.01
        steps = int(round(demo.t_s[-1] / dt))
        y, _ = dmp.integrate(steps, dt)
        ref = resample(demo.t_s, demo.joints, np.arange(steps + 1) * dt)
        rmse = np.sqrt(((y - ref) ** 2).mean(axis=0))
        assert np.degrees(rmse).max() < 0.1, np.degrees(rmse)
        pinch_err = np.linalg.norm(arm.fk(y)[:, :2] - arm.fk(ref)[:, :2], axis=-1)
        assert pinch_err.max() < 1e-3, pinch_err.max()


def test_a_dmp_converges_to_its_goal_and_to_a_new_one():
    """After the phase ends (t > tau) each joint is a critically damped spring with time constant
    tau / sqrt(alpha_y beta_y) = tau / 12.5: 3 s after tau (> 9 time constants for tau = 4 s) it sits on its goal."""
    geom, arm = geometry("small")
    demo = make_demonstrations("warping", 1, geom, arm, seed=2)[0]
    dmp = DMP.fit(demo.t_s, demo.joints, tau_s=demo.move_s)
    steps = int(round((dmp.tau_s + 3.0) / 0.01))
    y, yd = dmp.integrate(steps, 0.01)
    np.testing.assert_allclose(y[-1], demo.joints[-1], atol=1e-4)
    assert np.abs(yd[-1]).max() < 1e-3
    goal = demo.joints[-1] + np.array([0.1, -0.05, 0.08])
    y2, _ = dmp.with_goal(goal).integrate(steps, 0.01)
    np.testing.assert_allclose(y2[-1], goal, atol=1e-4)
    assert np.abs(y2[0] - demo.joints[0]).max() == 0.0  # it starts where it started


def test_fitting_a_dmps_own_trajectory_recovers_its_weights():
    """Eq. 2.6 inverts eq. 2.1–2.2: weights -> trajectory -> weights (limited by the finite differences of a
    1 kHz trajectory; the weights are O(10-100), recovered to 1 %)."""
    rng = np.random.default_rng(0)
    params = DMPParams(substeps=1)
    w = rng.normal(0.0, 30.0, size=(3, 10))
    dmp = DMP(w, start=[0.1, -0.2, 0.3], goal=[1.0, 0.5, -0.4], tau_s=2.0, params=params)
    dt = 0.0005
    y, _ = dmp.integrate(int(round(2.0 / dt)), dt)
    t = np.arange(y.shape[0]) * dt
    refit = DMP.fit(t, y, tau_s=2.0, params=params, goal=dmp.goal)
    np.testing.assert_allclose(refit.weights, w, rtol=0.0, atol=0.01 * np.abs(w).max())


def test_semi_implicit_euler_converges_to_the_ode_solution():
    """Independent reference: scipy's RK45 at tight tolerance on eq. 2.1 with the closed-form s(t), v(t). The scheme
    is first order: 10x more sub-steps must cut the error ~10x (measured 3.0e-2 -> 3.0e-3 -> 3.0e-4 rad for 10, 1,
    0.1 ms sub-steps on this 1 rad move in 1.5 s); at the default 1 ms it is within 5e-3 rad (0.5 % of the move)."""
    rng = np.random.default_rng(1)
    w = rng.normal(0.0, 50.0, size=(1, 10))
    base = DMP(w, start=[0.0], goal=[1.0], tau_s=1.5)
    a, b, tau = base.params.alpha_y, base.params.beta_y, base.tau_s

    def rhs(t, x):
        y, z = x
        f = float(base.forcing(t)[0])
        return [z / tau, (a * (b * (1.0 - y) - z) + base.gate(t) * f) / tau]

    t_end = 2.0
    ref = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0], rtol=1e-10, atol=1e-12, dense_output=True, max_step=1e-3)
    errors = []
    for substeps in (1, 10):
        dmp = DMP(w, start=[0.0], goal=[1.0], tau_s=1.5, params=DMPParams(substeps=substeps))
        y, _ = dmp.integrate(200, 0.01)
        exact = ref.sol(np.arange(201) * 0.01)[0]
        errors.append(np.abs(y[:, 0] - exact).max())
    assert errors[1] < 5e-3
    assert errors[0] / errors[1] > 5.0


def test_phase_and_gate_follow_eq_2_5_and_2_4():
    """s = 1 - t/tau on [0, tau], held at 0 after; the closed-form v satisfies tau dv/dt = -alpha_v v (1 - v / v_max)
    (central differences with h = 1e-5 s: their error ~ h^2 |v'''| / 6 < 1e-8, far below the 1e-6 x peak-rate
    bound), starts near v_max and has its midpoint at t = tau."""
    dmp = DMP(np.zeros((1, 10)), [0.0], [1.0], tau_s=2.0)
    t = np.linspace(0, 3, 31)
    np.testing.assert_allclose(dmp.phase(t), np.clip(1 - t / 2.0, 0, 1))
    p = dmp.params
    tt = np.linspace(0.0, 3.0, 3001)
    h = 1e-5
    rate = (dmp.gate(tt + h) - dmp.gate(tt - h)) / (2 * h)
    v = dmp.gate(tt)
    rhs = -p.alpha_v * v * (1 - v / p.v_max) / dmp.tau_s
    peak = p.alpha_v * p.v_max / (4 * dmp.tau_s)
    assert np.abs(rate - rhs).max() < 1e-6 * peak
    assert dmp.gate(0.0) > 0.999 and dmp.gate(2.0) == pytest.approx(0.5)


def test_batched_integration_equals_one_by_one():
    rng = np.random.default_rng(3)
    dmp = DMP(rng.normal(0, 20, (3, 10)), [0.1, 0.2, 0.3], [0.5, -0.2, 1.0], tau_s=1.0)
    batch = rng.normal(0, 20, (4, 3, 10))
    y, _ = dmp.integrate(50, 0.01, weights=batch)
    for i in range(4):
        yi, _ = DMP(batch[i], dmp.start, dmp.goal, 1.0).integrate(50, 0.01)
        np.testing.assert_allclose(y[i], yi, rtol=0, atol=1e-12)


def test_when_the_goal_is_past_a_joint_limit_expect_an_error_naming_the_goal():
    _, arm = geometry("small")
    goal = np.array([0.5, 2.9, 0.1])  # J4 = 166 deg > 150
    with pytest.raises(DMPError, match=r"goal \[0\.5, 2\.9, 0\.1\].*J4") as err:
        DMP(np.zeros((3, 10)), [0.0, 0.0, 0.0], goal, tau_s=1.0, limits=arm.limits)
    np.testing.assert_array_equal(err.value.goal, goal)
    dmp = DMP(np.zeros((3, 10)), [0.0, 0.0, 0.0], [0.1, 0.1, 0.1], tau_s=1.0, limits=arm.limits)
    with pytest.raises(DMPError, match="J4"):
        dmp.with_goal(goal)


def test_when_a_cartesian_goal_is_out_of_reach_expect_an_error_naming_it():
    _, arm = geometry("small")
    with pytest.raises(DMPError, match=r"\(y, z\) = \(3\.0000, 0\.1700\) m"):
        cartesian_goal(arm, 3.0, 0.17, math.pi * 1.45)
    q = cartesian_goal(arm, -0.2, 0.18, math.pi * 1.45)
    np.testing.assert_allclose(arm.fk(q)[:2], [-0.2, 0.18], atol=1e-9)


def test_when_weights_or_goals_are_malformed_expect_clear_errors():
    with pytest.raises(DMPError, match=r"weights must be \[joints, 10\]"):
        DMP(np.zeros((3, 9)), np.zeros(3), np.ones(3), 1.0)
    with pytest.raises(DMPError, match="not finite"):
        DMP(np.zeros((3, 10)), np.zeros(3), [np.nan, 0, 0], 1.0)
    with pytest.raises(DMPError, match="tau_s"):
        DMP(np.zeros((3, 10)), np.zeros(3), np.ones(3), 0.0)
    with pytest.raises(DMPError, match=r"theta must be \[30\]"):
        DMP(np.zeros((3, 10)), np.zeros(3), np.ones(3), 1.0).with_theta(np.zeros(29))


def test_dmp_policy_drives_the_env_with_its_precomputed_targets():
    """The TensorDictModule emits target k = y((k+1) dt) at env time k dt, float32, clipped into the limits."""
    env = PageFlipEnv(page="small", seed=0)
    demo = make_demonstrations("warping", 1, env.geometry, env.arm, seed=0)[0]
    dmp = DMP.fit(demo.t_s, demo.joints, tau_s=demo.move_s, limits=env.arm.limits).with_start(env.home_joints)
    policy = DMPPolicy(dmp, steps=30, step_s=0.01)
    assert policy.targets.shape == (30, 3) and policy.targets.dtype == np.float32
    with torch.no_grad():
        ro = env.rollout(30, policy)
    np.testing.assert_array_equal(ro["action"].numpy(), policy.targets)
    y, _ = dmp.integrate(30, 0.01)
    np.testing.assert_allclose(policy.targets, y[1:], atol=1e-6)
    # targets beyond the limits are clipped and counted
    wild = dmp.with_theta(dmp.theta * 40.0)
    q, n = wild.targets(300, 0.01)
    assert n > 0 and env.arm.within_limits(q).all()
    env.close()


def test_stepper_with_zero_extra_forcing_is_the_open_loop_primitive():
    rng = np.random.default_rng(4)
    dmp = DMP(rng.normal(0, 20, (3, 10)), [0.1, 0.2, 0.3], [0.5, -0.2, 1.0], tau_s=1.0)
    st = DMPStepper(dmp)
    ys = [st.advance(0.01, np.zeros(3)).copy() for _ in range(40)]
    y, _ = dmp.integrate(40, 0.01)
    np.testing.assert_array_equal(np.array(ys), y[1:])
