"""The §3.4.3 validation metric against a hand computation."""

from __future__ import annotations

import math

import pytest
import torch

from tactrl.models import ModelError, hold_last_error, open_loop_error, summarize_errors
from tactrl.models._metric import window_errors


def _case():
    # one window of 4 frames; frames convention: actions[:, t] was applied before frame t
    latents = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [0.0, 3.0]]])
    actions = torch.tensor([[[9.0, 9.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]])
    return latents, actions


def test_open_loop_error_equals_a_hand_computation():
    latents, actions = _case()
    # dynamics z' = z + u: rollout from z0 = (0,0): (1,0), (1,1), (1,2)
    # distances to the original (1,0), (1,2), (0,3): 0, 1, sqrt(2); mean over the 3 predicted frames
    err = open_loop_error(latents, actions, lambda x, u: x + u)
    assert err.shape == (1,)
    assert float(err[0]) == pytest.approx((0 + 1 + math.sqrt(2)) / 3)
    # over a window of 3 frames: (0 + 1) / 2
    assert float(open_loop_error(latents, actions, lambda x, u: x + u, window=3)[0]) == pytest.approx(0.5)


def test_hold_last_state_baseline_equals_a_hand_computation():
    latents, _ = _case()
    # |(1,0)| = 1, |(1,2)| = sqrt(5), |(0,3)| = 3
    assert float(hold_last_error(latents)[0]) == pytest.approx((1 + math.sqrt(5) + 3) / 3)
    assert float(hold_last_error(latents, window=2)[0]) == pytest.approx(1.0)


def test_window_errors_share_one_rollout_and_agree_with_the_single_window_forms():
    g = torch.Generator().manual_seed(0)
    latents, actions = torch.randn(5, 12, 2, generator=g), torch.randn(5, 12, 2, generator=g)
    dyn = lambda x, u: 0.9 * x + 0.1 * u  # noqa: E731
    out = window_errors(latents, actions, dyn, [4, 8, 12])
    for w, (e, h) in out.items():
        assert torch.allclose(e, open_loop_error(latents, actions, dyn, window=w))
        assert torch.allclose(h, hold_last_error(latents, window=w))
    summ = summarize_errors(out)
    assert set(summ) == {"4", "8", "12"} and {"median", "mean", "hold_median"} <= set(summ["8"])


def test_when_shapes_disagree_expect_error_naming_them():
    with pytest.raises(ModelError, match="actions"):
        open_loop_error(torch.zeros(2, 5, 2), torch.zeros(2, 4, 2), lambda x, u: x)
    with pytest.raises(ModelError, match="window"):
        hold_last_error(torch.zeros(2, 5, 2), window=9)
