"""Settings of the §3.4.6 closed-loop protocol (``conf/run_mpc.yaml``'s ``loop``), checked at construction with
the offending key named. The loop itself (env, positioning, recording) is the run_mpc job in ``tactrl.data``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ._errors import PlannerConfigError
from ._params import settings_from_mapping


@dataclass
class ClosedLoopParams:
    """Random start/goal pairs, goal encoding by touch, MPC until a latent tolerance or an iteration cap (§3.4.6).

    Units: latent quantities in the world model's normalised latent units; lengths m; angles deg.
    """

    episodes: int = 20  # start/goal pairs (the benchmark's 20)
    tolerance: float = 0.1  # success: |q(o) - x_g| below this (latent units); §3.4.6 gives no value
    max_iterations: int = 15  # MPC iterations (planner solves) per episode (issue 8: within 15 iterations)
    max_steps: int | None = None  # control steps of the MPC phase; None: max_iterations * horizon
    d_margin_m: float = 0.01  # starts and goals drawn this far inside the workspace's d bounds
    alpha_margin_deg: float = 5.0  # ... and its alpha bounds
    min_separation_m: float = 0.03  # start and goal at least this far apart
    position_tolerance_m: float = 0.002  # the privileged positioning controller stops this close to its target
    position_gain: float = 0.8  # fraction of the remaining (d, alpha) error it commands per step
    position_speed_m_per_s: float = 0.03  # its speed cap: §3.4.2's 3 cm/s, the only speed the world model saw
    position_max_steps: int = 80  # steps per positioning move
    settle_steps: int = 5  # zero-velocity steps after each move (the gel relaxes, the filter settles)

    def __post_init__(self) -> None:
        for k in ("episodes", "max_iterations", "position_max_steps", "settle_steps"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise PlannerConfigError(f"must be an integer >= 1, got {v!r}", key=f"loop.{k}")
        if self.max_steps is not None and (isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int)
                                           or self.max_steps < 1):
            raise PlannerConfigError(f"must be an integer >= 1 or null, got {self.max_steps!r}", key="loop.max_steps")
        for k, positive in (("tolerance", True), ("position_tolerance_m", True), ("min_separation_m", False),
                            ("d_margin_m", False), ("alpha_margin_deg", False)):
            v = float(getattr(self, k))
            if not math.isfinite(v) or v < 0 or (positive and v == 0):
                raise PlannerConfigError(f"must be finite and {'> 0' if positive else '>= 0'}, got {v!r}",
                                         key=f"loop.{k}")
        if not (math.isfinite(float(self.position_speed_m_per_s)) and float(self.position_speed_m_per_s) > 0):
            raise PlannerConfigError(f"must be finite and > 0, got {self.position_speed_m_per_s!r}",
                                     key="loop.position_speed_m_per_s")
        if not 0 < float(self.position_gain) <= 1:
            raise PlannerConfigError(f"must lie in (0, 1], got {self.position_gain!r}", key="loop.position_gain")

    def step_cap(self, horizon: int) -> int:
        """Control steps the MPC phase may take."""
        return int(self.max_steps) if self.max_steps is not None else int(self.max_iterations) * int(horizon)

    def episode_steps_needed(self, horizon: int) -> int:
        """Env steps one episode may take: three positioning moves with settling, then the MPC phase."""
        return 3 * (self.position_max_steps + self.settle_steps) + self.step_cap(horizon) + 1

    @classmethod
    def from_mapping(cls, cfg: Any) -> ClosedLoopParams:
        """From a dict / OmegaConf node; an unknown key fails naming it."""
        return settings_from_mapping(cls, cfg, "loop")
