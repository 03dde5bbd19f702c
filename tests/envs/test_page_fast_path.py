"""PageFlipEnv.rollout_targets (the open-loop fast path) against the step-by-step TorchRL path, and the
rollout pool against one serial env."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from tactrl.envs import PageFlipEnv, PageFlipRolloutPool
from tactrl.envs._seeding import RESET_SEED_KEY
from tactrl.primitives import make_demonstrations


class StepTargets(nn.Module):
    """time [*, 1] -> targets[round(time / step_s)] (the policy that plays a known target array step by step)."""

    def __init__(self, targets: np.ndarray, step_s: float) -> None:
        super().__init__()
        self.targets = torch.as_tensor(targets, dtype=torch.float32)
        self.step_s = step_s

    def forward(self, time_s: torch.Tensor) -> torch.Tensor:
        k = torch.round(time_s.reshape(-1) / self.step_s).long().clamp(max=len(self.targets) - 1)
        return self.targets[k].reshape(*time_s.shape[:-1], 3)


def step_policy(targets: np.ndarray, env: PageFlipEnv) -> TensorDictModule:
    return TensorDictModule(StepTargets(targets, env.world.step_s), in_keys=[("time", "sim")], out_keys=["action"])


def demo_targets(env: PageFlipEnv, family: str, steps: int, seed: int = 0) -> np.ndarray:
    demo = make_demonstrations(family, 1, env.geometry, env.arm, seed=seed)[0]
    t = (np.arange(steps) + 1) * env.world.step_s
    return np.stack([np.interp(t, demo.t_s, demo.joints[:, j]) for j in range(3)], axis=-1)


def assert_identical(a: TensorDict, b: TensorDict) -> None:
    keys_a, keys_b = set(a.keys(True, True)), set(b.keys(True, True))
    assert keys_a == keys_b, keys_a ^ keys_b
    assert a.batch_size == b.batch_size
    for key in keys_a:
        x, y = a.get(key), b.get(key)
        assert x.dtype == y.dtype and x.shape == y.shape, key
        # bit for bit (NaNs where the env writes them, at the same places)
        torch.testing.assert_close(x, y, rtol=0, atol=0, equal_nan=True, msg=f"{key} differs")


@pytest.fixture(scope="module")
def aggressive_targets() -> np.ndarray:
    # the aggressive yank (a rate-clipped, binder-dragging start) and the first part of the flip
    return demo_targets(PageFlipEnv(seed=0), "aggressive", 120)


def test_fast_path_equals_the_step_by_step_rollout_bit_for_bit(aggressive_targets):
    slow, fast = PageFlipEnv(seed=11), PageFlipEnv(seed=11)
    with torch.no_grad():
        want = slow.rollout(len(aggressive_targets), step_policy(aggressive_targets, slow), break_when_any_done=True)
    got = fast.rollout_targets(aggressive_targets)
    assert got.batch_size == torch.Size([120])
    assert_identical(got, want)
    # and the next episode too (the env's episode counter moved on alike)
    with torch.no_grad():
        want2 = slow.rollout(30, step_policy(aggressive_targets, slow), break_when_any_done=True)
    assert_identical(fast.rollout_targets(aggressive_targets[:30]), want2)
    assert want2["meta", "episode_seed"][0] != want["meta", "episode_seed"][0]


def test_fast_path_replays_a_seeded_episode_like_a_seeded_reset(aggressive_targets):
    slow, fast = PageFlipEnv(seed=2), PageFlipEnv(seed=2)
    first = slow.reset(TensorDict({RESET_SEED_KEY: torch.tensor([1234])}, []))
    with torch.no_grad():
        want = slow.rollout(40, step_policy(aggressive_targets, slow), auto_reset=False, tensordict=first,
                            break_when_any_done=True)
    got = fast.rollout_targets(torch.as_tensor(aggressive_targets[:40]), reset_seed=1234)
    assert_identical(got, want)
    assert int(got["meta", "episode_seed"][0]) == 1234


def test_fast_path_stops_where_the_episode_is_truncated(aggressive_targets):
    slow, fast = PageFlipEnv(seed=4, world={"episode_steps": 25}), PageFlipEnv(seed=4, world={"episode_steps": 25})
    with torch.no_grad():
        want = slow.rollout(60, step_policy(aggressive_targets, slow), break_when_any_done=True)
    got = fast.rollout_targets(aggressive_targets[:60])
    assert got.batch_size == torch.Size([25]) and got["next", "truncated"][-1].item()
    assert not got["next", "done"][:-1].any()
    assert_identical(got, want)


def test_when_physics_blows_up_mid_rollout_expect_the_same_truncation_on_both_paths(aggressive_targets, caplog):
    def break_at(env: PageFlipEnv, step: int) -> None:
        advance = env._advance

        def advance_then_break(action):
            out = advance(action)
            if env._ep.steps == step:
                env.mj_data.qvel[0] = float("inf")
            return out

        env._advance = advance_then_break

    slow, fast = PageFlipEnv(seed=5), PageFlipEnv(seed=5)
    break_at(slow, 8)
    break_at(fast, 8)
    with torch.no_grad():
        want = slow.rollout(20, step_policy(aggressive_targets, slow), break_when_any_done=True)
    got = fast.rollout_targets(aggressive_targets[:20])
    assert got.batch_size == torch.Size([8]) and got["next", "safety", "unstable"][-1].item()
    assert torch.isnan(got["next", "joints", "pos"][-1]).all()
    assert torch.equal(got["next", "tactile", "pdc"][-1], got["next", "tactile", "pdc"][-2])  # last valid reading
    assert_identical(got, want)


def test_when_a_target_row_is_outside_the_limits_expect_error_naming_row_and_joint_before_physics():
    env = PageFlipEnv(seed=0)
    env.reset()
    t = env.mj_data.time
    targets = np.tile(env.home_joints, (10, 1))
    targets[6, 2] = np.radians(130.0)  # J6 is limited to +-115 deg
    with pytest.raises(ValueError, match="'targets'.*row 6.*J6"):
        env.rollout_targets(targets)
    assert env.mj_data.time == t
    targets[6, 2] = np.nan
    with pytest.raises(ValueError, match="'targets'.*finite.*row 6"):
        env.rollout_targets(targets)
    with pytest.raises(ValueError, match=r"'targets'.*\[T, 3\]"):
        env.rollout_targets(targets[:, :2])
    assert env.mj_data.time == t


def test_pool_gives_what_one_serial_env_gives_whatever_worker_ran_it(aggressive_targets):
    trajectories = [aggressive_targets[:15], aggressive_targets[:12], aggressive_targets[:18]]
    serial = PageFlipEnv(seed=9, page="small")
    want = [serial.rollout_targets(t) for t in trajectories]
    with PageFlipRolloutPool({"_target_": "tactrl.envs.PageFlipEnv", "seed": 9, "page": "small"}, workers=2) as pool:
        got = pool.rollout_targets(trajectories)
        replay = pool.rollout_targets(trajectories[1:2], reset_seeds=[int(want[1]["meta", "episode_seed"][0])])
        with pytest.raises(ValueError, match="trajectory 1: 'targets'"):
            pool.rollout_targets([aggressive_targets[:3], np.full((3, 3), 9.0)])
    for a, b in zip(got, want):
        assert_identical(a, b)
    assert torch.equal(replay[0]["next", "tactile", "electrodes"], want[1]["next", "tactile", "electrodes"])
    with PageFlipRolloutPool({"seed": 9}, workers=0) as local:  # in-process: the same episodes
        assert_identical(local.rollout_targets(trajectories[:1])[0], want[0])


@pytest.mark.slow
def test_page_benchmark_runs_and_prints_json_lines():
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, str(root / "tools" / "bench" / "page_sim.py"), "--episodes", "1",
                           "--repeats", "1", "--parallel", "2", "--skip-collector", "--family", "semi_circular"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    names = {r["measurement"] for r in rows}
    assert {"mujoco_bare_resting", "mujoco_biotac", "env_step", "fast_path", "rollouts_serial",
            "rollouts_parallel"} <= names
    assert all(r["value"] > 0 for r in rows)
