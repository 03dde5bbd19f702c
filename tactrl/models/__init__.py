"""Latent world models of touch (dissertation §3.3.4, §3.4.3–3.4.5).

- :class:`RSSMWorldModel`: the sequential inference model (GRU belief h, 2-D stochastic latent x) on
  torchrl's ``RSSMPrior``/``RSSMPosterior``/``RSSMRollout``;
- :class:`StaticVAESVGP`: the static VAE with a jointly trained transition SVGP;
- :class:`LatentSVGP`: gpytorch SVGP latent dynamics (the model the planner exports);
- :func:`open_loop_error` / :func:`hold_last_error`: the §3.4.3 validation metric and its baseline;
- :func:`fit_world_model`, :func:`fit_latent_gp`, :func:`evaluate_open_loop`: the training procedures;
- :func:`load_world_model`, :func:`load_latent_gp`: trained models from run folders.

Both world models implement the control-loop encoder of CONTRACTS.md: ``filter(td)``, ``init_filter()``,
``filter_step(state, observation, prev_action)``, in normalised latent units.
"""

from ._data import EpisodeFrames, estimate_noise_std
from ._errors import CheckpointMismatchError, ModelError
from ._io import load_latent_gp, load_world_model, save_latent_gp, save_world_model, state_hash
from ._metric import hold_last_error, open_loop_error, open_loop_rollout, summarize_errors
from ._pipeline import build_world_model, evaluate_open_loop, fit_latent_gp, fit_world_model, resolve_noise_std
from ._rssm import RSSMWorldModel
from ._static import StaticVAESVGP
from ._svgp import LatentSVGP
from ._synthetic import synthetic_transitions

__all__ = [
    "CheckpointMismatchError",
    "EpisodeFrames",
    "LatentSVGP",
    "ModelError",
    "RSSMWorldModel",
    "StaticVAESVGP",
    "build_world_model",
    "estimate_noise_std",
    "evaluate_open_loop",
    "fit_latent_gp",
    "fit_world_model",
    "hold_last_error",
    "load_latent_gp",
    "load_world_model",
    "open_loop_error",
    "open_loop_rollout",
    "resolve_noise_std",
    "save_latent_gp",
    "save_world_model",
    "state_hash",
    "summarize_errors",
    "synthetic_transitions",
]
