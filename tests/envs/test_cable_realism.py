"""The cable world is not easier than the real rig (issue 7, part 0): the figures of tactrl/assets/cable/README.md.

The statistics come from tools/cable_realism.py (imported here, so the tool keeps working), computed once
per session on a small grid and short episodes; the README's sizes run in the slow test at the end.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tactrl.envs import CableEnv, CableWorldParams
from tactrl.sensors import GelSightParams

ROOT = Path(__file__).resolve().parents[2]


def _load_tool():
    spec = importlib.util.spec_from_file_location("cable_realism", ROOT / "tools" / "cable_realism.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("cable_realism", module)
    spec.loader.exec_module(module)
    return module


cr = _load_tool()


@pytest.fixture(scope="session")
def world_data():
    """Noise-free: a 5 d x 7 alpha rest grid, 8 + 3 episodes of 60 s; with the default noise: 8 + 3 more (~11 s CPU)."""
    steps = 300
    return {
        "grid": cr.rest_grid(cr.make_env(True, steps, seed=0), 5, 7),
        "train": cr.rollouts(cr.make_env(True, steps, seed=1), 8, steps, policy_seed=1),
        "test": cr.rollouts(cr.make_env(True, steps, seed=2), 3, steps, policy_seed=2),
        "noisy_train": cr.rollouts(cr.make_env(False, steps, seed=3), 8, steps, policy_seed=3),
        "noisy_test": cr.rollouts(cr.make_env(False, steps, seed=4), 3, steps, policy_seed=4),
    }


def test_noise_free_field_is_not_a_linear_image_of_two_numbers(world_data):
    grid, train = world_data["grid"], world_data["train"]
    pca = cr.pca_fractions(np.concatenate([grid["fields"].reshape(-1, 260), train["fields"].reshape(-1, 260)]))
    # the old world: 0.99997 (a linear image of the 2-D gel force); measured here ~0.977
    assert pca[:2].sum() < 0.99, pca[:4]
    assert pca[2] > 5e-3  # a third direction carries real variance, not rounding (old world: 2e-5)


def test_a_linear_two_d_latent_does_not_decode_the_state(world_data):
    """Noise-free, the field's 2-D principal subspace determines (d, alpha) -- a k-NN reads them out of those two
    numbers -- but no linear map does: the same input, a linear and a nonlinear decode."""
    split = cr.decode_split(world_data["train"], world_data["test"])
    r2 = cr.subspace_r2(*split, 2)
    # measured (seeds 1/2): linear d 0.83, alpha -0.26; k-NN on the same two numbers 0.994, 0.98
    assert np.all(r2["knn"] >= 0.95), r2
    assert r2["linear"][0] <= r2["knn"][0] - 0.05 and r2["linear"][1] <= r2["knn"][1] - 0.3, r2


def test_subspace_decodes_on_a_known_linear_case():
    """The tool's linear decode is exact where the target is linear in the leading components (it can fail)."""
    rng = np.random.default_rng(0)
    z = rng.normal(size=(400, 3)) * [3.0, 2.0, 1.0]
    x = z @ rng.normal(size=(3, 20)) + 1e-6 * rng.normal(size=(400, 20))
    y = np.stack([z[:, 0] - 2 * z[:, 1], np.sin(z[:, 2])], 1)
    assert cr.resolvable_components(x[:300], 0.01) == 3
    r2 = cr.subspace_r2(x[:300], y[:300], x[300:], y[300:], 3)
    assert r2["linear"][0] > 0.999999 and r2["linear"][1] < 0.9, r2  # sin(z) is not linear in z
    r2_2, _ = cr.linear_r2_by_components(x[:300], y[:300], x[300:], y[300:], [1, 2, 3])
    assert r2_2[0, 0] < r2_2[1, 0] < r2_2[2, 0], r2_2


def test_linear_decode_of_alpha_is_clearly_worse_than_nonlinear_with_the_default_noise(world_data):
    split = cr.decode_split(world_data["noisy_train"], world_data["noisy_test"])
    ridge = cr.ridge_r2(*split, groups=cr.episode_groups(world_data["noisy_train"]))  # lambda by episode CV
    knn = cr.knn_r2(*split)
    # measured over four seed pairs: ridge leaves 12-21x the unexplained alpha variance of k-NN; 4x is the margin
    assert 1 - ridge[1] >= 4 * (1 - knn[1]), (ridge, knn)


def test_touch_carries_the_state_with_the_default_noise(world_data):
    """k-NN on the noisy 260-D field predicts d, alpha and tension on held-out episodes with R^2 >= 0.9."""
    r2 = cr.knn_r2(*cr.decode_split(world_data["noisy_train"], world_data["noisy_test"], keys=3))
    assert np.all(r2 >= 0.9), f"R^2 (d, alpha, tension) = {r2.tolist()}"  # measured ~0.994, 0.998, 0.994


def test_alpha_is_resolved_at_low_tension(world_data):
    res = cr.alpha_resolution(world_data["grid"])
    assert res["tension_n"][0] < 0.6  # the lowest tensions of the workspace (d = d_min, alpha -> 60 deg)
    # the old world: 0.112 mm per 10 deg for its worst pair (0.175 mean); measured here 0.187 (0.287 mean)
    assert res["worst_mm_per_10deg"] > 0.15, res


def test_field_depends_on_how_the_pose_was_reached():
    env = cr.make_env(True, 450, seed=0)
    visco = cr.history(env)
    # the same pose from below and from above: the gel still creeps, so the fields differ on arrival
    assert visco["pose_gap_mm"] < 1e-3  # (the rig is at the same d to within 1 um)
    assert visco["on_arrival_mm"] > 0.2 and visco["creep_after_stop_mm"] > 0.1, visco  # measured 0.47, 0.24
    assert visco["after_hold_mm"] < 1e-2, visco  # ... and relax to the same field (measured 5e-5)
    elastic = cr.history(cr.make_env(True, 450, seed=0, gelsight={"relaxation_ratio": 0.0}))
    assert visco["on_arrival_mm"] > 4 * elastic["on_arrival_mm"], (visco, elastic)


def test_gel_creeps_under_a_held_load_with_the_standard_linear_solid_time():
    """After a quick pull the rig creeps towards the anchor: delta(t) = delta_inf - A exp(-t / (tau (1 + r1)))."""
    env = CableEnv(world=CableWorldParams(episode_steps=100, **cr.QUIET_WORLD), gelsight=cr.QUIET_GEL, seed=0)
    env.reset()
    alpha = math.radians(10.0)
    env.place_grasp(0.24, alpha, seconds=6.0)
    env.place_grasp(0.30, alpha, seconds=0.1)  # 50 ms pull, 50 ms hold
    t, d = [], []
    for k in range(12):
        env.step(TensorDict({"action": torch.zeros(2)}, batch_size=[]))
        t.append(0.05 + 0.2 * (k + 1))
        d.append(env.cable_state()[0])
    env.place_grasp(0.30, alpha, seconds=8.0)
    d_inf = env.cable_state()[0]
    t, creep = np.array(t), np.array(d) - d_inf  # the gel's deflection still to come (m)
    tau_c = env.gel_params.creep_time_s
    amp = creep[0] / math.exp(-t[0] / tau_c)
    # the cable is 125x softer than the gel, so the load is held to ~0.3 %; the Maxwell arm is updated every
    # 30 ms (tau / 10). Measured: within 0.6 % of the creep amplitude; 2 % is the margin.
    assert amp > 5e-5  # ~0.12 mm of creep still to come after the 2.4 N pull
    np.testing.assert_allclose(creep, amp * np.exp(-t / tau_c), atol=0.02 * amp)


@pytest.mark.slow
def test_realism_figures_at_the_readme_sizes(tmp_path):
    """tools/cable_realism.py as the README ran it (7 x 9 grid, 12 + 4 episodes of 90 s), end to end."""
    res = cr.measure(7, 9, 12, 4, 450, seed=0, mlp=True)
    assert res["pca"][:2].sum() < 0.99
    assert np.all(res["knn_noisy"] >= 0.9)
    assert res["alpha_resolution"]["worst_mm_per_10deg"] > 0.15
    assert np.all(res["decode"]["mlp"] >= 0.95)  # measured 0.994, 0.998 (README)
    assert 3 <= res["decode_resolvable"]["components"] < 40, res["decode_resolvable"]
    assert res["history"]["on_arrival_mm"] > 0.2
    cr.main(["--grid-d", "3", "--grid-alpha", "3", "--episodes", "2", "--test-episodes", "1", "--steps", "60",
             "--no-mlp", "--out", str(tmp_path)])
    assert (tmp_path / "realism_field.png").exists() and (tmp_path / "realism_decode.png").exists()
