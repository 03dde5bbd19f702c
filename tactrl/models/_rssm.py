"""Sequential inference model: a recurrent state-space model (dissertation §3.3.4.2, eq. 3.25–3.29, fig. 3.14).

Legend (paper symbol -> code):
- o_t (260-D marker field) -> ``observation`` (standardised inside); u_{t-1} -> ``action`` of frame t
  (CONTRACTS.md: the action applied before o_t was seen);
- h_t (deterministic path, size 8, §3.4.4) -> ``belief``; p(h_t | h_{t-1}, x_{t-1}, u_{t-1}) -> the GRU of
  torchrl's :class:`RSSMPrior` (a delta function, eq. 3.26–3.27);
- x_t (stochastic latent, size 2, §3.4.3) -> ``state``; prior p(x_t | h_t) -> :class:`RSSMPrior`'s head;
  posterior q(x_t | h_t, o_t) -> :class:`RSSMPosterior` on the MLP embedding of o_t;
- decoder p(o_t | x_t, h_t) -> ``decoder`` (an MLP on [x_t, h_t]);
- ELBO of eq. 3.29: term (I) -> ``recon`` (−log p(o_t | x_t, h_t) per step), term (II) -> ``kl``
  (KL(q || p) per step).

Loss normalisation. The ELBO is a sum over steps; here both terms are per step: the reconstruction NLL is
summed over the 260 dimensions (one learned std per dimension, standardised units) and the KL over the latent
dimensions, and both are averaged over batch and time. (torchrl's ``DreamerModelLoss`` with
``global_average=False`` sums its image reconstruction over the last three dims — for ``[B, T, 260]`` vectors
that is batch, time and features — which makes the reconstruction grow with the batch and swamp the KL; it also
needs a reward model. This module computes eq. 3.29 itself instead.) ``free_nats`` (default 0, none in
eq. 3.29) floors the per-step KL as Dreamer does; ``kl_weight`` scales it.

Filtering (``filter``, ``filter_step``): the posterior mean is fed back as x_{t-1} (no sampling), so the
latent trajectory of a sequence is deterministic; the reported covariance is the posterior's diagonal. Both
are in normalised latent units (see :class:`~tactrl.models._common.WorldModelBase`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Unbounded
from torchrl.modules import MLP
from torchrl.modules.models.model_based import RSSMPosterior, RSSMPrior, RSSMRollout

from ._common import WorldModelBase
from ._errors import ModelError


class RSSMWorldModel(WorldModelBase):
    """RSSM over 260-D tactile fields with a 2-D stochastic latent and an 8-D GRU belief (§3.4.4).

    Args:
        obs_dim, action_dim: observation (260) and action (2) sizes.
        latent_dim: x (2, §3.4.3). belief_dim: h (8, §3.4.4).
        hidden_dim: width of the prior/posterior projections and the GRU input (not given in the text).
        encoder_cells: encoder MLP widths 260 -> ... ; the last is the embedding size (as table 3.1).
        decoder_cells: decoder MLP widths [x, h] -> ... -> 260 (as table 3.2).
        scale_lb: lower bound of the prior and posterior std (torchrl's ``scale_lb``), raw latent units.
        free_nats, kl_weight: see the module docstring. obs_std: ``"learned"`` or a fixed std.
        latent_norm: ``"isotropic"`` or ``"per_dim"`` normalisation of reported latents.
    """

    kind = "rssm"

    def __init__(self, obs_dim: int = 260, action_dim: int = 2, latent_dim: int = 2, belief_dim: int = 8,
                 hidden_dim: int = 64, encoder_cells: Sequence[int] = (512, 256, 128),
                 decoder_cells: Sequence[int] = (128, 256, 512), scale_lb: float = 0.01, free_nats: float = 0.0,
                 kl_weight: float = 1.0, obs_std: str | float = "learned", latent_norm: str = "isotropic") -> None:
        super().__init__(obs_dim, action_dim, latent_dim, obs_std, latent_norm)
        if belief_dim < 1 or hidden_dim < 1 or not encoder_cells or not decoder_cells:
            raise ModelError("belief_dim, hidden_dim >= 1 and non-empty encoder/decoder cells required",
                             key="world_model")
        if not scale_lb > 0 or free_nats < 0 or kl_weight < 0:
            raise ModelError(f"scale_lb > 0, free_nats >= 0, kl_weight >= 0 required, got {scale_lb}, "
                             f"{free_nats}, {kl_weight}", key="world_model")
        self.belief_dim, self.hidden_dim = int(belief_dim), int(hidden_dim)
        self.encoder_cells, self.decoder_cells = [int(c) for c in encoder_cells], [int(c) for c in decoder_cells]
        self.scale_lb, self.free_nats, self.kl_weight = float(scale_lb), float(free_nats), float(kl_weight)
        embed = self.encoder_cells[-1]
        self.encoder = MLP(in_features=obs_dim, out_features=embed, num_cells=self.encoder_cells[:-1],
                           activation_class=nn.ReLU, activate_last_layer=True)
        self.decoder = MLP(in_features=latent_dim + belief_dim, out_features=obs_dim, num_cells=self.decoder_cells,
                           activation_class=nn.ReLU)
        self.prior = RSSMPrior(Unbounded(shape=(action_dim,)), hidden_dim=hidden_dim, rnn_hidden_dim=belief_dim,
                               state_dim=latent_dim, scale_lb=scale_lb, action_dim=action_dim)
        _fix_prior_head(self.prior, belief_dim, hidden_dim)
        self.posterior = RSSMPosterior(hidden_dim=hidden_dim, state_dim=latent_dim, scale_lb=scale_lb,
                                       rnn_hidden_dim=belief_dim, obs_embed_dim=embed)
        self.rollout = RSSMRollout(
            TensorDictModule(self.prior, in_keys=["state", "belief", "action"],
                             out_keys=[("next", "prior_mean"), ("next", "prior_std"), "_", ("next", "belief")]),
            TensorDictModule(self.posterior, in_keys=[("next", "belief"), ("next", "encoded_latents")],
                             out_keys=[("next", "posterior_mean"), ("next", "posterior_std"), ("next", "state")]),
        )
        self._fused = None

    def config(self) -> dict:
        return {"obs_dim": self.obs_dim, "action_dim": self.action_dim, "latent_dim": self.latent_dim,
                "belief_dim": self.belief_dim, "hidden_dim": self.hidden_dim, "encoder_cells": self.encoder_cells,
                "decoder_cells": self.decoder_cells, "scale_lb": self.scale_lb, "free_nats": self.free_nats,
                "kl_weight": self.kl_weight, "obs_std": self.obs_std_mode, "latent_norm": self.latent_norm}

    # ---- training -----------------------------------------------------------------------------------------
    def elbo_terms(self, td: TensorDictBase) -> dict[str, torch.Tensor]:
        """Per-step ELBO terms of eq. 3.29 on windows ``td`` ``[B, T]`` (frames convention), sampled through
        :class:`RSSMRollout`: ``recon`` (I, NLL), ``kl`` (II), ``loss = recon + kl_weight * max(kl, free_nats)``."""
        obs = self.standardize(td.get("observation"))
        act = td.get("action") / self.action_scale
        b, t = td.shape
        roll = TensorDict({
            "state": torch.zeros(b, t, self.latent_dim), "belief": torch.zeros(b, t, self.belief_dim),
            "action": act, "next": {"encoded_latents": self.encoder(obs)},
        }, batch_size=[b, t])
        out = self.rollout(roll)
        nxt = out.get("next")
        x, h = nxt.get("state"), nxt.get("belief")
        recon = self.obs_nll(obs, self.decoder(torch.cat([x, h], -1)))  # [B, T]
        kl = _kl_normal(nxt.get("posterior_mean"), nxt.get("posterior_std"), nxt.get("prior_mean"),
                        nxt.get("prior_std")).sum(-1)
        loss = recon.mean() + self.kl_weight * kl.clamp_min(self.free_nats).mean()
        return {"loss": loss, "recon": recon.mean().detach(), "kl": kl.mean().detach()}

    # ---- filtering ----------------------------------------------------------------------------------------
    def embed(self, observation: torch.Tensor) -> torch.Tensor:
        """Encoder embedding ``[..., E]`` of observations ``[..., obs_dim]`` (mm)."""
        return self.encoder(self.standardize(observation))

    def _features(self, observation: torch.Tensor) -> torch.Tensor:
        return self.embed(observation)

    def latents_from_features(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Raw filter means ``[..., T, n_x]`` from embeddings ``[..., T, E]`` and actions ``[..., T, 2]``."""
        return self.filter_embedded(features, action)[0]

    def filter_embedded(self, emb: torch.Tensor, action: torch.Tensor, belief: torch.Tensor | None = None,
                        state: torch.Tensor | None = None):
        """Deterministic filter over embeddings ``[..., T, E]`` and actions ``[..., T, action_dim]`` (m/s).

        Returns raw (unnormalised) posterior means and stds ``[..., T, latent_dim]`` and beliefs
        ``[..., T, belief_dim]``.
        """
        batch = emb.shape[:-2]
        h = torch.zeros(*batch, self.belief_dim) if belief is None else belief
        x = torch.zeros(*batch, self.latent_dim) if state is None else state
        act = action / self.action_scale
        means, stds, beliefs = [], [], []
        for t in range(emb.shape[-2]):
            h, x, s = self._step(x, h, act[..., t, :], emb[..., t, :])
            means.append(x)
            stds.append(s)
            beliefs.append(h)
        return torch.stack(means, -2), torch.stack(stds, -2), torch.stack(beliefs, -2)

    def _step(self, x, h, act_scaled, emb):
        zeros = torch.zeros(*x.shape)
        _, _, _, h = self.prior(x, h, act_scaled, noise=zeros)
        mean, std, _ = self.posterior(h, emb, noise=zeros)
        return h, mean, std

    @torch.no_grad()
    def filter(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent means ``[..., T, n_x]`` and covariances ``[..., T, n_x, n_x]`` (normalised units) of
        ``td``'s ``observation`` ``[..., T, 260]`` given ``action`` ``[..., T, 2]`` (frames convention),
        starting from a zero belief at ``T = 0``."""
        self.check_inputs(td, "filter input")
        mean, std, _ = self.filter_embedded(self.embed(td.get("observation")), td.get("action"))
        return self.normalize(mean), torch.diag_embed((std / self.latent_scale).pow(2))

    def init_filter(self, batch_shape: Sequence[int] | torch.Size = ()) -> TensorDict:
        """A filter state (zero belief ``h`` and latent ``x``) for :meth:`filter_step`."""
        shape = torch.Size(batch_shape)
        return TensorDict({"belief": torch.zeros(*shape, self.belief_dim),
                           "state": torch.zeros(*shape, self.latent_dim)}, batch_size=shape)

    @torch.no_grad()
    def filter_step(self, state: TensorDictBase, observation: torch.Tensor, prev_action: torch.Tensor):
        """One control step: ``(state, mean [..., n_x], cov [..., n_x, n_x])`` after seeing ``observation``
        ``[..., 260]`` (mm), ``prev_action`` ``[..., 2]`` (m/s) being the action applied before it.

        Equal to one step of :meth:`filter` (tested). Unbatched calls in eval mode run a fused numpy path
        (:class:`~tactrl.models._fused.FusedRSSMFilter`), rebuilt when the parameters change.
        """
        if not self.training and np.ndim(observation) == 1:
            o = np.asarray(observation, dtype=np.float32)
            pa = np.asarray(prev_action, dtype=np.float32)
            if o.shape[-1] != self.obs_dim or pa.shape[-1] != self.action_dim or not (
                    np.isfinite(o).all() and np.isfinite(pa).all()):
                self.check_step_inputs(torch.as_tensor(o), torch.as_tensor(pa))  # raises, naming the problem
            fused = self.fused_filter()
            h, x, std = fused.step(state.get("belief").numpy(), state.get("state").numpy(), o, pa)
            z, cov = fused.normalized(x, std)
            new = TensorDict({"belief": torch.from_numpy(h), "state": torch.from_numpy(x)}, batch_size=())
            return new, torch.from_numpy(z), torch.from_numpy(cov)
        observation = torch.as_tensor(observation, dtype=torch.float32)
        prev_action = torch.as_tensor(prev_action, dtype=torch.float32)
        self.check_step_inputs(observation, prev_action)
        h, x, s = self._step(state.get("state"), state.get("belief"), prev_action / self.action_scale,
                             self.embed(observation))
        new = TensorDict({"belief": h, "state": x}, batch_size=state.batch_size)
        return new, self.normalize(x), torch.diag_embed((s / self.latent_scale).pow(2))

    def fused_filter(self):
        """The numpy batch-1 filter step built from the current parameters (cached; rebuilt when any parameter
        or buffer changes in place, or after ``to``/``double``/``load_state_dict``)."""
        from ._fused import FusedRSSMFilter

        if self._fused is not None:
            tensors, versions, fused = self._fused
            if all(t._version == v for t, v in zip(tensors, versions)):  # noqa: SLF001 - in-place edits
                return fused
        tensors = list(self.parameters()) + list(self.buffers())
        fused = FusedRSSMFilter(self)
        self._fused = (tensors, [t._version for t in tensors], fused)  # noqa: SLF001
        return fused

    def _apply(self, fn, recurse=True):  # to(), double(), ...: tensors may be replaced
        self._fused = None
        return super()._apply(fn, recurse)

    def load_state_dict(self, *args, **kwargs):
        self._fused = None
        return super().load_state_dict(*args, **kwargs)

    # ---- generation ---------------------------------------------------------------------------------------
    @torch.no_grad()
    def decode(self, z: torch.Tensor, belief: torch.Tensor) -> torch.Tensor:
        """Marker fields ``[..., 260]`` (mm) of normalised latents ``z`` ``[..., n_x]`` and beliefs ``[..., n_h]``."""
        return self.destandardize(self.decoder(torch.cat([self.denormalize(z), belief], -1)))

    @torch.no_grad()
    def beliefs_along(self, z: torch.Tensor, action: torch.Tensor, belief0: torch.Tensor) -> torch.Tensor:
        """Beliefs ``[..., T, n_h]`` of the deterministic path driven by latents ``z`` ``[..., T, n_x]``
        (normalised), from ``belief0`` ``[..., n_h]`` at ``t = 0``: h_t = GRU(h_{t-1}, x_{t-1}, u_{t-1})
        with ``action`` ``[..., T, 2]`` in the frames convention. Used to decode GP-predicted latents."""
        x = self.denormalize(z)
        act = action / self.action_scale
        hs = [belief0]
        h = belief0
        for t in range(1, z.shape[-2]):
            _, _, _, h = self.prior(x[..., t - 1, :], h, act[..., t, :], noise=torch.zeros_like(x[..., 0, :]))
            hs.append(h)
        return torch.stack(hs, -2)


def _fix_prior_head(prior: RSSMPrior, belief_dim: int, hidden_dim: int) -> None:
    """Upstream gap (torchrl 0.15): ``RSSMPrior`` builds its belief -> prior head as
    ``Linear(hidden_dim, hidden_dim)`` although the belief has ``rnn_hidden_dim`` features, so any
    ``rnn_hidden_dim != hidden_dim`` fails at the first call. Replace that first layer with the right input size."""
    head = prior.rnn_to_prior_projector
    if head[0].in_features != belief_dim:
        head[0] = nn.Linear(belief_dim, hidden_dim)


def _kl_normal(mq: torch.Tensor, sq: torch.Tensor, mp: torch.Tensor, sp: torch.Tensor) -> torch.Tensor:
    """KL(N(mq, sq^2) || N(mp, sp^2)) elementwise."""
    return torch.log(sp / sq) + (sq.pow(2) + (mq - mp).pow(2)) / (2 * sp.pow(2)) - 0.5
