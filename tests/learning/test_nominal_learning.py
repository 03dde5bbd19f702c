"""A short nominal-learning run on the real page task improves on its first pool (slow)."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.learning import flip_nominal_run

from ..recipes.test_flip_learning_recipes import composed


@pytest.mark.slow
def test_a_short_nominal_learning_run_improves_the_mean_reward_over_its_first_pool(tmp_path):
    """Small page, the default warping start and exploration, MORE on §2.5.2's schedule (a pool of 40, an update
    every 5) for 120 rollouts (16 updates), episodes cut to 4.5 s (the 4 s flip and its landing).

    The reward is heavy-tailed: about a fifth of the pool's samples crash the fingertips into the page or the binder
    (penalties of 10-1000 against ~1-3 for the rest), so the mean of 20-40 rollouts swings with one crash (measured,
    seed 0: the last-20 mean is -6.2 at 80 rollouts, -33 at 100, -3.2 at 120 against the pool's -8.7). What learning
    does robustly in this budget is remove the crashes: measured on seeds 0 / 1, the share of rollouts below -10
    falls from 0.22 / 0.225 in the pool to 0.08 / 0.05 in the last 40; the bound asks for half. The mean reward of
    the final policy (15 -> 3 rollouts of the search mean) is -0.69 / -2.0 against pool means of -8.7 / -12.2; the
    bound asks for half the pool's penalty. (The median rollout improves by 38 % on seed 0 but only 5 % on seed 1,
    so it is not asserted; the small page's warping start is already mild, -0.75.)"""
    import torch

    cfg = composed("flip_nominal", ["page=small", "seed=0", "learning.rollouts=120", "learning.eval_rollouts=3",
                                    "learning.progress=false", "env.world.episode_steps=450"])
    summary = flip_nominal_run(cfg, tmp_path)
    rewards = np.asarray(torch.load(tmp_path / "checkpoints" / "search.pt", weights_only=False)["history"]["rewards"])
    assert rewards.shape == (120,)
    pool, last = rewards[:40], rewards[-40:]
    crashes = (pool < -10).mean(), (last < -10).mean()
    assert crashes[1] <= 0.5 * crashes[0], crashes
    assert summary["final"]["reward_mean"] > 0.5 * pool.mean(), (summary["final"]["reward_mean"], pool.mean())


@pytest.mark.slow
def test_rollouts_in_worker_processes_score_like_rollouts_in_this_process():
    """learning.workers=2 plays the same trajectories with the same reset seeds in a PageFlipRolloutPool: the
    rewards and the accumulated normalisation moments are the same, bit for bit."""
    from tactrl.envs import PageFlipEnv, PageFlipRolloutPool
    from tactrl.learning import NominalEvaluator
    from tactrl.learning._common import exploration_cov
    from tactrl.learning._nominal import demo_dmp
    from tactrl.rewards import NominalRewardWeights

    cfg = composed("flip_nominal", ["env.world.episode_steps=40"])
    env = PageFlipEnv(page="large", seed=0, world={"episode_steps": 40})
    dmp, _ = demo_dmp(cfg, env)
    rng = np.random.default_rng(0)
    samples = rng.multivariate_normal(dmp.theta, exploration_cov(dmp, 40, 0.01, [0.01] * 3), size=3)
    w = NominalRewardWeights(alpha=3.0, sigma=4.0, lam=0.01)
    serial = NominalEvaluator(env, dmp, 40, w, seed=5)
    r1, *_ = serial(samples, 0)
    with PageFlipRolloutPool({"page": "large", "seed": 0, "world": {"episode_steps": 40}}, workers=2) as pool:
        parallel = NominalEvaluator(env, dmp, 40, w, seed=5, pool=pool)
        r2, *_ = parallel(samples, 0)
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(serial.moments.outer, parallel.moments.outer)
    env.close()
