"""MPCPolicy.observe (the filter advanced while another controller moves the gripper) and ClosedLoopParams."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tactrl.planning import ChanceConstrainedMPC, ClosedLoopParams, MPCPolicy, PlannerConfigError
from tactrl.planning import linear_gaussian_dynamics


class RecordingEncoder:
    """Latent = the first two observation entries; remembers every (observation, prev_action) it was given."""

    def __init__(self) -> None:
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def init_filter(self, batch_shape=()):
        return {"n": 0}

    def filter_step(self, state, observation, prev_action):
        self.calls.append((observation[:2].numpy().copy(), prev_action.numpy().copy()))
        return {"n": state["n"] + 1}, observation[:2].clone(), 0.01 * torch.eye(2)


def _td(t: float, obs: np.ndarray, applied=None, action=None) -> TensorDict:
    d = {"observation": torch.as_tensor(np.r_[obs, np.zeros(258)], dtype=torch.float32),
         "time": {"sim": torch.tensor([t], dtype=torch.float64)}}
    if applied is not None:
        d["safety"] = {"applied_action": torch.as_tensor(applied, dtype=torch.float32)}
    if action is not None:
        d["action"] = torch.as_tensor(action, dtype=torch.float32)
    return TensorDict(d, batch_size=[])


@pytest.fixture
def policy_and_encoder():
    dyn = linear_gaussian_dynamics(np.eye(2), 10 * np.eye(2), noise_var=[1e-4, 1e-4])
    planner = ChanceConstrainedMPC(dyn, {"horizon": 5, "max_speed_m_per_s": 0.05})
    enc = RecordingEncoder()
    return MPCPolicy(planner, enc, goal=[0.1, 0.0], applied_action_key=None), enc


def test_observe_feeds_the_filter_the_command_that_preceded_each_frame(policy_and_encoder):
    policy, enc = policy_and_encoder
    x, S = policy.observe(_td(0.0, [0.3, 0.4], action=[0.01, 0.02]))
    np.testing.assert_allclose(x, [0.3, 0.4], atol=1e-6)
    policy.observe(_td(0.2, [0.5, 0.6], action=[0.0, -0.01]))
    td = policy(_td(0.4, [0.7, 0.8]))  # the planner's step continues the same filter
    prevs = [p for _, p in enc.calls]
    np.testing.assert_allclose(prevs, [[0, 0], [0.01, 0.02], [0.0, -0.01]], atol=1e-7)
    np.testing.assert_allclose(td["plan", "latent"].numpy(), [0.7, 0.8], atol=1e-6)
    # a fresh episode (time 0) resets: the previous action is zero again
    policy.observe(_td(0.0, [0.0, 0.0], action=[0.02, 0.0]))
    np.testing.assert_allclose(enc.calls[-1][1], [0, 0])


def test_observe_uses_the_executed_action_when_the_model_was_trained_on_it():
    dyn = linear_gaussian_dynamics(np.eye(2), 10 * np.eye(2), noise_var=[1e-4, 1e-4])
    enc = RecordingEncoder()
    policy = MPCPolicy(ChanceConstrainedMPC(dyn, {"horizon": 5}), enc, goal=[0.0, 0.0])  # default key: applied
    policy.observe(_td(0.0, [0.1, 0.1], action=[0.03, 0.0]))
    policy.observe(_td(0.2, [0.1, 0.1], applied=[0.025, 0.001], action=[0.0, 0.0]))
    np.testing.assert_allclose(enc.calls[-1][1], [0.025, 0.001], atol=1e-7)


def test_when_observe_gets_a_batch_expect_a_named_error(policy_and_encoder):
    policy, _ = policy_and_encoder
    with pytest.raises(PlannerConfigError, match="tensordict.batch_size"):
        policy.observe(torch.stack([_td(0.0, [0, 0]), _td(0.0, [0, 0])]))


@pytest.mark.parametrize("field, value", [("tolerance", 0.0), ("episodes", 0), ("max_steps", 0),
                                          ("position_gain", 1.5), ("position_speed_m_per_s", -0.01),
                                          ("min_separation_m", float("nan"))])
def test_when_a_loop_setting_is_out_of_range_expect_its_key_named(field, value):
    with pytest.raises(PlannerConfigError, match=f"loop.{field}"):
        ClosedLoopParams(**{field: value})


def test_loop_step_budget():
    p = ClosedLoopParams(max_iterations=4, position_max_steps=10, settle_steps=2)
    assert p.step_cap(25) == 100 and ClosedLoopParams(max_steps=7).step_cap(25) == 7
    assert p.episode_steps_needed(25) == 3 * 12 + 100 + 1
    with pytest.raises(PlannerConfigError, match="loop.toleranse"):
        ClosedLoopParams.from_mapping({"toleranse": 0.1})


class CheckingEncoder(RecordingEncoder):
    """Rejects a non-finite observation as the world models' filter_step does (a ValueError naming it)."""

    def filter_step(self, state, observation, prev_action):
        if not torch.isfinite(observation).all():
            raise ValueError("observation: non-finite observation given to filter_step")
        return super().filter_step(state, observation, prev_action)


def test_when_the_encoder_rejects_a_frame_expect_a_safe_stop_not_a_crash():
    from tactrl.planning import PlanStatus

    dyn = linear_gaussian_dynamics(np.eye(2), 10 * np.eye(2), noise_var=[1e-4, 1e-4])
    enc = CheckingEncoder()
    policy = MPCPolicy(ChanceConstrainedMPC(dyn, {"horizon": 5}), enc, goal=[0.1, 0.0], applied_action_key=None)
    policy(_td(0.0, [0.0, 0.0]))
    bad = _td(0.2, [np.nan, 0.0])
    td = policy(bad)
    assert int(td["plan", "status"]) == PlanStatus.SAFE_STOP
    assert torch.equal(td["action"], torch.zeros(2))
    assert len(enc.calls) == 1  # the rejected frame left the filter state as it was
    td = policy(_td(0.4, [0.05, 0.0]))  # the next good frame plans again
    assert int(td["plan", "status"]) in (PlanStatus.SOLVED, PlanStatus.ITERATION_LIMIT, PlanStatus.FALLBACK)
    assert torch.isfinite(td["action"]).all()
