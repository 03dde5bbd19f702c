"""MORE end to end: the bounds hold on every update, convergence on a convex quadratic, progress on
Rosenbrock, the §2.5.2 schedule, exact resume, and bad input."""

import pickle

import numpy as np
import pytest
import torch

from tactrl.search import MORE, SearchError


def _kl(m1, s1, m0, s0):
    """KL(N(m1, s1) ‖ N(m0, s0)) via inverse and slogdet (independent of the room's Cholesky forms)."""
    inv0 = np.linalg.inv(s0)
    d = m0 - m1
    return 0.5 * (np.trace(inv0 @ s1) + d @ inv0 @ d - m1.size + np.linalg.slogdet(s0)[1] - np.linalg.slogdet(s1)[1])


def _entropy(s):
    return 0.5 * (s.shape[0] * np.log(2 * np.pi * np.e) + np.linalg.slogdet(s)[1])


def _ellipsoid(dim, cond=100.0, seed=0):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(dim, dim)))
    h = (q * np.logspace(0, np.log10(cond), dim)) @ q.T
    opt = np.linspace(-1.0, 1.0, dim)
    return (lambda x: -np.einsum("ni,ij,nj->n", x - opt, h, x - opt)), opt


def _rosenbrock(x):
    return -np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def _run(search, reward, evaluations, trace=None):
    while search.n_told < evaluations:
        before = (search.mean, search.cov)
        x = search.ask()
        if search.tell(x, reward(x)) is not None and trace is not None:
            trace.append((before, (search.mean, search.cov), search.last_update))
    return search


@pytest.mark.parametrize("eps,beta", [(0.1, 0.075), (0.5, 0.01), (0.05, 2.0)])
def test_every_update_respects_the_kl_and_entropy_bounds(eps, beta):
    reward, _ = _ellipsoid(8)
    trace = []
    _run(MORE(np.zeros(8), 4.0 * np.eye(8), eps, beta, seed=1), reward, 400, trace)
    assert len(trace) >= 60
    for (m0, s0), (m1, s1), rec in trace:
        kl = _kl(m1, s1, m0, s0)
        loss = _entropy(s0) - _entropy(s1)
        # the dual is accepted at 1e-6 relative; the independent float64 recomputation adds ~1e-10
        assert kl <= eps * (1 + 1e-5), rec
        assert loss <= beta * (1 + 1e-5) + 1e-8, rec
        assert rec["kl"] == pytest.approx(kl, rel=1e-6, abs=1e-9)
        assert rec["entropy_change"] == pytest.approx(-loss, rel=1e-6, abs=1e-9)
        # complementary slackness of the dual's solution: a bound is active or its multiplier is zero
        assert abs(rec["kl"] - eps) <= 1e-3 * eps or rec["eta"] < 1e-8, rec
        assert abs(rec["entropy_change"] + beta) <= 1e-3 * max(beta, 1e-3) or rec["omega"] < 1e-8 * max(1, rec["eta"])
    # the KL bound binds in a share of the updates (else the model's optimum lies inside it, η = 0)
    assert np.mean([abs(rec["kl"] - eps) <= 1e-3 * eps for (_, _, rec) in trace]) > 0.1


def test_converges_on_a_convex_quadratic_in_15d():
    reward, opt = _ellipsoid(15, cond=100.0)
    mean0 = opt + 3.0
    # a pool of 140 >= 136 coefficients of a 15-D quadratic makes the surrogate exact, and ε = 0.3,
    # β = 1 nat let each update move and shrink the distribution far: the mean converges linearly.
    search = MORE(mean0, np.eye(15), 0.3, 1.0, initial_pool=140, pool_size=140, samples_per_update=30,
                  surrogate="full", seed=0)
    _run(search, reward, 1500)
    f0 = -reward(mean0[None])[0]
    f = -reward(search.mean[None])[0]
    # measured 1e-16 relative at 1500 evaluations over 3 seeds; 1e-10 leaves a wide margin yet fails
    # any non-converging search (a fixed distribution stays at ~1, a gradient-only one at ~1e-2)
    assert f / f0 < 1e-10
    assert np.linalg.norm(search.mean - opt) < 1e-4


def test_default_schedule_makes_progress_on_a_convex_quadratic_in_15d():
    reward, opt = _ellipsoid(15, cond=100.0)
    mean0 = opt + 3.0
    search = _run(MORE(mean0, np.eye(15), seed=0), reward, 600)  # the §2.5.2 schedule and bounds
    assert search.n_updates == 1 + (600 - 40) // 5
    f0 = -reward(mean0[None])[0]
    # measured 0.003–0.012 of the start over 5 seeds at 600 evaluations (the pool of 40 does not
    # determine the 136 coefficients, and β = 0.075 nat lets the covariance shrink only slowly);
    # 0.05 leaves a 4x margin and fails a search that does not learn (a fixed distribution stays at 1)
    assert -reward(search.mean[None])[0] / f0 < 0.05


def test_progress_on_rosenbrock_10d():
    search = MORE(np.zeros(10), 0.25 * np.eye(10), 0.1, 0.075, seed=3)  # §2.5.2 bounds and schedule
    first = None
    while search.n_told < 1000:
        x = search.ask()
        cost = -_rosenbrock(x)
        first = cost.mean() if first is None else first  # the initial pool's mean cost (~380)
        search.tell(x, -cost)
    last = -search.pool[1].mean()  # the last 40 rollouts
    # MORE maximises the expected reward, so progress is measured as a learning curve is: the mean
    # cost of the last pool against the first. Measured over 8 seeds at 1000 evaluations: ratio
    # 0.054–0.080 (0.027–0.035 at 1500); 0.15 fails a search that does not learn (a fixed
    # distribution stays at ~1), with a 2x margin for unseen seeds.
    assert last / first < 0.15


def test_schedule_is_40_then_every_5():
    reward, _ = _ellipsoid(4)
    search = MORE(np.zeros(4), np.eye(4), seed=0)
    assert search.samples_until_update() == 40
    assert search.tell(search.ask(39), reward(search.ask(39))) is None
    assert search.samples_until_update() == 1
    rec = search.tell(search.ask(1), np.zeros(1))
    assert rec is not None and rec["update"] == 1 and rec["pool"] == 40
    for k in range(4):
        assert search.tell(search.ask(1), np.zeros(1)) is None
    x = search.ask(1)
    assert search.tell(x, reward(x))["evaluations"] == 45
    assert search.pool[0].shape == (40, 4)
    np.testing.assert_array_equal(search.pool[0][-1], x[0])


def test_state_dict_resume_gives_the_same_samples_as_an_uninterrupted_run():
    reward, _ = _ellipsoid(6)
    full = MORE(np.zeros(6), np.eye(6), seed=7)
    seen_full = []
    for _ in range(30):
        x = full.ask()
        seen_full.append(x)
        full.tell(x, reward(x))
    part = MORE(np.zeros(6), np.eye(6), seed=7)
    seen = []
    for i in range(30):
        if i == 13:
            blob = pickle.dumps(part.state_dict())
            part = MORE(np.zeros(6), np.eye(6), seed=7)
            part.load_state_dict(pickle.loads(blob))
        x = part.ask()
        seen.append(x)
        part.tell(x, reward(x))
    for a, b in zip(seen_full, seen):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(full.mean, part.mean)
    np.testing.assert_array_equal(full.cov, part.cov)
    timeless = lambda h: [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in h]  # noqa: E731
    assert timeless(full.history) == timeless(part.history)


def test_when_resumed_with_another_config_expect_error_naming_the_key():
    search = MORE(np.zeros(3), np.eye(3), seed=0)
    state = search.state_dict()
    with pytest.raises(SearchError, match=r"config\.epsilon.*0\.1.*0\.2"):
        MORE(np.zeros(3), np.eye(3), epsilon=0.2, seed=0).load_state_dict(state)
    with pytest.raises(SearchError, match=r"config\.seed"):
        MORE(np.zeros(3), np.eye(3), seed=1).load_state_dict(state)
    with pytest.raises(SearchError, match=r"config\.dim"):
        MORE(np.zeros(4), np.eye(4), seed=0).load_state_dict(state)
    with pytest.raises(SearchError, match=r"initial_mean"):
        MORE(np.ones(3), np.eye(3), seed=0).load_state_dict(state)


def test_torch_inputs_are_accepted_and_float64_inside():
    search = MORE(torch.zeros(3, dtype=torch.float32), torch.eye(3), seed=0, initial_pool=5, pool_size=5)
    x = search.ask(5)
    assert x.dtype == np.float64 and x.shape == (5, 3)
    rec = search.tell(torch.as_tensor(x), torch.as_tensor(-np.sum(x**2, axis=1)))
    assert rec is not None and search.mean.dtype == np.float64


def test_when_rewards_are_constant_expect_a_skipped_update_and_the_distribution_kept():
    search = MORE(np.zeros(2), np.eye(2), seed=0, initial_pool=5, pool_size=5)
    rec = search.tell(search.ask(5), np.full(5, -2.0))
    assert rec["skipped"] and np.array_equal(search.mean, np.zeros(2)) and np.array_equal(search.cov, np.eye(2))


def test_when_a_reward_is_not_finite_expect_error_naming_the_index_and_no_data_lost():
    search = MORE(np.zeros(2), np.eye(2), seed=0)
    search.tell(search.ask(3), np.ones(3))
    x = search.ask(4)
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(SearchError, match=r"rewards index 2: reward is not finite"):
            search.tell(x, np.array([0.0, 1.0, bad, 2.0]))
    assert search.n_told == 3 and search.pool[0].shape == (3, 2)


def test_when_a_sample_is_not_finite_expect_error_naming_the_index():
    search = MORE(np.zeros(2), np.eye(2), seed=0)
    x = search.ask(4)
    x[3, 1] = np.nan
    with pytest.raises(SearchError, match=r"samples index 3: .*coordinate 1"):
        search.tell(x, np.zeros(4))
    with pytest.raises(SearchError, match=r"samples: expected shape \[n, 2\]"):
        search.tell(np.zeros((4, 3)), np.zeros(4))
    with pytest.raises(SearchError, match=r"rewards: expected shape \[4\]"):
        search.tell(np.zeros((4, 2)), np.zeros(3))


@pytest.mark.parametrize("cov,match", [
    (np.array([[1.0, 0.5], [0.4, 1.0]]), r"cov: not symmetric: cov\[0, 1\]"),
    (np.array([[1.0, 2.0], [2.0, 1.0]]), r"cov: not positive definite: smallest eigenvalue -1"),
    (np.array([[1.0, 0.0], [0.0, 0.0]]), r"cov: not positive definite"),
    (np.eye(3), r"cov: expected shape \[2, 2\] to match mean \[2\], got \[3, 3\]"),
    (np.array([[1.0, np.nan], [np.nan, 1.0]]), r"cov: entry \[0, 1\] is not finite"),
    (np.ones(2), r"cov: expected shape \[2, 2\]"),
])
def test_when_covariance_is_invalid_expect_error_at_construction(cov, match):
    with pytest.raises(SearchError, match=match):
        MORE(np.zeros(2), cov)


def test_when_mean_is_invalid_expect_error_naming_it():
    with pytest.raises(SearchError, match=r"mean: entry 1 is not finite"):
        MORE(np.array([0.0, np.inf]), np.eye(2))
    with pytest.raises(SearchError, match=r"mean: expected a vector"):
        MORE(np.zeros((2, 2)), np.eye(2))


@pytest.mark.parametrize("kwargs,key", [
    (dict(epsilon=0.0), "epsilon"), (dict(epsilon=float("nan")), "epsilon"), (dict(beta=-0.1), "beta"),
    (dict(initial_pool=1), "initial_pool"), (dict(samples_per_update=0), "samples_per_update"),
    (dict(pool_size=10), "pool_size"), (dict(initial_pool=40.0), "initial_pool"),
    (dict(surrogate="cubic"), "surrogate"), (dict(ridge=-1.0), "ridge"),
    (dict(reward_transform="log"), "reward_transform"), (dict(curvature="no"), "curvature"),
    (dict(seed=-1), "seed"), (dict(epsilon="0.1"), "epsilon"),
])
def test_when_a_config_value_is_invalid_expect_error_naming_the_key(kwargs, key):
    with pytest.raises(SearchError, match=rf"^{key}: expected"):
        MORE(np.zeros(2), np.eye(2), **kwargs)


def test_when_seed_is_none_expect_a_fresh_stream_and_a_resume_that_continues_the_checkpoints():
    a, b = MORE(np.zeros(3), np.eye(3)), MORE(np.zeros(3), np.eye(3))
    assert not np.array_equal(a.ask(4), b.ask(4))  # OS entropy: independent streams
    state = a.state_dict()
    resumed = MORE(np.zeros(3), np.eye(3))  # seed=None: takes the checkpoint's RNG state
    resumed.load_state_dict(state)
    np.testing.assert_array_equal(resumed.ask(4), a.ask(4))
    with pytest.raises(SearchError, match=r"config\.seed"):  # a named seed must match
        MORE(np.zeros(3), np.eye(3), seed=0).load_state_dict(state)


@pytest.mark.parametrize("stop", [6, 8, 10])
def test_resume_after_an_update_is_bit_identical_at_thirty_dims(stop):
    # the update's Cholesky factor comes out of QR Fortran-ordered and a checkpoint's copy is C-ordered: numpy's
    # BLAS sums L @ x in a layout-dependent order at this size, which a resume must not see (flip_nominal's 30 weights)
    reward, _ = _ellipsoid(30, seed=3)
    kw = dict(initial_pool=6, samples_per_update=2, pool_size=6, seed=0)
    cov0 = np.diag(np.logspace(-2, 2, 30))
    full = MORE(np.zeros(30), cov0, **kw)
    part = MORE(np.zeros(30), cov0, **kw)
    while full.n_told < 16:
        x = full.ask()
        full.tell(x, reward(x))
        if part.n_told < 16:
            if part.n_told == stop:
                blob = pickle.dumps(part.state_dict())
                part = MORE(np.zeros(30), cov0, **kw)
                part.load_state_dict(pickle.loads(blob))
            y = part.ask()
            np.testing.assert_array_equal(x, y)
            part.tell(y, reward(y))
    np.testing.assert_array_equal(full.mean, part.mean)
    np.testing.assert_array_equal(full.cov, part.cov)
