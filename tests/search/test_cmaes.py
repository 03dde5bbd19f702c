"""The CMA-ES baseline behind MORE's interface: convergence, full initial covariance, batches of any
size, exact resume, its own RNG, bad input."""

import pickle

import numpy as np
import pytest

from tactrl.search import CMAES, SearchError

from .test_more import _ellipsoid


def test_converges_on_a_convex_quadratic_in_15d():
    reward, opt = _ellipsoid(15, cond=100.0)
    mean0 = opt + 3.0
    search = CMAES(mean0, 1.0, seed=0)
    while search.n_told < 3500:
        x = search.ask()
        search.tell(x, reward(x))
    # pycma reaches 1e-13–1e-14 relative by 3500 evaluations here (measured, 3 seeds); 1e-9 fails a
    # wrapper that hands pycma the wrong sign, the wrong coordinates or stale generations
    assert -reward(search.mean[None])[0] / -reward(mean0[None])[0] < 1e-9


def test_full_initial_covariance_is_the_sampling_distribution():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 4))
    cov = a @ a.T + 0.1 * np.eye(4)
    search = CMAES(np.arange(4.0), cov, seed=1)
    np.testing.assert_allclose(search.cov, cov, rtol=1e-3)  # pycma perturbs its initial C by ~1e-4
    x = search.ask(20000)
    # 20000 samples: the sample covariance is within ~3 * sqrt(2 / 20000) = 3 % of Σ entrywise scale
    np.testing.assert_allclose(np.cov(x.T), cov, atol=0.03 * np.abs(cov).max())
    np.testing.assert_allclose(x.mean(axis=0), np.arange(4.0), atol=0.03 * np.sqrt(cov.max()))


def test_batches_of_any_size_update_once_per_generation():
    reward, _ = _ellipsoid(6)
    search = CMAES(np.zeros(6), 1.0, seed=2)
    lam = search.popsize
    assert lam == 4 + int(3 * np.log(6))
    x = search.ask(5)
    assert search.tell(x, reward(x)) is None
    x = search.ask(2 * lam)
    rec = search.tell(x, reward(x))
    assert search.n_updates == 2 and rec["evaluations"] == 2 * lam and search.samples_until_update() == lam - 5
    assert rec["kl"] > 0 and np.isfinite(rec["entropy_change"])


def test_state_dict_resume_gives_the_same_samples_and_ignores_the_global_rng():
    reward, _ = _ellipsoid(5)

    def run(cut):
        search, seen = CMAES(np.zeros(5), 0.5, seed=3), []
        for i in range(25):
            if i == cut:
                blob = pickle.dumps(search.state_dict())
                search = CMAES(np.zeros(5), 0.5, seed=3)
                search.load_state_dict(pickle.loads(blob))
            np.random.seed(i)  # pycma must not draw from numpy's global RNG
            x = search.ask(3)
            seen.append(x)
            search.tell(x, reward(x))
        return np.concatenate(seen), search

    a, sa = run(None)
    b, sb = run(11)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sa.mean, sb.mean)
    np.testing.assert_array_equal(sa.cov, sb.cov)


def test_when_resumed_with_another_config_expect_error_naming_the_key():
    state = CMAES(np.zeros(3), 1.0, seed=0).state_dict()
    with pytest.raises(SearchError, match=r"config\.popsize"):
        CMAES(np.zeros(3), 1.0, seed=0, popsize=12).load_state_dict(state)
    from tactrl.search import MORE

    with pytest.raises(SearchError, match=r"algorithm: expected a MORE checkpoint, got 'CMAES'"):
        MORE(np.zeros(3), np.eye(3), seed=0).load_state_dict(state)


def test_when_input_is_bad_expect_errors_naming_it():
    with pytest.raises(SearchError, match=r"cov_or_sigma: expected > 0"):
        CMAES(np.zeros(3), -1.0)
    with pytest.raises(SearchError, match=r"cov: not positive definite"):
        CMAES(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(SearchError, match=r"popsize: expected an integer >= 2"):
        CMAES(np.zeros(2), 1.0, popsize=1)
    search = CMAES(np.zeros(2), 1.0, seed=0)
    with pytest.raises(SearchError, match=r"rewards index 1: reward is not finite"):
        search.tell(search.ask(2), np.array([0.0, np.nan]))
