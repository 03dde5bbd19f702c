"""Static inference model: VAE encoder/decoder with an SVGP over latent transitions (§3.3.4.1, eq. 3.21–3.24).

Legend (paper symbol -> code):
- o_t, o_{t+1} -> ``obs``, ``obs_next`` (transition pairs of frames); u_t -> ``action`` (m/s);
- encoder q(x | o) = N(mu(o), sigma(o)^2) (table 3.1: 260 -> 512 -> 256 -> 128 -> (mu, sigma) of size 2, with
  sigma = exp(0.5 * Linear(.))) -> ``encoder`` + ``encode``;
- decoder p(o | x) (table 3.2: 2 -> 128 -> 256 -> 512 -> 260) -> ``decoder`` (diagonal Gaussian, one learned std
  per dimension, standardised units);
- p(x_{t+1} | x_t, u_t) -> ``gp``, a :class:`LatentSVGP` (300 inducing points, constant mean, §3.4.3)
  predicting the increment, in float64, on GP units x_g = (x - gp_shift) / gp_scale, where ``gp_shift``,
  ``gp_scale`` ``[n_x]`` are running (detached) statistics of the encoder means; the transition density
  carries the Jacobian, p(x_{t+1} | x_t, u_t) = p_GP(x_g,{t+1} | x_g,t, u_t) / prod(gp_scale), so eq. 3.24
  is unchanged. Why: the ELBO is invariant to rescaling the latent space, so the encoder's latents drift in
  scale during training, and GP hyperparameters learned at lr 1e-3 (softplus-parameterised, ~1e-3 nats per
  step) lag thousands of steps behind that drift; in GP units the scale gauge is fixed;
- ELBO of eq. 3.24 (per transition, to be maximised) = (I) + (II) + (III). ``elbo_terms`` returns the losses
  ``recon`` = −(I) (reconstruction NLL of o_{t+1} under a sample x_{t+1} ~ q(. | o_{t+1})), ``transition`` =
  −(II) (gpytorch's ``VariationalELBO`` of the GP on sampled (x_t, u_t) -> x_{t+1}: expected NLL plus the
  inducing KL per datum) and ``neg_entropy`` = −(III) = −H[q(x_{t+1} | o_{t+1})]; ``loss`` is their sum.

How the terms move in training (tested on synthetic data): ``recon`` falls steeply and dominates the loss (the
260-D term, as §3.4.3 expected); ``transition`` starts large — the fresh encoder's samples are noisy on the
scale of the dynamics the GP starts from — and falls as the encoder sharpens and the GP learns the latent flow;
``neg_entropy`` rises (the encoder grows more certain). The sum (II) + (III) is invariant to a rescaling of the
latent space (the GP density shrinks by the same log-factor as the entropy grows), so the encoder cannot win by
shrinking its latents.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gpytorch
import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.modules import MLP

from ._common import WorldModelBase
from ._errors import ModelError
from ._svgp import LatentSVGP


class StaticVAESVGP(WorldModelBase):
    """VAE + transition SVGP trained jointly on transition pairs (§3.3.4.1, §3.4.3).

    Args:
        obs_dim, action_dim, latent_dim: 260, 2, 2. encoder_cells/decoder_cells: tables 3.1/3.2.
        num_inducing: the GP's inducing points (300, §3.4.3). noise_floor: its noise variance floor.
        obs_std, latent_norm: as :class:`RSSMWorldModel`.
    """

    kind = "static"

    def __init__(self, obs_dim: int = 260, action_dim: int = 2, latent_dim: int = 2,
                 encoder_cells: Sequence[int] = (512, 256, 128), decoder_cells: Sequence[int] = (128, 256, 512),
                 num_inducing: int = 300, noise_floor: float = 1e-6, obs_std: str | float = "learned",
                 latent_norm: str = "isotropic") -> None:
        super().__init__(obs_dim, action_dim, latent_dim, obs_std, latent_norm)
        if not encoder_cells or not decoder_cells:
            raise ModelError("non-empty encoder/decoder cells required", key="world_model")
        self.encoder_cells, self.decoder_cells = [int(c) for c in encoder_cells], [int(c) for c in decoder_cells]
        self.num_inducing, self.noise_floor = int(num_inducing), float(noise_floor)
        self.encoder = MLP(in_features=obs_dim, out_features=2 * latent_dim, num_cells=self.encoder_cells,
                           activation_class=nn.ReLU)
        self.decoder = MLP(in_features=latent_dim, out_features=obs_dim, num_cells=self.decoder_cells,
                           activation_class=nn.ReLU)
        # the GP runs in float64 inside a float32 model (gradients flow through the casts): the planner exports
        # it in float64, and a float32 GP would be trained under gpytorch's 1e-4 float32 jitter instead
        self.gp = LatentSVGP(latent_dim, action_dim, num_inducing, predicts_increment=True,
                             noise_floor=noise_floor).double()
        self.register_buffer("gp_shift", torch.zeros(latent_dim))
        self.register_buffer("gp_scale", torch.ones(latent_dim))
        self.gp_momentum = 0.02  # running statistics: ~50 batches of memory

    def config(self) -> dict:
        return {"obs_dim": self.obs_dim, "action_dim": self.action_dim, "latent_dim": self.latent_dim,
                "encoder_cells": self.encoder_cells, "decoder_cells": self.decoder_cells,
                "num_inducing": self.num_inducing, "noise_floor": self.noise_floor, "obs_std": self.obs_std_mode,
                "latent_norm": self.latent_norm}

    def network_parameters(self) -> list[nn.Parameter]:
        """Encoder, decoder and observation-noise parameters (lr 5e-4, §3.4.3); the rest is the GP's (1e-3)."""
        gp = {id(p) for p in self.gp.parameters()}
        return [p for p in self.parameters() if id(p) not in gp]

    # ---- encoder ------------------------------------------------------------------------------------------
    def encode(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw q(x | o): mean and std ``[..., latent_dim]`` of observations ``[..., obs_dim]`` (mm)."""
        out = self.encoder(self.standardize(observation))
        mu, pre = out.split(self.latent_dim, -1)
        return mu, torch.exp(0.5 * pre)  # table 3.1: sigma = Exp(Linear(.) * 0.5)

    def _features(self, observation: torch.Tensor) -> torch.Tensor:
        return self.encode(observation)[0]

    def latents_from_features(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Raw latent means: the features themselves (no history)."""
        return features

    @torch.no_grad()
    def init_gp(self, observation: torch.Tensor, observation_next: torch.Tensor, action: torch.Tensor) -> None:
        """Start the transition GP on encoded transitions o_k -> o_{k+1} under u_k (``[N, obs_dim]`` twice,
        ``[N, action_dim]``; N >= a few hundred): the action scaling of its input map, inducing inputs on a
        random subset, and data-driven hyperparameters (:meth:`LatentSVGP.init_hyperparameters`)."""
        mu, _ = self.encode(observation)
        mu_next, _ = self.encode(observation_next)
        self.gp_shift.copy_(mu.mean(0))
        self.gp_scale.copy_(mu.std(0).clamp_min(1e-6))
        mu, mu_next = self.to_gp_units(mu), self.to_gp_units(mu_next)
        shift = torch.zeros(self.latent_dim + self.action_dim, dtype=torch.float64)
        scale = torch.cat([torch.ones(self.latent_dim, dtype=torch.float64), self.action_scale.double()])
        self.gp.set_input_normalization(shift, scale)
        z = self.gp.gp_inputs(mu, action)
        idx = torch.randperm(z.shape[0])[: self.num_inducing]
        if idx.numel() < self.num_inducing:
            idx = torch.cat([idx, torch.randint(z.shape[0], (self.num_inducing - idx.numel(),))])
        base = self.gp.model.variational_strategy.base_variational_strategy
        pts = z[idx] + 1e-3 * torch.randn_like(z[idx])
        base.inducing_points.copy_(pts.unsqueeze(0).expand_as(base.inducing_points))
        # hyperparameters from the encoder means' increments in GP units (unit latent spread): the scale the
        # dynamics have once the encoder is sharp; its early, noisy samples make (II) large, which is the
        # ELBO's push towards a confident encoder
        self.gp.init_hyperparameters(z, self.gp.targets(mu, mu_next))

    def to_gp_units(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.gp_shift) / self.gp_scale

    @torch.no_grad()
    def _track_scale(self, mu: torch.Tensor) -> None:
        m = self.gp_momentum
        self.gp_shift.mul_(1 - m).add_(m * mu.mean(0))
        self.gp_scale.mul_(1 - m).add_(m * mu.std(0).clamp_min(1e-6))

    # ---- training -----------------------------------------------------------------------------------------
    def elbo_terms(self, pairs: TensorDictBase, num_data: int) -> dict[str, torch.Tensor]:
        """Eq. 3.24 losses on transitions ``pairs`` ``[B, 2]`` (frames k, k+1), ``num_data`` the size of the
        training set (for the GP's KL per datum). See the module docstring."""
        obs = pairs.get("observation")
        o_t, o_n = obs[:, 0], obs[:, 1]
        u_t = pairs.get("action")[:, 1]  # frame k+1's action is u_k
        mu_t, sd_t = self.encode(o_t)
        mu_n, sd_n = self.encode(o_n)
        x_t = mu_t + sd_t * torch.randn_like(sd_t)
        x_n = mu_n + sd_n * torch.randn_like(sd_n)
        recon = self.obs_nll(self.standardize(o_n), self.decoder(x_n)).mean()
        if self.training:
            self._track_scale(mu_t.detach())
        elbo = gpytorch.mlls.VariationalELBO(self.gp.likelihood, self.gp.model, num_data=num_data)
        g_t = self.to_gp_units(x_t)
        f = self.gp(g_t, u_t)
        jacobian = torch.log(self.gp_scale).sum()  # -log p(x) = -log p_GP(x_g) + sum log gp_scale
        transition = (-elbo(f, self.gp.targets(g_t, self.to_gp_units(x_n)))).to(recon.dtype) + jacobian
        entropy = (torch.log(sd_n).sum(-1) + 0.5 * self.latent_dim * math.log(2 * math.pi * math.e)).mean()
        loss = recon + transition - entropy
        return {"loss": loss, "recon": recon.detach(), "transition": transition.detach(),
                "neg_entropy": -entropy.detach()}

    # ---- filtering (history-free) -------------------------------------------------------------------------
    @torch.no_grad()
    def filter(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised latent means ``[..., T, n_x]`` and covariances ``[..., T, n_x, n_x]`` of each frame's
        observation on its own (the static model ignores history and actions)."""
        self.check_inputs(td, "filter input")
        mu, sd = self.encode(td.get("observation"))
        return self.normalize(mu), torch.diag_embed((sd / self.latent_scale).pow(2))

    def init_filter(self, batch_shape: Sequence[int] | torch.Size = ()) -> TensorDict:
        """An empty filter state (the static model keeps none)."""
        return TensorDict({}, batch_size=torch.Size(batch_shape))

    @torch.no_grad()
    def filter_step(self, state: TensorDictBase, observation: torch.Tensor, prev_action: torch.Tensor):
        """``(state, mean [..., n_x], cov [..., n_x, n_x])`` of ``observation`` ``[..., 260]`` alone."""
        observation = torch.as_tensor(observation, dtype=torch.float32)
        prev_action = torch.as_tensor(prev_action, dtype=torch.float32)
        self.check_step_inputs(observation, prev_action)
        mu, sd = self.encode(observation)
        return state, self.normalize(mu), torch.diag_embed((sd / self.latent_scale).pow(2))

    # ---- generation ---------------------------------------------------------------------------------------
    @torch.no_grad()
    def decode(self, z: torch.Tensor, belief: torch.Tensor | None = None) -> torch.Tensor:
        """Marker fields ``[..., 260]`` (mm) of normalised latents ``z`` ``[..., n_x]`` (``belief`` unused)."""
        return self.destandardize(self.decoder(self.denormalize(z)))

    def latent_gp(self) -> LatentSVGP:
        """The jointly trained transition GP re-expressed in normalised latent units (a new LatentSVGP):
        z = (x - latent_shift) / latent_scale and x_g = (x - gp_shift) / gp_scale give
        z = (x_g - (latent_shift - gp_shift) / gp_scale) / (latent_scale / gp_scale)."""
        s = self.gp_scale.double()
        return self.gp.reparameterized((self.latent_shift.double() - self.gp_shift.double()) / s,
                                       self.latent_scale.double() / s)
