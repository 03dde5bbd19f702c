"""Chance-constrained MPC over a latent SVGP, exported to CasADi (dissertation §3.3.1–3.3.3, §3.4.6).

- :func:`export_svgp`: a gpytorch SVGP -> :class:`ExportedSVGP` (CasADi ``mean``/``var``/``jac``; saves and
  loads without torch).
- :class:`LatentDynamics` from :func:`gp_dynamics` / :func:`latent_gp_dynamics` (a ``LatentSVGP``) or
  :func:`linear_gaussian_dynamics`.
- :class:`ChanceConstrainedMPC` (eq. 3.15, ``exact`` or zero-order ``fast``), configured by :class:`MPCParams`.
- :class:`ClosedLoopParams`: the §3.4.6 closed-loop protocol's settings (``recipes/run_mpc.py``).
- :class:`MPCPolicy`: the planner as a TensorDict policy for TorchRL collectors (needs torch).
"""

from ._dynamics import LatentDynamics, gp_dynamics, latent_gp_dynamics, linear_gaussian_dynamics
from ._errors import PlannerConfigError, PlannerError, UnsupportedModelError
from ._loop import ClosedLoopParams
from ._export import ExportedSVGP, SVGPParameters, export_svgp
from ._mpc import ChanceConstrainedMPC, ControlStats, Plan, PlanStatus
from ._params import MPCParams

__all__ = [
    "ChanceConstrainedMPC",
    "ClosedLoopParams",
    "ControlStats",
    "ExportedSVGP",
    "LatentDynamics",
    "MPCParams",
    "MPCPolicy",
    "Plan",
    "PlanStatus",
    "PlannerConfigError",
    "PlannerError",
    "SVGPParameters",
    "UnsupportedModelError",
    "export_svgp",
    "gp_dynamics",
    "latent_gp_dynamics",
    "linear_gaussian_dynamics",
]


def __getattr__(name: str):  # MPCPolicy needs torch/tensordict; the planner itself does not
    if name == "MPCPolicy":
        from ._policy import MPCPolicy

        return MPCPolicy
    raise AttributeError(f"module 'tactrl.planning' has no attribute {name!r}")
