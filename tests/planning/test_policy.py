"""MPCPolicy in a TorchRL Collector, on a known latent system seen through a linear 'sensor'.

The fixture encoder inverts a known linear observation map o = C x + noise (least squares, with its
covariance): it stands in for the world model's filter (CONTRACTS.md init_filter/filter_step) so the loop
can be checked against the true latent.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from tactrl.planning import ChanceConstrainedMPC, MPCPolicy, PlannerConfigError, PlanStatus

OBS_DIM = 260


class LinearEncoder:
    """q(x | o) for o = C x + N(0, σ² I): mean C⁺ o, covariance σ² (CᵀC)⁻¹."""

    def __init__(self, C: np.ndarray, noise_std: float) -> None:
        self.C = torch.as_tensor(C, dtype=torch.float32)
        self.pinv = torch.linalg.pinv(self.C)
        self.cov = noise_std ** 2 * torch.linalg.inv(self.C.T @ self.C)
        self.steps = 0

    def init_filter(self, batch_shape=()):
        return {"steps": 0}

    def filter_step(self, state, observation, prev_action):
        assert observation.shape[-1] == OBS_DIM and prev_action.shape[-1] == 2
        self.steps += 1
        return {"steps": state["steps"] + 1}, observation @ self.pinv.T, self.cov.clone()


class LatentObservationEnv(EnvBase):
    """The polar latent system observed through o = C x + noise; actions are planar velocities (m/s)."""

    def __init__(self, system, C, noise_std, x0, seed=0):
        super().__init__(batch_size=torch.Size([]))
        self.system, self.C, self.noise_std = system, np.asarray(C), noise_std
        self.x0 = np.asarray(x0, dtype=np.float64)
        self.rng = np.random.default_rng(seed)
        v = system.max_speed_m_per_s
        self.observation_spec = Composite(
            observation=Unbounded(shape=(OBS_DIM,), dtype=torch.float32),
            latent=Unbounded(shape=(2,), dtype=torch.float64),
            safety=Composite(applied_action=Bounded(low=-v, high=v, shape=(2,), dtype=torch.float32)),
            time=Composite(sim=Unbounded(shape=(1,), dtype=torch.float64)))
        self.action_spec = Bounded(low=-v, high=v, shape=(2,), dtype=torch.float32)
        self.reward_spec = Unbounded(shape=(1,), dtype=torch.float32)
        self.full_done_spec = Composite(done=Binary(n=1, shape=(1,), dtype=torch.bool),
                                        terminated=Binary(n=1, shape=(1,), dtype=torch.bool),
                                        truncated=Binary(n=1, shape=(1,), dtype=torch.bool))

    def _obs(self, applied):
        o = self.C @ self.x + self.rng.normal(scale=self.noise_std, size=OBS_DIM)
        return TensorDict({"observation": torch.as_tensor(o, dtype=torch.float32),
                           "latent": torch.as_tensor(self.x),
                           "safety": {"applied_action": torch.as_tensor(applied, dtype=torch.float32)},
                           "time": {"sim": torch.tensor([self.t], dtype=torch.float64)},
                           "done": torch.zeros(1, dtype=torch.bool), "terminated": torch.zeros(1, dtype=torch.bool),
                           "truncated": torch.zeros(1, dtype=torch.bool)}, [])

    def _reset(self, tensordict=None, **kwargs):
        self.x, self.t = self.x0.copy(), 0.0
        return self._obs(np.zeros(2))

    def _step(self, tensordict):
        u = tensordict["action"].double().numpy()
        assert np.all(np.isfinite(u)) and np.linalg.norm(u) <= self.system.max_speed_m_per_s + 1e-6
        self.x = self.system.step(self.x[None], u[None], self.rng)[0]
        self.t += self.system.step_s
        td = self._obs(u)
        td["reward"] = torch.zeros(1)
        return td

    def _set_seed(self, seed):
        self.rng = np.random.default_rng(seed)


@pytest.fixture
def sensor():
    rng = np.random.default_rng(3)
    return rng.normal(size=(OBS_DIM, 2)), 0.05


def test_policy_runs_in_a_collector_and_reaches_the_goal(polar_dynamics, polar_system, sensor):
    C, noise = sensor
    env = LatentObservationEnv(polar_system, C, noise, x0=[-0.5, 0.1])
    goal = np.array([0.4, 0.0])
    planner = ChanceConstrainedMPC(polar_dynamics, {"horizon": 10, "feedback_gain": [[-0.01, 0], [0, -0.01]],
                                                    "max_speed_m_per_s": polar_system.max_speed_m_per_s})
    encoder = LinearEncoder(C, noise)
    policy = MPCPolicy(planner, encoder, goal=goal)
    collector = Collector(env, policy, frames_per_batch=20, total_frames=20, auto_register_policy_transforms=False)
    batch = next(iter(collector))
    collector.shutdown()
    N = planner.N
    assert batch["action"].shape == (20, 2) and batch["action"].dtype == torch.float32
    assert batch["plan", "mean"].shape == (20, N + 1, 2)
    assert batch["plan", "cov"].shape == (20, N + 1, 2, 2)
    assert batch["plan", "status"].shape == (20, 1) and batch["plan", "solve_ms"].shape == (20, 1)
    statuses = set(batch["plan", "status"].reshape(-1).tolist())
    assert statuses <= {PlanStatus.SOLVED, PlanStatus.ITERATION_LIMIT}
    # the plan starts at the filtered latent, which tracks the true latent to the sensor's resolution
    np.testing.assert_allclose(batch["plan", "mean"][:, 0].numpy(), batch["plan", "latent"].numpy(), atol=1e-6)
    err = (batch["plan", "latent"].double() - batch["latent"]).norm(dim=-1)
    assert float(err.max()) < 0.05  # σ sqrt(tr (CᵀC)⁻¹) ≈ 0.05 / sqrt(260) per dim: far below 0.05
    final = batch["next", "latent"][-1].numpy()
    assert np.linalg.norm(final - goal) < 0.1  # 0.9 latent units travelled; noise 0.01 per step
    assert encoder.steps >= 20  # one filter step per control step (the Collector may probe the policy once first)
    assert not bool(batch["plan", "goal_uncertain"].any())


def test_policy_handles_batched_tensordicts_and_episode_starts(polar_dynamics, sensor):
    C, noise = sensor
    planner = ChanceConstrainedMPC(polar_dynamics, {"horizon": 6})
    policy = MPCPolicy(planner, LinearEncoder(C, noise), goal=[0.2, 0.1])
    x = np.array([[0.0, 0.0], [0.5, -0.2]])
    obs = torch.as_tensor(x @ C.T, dtype=torch.float32)
    td = TensorDict({"observation": obs, "time": {"sim": torch.zeros(2, 1, dtype=torch.float64)}}, [2])
    out = policy(td)
    assert out["action"].shape == (2, 2) and out["plan", "mean"].shape == (2, 7, 2)
    assert len(policy._planners) == 2 and policy._planners[1] is not policy._planners[0]
    np.testing.assert_allclose(out["plan", "latent"].numpy(), x, atol=1e-4)
    # a second call continues the episode (warm start): the stored plans are one step old
    td2 = TensorDict({"observation": obs, "time": {"sim": torch.full((2, 1), 0.2, dtype=torch.float64)}}, [2])
    policy(td2)
    assert all(p.last_plan is not None for p in policy._planners)


def test_when_goal_is_outside_the_data_expect_flag_in_the_tensordict(polar_dynamics, sensor):
    C, noise = sensor
    policy = MPCPolicy(ChanceConstrainedMPC(polar_dynamics, {"horizon": 5}), LinearEncoder(C, noise),
                       goal=[8.0, 8.0])
    td = TensorDict({"observation": torch.zeros(OBS_DIM)}, [])
    out = policy(td)
    assert bool(out["plan", "goal_uncertain"]) and out["plan", "goal_uncertain"].shape == (1,)


def test_when_encoder_lacks_the_filter_contract_expect_error_naming_it(polar_dynamics):
    with pytest.raises(PlannerConfigError) as err:
        MPCPolicy(ChanceConstrainedMPC(polar_dynamics, {"horizon": 5}), object(), goal=[0.0, 0.0])
    assert err.value.key == "encoder.init_filter"


def test_when_no_goal_is_set_expect_error(polar_dynamics, sensor):
    C, noise = sensor
    policy = MPCPolicy(ChanceConstrainedMPC(polar_dynamics, {"horizon": 5}), LinearEncoder(C, noise))
    with pytest.raises(PlannerConfigError) as err:
        policy(TensorDict({"observation": torch.zeros(OBS_DIM)}, []))
    assert err.value.key == "goal"
