"""A fused float32 numpy path for one batch-1 RSSM filter step (the MPC calls it every 0.2 s).

Plain torch spends ~10 us of dispatch per op on a batch of one; the step is ~20 small ops (encoder MLP,
the prior's projection + GRUCell, the posterior head), so numpy on contiguous float64 copies of the weights
is several times faster (float32, as the modules: a float64 encoder matvec alone costs 0.2 ms). :meth:`RSSMWorldModel.filter_step` uses it for unbatched inputs; tests check it
equals the module path.
"""

from __future__ import annotations

import numpy as np
from torch import nn


def _linears(seq: nn.Module) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(m.weight.detach().float().numpy().copy(), m.bias.detach().float().numpy().copy())
            for m in seq.modules() if isinstance(m, nn.Linear)]


def _elu(v: np.ndarray) -> np.ndarray:
    return np.where(v > 0, v, np.expm1(np.minimum(v, 0)))


def _sigmoid(v: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * v))


class FusedRSSMFilter:
    """Weights of one :class:`RSSMWorldModel` as numpy arrays and its filter step ``h, x -> h', mean, std``."""

    def __init__(self, model) -> None:
        for m in model.encoder:
            if not isinstance(m, (nn.Linear, nn.ReLU)):
                raise TypeError(f"fused filter supports Linear/ReLU encoders, got {type(m).__name__}")
        self.obs_mean = model.obs_mean.float().numpy().copy()
        self.obs_inv_scale = 1.0 / model.obs_scale.float().numpy()
        self.inv_action_scale = 1.0 / model.action_scale.float().numpy()
        self.encoder = _linears(model.encoder)
        (self.w_in, self.b_in), = _linears(model.prior.action_state_projector)
        rnn = model.prior.rnn
        self.w_ih = rnn.weight_ih.detach().float().numpy().copy()
        self.b_ih = rnn.bias_ih.detach().float().numpy().copy()
        self.w_hh = rnn.weight_hh.detach().float().numpy().copy()
        self.b_hh = rnn.bias_hh.detach().float().numpy().copy()
        (self.w_p1, self.b_p1), (self.w_p2, self.b_p2) = _linears(model.posterior.obs_rnn_to_post_projector)
        self.scale_lb = float(model.posterior.obs_rnn_to_post_projector[-1].scale_lb)
        self.latent_shift = model.latent_shift.float().numpy().copy()
        self.inv_latent_scale = 1.0 / model.latent_scale.float().numpy()
        self.n_h = int(model.belief_dim)
        self.n_x = int(model.latent_dim)

    def step(self, h: np.ndarray, x: np.ndarray, obs: np.ndarray, prev_action: np.ndarray):
        """Belief ``[n_h]``, posterior mean and std ``[n_x]`` (raw units) after ``obs`` ``[260]`` (mm)."""
        e = (obs - self.obs_mean) * self.obs_inv_scale
        for w, b in self.encoder:
            e = np.maximum(w @ e + b, 0.0)
        a = prev_action * self.inv_action_scale
        p = _elu(self.w_in @ np.concatenate([x, a]) + self.b_in)
        gi = self.w_ih @ p + self.b_ih
        gh = self.w_hh @ h + self.b_hh
        n = self.n_h
        r = _sigmoid(gi[:n] + gh[:n])
        z = _sigmoid(gi[n:2 * n] + gh[n:2 * n])
        c = np.tanh(gi[2 * n:] + r * gh[2 * n:])
        h_new = (1.0 - z) * c + z * h
        q = self.w_p2 @ _elu(self.w_p1 @ np.concatenate([h_new, e]) + self.b_p1) + self.b_p2
        mean = q[: self.n_x]
        std = np.maximum(np.logaddexp(0.0, q[self.n_x:]), self.scale_lb)
        return h_new, mean, std

    def normalized(self, mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised latent mean ``[n_x]`` and diagonal covariance ``[n_x, n_x]`` (float32)."""
        z = ((mean - self.latent_shift) * self.inv_latent_scale).astype(np.float32)
        return z, np.diag(((std * self.inv_latent_scale) ** 2).astype(np.float32))
