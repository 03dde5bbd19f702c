"""StaticVAESVGP: the eq. 3.24 terms move the documented way; history-free filter; its GP in normalised units."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from tactrl.models import EpisodeFrames, StaticVAESVGP, fit_world_model, synthetic_transitions


def test_elbo_terms_move_the_documented_way():
    """Documented in tactrl/models/_static.py: (I) the reconstruction NLL falls steeply and dominates the loss,
    (II) the GP transition NLL falls from its large start, (III) the negative entropy rises (the encoder grows
    more certain)."""
    rows = synthetic_transitions(16, 50, obs_dim=260, seed=2)
    train, val = EpisodeFrames.from_transitions(rows).split(0.25, 0)
    torch.manual_seed(0)
    m = StaticVAESVGP(encoder_cells=(64, 32), decoder_cells=(32, 64), num_inducing=64)
    res = fit_world_model(m, train, val, window=20, epochs=6, lr=2e-3, lr_gp=1e-2, batch_size=128,
                          batches_per_epoch=12, val_sequences=50, progress=False, noise_std=None)
    first, last = res.history[0], res.history[-1]
    assert last["train_recon"] < 0.8 * first["train_recon"]
    assert abs(last["train_recon"]) > 10 * abs(last["train_transition"])  # (I) dominates the loss
    assert last["train_transition"] < 0.1 * first["train_transition"]
    assert last["train_neg_entropy"] > first["train_neg_entropy"]
    assert "val_open_loop" in res.history[1] and "val_hold" in res.history[1]


def test_filter_is_history_free_and_its_gp_works_in_normalised_units():
    torch.manual_seed(0)
    m = StaticVAESVGP(encoder_cells=(16,), decoder_cells=(16,), num_inducing=20).eval()
    with torch.no_grad():
        m.latent_shift.copy_(torch.tensor([0.2, -0.3]))
        m.latent_scale.copy_(torch.tensor([1.7, 1.7]))
        m.gp_shift.copy_(torch.tensor([-0.1, 0.4]))
        m.gp_scale.copy_(torch.tensor([0.5, 2.5]))
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(2, 5, 260, generator=g)
    td = TensorDict({"observation": obs, "action": torch.randn(2, 5, 2, generator=g)}, [2, 5])
    mean, cov = m.filter(td)
    td2 = td.clone()
    td2["observation"][:, :2] = 0.0  # change the past: later latents must not move
    td2["action"] = torch.zeros(2, 5, 2)
    assert torch.equal(m.filter(td2)[0][:, 2:], mean[:, 2:])
    state, mu, c = m.filter_step(m.init_filter(), obs[0, 3], torch.zeros(2))
    assert torch.allclose(mu, mean[0, 3]) and torch.allclose(c, cov[0, 3])
    raw, _ = m.encode(obs[0])
    assert torch.allclose(mean[0], (raw - m.latent_shift) / m.latent_scale, atol=1e-6)
    # the normalised GP predicts the normalised image of the GP's prediction in raw latent units
    m.gp.eval()
    u = 0.03 * torch.randn(5, 2, generator=g)
    g_next, _ = m.gp.predict(m.to_gp_units(raw).double(), u.double())  # the GP works in its own units
    raw_next = g_next * m.gp_scale.double() + m.gp_shift.double()
    z_next, _ = m.latent_gp().eval().predict(mean[0].double(), u.double())
    s, c0 = m.latent_scale.double(), m.latent_shift.double()
    assert torch.allclose(z_next, (raw_next - c0) / s, atol=1e-4)
    assert m.gp.dtype == torch.float64


def test_decoder_reconstructs_observations_in_mm():
    m = StaticVAESVGP(encoder_cells=(8,), decoder_cells=(8,), num_inducing=8).eval()
    with torch.no_grad():
        m.obs_mean.fill_(3.0)
    out = m.decode(torch.zeros(4, 2))
    assert out.shape == (4, 260) and float(out.mean()) == pytest.approx(3.0, abs=1.0)


@pytest.mark.parametrize("norm", ["isotropic", "per_dim"])
def test_latent_normalisation_modes(norm):
    m = StaticVAESVGP(encoder_cells=(8,), decoder_cells=(8,), num_inducing=8, latent_norm=norm)
    g = torch.Generator().manual_seed(0)
    raw = torch.randn(5000, 2, generator=g) * torch.tensor([3.0, 0.5]) + torch.tensor([1.0, -2.0])
    m.set_latent_normalization_from(raw)
    z = m.normalize(raw)
    assert torch.allclose(z.mean(0), torch.zeros(2), atol=1e-4)
    if norm == "per_dim":
        assert torch.allclose(z.var(0), torch.ones(2), atol=1e-3)
    else:  # one scale: unit mean variance, the 6:1 aspect ratio kept
        assert float(z.var(0).mean()) == pytest.approx(1.0, abs=1e-3)
        assert float(z.std(0)[0] / z.std(0)[1]) == pytest.approx(6.0, rel=0.05)
