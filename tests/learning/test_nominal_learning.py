"""A short nominal-learning run on the real page task improves on its first pool (slow)."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.learning import flip_nominal_run

from ..recipes.test_flip_learning_recipes import composed


@pytest.mark.slow
def test_a_short_nominal_learning_run_improves_the_mean_reward_over_its_first_pool(tmp_path):
    """Small page, the default warping start and exploration, MORE on §2.5.2's schedule (a pool of 40, an update
    every 5) for 80 rollouts, episodes cut to 4.5 s (the 4 s flip and its landing).

    The first pool's mean is dominated by the samples that crash the fingertips into the page or the binder
    (penalties of 10-1000 against ~2 for the warping demonstrations; the large-page run of the report: pool
    batches -11 to -67). Measured here: the last 20 rollouts' mean penalty is below a third of the pool's on seeds
    0-2; the bound asks for half, and for the final policy's mean reward to beat the pool's mean too."""
    cfg = composed("flip_nominal", ["page=small", "seed=0", "learning.rollouts=80", "learning.eval_rollouts=3",
                                    "learning.progress=false", "env.world.episode_steps=450"])
    summary = flip_nominal_run(cfg, tmp_path)
    curve = summary["learning_curve"]
    pool = np.mean([c["mean"] for c in curve[:4]])
    last = np.mean([c["mean"] for c in curve[-2:]])
    assert last > 0.5 * pool, (pool, last)  # rewards are negative: half the penalty or less
    assert summary["final"]["reward_mean"] > pool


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
