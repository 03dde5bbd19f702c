"""The MPC against closed forms (linear-Gaussian LQR), sampling (Monte Carlo chance constraints), injected
failures, and closed loops on a GP fitted to a known system."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from tactrl.planning import (
    ChanceConstrainedMPC, MPCParams, PlannerConfigError, PlanStatus, linear_gaussian_dynamics,
)
from tactrl.planning._ocp import quantile

A = np.array([[1.0, 0.1], [0.0, 0.95]])
B = np.array([[0.5, 0.0], [0.1, 0.8]])
C = np.array([0.01, -0.02])
W = np.array([1e-4, 2e-4])


def lqr_reference(x0, goal, N, q, r, w_N, u_scale):
    """The unconstrained plan by least squares on the stacked prediction μ = Φ x0 + Γ U + h (numpy)."""
    nx, nu = B.shape
    Phi = np.zeros((N * nx, nx))
    Gam = np.zeros((N * nx, N * nu))
    h = np.zeros(N * nx)
    Ak = np.eye(nx)
    for i in range(N):  # μ_{i+1}
        Ak = A @ Ak
        Phi[i * nx:(i + 1) * nx] = Ak
        for j in range(i + 1):
            Gam[i * nx:(i + 1) * nx, j * nu:(j + 1) * nu] = np.linalg.matrix_power(A, i - j) @ B
            h[i * nx:(i + 1) * nx] += np.linalg.matrix_power(A, i - j) @ C
    wts = np.ones(N)
    wts[-1] = w_N
    Qb = np.diag(np.concatenate([w * q for w in wts]))
    Rb = np.diag(np.tile(r / u_scale ** 2, N))
    g = np.tile(goal, N)
    d = Phi @ x0 + h - g
    U = np.linalg.solve(Gam.T @ Qb @ Gam + Rb, -Gam.T @ Qb @ d)
    mu = np.concatenate([x0, Phi @ x0 + Gam @ U + h]).reshape(N + 1, nx)
    return mu, U.reshape(N, nu)


@pytest.mark.parametrize("mode", ["fast", "exact"])
@pytest.mark.parametrize("K", [None, [[-0.5, 0.0], [0.0, -0.4]]])
def test_plan_matches_closed_form_lqr_on_a_linear_gaussian_system(mode, K):
    dyn = linear_gaussian_dynamics(A, B, C, W)
    N = 8
    # fast: the cold solve (sqpmethod, Gauss-Newton) is exact in one step for linear dynamics and a quadratic cost
    p = MPCParams(mode=mode, horizon=N, state_weight=[1.0, 2.0], control_weight=[0.3, 0.1], terminal_weight=3.0,
                  feedback_gain=K, max_speed_m_per_s=50.0)
    mpc = ChanceConstrainedMPC(dyn, p)
    x0, goal = np.array([1.0, -1.0]), np.array([0.2, 0.4])
    plan = mpc.solve(x0, goal)
    assert plan.ok, plan.reason
    mu, U = lqr_reference(x0, goal, N, np.array([1.0, 2.0]), np.array([0.3, 0.1]), 3.0, mpc.u_scale)
    # both are exact minimisers of the same strictly convex QP: agreement to solver tolerance
    np.testing.assert_allclose(plan.mean, mu, atol=1e-6)
    np.testing.assert_allclose(plan.u, U, atol=1e-6)
    # the covariance of eq. 3.10b/3.12 is exact for linear dynamics: Σ_{i+1} = W + (A + BK) Σ_i (A + BK)ᵀ
    Acl = A + B @ (np.zeros((2, 2)) if K is None else np.asarray(K))
    S = np.zeros((2, 2))
    for i in range(N):
        np.testing.assert_allclose(plan.cov[i], S, atol=1e-10)
        S = np.diag(W) + Acl @ S @ Acl.T
    np.testing.assert_allclose(plan.cov[N], S, atol=1e-10)
    assert np.all(np.abs(plan.u) < mpc.u_upper)  # the bounds were indeed inactive
    # the warm path (fast: one real-time iteration; exact: warm-started IPOPT) from another state: for linear
    # dynamics one Gauss-Newton step is exact, so it too meets the closed form
    x1 = np.array([0.4, 0.3])
    warm = mpc.solve(x1, goal)
    assert warm.ok and warm.iterations <= (1 if mode == "fast" else 20)
    mu1, U1 = lqr_reference(x1, goal, N, np.array([1.0, 2.0]), np.array([0.3, 0.1]), 3.0, mpc.u_scale)
    np.testing.assert_allclose(warm.mean, mu1, atol=1e-6)
    np.testing.assert_allclose(warm.u, U1, atol=1e-6)


def _mc_violation_rate(p_u: float, runs: int = 4000, seed: int = 0):
    """Solve once, then run the plan's feedback policy u_i = K(x_i − x_r) + v_i on sampled noise."""
    dyn = linear_gaussian_dynamics(A, B, C, 4 * W)
    K = np.array([[-0.8, 0.0], [0.0, -0.6]])
    N = 10
    mpc = ChanceConstrainedMPC(dyn, MPCParams(mode="exact", horizon=N, p_u=p_u, feedback_gain=K.tolist(),
                                              u_lower=[-0.3, -0.3], u_upper=[0.3, 0.3]))
    x0, goal = np.array([0.0, 0.0]), np.array([3.0, -3.0])  # far: the feedforward rides the tightened bound
    plan = mpc.solve(x0, goal)
    assert plan.ok, plan.reason
    rng = np.random.default_rng(seed)
    x = np.repeat(x0[None], runs, axis=0)
    viol = np.zeros((runs, N), dtype=bool)
    xs = [x]
    for i in range(N):
        u = (x - goal) @ K.T + plan.v[i]
        viol[:, i] = np.any((u > 0.3) | (u < -0.3), axis=1)
        x = x @ A.T + u @ B.T + C + rng.normal(size=x.shape) * np.sqrt(4 * W)
        xs.append(x)
    return plan, viol, np.array(xs)


def test_when_sampling_the_closed_loop_expect_chance_constraints_hold():
    p_u = 0.9
    runs = 4000
    plan, viol, xs = _mc_violation_rate(p_u, runs)
    active = np.max(np.abs(plan.u) + plan.tightening, axis=1) > 0.3 - 1e-6
    assert active.sum() >= 3, "the tightened bounds must be active for this test to mean anything"
    rate = viol.mean(axis=0)
    # Boole splits 1 − p_u over the 4 half-spaces, so each step may violate at most 1 − p_u; 4σ of the
    # binomial Monte Carlo error on top
    assert np.all(rate <= (1 - p_u) + 4 * np.sqrt(p_u * (1 - p_u) / runs)), rate
    # the planner's Σ_i is the state covariance of this closed loop (eq. 3.10b exact for linear dynamics)
    for i in (3, 7, 10):
        S = plan.cov[i]
        # 4 standard errors of a sample covariance entry: sqrt((S_ii S_jj + S_ij²) / n)
        se = np.sqrt((np.outer(np.diag(S), np.diag(S)) + S ** 2) / runs)
        assert np.all(np.abs(np.cov(xs[i].T) - S) <= 4 * se), (i, np.cov(xs[i].T), S)


def test_when_p_u_is_lower_expect_more_violations_but_within_its_bound():
    strict = _mc_violation_rate(0.98, runs=3000)[1].mean()
    loose_plan, loose_viol, _ = _mc_violation_rate(0.6, runs=3000)
    loose = loose_viol.mean(axis=0)
    assert loose.max() <= 0.4 + 4 * np.sqrt(0.24 / 3000)
    assert loose.mean() > 3 * strict  # the bound binds: a looser p_u spends its violation budget


# ---- failures, fallbacks, safe stop -------------------------------------------------------------------------
def _linear_mpc(**kw):
    dyn = linear_gaussian_dynamics(A, B, C, W)
    return ChanceConstrainedMPC(dyn, MPCParams(horizon=6, max_failures=3, feedback_gain=[[-0.2, 0], [0, -0.2]],
                                               u_lower=[-1.0, -1.0], u_upper=[1.0, 1.0], max_iter=5, **kw))


def test_when_bounds_become_infeasible_expect_fallback_then_safe_stop():
    mpc = _linear_mpc()
    goal = np.array([0.5, 0.5])
    x = np.array([0.0, 0.0])
    u0, plan0 = mpc.control(x, goal)
    assert plan0.ok
    mpc.set_control_bounds([0.2, 0.2], [-0.2, -0.2])  # lower above upper: nothing is feasible
    statuses, commands = [], []
    for k in range(5):
        x = A @ x + B @ commands[-1] + C if commands else A @ x + B @ u0 + C
        u, plan = mpc.control(x, goal)
        statuses.append(plan.status)
        commands.append(u)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 0.2 + 1e-12)
    assert statuses[:2] == [PlanStatus.FALLBACK, PlanStatus.FALLBACK]
    assert statuses[2:] == [PlanStatus.SAFE_STOP] * 3
    # the first fallback applies the previous plan's next feedforward through the feedback law, clipped
    expected = np.clip(mpc.K @ (A @ np.zeros(2) + B @ u0 + C - goal) + plan0.v[1], -0.2, 0.2)
    np.testing.assert_allclose(commands[0], expected, atol=1e-12)
    np.testing.assert_array_equal(commands[2:], np.zeros((3, 2)))
    assert mpc.stats.reasons == {"infeasible_bounds": 5}


def test_when_model_returns_non_finite_values_expect_fallback_then_safe_stop():
    import casadi as ca

    base = linear_gaussian_dynamics(A, B, C, W)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    bad = ca.if_else(x[0] > 1.0, np.nan, 0.0)  # the model breaks beyond x_0 = 1
    from tactrl.planning import LatentDynamics

    dyn = LatentDynamics(2, 2, mean=ca.Function("m", [x, u], [base.mean(x, u) + bad]),
                         var=ca.Function("v", [x, u], [base.var(x, u) + bad]),
                         jac=ca.Function("j", [x, u], [base.jac(x, u) + bad]))
    mpc = ChanceConstrainedMPC(dyn, MPCParams(horizon=6, max_failures=2, u_lower=[-1, -1], u_upper=[1, 1],
                                              max_iter=5))
    goal = np.array([0.5, 0.0])
    u, plan = mpc.control(np.array([0.0, 0.0]), goal)
    assert plan.ok
    u, plan = mpc.control(np.array([1.5, 0.0]), goal)  # the state jumped into the broken region
    assert plan.status == PlanStatus.FALLBACK and np.all(np.isfinite(u))
    u, plan = mpc.control(np.array([1.5, 0.0]), goal)
    assert plan.status == PlanStatus.SAFE_STOP
    np.testing.assert_array_equal(u, np.zeros(2))


def test_when_first_solve_fails_expect_safe_stop_at_once():
    mpc = _linear_mpc()
    mpc.set_control_bounds([0.5, 0.5], [-0.5, -0.5])
    u, plan = mpc.control(np.zeros(2), np.ones(2))
    assert plan.status == PlanStatus.SAFE_STOP and plan.reason == "infeasible_bounds"
    np.testing.assert_array_equal(u, np.zeros(2))


def test_when_state_is_not_finite_expect_zero_command():
    mpc = _linear_mpc()
    mpc.control(np.zeros(2), np.ones(2))
    u, plan = mpc.control(np.array([np.nan, 0.0]), np.ones(2))
    assert plan.reason == "non_finite_state" and not plan.ok
    assert np.all(np.isfinite(u))
    np.testing.assert_array_equal(u, np.zeros(2))


def test_when_goal_is_not_finite_expect_config_error():
    mpc = _linear_mpc()
    with pytest.raises(PlannerConfigError) as err:
        mpc.control(np.zeros(2), np.array([np.inf, 0.0]))
    assert err.value.key == "goal"


def test_commands_are_always_finite_and_inside_the_box(rng):
    mpc = _linear_mpc()
    for _ in range(30):
        x = rng.normal(scale=5, size=2)
        goal = rng.normal(scale=5, size=2)
        u, plan = mpc.control(x, goal)
        assert np.all(np.isfinite(u)) and np.all(u >= mpc.u_lower) and np.all(u <= mpc.u_upper)


def test_receding_plan_mode_follows_the_plan_then_replans():
    mpc = _linear_mpc(receding="plan")
    goal = np.array([0.5, -0.5])
    x = np.zeros(2)
    statuses = []
    for k in range(13):
        u, plan = mpc.control(x, goal)
        statuses.append(plan.status)
        if plan.status == PlanStatus.FOLLOWING:  # u_k = K(x_k − x_r) + v_k along the stored plan
            np.testing.assert_allclose(u, np.clip(mpc.K @ (x - goal) + mpc.last_plan.v[k % 6], -1, 1), atol=1e-12)
        x = A @ x + B @ u + C
    solved = [s != PlanStatus.FOLLOWING for s in statuses]
    assert solved == [k % 6 == 0 for k in range(13)]


# ---- settings --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, key", [
    ({"horizon": 0}, "planner.horizon"),
    ({"p_u": 1.2}, "planner.p_u"),
    ({"mode": "slow"}, "planner.mode"),
    ({"state_weight": [-1.0]}, "planner.state_weight"),
    ({"u_lower": [0.1, 0.1]}, "planner.u_lower"),
    ({"solver": "snopt"}, "planner.solver"),
    ({"mode": "exact", "solver": "rti"}, "planner.solver"),
    ({"goal_var_ratio": 0.0}, "planner.goal_var_ratio"),
])
def test_when_setting_is_bad_expect_error_naming_the_key(kw, key):
    with pytest.raises(PlannerConfigError) as err:
        MPCParams(**kw)
    assert err.value.key == key and key in str(err.value)


def test_when_setting_disagrees_with_the_model_expect_error_naming_the_key():
    dyn = linear_gaussian_dynamics(A, B)
    with pytest.raises(PlannerConfigError) as err:
        ChanceConstrainedMPC(dyn, {"feedback_gain": [[1.0, 0.0, 0.0]]})
    assert err.value.key == "planner.feedback_gain"
    with pytest.raises(PlannerConfigError) as err:
        ChanceConstrainedMPC(dyn, {"state_weight": [1.0, 2.0, 3.0]})
    assert err.value.key == "planner.state_weight"
    with pytest.raises(PlannerConfigError) as err:
        MPCParams.from_mapping({"horizn": 3})
    assert err.value.key == "planner.horizn"


def test_chance_quantile_uses_boole_over_the_box_half_spaces():
    from statistics import NormalDist

    # 2 controls, p_u = 0.95: each of 4 half-spaces gets 1.25 %
    assert quantile(0.95, 2) == pytest.approx(NormalDist().inv_cdf(1 - 0.0125))


# ---- on a GP fitted to a known nonlinear system -------------------------------------------------------
def _closed_loop(mpc, system, x0, goal, steps, seed=0):
    rng = np.random.default_rng(seed)
    x = np.array(x0, dtype=float)
    for _ in range(steps):
        u, plan = mpc.control(x, goal)
        assert np.all(np.isfinite(u)) and np.linalg.norm(u) <= system.max_speed_m_per_s + 1e-12
        x = system.step(x[None], u[None], rng)[0]
    return x


def test_fast_and_exact_reach_the_same_goals(polar_dynamics, polar_system):
    # latent units: d spans 0.12 m over [-1, 1], α 2.1 rad; at the box speed one 0.2 s step moves d by ≤ 0.12 and
    # α by ≤ 0.03, so these pairs (mostly along d) are reachable within the 25 steps
    pairs = [([-0.6, 0.2], [0.5, 0.0]), ([0.5, -0.3], [-0.4, -0.2])]
    K = [[-0.01, 0.0], [0.0, -0.01]]
    finals = {}
    for mode in ("fast", "exact"):
        mpc = ChanceConstrainedMPC(polar_dynamics, {"mode": mode, "horizon": 10, "feedback_gain": K})
        finals[mode] = []
        for x0, goal in pairs:
            mpc.reset()
            finals[mode].append(_closed_loop(mpc, polar_system, x0, goal, steps=25))
    for (x0, goal), xf, xe in zip(pairs, finals["fast"], finals["exact"]):
        # tolerance: the noise floor of the system (0.01 latent units per step) times a few, far below the
        # start-goal distances (>= 0.9)
        assert np.linalg.norm(xf - goal) < 0.08
        assert np.linalg.norm(xe - goal) < 0.08


def test_when_goal_is_outside_the_data_expect_flag_and_log(polar_dynamics, caplog):
    mpc = ChanceConstrainedMPC(polar_dynamics, {"horizon": 5})
    with caplog.at_level(logging.WARNING, logger="tactrl.planning"):
        _, inside = mpc.control(np.zeros(2), np.array([0.3, 0.2]))
        _, outside = mpc.control(np.zeros(2), np.array([6.0, -6.0]))
    assert not inside.goal_uncertain
    assert outside.goal_uncertain and np.all(outside.goal_var > 0.5 * polar_dynamics.prior_var)
    assert any("outside the latent region" in r.message for r in caplog.records)
