"""Actions of a non-floating dtype are refused before any physics, naming 'action' and the dtype."""

import numpy as np
import pytest
import torch

from tactrl.envs import CableEnv, CableWorldParams, PageFlipEnv


@pytest.mark.parametrize("dtype", [torch.bool, torch.int64, torch.int32, torch.uint8])
@pytest.mark.parametrize("make", [lambda: CableEnv(world=CableWorldParams(episode_steps=5)), lambda: PageFlipEnv()],
                         ids=["cable", "page_flip"])
def test_when_action_is_not_floating_point_expect_value_error_naming_action_and_dtype(make, dtype):
    env = make()
    try:
        td = env.reset()
        td.set("action", torch.ones(env.action_spec.shape, dtype=dtype))
        with pytest.raises(ValueError, match=rf"'action'.*{str(dtype).removeprefix('torch.')}"):
            env.step(td)
        td.set("action", env.action_spec.zero().to(torch.float32))  # a float action still steps
        env.step(td)
    finally:
        env.close()


@pytest.mark.parametrize("dtype", [torch.bfloat16, torch.float16, torch.float64])
@pytest.mark.parametrize("make", [lambda: CableEnv(world=CableWorldParams(episode_steps=5)), lambda: PageFlipEnv()],
                         ids=["cable", "page_flip"])
def test_when_action_is_a_narrow_or_wide_float_expect_it_stepped(make, dtype):
    env = make()
    try:
        td = env.reset()
        td.set("action", env.action_spec.zero().to(dtype))
        assert torch.isfinite(env.step(td)["next", "reward"]).all()
    finally:
        env.close()


@pytest.mark.parametrize("dtype", [torch.bool, torch.int64, torch.int32])
def test_when_page_targets_are_not_floating_point_expect_value_error_naming_targets_and_dtype(dtype):
    env = PageFlipEnv()
    try:
        with pytest.raises(ValueError, match=rf"'targets'.*{str(dtype).removeprefix('torch.')}"):
            env.rollout_targets(torch.zeros(3, 3, dtype=dtype))
        with pytest.raises(ValueError, match=r"'targets'.*int64"):
            env.rollout_targets(np.zeros((3, 3), dtype=np.int64))
    finally:
        env.close()
