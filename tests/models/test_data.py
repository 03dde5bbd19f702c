"""Frames from transition rows, split by episode, §3.4.2 augmentation, windows, bad input."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from tactrl.models import EpisodeFrames, ModelError, estimate_noise_std, synthetic_transitions
from tactrl.models._data import TRAJ_KEY


def _rows(lengths=(4, 3), obs_dim=3) -> TensorDict:
    """Integrator rows: o_{t+1} = o_t + [u_t, 0] (obs_dim 3, action 2), one traj id per episode."""
    parts = []
    for ep, n in enumerate(lengths):
        u = torch.arange(1, 2 * n + 1, dtype=torch.float32).reshape(n, 2) * (ep + 1)
        o = torch.zeros(n + 1, obs_dim)
        o[0] = ep
        for t in range(n):
            o[t + 1] = o[t]
            o[t + 1, :2] += u[t]
        parts.append(TensorDict({"observation": o[:-1], "action": u, "next": {"observation": o[1:]},
                                 "collector": {"traj_ids": torch.full((n,), 10 + ep)}}, batch_size=[n]))
    return torch.cat(parts)


def test_transitions_become_frames_with_the_action_applied_before_each_frame():
    rows = _rows()
    fr = EpisodeFrames.from_transitions(rows)
    assert fr.num_episodes == 2 and fr.lengths.tolist() == [5, 4] and len(fr) == 9
    ep = fr.episode(0)
    obs, act = ep["observation"], ep["action"]
    assert torch.equal(obs[0], rows["observation"][0]) and torch.equal(obs[1:], rows["next", "observation"][:4])
    assert torch.equal(act[0], torch.zeros(2)) and torch.equal(act[1:], rows["action"][:4])
    # action[k] moved o_{k-1} to o_k
    assert torch.allclose(obs[1:, :2] - obs[:-1, :2], act[1:])
    assert fr.episode(1)["frame", "episode"].unique().tolist() == [11]


def test_reversal_keeps_observations_and_actions_paired():
    # for a velocity integrator the reversed episode must obey the same law: o'_k - o'_{k-1} = action'[k]
    fr = EpisodeFrames.from_transitions(_rows((6, 5)))
    rev = fr.reversed()
    for i in range(rev.num_episodes):
        ep, orig = rev.episode(i), fr.episode(i)
        assert torch.equal(ep["observation"], orig["observation"].flip(0))
        assert torch.equal(ep["action"][0], torch.zeros(2))
        assert torch.allclose(ep["observation"][1:, :2] - ep["observation"][:-1, :2], ep["action"][1:])
    twice = rev.reversed()
    assert torch.equal(twice.frames["observation"], fr.frames["observation"])
    assert torch.equal(twice.frames["action"], fr.frames["action"])


def test_augmentation_adds_reversed_and_noisy_copies_with_fresh_trajectory_ids():
    fr = EpisodeFrames.from_transitions(_rows((6, 5)))
    aug = fr.augmented(True, torch.full((3,), 0.1), seed=0)
    assert aug.num_episodes == 6 and len(aug) == 3 * len(fr)
    assert aug.frames[TRAJ_KEY].unique().tolist() == list(range(6))
    noisy = aug.episode(4)["observation"] - fr.episode(0)["observation"]
    assert 0.03 < float(noisy.std()) < 0.3
    assert torch.equal(aug.episode(4)["action"], fr.episode(0)["action"])  # noise on observations only


def test_split_is_by_episode_and_reproducible():
    fr = EpisodeFrames.from_transitions(synthetic_transitions(10, 12, obs_dim=8))
    train, val = fr.split(0.3, seed=4)
    train2, val2 = fr.split(0.3, seed=4)
    ids = lambda d: set(d.frames["frame", "episode"].tolist())  # noqa: E731
    assert ids(train).isdisjoint(ids(val)) and len(ids(train)) + len(ids(val)) == 10 and len(ids(val)) == 3
    assert ids(val) == ids(val2)


def test_sequence_buffer_windows_stay_inside_one_episode():
    fr = EpisodeFrames.from_transitions(synthetic_transitions(4, 30, obs_dim=8))
    buf = fr.sequence_buffer(window=10, batch_sequences=6)
    batch = buf.sample().reshape(6, 10)
    traj = batch[TRAJ_KEY]
    assert torch.all(traj == traj[:, :1])
    steps = batch["frame", "step"]
    assert torch.all(steps[:, 1:] - steps[:, :-1] == 1)


def test_noise_estimate_recovers_the_tracking_noise():
    # the synthetic fields are smooth at 5 Hz; second differences see the white noise of std 0.02 mm
    fr = EpisodeFrames.from_transitions(synthetic_transitions(6, 80, obs_dim=40, noise_mm=0.02))
    est = estimate_noise_std(fr)
    assert 0.017 < float(est.median()) < 0.025


@pytest.mark.parametrize("key", ["observation", ("next", "observation"), "action"])
def test_when_data_holds_a_nan_expect_error_naming_episode_and_step(key):
    rows = _rows((4, 3))
    rows.get(key)[5, 1] = float("nan")  # row 5 = episode 11, transition step 1
    with pytest.raises(ModelError) as err:
        EpisodeFrames.from_transitions(rows)
    e = err.value
    assert e.episode == 11 and e.step == (2 if key == ("next", "observation") else 1)
    assert "episode 11" in str(e) and "non-finite" in str(e)


def test_when_observation_size_differs_from_the_model_expect_error_naming_both_sizes():
    with pytest.raises(ModelError, match=r"size 3.*obs_dim=260"):
        EpisodeFrames.from_transitions(_rows(), obs_dim=260)


def test_when_episodes_are_shorter_than_a_window_expect_error_naming_window_and_length():
    fr = EpisodeFrames.from_transitions(_rows((4, 3)))
    with pytest.raises(ModelError, match=r"5 frames \(4 steps\).*window of 50 frames") as err:
        fr.require_window(50)
    assert err.value.key == "data.window"


def test_when_a_key_is_missing_expect_error_naming_it():
    rows = _rows().exclude("action")
    with pytest.raises(ModelError, match="'action'"):
        EpisodeFrames.from_transitions(rows)


def test_executed_action_is_read_from_the_step_that_executed_it():
    rows = _rows((4,))
    applied = rows["action"] * 0.5
    rows.set(("next", "safety", "applied_action"), applied)
    rows.set(("safety", "applied_action"), torch.zeros_like(applied))  # the step before's
    fr = EpisodeFrames.from_transitions(rows, action_key="safety/applied_action")
    assert torch.equal(fr.frames["action"][1:], applied)
