"""D_markers of eq. 2.20 (tactrl.sensors.binder_displacement_mm) against hand computations."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tactrl.sensors import binder_displacement_mm


def square_path(side_m: float, n_per_side: int = 5) -> np.ndarray:
    """One marker going once round a square in the y–z plane ``[4 n + 1, 2]`` (m)."""
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float) * side_m
    pts = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):
        for k in range(1, n_per_side + 1):
            pts.append(a + (b - a) * k / n_per_side)
    return np.array(pts)


def test_path_length_of_a_closed_square_is_its_perimeter_not_its_net_offset():
    track = square_path(0.01)[:, None, :]  # [T, 1 marker, 2]: 10 mm sides, back where it started
    assert binder_displacement_mm(track) == pytest.approx(40.0, rel=1e-12)


def test_markers_are_summed_and_a_still_marker_adds_nothing():
    t = np.linspace(0, 1, 11)
    moving = np.stack([0.003 * t, 0.004 * t], -1)  # 5 mm in a straight line
    still = np.zeros_like(moving)
    track = np.stack([moving, still, 2 * moving], axis=1)  # [T, 3, 2]
    assert binder_displacement_mm(track) == pytest.approx(5.0 + 0.0 + 10.0, rel=1e-12)


def test_batches_torch_and_rollout_tensordicts_give_the_same_figures():
    rng = np.random.default_rng(0)
    tracks = rng.normal(0, 1e-3, size=(4, 30, 3, 2))
    want = np.array([sum(np.linalg.norm(np.diff(tr[:, k], axis=0), axis=-1).sum() for k in range(3)) * 1e3
                     for tr in tracks])
    np.testing.assert_allclose(binder_displacement_mm(tracks), want, rtol=1e-12)
    got = binder_displacement_mm(torch.as_tensor(tracks))
    assert isinstance(got, torch.Tensor) and got.dtype == torch.float64
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-12)
    # a rollout [B, T-1]: the reset frame at the root's first step, then every "next" frame
    x = torch.as_tensor(tracks, dtype=torch.float32)
    td = TensorDict({"state": {"binder_marker_yz": x[:, :-1]}, "next": {"state": {"binder_marker_yz": x[:, 1:]}}},
                    batch_size=[4, 29])
    np.testing.assert_allclose(binder_displacement_mm(td), binder_displacement_mm(x.double().numpy()), rtol=1e-6)


def test_lost_samples_are_bridged_between_the_valid_ones():
    track = square_path(0.01)[:, None, :].copy()
    full = binder_displacement_mm(track)
    track[7] = np.nan  # a dropout mid-side: the path across it is still a straight line
    assert binder_displacement_mm(track) == pytest.approx(full, rel=1e-12)
    track[:3] = np.nan  # lost at the start: counted from the first valid sample
    assert binder_displacement_mm(track) == pytest.approx(full - 3 * 2.0, rel=1e-12)
    assert binder_displacement_mm(np.full((5, 2, 2), np.nan)) == 0.0


def test_when_markers_have_the_wrong_shape_expect_error_naming_the_shape():
    with pytest.raises(ValueError, match=r"\[\.\.\., T, K, 2\]"):
        binder_displacement_mm(np.zeros((10, 3)))
