"""What both world models share: data statistics, the observation likelihood, latent normalisation, checks."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torch import nn

from ._data import check_finite_frames
from ._errors import ModelError

LATENT_NORMS = ("isotropic", "per_dim")


class WorldModelBase(nn.Module):
    """Buffers and helpers of :class:`RSSMWorldModel` and :class:`StaticVAESVGP`.

    Observations enter the networks standardised per dimension with the training split's statistics
    (``obs_mean``, ``obs_std``, mm); actions divided by their RMS (``action_scale``, m/s). The observation
    likelihood is a diagonal Gaussian in standardised units with one learned std per dimension
    (``obs_std="learned"``) or a fixed one (a float).

    Latent normalisation (§3.4.5: "the resulting latent space structures were normalized so that we could
    directly compare"): reported latents are z = (x - latent_shift) / latent_scale, where the shift is the
    mean of the raw latent means over the training split and the scale is, with ``latent_norm="isotropic"``
    (default), one number for all dimensions, the RMS spread sqrt(mean_l Var[x_l]); with ``"per_dim"``, each
    dimension's own std. Isotropic keeps distances' geometry (a metric in it is invariant to translation,
    rotation and uniform scaling of the latent space) and does not blow up a collapsed, noise-only
    dimension to unit spread, which per-dimension standardisation would.
    """

    kind: str = ""

    def __init__(self, obs_dim: int, action_dim: int, latent_dim: int, obs_std: str | float, latent_norm: str):
        super().__init__()
        if obs_dim < 1 or action_dim < 1 or latent_dim < 1:
            raise ModelError(f"obs_dim, action_dim, latent_dim must be >= 1, got {obs_dim}, {action_dim}, "
                             f"{latent_dim}", key="world_model")
        if latent_norm not in LATENT_NORMS:
            raise ModelError(f"must be one of {LATENT_NORMS}, got {latent_norm!r}", key="world_model.latent_norm")
        self.obs_dim, self.action_dim, self.latent_dim = int(obs_dim), int(action_dim), int(latent_dim)
        self.latent_norm = latent_norm
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_scale", torch.ones(obs_dim))
        self.register_buffer("action_scale", torch.ones(action_dim))
        self.register_buffer("latent_shift", torch.zeros(latent_dim))
        self.register_buffer("latent_scale", torch.ones(latent_dim))
        if obs_std == "learned":
            self.log_obs_std = nn.Parameter(torch.zeros(obs_dim))
        else:
            try:
                value = float(obs_std)
            except (TypeError, ValueError):
                raise ModelError(f"must be 'learned' or a positive float, got {obs_std!r}",
                                 key="world_model.obs_std") from None
            if not value > 0:
                raise ModelError(f"must be > 0, got {value}", key="world_model.obs_std")
            self.register_buffer("log_obs_std", torch.full((obs_dim,), math.log(value)))
        self.obs_std_mode = obs_std

    # ---- data statistics ----------------------------------------------------------------------------------
    def set_data_stats(self, obs_mean: torch.Tensor, obs_scale: torch.Tensor, action_scale: torch.Tensor) -> None:
        """Standardisation of observations (mean, std ``[obs_dim]``, mm) and actions (RMS ``[action_dim]``)."""
        self.obs_mean.copy_(obs_mean.reshape(self.obs_dim))
        self.obs_scale.copy_(obs_scale.reshape(self.obs_dim))
        self.action_scale.copy_(action_scale.reshape(self.action_dim))

    @torch.no_grad()
    def init_obs_std(self, noise_std: torch.Tensor, floor: float = 0.02) -> None:
        """Start a learned observation std at the sensor noise ``[obs_dim]`` (mm), in standardised units and
        floored at ``floor``: the std a perfect decoder would reach. (From 1, a unit std in standardised
        units, Adam at lr 5e-4 needs thousands of steps to sharpen the likelihood; until then the
        reconstruction barely constrains the encoder's uncertainty.) A fixed ``obs_std`` is left alone."""
        if isinstance(self.log_obs_std, nn.Parameter):
            self.log_obs_std.copy_(torch.log((noise_std.reshape(-1) / self.obs_scale).clamp_min(floor)))

    def standardize(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_mean) / self.obs_scale

    def destandardize(self, obs_std: torch.Tensor) -> torch.Tensor:
        return obs_std * self.obs_scale + self.obs_mean

    def obs_nll(self, obs_std: torch.Tensor, recon_std: torch.Tensor) -> torch.Tensor:
        """-log p(o | reconstruction) ``[...]``, summed over the observation dimensions (standardised units)."""
        log_s = self.log_obs_std
        return (0.5 * ((obs_std - recon_std) * torch.exp(-log_s)).pow(2) + log_s
                + 0.5 * math.log(2 * math.pi)).sum(-1)

    # ---- latent normalisation -----------------------------------------------------------------------------
    def set_latent_normalization_from(self, raw_means: torch.Tensor) -> None:
        """Fit ``latent_shift``/``latent_scale`` to raw latent means ``[N, latent_dim]`` (see the class doc)."""
        x = raw_means.reshape(-1, self.latent_dim).double()
        shift = x.mean(0)
        var = x.var(0).clamp_min(1e-12)
        scale = var.mean().sqrt().expand(self.latent_dim) if self.latent_norm == "isotropic" else var.sqrt()
        self.latent_shift.copy_(shift.float())
        self.latent_scale.copy_(scale.float())

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.latent_shift) / self.latent_scale

    def denormalize(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.latent_scale + self.latent_shift

    # ---- checks -------------------------------------------------------------------------------------------
    def check_inputs(self, td: TensorDictBase, what: str = "batch") -> None:
        """Sizes and finiteness of ``observation`` ``[..., T, obs_dim]`` and ``action`` ``[..., T, action_dim]``."""
        for key, size in (("observation", self.obs_dim), ("action", self.action_dim)):
            if key not in td.keys():
                raise ModelError(f"the {what} has no {key!r} key", key=key)
            shape = td.get(key).shape
            if shape[-1] != size:
                raise ModelError(f"the {what} has {key} size {shape[-1]}, the model expects {size}", key=key)
        check_finite_frames(td, what)

    def check_step_inputs(self, observation: torch.Tensor, prev_action: torch.Tensor) -> None:
        if observation.shape[-1] != self.obs_dim:
            raise ModelError(f"observation size {observation.shape[-1]}, the model expects {self.obs_dim}",
                             key="observation")
        if prev_action.shape[-1] != self.action_dim:
            raise ModelError(f"action size {prev_action.shape[-1]}, the model expects {self.action_dim}",
                             key="action")
        for key, v in (("observation", observation), ("action", prev_action)):
            if not bool(torch.isfinite(v).all()):
                raise ModelError(f"non-finite {key} given to filter_step", key=key)

    # ---- latents of windows (evaluation) ------------------------------------------------------------------
    @torch.no_grad()
    def frame_features(self, observation: torch.Tensor, chunk: int = 8192) -> torch.Tensor:
        """Per-frame features ``[N, F]`` of observations ``[N, obs_dim]`` that :meth:`latents_from_features`
        turns into latents (computed once per frame, shared by all windows containing it)."""
        return torch.cat([self._features(observation[i:i + chunk]) for i in range(0, observation.shape[0], chunk)])

    @torch.no_grad()
    def window_latents(self, frames, starts: torch.Tensor, window: int, features: torch.Tensor | None = None,
                       chunk: int = 2048) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised filter means ``[K, window, n_x]`` and actions ``[K, window, n_u]`` of the windows of
        :class:`EpisodeFrames` ``frames`` starting at frame indices ``starts`` ``[K]``."""
        obs = frames.frames.get("observation")
        act = frames.frames.get("action")
        feats = self.frame_features(obs) if features is None else features
        zs, acts = [], []
        for c in range(0, starts.shape[0], chunk):
            idx = starts[c:c + chunk].reshape(-1, 1) + torch.arange(window)
            a = act[idx]
            zs.append(self.normalize(self.latents_from_features(feats[idx], a)))
            acts.append(a)
        if not zs:
            raise ModelError("no windows to evaluate", key="window")
        return torch.cat(zs), torch.cat(acts)

    def _features(self, observation: torch.Tensor) -> torch.Tensor:  # pragma: no cover - overridden
        raise NotImplementedError

    def latents_from_features(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:  # pragma: no cover
        raise NotImplementedError

    def config(self) -> dict:  # pragma: no cover - overridden
        raise NotImplementedError
