"""RSSMWorldModel: filter forms agree, bad input, and latent dynamics learnt on a known 2-D system."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from tactrl.models import (EpisodeFrames, ModelError, RSSMWorldModel, evaluate_open_loop, fit_latent_gp,
                           fit_world_model, synthetic_transitions)


def _model(**kw) -> RSSMWorldModel:
    torch.manual_seed(0)
    return RSSMWorldModel(encoder_cells=(32,), decoder_cells=(32,), hidden_dim=16, **kw).eval()


def _td(b=3, t=7, obs_dim=260) -> TensorDict:
    g = torch.Generator().manual_seed(1)
    return TensorDict({"observation": torch.randn(b, t, obs_dim, generator=g),
                       "action": 0.03 * torch.randn(b, t, 2, generator=g)}, batch_size=[b, t])


def test_filter_step_batched_and_fused_equal_the_sequence_filter():
    m = _model()
    with torch.no_grad():
        m.latent_shift.copy_(torch.tensor([0.3, -0.1]))
        m.latent_scale.fill_(2.0)
        m.obs_scale.fill_(1.5)
        m.action_scale.fill_(0.03)
    td = _td()
    mean, cov = m.filter(td)
    assert mean.shape == (3, 7, 2) and cov.shape == (3, 7, 2, 2)
    assert torch.all(torch.linalg.eigvalsh(cov) > 0)
    state = m.init_filter((3,))
    for t in range(7):
        state, mu, c = m.filter_step(state, td["observation"][:, t], td["action"][:, t])
        assert torch.allclose(mu, mean[:, t], atol=1e-5) and torch.allclose(c, cov[:, t], atol=1e-6)
    state = m.init_filter()
    for t in range(7):  # unbatched: the fused numpy path
        state, mu, c = m.filter_step(state, td["observation"][1, t], td["action"][1, t])
        assert torch.allclose(mu, mean[1, t], atol=1e-5) and torch.allclose(c, cov[1, t], atol=1e-6)


def test_fused_path_follows_parameter_updates():
    m = _model()
    td = _td(1, 3)
    m.filter_step(m.init_filter(), td["observation"][0, 0], td["action"][0, 0])
    with torch.no_grad():
        for p in m.posterior.parameters():
            p.add_(0.1)
    _, mu, _ = m.filter_step(m.init_filter(), td["observation"][0, 0], td["action"][0, 0])
    assert torch.allclose(mu, m.filter(td)[0][0, 0], atol=1e-5)


def test_when_observation_size_differs_expect_error_naming_both_sizes():
    m = _model()
    with pytest.raises(ModelError, match="size 200, the model expects 260"):
        m.filter(_td(obs_dim=200))
    with pytest.raises(ModelError, match="size 200, the model expects 260"):
        m.filter_step(m.init_filter(), torch.zeros(200), torch.zeros(2))


def test_when_a_filter_input_is_not_finite_expect_error_naming_sequence_and_step():
    td = _td()
    td["action"][2, 4, 0] = float("inf")
    with pytest.raises(ModelError) as err:
        _model().filter(td)
    assert err.value.episode == 2 and err.value.step == 4 and err.value.key == "action"
    with pytest.raises(ModelError, match="non-finite observation"):
        _model().filter_step(_model().init_filter(), torch.full((260,), float("nan")), torch.zeros(2))


def test_elbo_terms_are_per_step_and_do_not_grow_with_the_batch():
    m = _model()
    small, big = _td(2, 5), _td(8, 5)
    torch.manual_seed(0)
    a = m.elbo_terms(small)
    torch.manual_seed(0)
    b = m.elbo_terms(big)
    # per-step NLL of 260 standardised dims is O(260), not O(B * T * 260)
    assert 100 < float(a["recon"]) < 2000 and float(b["recon"]) < 2 * float(a["recon"])
    assert float(a["kl"]) >= 0


def _synthetic_split():
    rows = synthetic_transitions(30, 60, obs_dim=260, seed=0)
    return EpisodeFrames.from_transitions(rows).split(0.25, 0)


def test_rssm_latent_dynamics_beat_the_hold_last_state_baseline():
    """Known system: a velocity-commanded 2-D point seen through a fixed random nonlinear 260-D map. Holding
    the state is off by the distance travelled (it grows linearly over a window: ~0.8 normalised units over 20
    frames here); a latent model that learned the commanded motion stays near the truth. The margin 0.6x
    leaves room: after 60 training batches the RSSM + latent SVGP reach ~0.3x (measured 0.25 / 0.79)."""
    train, val = _synthetic_split()
    torch.manual_seed(0)
    m = RSSMWorldModel(encoder_cells=(64,), decoder_cells=(64,), hidden_dim=32)
    fit_world_model(m, train, val, window=20, epochs=4, lr=3e-3, batch_size=16, batches_per_epoch=15,
                    val_sequences=100, progress=False)
    gp, _ = fit_latent_gp(m, train, val, window=20, num_inducing=50, epochs=6, lr=1e-2, batch_size=256,
                          val_sequences=100, progress=False)
    _, summ, _ = evaluate_open_loop(m, gp, val, windows=(10, 20), sequences=300)
    assert summ["20"]["median"] < 0.6 * summ["20"]["hold_median"], summ
    assert summ["10"]["median"] < summ["10"]["hold_median"], summ
    # the latent normalisation of §3.4.5: unit RMS spread, zero mean over the training split
    z, _ = m.window_latents(train, train.window_starts(20, 20), 20)
    z = z.reshape(-1, 2)
    assert float(z.mean(0).abs().max()) < 0.05 and float(z.var(0).mean()) == pytest.approx(1.0, rel=0.05)


@pytest.mark.slow
def test_full_size_rssm_beats_hold_by_a_wide_margin():
    """The paper's sizes (encoder 512-256-128, belief 8) on the same known system, longer training."""
    train, val = _synthetic_split()
    torch.manual_seed(0)
    m = RSSMWorldModel()
    fit_world_model(m, train, val, window=20, epochs=8, lr=5e-4, batch_size=16, batches_per_epoch=30,
                    val_sequences=100, progress=False)
    gp, _ = fit_latent_gp(m, train, val, window=20, epochs=10, lr=5e-3, batch_size=256, val_sequences=100,
                          progress=False)
    _, summ, _ = evaluate_open_loop(m, gp, val, windows=(10, 20), sequences=300)
    assert summ["20"]["median"] < 0.5 * summ["20"]["hold_median"], summ
