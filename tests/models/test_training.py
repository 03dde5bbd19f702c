"""Exact resume after an interruption; a resume under another model or config fails naming the key."""

from __future__ import annotations

import pytest
import torch

from tactrl.models import (CheckpointMismatchError, EpisodeFrames, RSSMWorldModel, StaticVAESVGP, fit_latent_gp,
                           fit_world_model, load_latent_gp, load_world_model, save_latent_gp, save_world_model,
                           synthetic_transitions)


class Interrupt(Exception):
    pass


@pytest.fixture(scope="module")
def split():
    rows = synthetic_transitions(8, 30, obs_dim=260, seed=3)
    return EpisodeFrames.from_transitions(rows).split(0.25, 0)


def _rssm():
    torch.manual_seed(0)
    return RSSMWorldModel(encoder_cells=(16,), decoder_cells=(16,), hidden_dim=8)


def _static():
    torch.manual_seed(0)
    return StaticVAESVGP(encoder_cells=(16,), decoder_cells=(16,), num_inducing=16)


KW = dict(window=10, epochs=3, lr=1e-3, batch_size=4, batches_per_epoch=3, val_every=2, val_sequences=10,
          progress=False, noise_std=torch.full((260,), 0.01), seed=5)


def _interrupt_after(n):
    def hook(epoch, record):
        if epoch == n:
            raise Interrupt

    return hook


@pytest.mark.parametrize("make,lr_gp", [(_rssm, None), (_static, 1e-2)])
def test_resume_after_an_interruption_reaches_the_uninterrupted_parameters(tmp_path, split, make, lr_gp):
    train, val = split
    ref = make()
    r_ref = fit_world_model(ref, train, val, lr_gp=lr_gp, checkpoint=tmp_path / "a.pt", fingerprint={"k": 1}, **KW)
    killed = make()
    with pytest.raises(Interrupt):
        fit_world_model(killed, train, val, lr_gp=lr_gp, checkpoint=tmp_path / "b.pt", fingerprint={"k": 1},
                        on_epoch_end=_interrupt_after(1), **KW)
    resumed = make()  # a fresh process would build the model anew
    r_res = fit_world_model(resumed, train, val, lr_gp=lr_gp, checkpoint=tmp_path / "b.pt", fingerprint={"k": 1},
                            resume=True, **KW)
    assert r_res.resumed_from == 1
    sa, sb = ref.state_dict(), resumed.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k
    assert [h["train_loss"] for h in r_ref.history] == [h["train_loss"] for h in r_res.history]
    # the final, last-epoch checkpoints agree too
    ca, cb = torch.load(tmp_path / "a.pt", weights_only=False), torch.load(tmp_path / "b.pt", weights_only=False)
    for k in ca["module"]:
        assert torch.equal(ca["module"][k], cb["module"][k]), k


def test_latent_gp_resume_reaches_the_uninterrupted_parameters(tmp_path, split):
    train, val = split
    m = _rssm()
    fit_world_model(m, train, val, **KW)
    kw = dict(window=10, num_inducing=12, epochs=3, batch_size=64, val_sequences=10, progress=False, seed=2)
    gp_ref, _ = fit_latent_gp(m, train, val, checkpoint=tmp_path / "g1.pt", **kw)
    with pytest.raises(Interrupt):
        fit_latent_gp(m, train, val, checkpoint=tmp_path / "g2.pt", on_epoch_end=_interrupt_after(2), **kw)
    gp_res, res = fit_latent_gp(m, train, val, checkpoint=tmp_path / "g2.pt", resume=True, **kw)
    assert res.resumed_from == 2
    for k, v in gp_ref.state_dict().items():
        assert torch.equal(v, gp_res.state_dict()[k]), k


def test_when_resuming_another_config_expect_error_naming_the_key(tmp_path, split):
    train, val = split
    fit_world_model(_rssm(), train, val, checkpoint=tmp_path / "c.pt",
                    fingerprint={"kind": "rssm", "model": {"belief_dim": 8}}, **{**KW, "epochs": 1})
    with pytest.raises(CheckpointMismatchError, match="model.belief_dim") as err:
        fit_world_model(_rssm(), train, val, checkpoint=tmp_path / "c.pt", resume=True,
                        fingerprint={"kind": "rssm", "model": {"belief_dim": 16}}, **KW)
    assert err.value.key == "model.belief_dim"
    with pytest.raises(CheckpointMismatchError, match="kind='rssm'.*kind='static'"):
        fit_world_model(_static(), train, val, checkpoint=tmp_path / "c.pt", resume=True, lr_gp=1e-2,
                        fingerprint={"kind": "static", "model": {"belief_dim": 8}}, **KW)


def test_saved_models_reload_and_a_gp_checks_its_world_model(tmp_path, split):
    train, val = split
    m = _rssm()
    fit_world_model(m, train, val, **{**KW, "epochs": 1})
    gp, _ = fit_latent_gp(m, train, val, window=10, num_inducing=8, epochs=1, batch_size=64, val_sequences=5,
                          progress=False)
    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    save_world_model(tmp_path / "run" / "checkpoints" / "world_model.pt", m, run="x")
    save_latent_gp(tmp_path / "run" / "checkpoints" / "latent_gp.pt", gp, m)
    m2 = load_world_model(tmp_path / "run")
    td = val.windows(val.window_starts(10)[:3], 10)
    assert torch.equal(m.filter(td)[0], m2.filter(td)[0]) and m2.provenance["run"] == "x"
    gp2 = load_latent_gp(tmp_path / "run", world_model=m2)
    x, u = torch.zeros(2, 2, dtype=torch.float64), torch.zeros(2, 2, dtype=torch.float64)
    assert torch.equal(gp.predict(x, u)[0], gp2.predict(x, u)[0]) and gp2.dtype == torch.float64
    other = _rssm()
    with pytest.raises(CheckpointMismatchError, match="state hash"):
        load_latent_gp(tmp_path / "run", world_model=other)
