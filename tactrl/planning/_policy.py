"""The MPC as a TensorDict policy: filter the latent from touch, plan, act (dissertation §3.4.6).

Per control step and env: the world model's stateful filter (CONTRACTS.md: ``init_filter`` /
``filter_step``) turns the new observation o_t and the action applied before it into the latent q(o_t)
(mean, covariance); the planner (:class:`ChanceConstrainedMPC`) plans from it towards the goal latent;
the policy writes the command and the plan into the TensorDict, so collectors, recorders and plots carry
them. An episode starts (filter and warm start reset) where ``("time","sim")`` reads 0 or ``"is_init"``
is set (TorchRL's ``InitTracker``).

Keys written (unbatched shapes; N = horizon):

=============================  ==================  ==============================================
key                            shape               meaning
=============================  ==================  ==============================================
``"action"``                   [n_u]               the command (m/s), finite, inside the box
``("plan","mean")``            [N+1, n_x]          μ_{0:N}
``("plan","cov")``             [N+1, n_x, n_x]     Σ_{0:N}
``("plan","status")``          [1] int64           :class:`PlanStatus` value
``("plan","solve_ms")``        [1] float32         planner wall time of this step (ms)
``("plan","latent")``          [n_x]               the filtered latent μ_0 = q(o_t)
``("plan","latent_cov")``      [n_x, n_x]          its covariance from the filter
``("plan","goal")``            [n_x]               the goal latent x_g
``("plan","goal_uncertain")``  [1] bool            the GP's latent variance at the goal is above
                                                   ``goal_var_ratio`` of its prior: outside the data
``("plan","clipped")``         [1] bool            the control law asked for more than the box
=============================  ==================  ==============================================
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from ._errors import PlannerConfigError
from ._mpc import ChanceConstrainedMPC, PlanStatus

log = logging.getLogger(__name__)

PLAN_KEYS = (("plan", "mean"), ("plan", "cov"), ("plan", "status"), ("plan", "solve_ms"), ("plan", "latent"),
             ("plan", "latent_cov"), ("plan", "goal"), ("plan", "goal_uncertain"), ("plan", "clipped"))


class MPCPolicy(TensorDictModuleBase):
    """Latent chance-constrained MPC from touch, as a TorchRL policy.

    Args:
        planner: the :class:`ChanceConstrainedMPC` (one per policy; batched envs get forks that share its
            solvers and keep their own warm starts).
        encoder: the world model's encoder with ``init_filter(batch_shape=()) -> state`` and
            ``filter_step(state, observation [260], prev_action [2]) -> (state, mean [n_x], cov [n_x, n_x])``.
        goal: the goal latent x_g [n_x] (or set later with :meth:`set_goal`, or per env via ``goal_key``).
        observation_key, action_key: TensorDict keys.
        applied_action_key: where the env reports the action it executed (used as the filter's previous
            action; the policy's own last command where absent or ``None``). Use ``None`` for a world model
            trained on the commanded action (``data.action_key=action``, the default), so the filter sees
            what it was trained on.
        goal_key: optional per-env goal latent in the TensorDict [n_x].
        action_dtype: dtype of the written action (the env's action spec; float32 for ``CableEnv``).
    """

    def __init__(self, planner: ChanceConstrainedMPC, encoder: Any, goal: Any = None, *,
                 observation_key: Any = "observation", action_key: Any = "action",
                 applied_action_key: Any = ("safety", "applied_action"), time_key: Any = ("time", "sim"),
                 goal_key: Any = None, action_dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        for name in ("init_filter", "filter_step"):
            if not callable(getattr(encoder, name, None)):
                raise PlannerConfigError(f"{type(encoder).__name__} has no {name}() (CONTRACTS.md: the world model's "
                                         "encoder for control)", key=f"encoder.{name}")
        self.planner = planner
        self.encoder = encoder
        self.observation_key = observation_key
        self.action_key = action_key
        self.applied_action_key = applied_action_key
        self.time_key = time_key
        self.goal_key = goal_key
        self.action_dtype = action_dtype
        self.in_keys = [observation_key]
        self.out_keys = [action_key, *PLAN_KEYS]
        self._goal: np.ndarray | None = None
        if goal is not None:
            self.set_goal(goal)
        self._planners: list[ChanceConstrainedMPC] = []
        self._states: list[Any] = []
        self._prev: list[np.ndarray] = []

    # ---- episode bookkeeping -------------------------------------------------------------------------------
    def set_goal(self, goal: Any) -> None:
        """The goal latent x_g [n_x] for every env (a new goal resets the stored plans' relevance)."""
        g = _numpy(goal).reshape(-1)
        if g.shape != (self.planner.n_x,) or not np.all(np.isfinite(g)):
            raise PlannerConfigError(f"must be a finite latent of {self.planner.n_x} entries, got {goal!r}", key="goal")
        self._goal = g

    def reset(self) -> None:
        """Forget filter states, warm starts and previous actions of every env."""
        self._planners, self._states, self._prev = [], [], []

    def _ensure(self, n: int) -> None:
        while len(self._planners) < n:
            self._planners.append(self.planner if not self._planners else self.planner.fork())
            self._states.append(self.encoder.init_filter(()))
            self._prev.append(np.zeros(self.planner.n_u))

    def _reset_env(self, b: int) -> None:
        self._planners[b].reset()
        self._states[b] = self.encoder.init_filter(())
        self._prev[b] = np.zeros(self.planner.n_u)

    def observe(self, tensordict: TensorDictBase) -> tuple[np.ndarray, np.ndarray]:
        """Advance the filter on ``tensordict``'s observation without planning, e.g. while another controller
        positions the gripper; the ``"action"`` it holds (zero where absent) is remembered as the command
        about to be applied (the filter's previous action at the next step). Unbatched env only.

        Writes ``("plan","latent")`` [n_x] and ``("plan","latent_cov")`` [n_x, n_x]; returns them (numpy).
        """
        if len(tensordict.batch_size):
            raise PlannerConfigError(f"observe() takes one env's step (batch []), got {list(tensordict.batch_size)}",
                                     key="tensordict.batch_size")
        self._ensure(1)
        obs = tensordict.get(self.observation_key)
        times = tensordict.get(self.time_key, None)
        is_init = tensordict.get("is_init", None)
        fresh = (is_init is not None and bool(is_init.any())) or (
            times is not None and float(times.reshape(-1)[0]) <= 0.0)
        if fresh:
            self._reset_env(0)
        applied = tensordict.get(self.applied_action_key, None) if self.applied_action_key is not None else None
        prev = self._prev[0] if (applied is None or fresh) else _numpy(applied).reshape(self.planner.n_u)
        x, S = self._filter(0, obs, prev)
        cmd = tensordict.get(self.action_key, None)
        self._prev[0] = np.zeros(self.planner.n_u) if cmd is None else _numpy(cmd).reshape(self.planner.n_u)
        tensordict.set(("plan", "latent"), torch.as_tensor(x, dtype=torch.float32))
        tensordict.set(("plan", "latent_cov"), torch.as_tensor(S, dtype=torch.float32))
        return x, S

    def _filter(self, b: int, observation: torch.Tensor, prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance env ``b``'s filter; an observation or action the encoder rejects (non-finite: a dropped marker,
        a sensor glitch) keeps the filter state and returns a NaN latent, which the planner answers with its
        fallback or the safe stop (status in the TensorDict, a log line) instead of ending the mission."""
        nx = self.planner.n_x
        try:
            with torch.no_grad():
                state, mean, cov = self.encoder.filter_step(
                    self._states[b], observation,
                    torch.as_tensor(prev, dtype=observation.dtype, device=observation.device))
        except ValueError as err:  # the encoders' input checks (tactrl.models.ModelError is a ValueError)
            log.warning("env %d: the encoder rejected this step (%s): no latent, the planner falls back", b, err)
            return np.full(nx, np.nan), np.full((nx, nx), np.nan)
        self._states[b] = state
        return _numpy(mean).reshape(nx), _numpy(cov).reshape(nx, nx)

    # ---- one step ----------------------------------------------------------------------------------------
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        flat = tensordict.reshape(-1) if len(batch) else tensordict.unsqueeze(0)
        n = flat.batch_size[0]
        self._ensure(n)
        obs = flat.get(self.observation_key)
        times = flat.get(self.time_key, None)
        is_init = flat.get("is_init", None)
        applied = flat.get(self.applied_action_key, None) if self.applied_action_key is not None else None
        goals = flat.get(self.goal_key, None) if self.goal_key is not None else None
        planner = self.planner
        N, nx, nu = planner.N, planner.n_x, planner.n_u
        out = {
            "action": torch.zeros(n, nu, dtype=self.action_dtype),
            "mean": torch.zeros(n, N + 1, nx), "cov": torch.zeros(n, N + 1, nx, nx),
            "status": torch.zeros(n, 1, dtype=torch.int64), "solve_ms": torch.zeros(n, 1),
            "latent": torch.zeros(n, nx), "latent_cov": torch.zeros(n, nx, nx), "goal": torch.zeros(n, nx),
            "goal_uncertain": torch.zeros(n, 1, dtype=torch.bool), "clipped": torch.zeros(n, 1, dtype=torch.bool),
        }
        for b in range(n):
            fresh = (is_init is not None and bool(is_init[b].any())) or (
                times is not None and float(times[b].reshape(-1)[0]) <= 0.0)
            if fresh:
                self._reset_env(b)
            goal = _numpy(goals[b]) if goals is not None else self._goal
            if goal is None:
                raise PlannerConfigError("no goal latent: pass goal=, call set_goal(), or give goal_key", key="goal")
            prev = self._prev[b] if (applied is None or fresh) else _numpy(applied[b]).reshape(nu)
            x, S = self._filter(b, obs[b], prev)
            u, plan = self._planners[b].control(x, goal, sigma0=S)
            self._prev[b] = u
            out["action"][b] = torch.as_tensor(u, dtype=self.action_dtype)
            out["mean"][b] = torch.as_tensor(plan.mean, dtype=torch.float32)
            out["cov"][b] = torch.as_tensor(plan.cov, dtype=torch.float32)
            out["status"][b, 0] = int(plan.status)
            out["solve_ms"][b, 0] = float(plan.solve_ms)
            out["latent"][b] = torch.as_tensor(x, dtype=torch.float32)
            out["latent_cov"][b] = torch.as_tensor(S, dtype=torch.float32)
            out["goal"][b] = torch.as_tensor(goal, dtype=torch.float32)
            out["goal_uncertain"][b, 0] = bool(plan.goal_uncertain)
            out["clipped"][b, 0] = bool(plan.clipped)
            if plan.status in (PlanStatus.FALLBACK, PlanStatus.SAFE_STOP):
                log.warning("env %d: %s (%s)", b, plan.status.name, plan.reason)
        device = obs.device
        shape = tuple(batch)
        for key, name in zip(self.out_keys, ["action", "mean", "cov", "status", "solve_ms", "latent", "latent_cov",
                                             "goal", "goal_uncertain", "clipped"]):
            v = out[name].to(device)
            tensordict.set(key, v.reshape(*shape, *v.shape[1:]) if shape else v[0])
        return tensordict


def _numpy(v: Any) -> np.ndarray:
    if isinstance(v, torch.Tensor):
        return v.detach().cpu().double().numpy()
    return np.asarray(v, dtype=np.float64)
