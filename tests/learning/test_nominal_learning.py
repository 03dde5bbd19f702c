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
