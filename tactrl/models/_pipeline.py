"""Training and evaluation procedures of §3.4.3–3.4.5 on :class:`EpisodeFrames`.

- :func:`fit_world_model`: the static model on transition pairs (30 epochs, Adam 5e-4 networks / 1e-3 GP,
  validation every 2 by the open-loop metric) or the RSSM on windows from a TorchRL ``SliceSampler`` (26
  epochs, 5e-4, validation ELBO every 2), both on the §3.4.2-augmented training split; then the latent
  normalisation of §3.4.5 is fitted on the training split.
- :func:`fit_latent_gp`: the latent SVGP (100 inducing points, 5e-3, 40 epochs, validation every 2) on the
  world model's latent trajectories of the training split.
- :func:`evaluate_open_loop`: the §3.4.5 comparison metric over validation windows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gpytorch
import torch

from ._common import WorldModelBase
from ._data import EpisodeFrames, action_scale, estimate_noise_std, observation_stats
from ._errors import ModelError
from ._metric import hold_last_error, open_loop_error, summarize_errors, window_errors
from ._rssm import RSSMWorldModel
from ._static import StaticVAESVGP
from ._svgp import LatentSVGP
from ._training import StageResult, TrainingStage

WORLD_MODELS = {"rssm": RSSMWorldModel, "static": StaticVAESVGP}


def build_world_model(kind: str, **kwargs: Any) -> WorldModelBase:
    """A fresh ``"rssm"`` or ``"static"`` world model from its constructor arguments."""
    if kind not in WORLD_MODELS:
        raise ModelError(f"must be one of {sorted(WORLD_MODELS)}, got {kind!r}", key="world_model.kind")
    return WORLD_MODELS[kind](**kwargs)


def select_windows(frames: EpisodeFrames, window: int, count: int | None, seed: int) -> torch.Tensor:
    """Start frames ``[K]`` of up to ``count`` distinct windows (all when ``None`` or fewer exist), drawn with
    ``seed`` and sorted."""
    frames.require_window(window)
    starts = frames.window_starts(window)
    if count is not None and count < starts.numel():
        g = torch.Generator().manual_seed(int(seed))
        starts = starts[torch.randperm(starts.numel(), generator=g)[:count]].sort().values
    return starts


def resolve_noise_std(train: EpisodeFrames, noise: str | float | None) -> torch.Tensor | None:
    """``"auto"`` -> :func:`estimate_noise_std`; a float -> that std (mm) for every dimension; ``None``/0 -> off."""
    if noise is None:
        return None
    if isinstance(noise, str):
        if noise != "auto":
            raise ModelError(f"must be 'auto', a std in mm, or null, got {noise!r}", key="data.augment.noise_std_mm")
        return estimate_noise_std(train)
    if float(noise) < 0:
        raise ModelError(f"must be >= 0, got {noise}", key="data.augment.noise_std_mm")
    return None if float(noise) == 0 else torch.full((train.obs_dim,), float(noise))


@torch.no_grad()
def fit_latent_normalization(model: WorldModelBase, frames: EpisodeFrames, window: int,
                             max_windows: int = 4000) -> None:
    """Fit the §3.4.5 latent normalisation to raw filter means over non-overlapping windows of ``frames``."""
    model.latent_shift.zero_()
    model.latent_scale.fill_(1.0)
    starts = frames.window_starts(window, stride=window)
    if starts.numel() == 0:
        starts = frames.window_starts(min(window, int(frames.lengths.max())))
    starts = starts[:: max(1, starts.numel() // max_windows)]
    z, _ = model.window_latents(frames, starts, window if starts.numel() else 2)
    model.set_latent_normalization_from(z.reshape(-1, model.latent_dim))


def fit_world_model(model: WorldModelBase, train: EpisodeFrames, val: EpisodeFrames, *, window: int = 50,
                    epochs: int, lr: float, lr_gp: float | None = None, batch_size: int, val_every: int = 2,
                    val_sequences: int | None = 1000, grad_clip: float | None = 100.0,
                    batches_per_epoch: int | None = None, reverse: bool = True,
                    noise_std: torch.Tensor | None = None, obs_std_init: str | float = "noise", seed: int = 0, checkpoint: Path | None = None,
                    fingerprint: Mapping[str, Any] | None = None, logger: Any | None = None, progress: bool = True,
                    resume: bool = False, on_epoch_end: Callable[[int, dict], None] | None = None) -> StageResult:
    """Train ``model`` (in place; it ends holding the best validation epoch's weights and the latent
    normalisation). ``batch_size``: windows (RSSM) or transition pairs (static) per batch; an epoch is one
    pass's worth of them (``batches_per_epoch`` caps it). ``obs_std_init``: start of a learned observation std,
    ``"noise"`` (the estimated sensor noise, :meth:`WorldModelBase.init_obs_std`) or a std in standardised
    units. Returns the stage's history."""
    for data, name in ((train, "training"), (val, "validation")):
        data.require_window(window)
        if data.obs_dim != model.obs_dim:
            raise ModelError(f"the {name} data has observations of size {data.obs_dim}, the model expects "
                             f"obs_dim={model.obs_dim}", key="world_model.obs_dim")
        if data.action_dim != model.action_dim:
            raise ModelError(f"the {name} data has actions of size {data.action_dim}, the model expects "
                             f"action_dim={model.action_dim}", key="world_model.action_dim")
    model.set_data_stats(*observation_stats(train), action_scale(train))
    if obs_std_init == "noise":
        model.init_obs_std(estimate_noise_std(train))
    else:
        model.init_obs_std(torch.full((model.obs_dim,), float(obs_std_init)) * model.obs_scale, floor=1e-6)
    aug = train.augmented(reverse, noise_std, seed)
    val_starts = select_windows(val, window, val_sequences, seed=0)
    if isinstance(model, RSSMWorldModel):
        buffer = aug.sequence_buffer(window, batch_size)
        n_batches = batches_per_epoch or max(1, math.ceil(aug.window_starts(window).numel() / batch_size))

        def batches(epoch: int):
            for _ in range(n_batches):
                yield buffer.sample().reshape(batch_size, window)

        val_td = val.windows(val_starts, window)

        def validate(epoch: int) -> dict[str, float]:
            with torch.no_grad():
                return {k: float(v) for k, v in model.elbo_terms(val_td).items()}

        step = model.elbo_terms
        optimizer = torch.optim.Adam(model.parameters(), lr=lr)
        select = "loss"
    elif isinstance(model, StaticVAESVGP):
        pairs = aug.pair_starts()
        n_pairs = int(pairs.numel())
        n_batches = batches_per_epoch or max(1, math.ceil(n_pairs / batch_size))
        sample = pairs[torch.randperm(n_pairs)[: max(4 * model.num_inducing, 2048)]]  # (a resume overwrites it)
        obs = aug.frames.get("observation")
        model.init_gp(obs[sample], obs[sample + 1], aug.frames.get("action")[sample + 1])

        def batches(epoch: int):
            perm = torch.randperm(n_pairs)
            for i in range(n_batches):
                idx = perm[(i * batch_size) % n_pairs:][:batch_size]
                yield aug.windows(pairs[idx], 2)

        val_pairs = val.windows(select_windows(val, 2, 4096, seed=1), 2)

        def validate(epoch: int) -> dict[str, float]:
            with torch.no_grad():
                terms = {k: float(v) for k, v in model.elbo_terms(val_pairs, num_data=n_pairs).items()}
                fit_latent_normalization(model, train, window, max_windows=300)  # a sample suffices here
                z, a = model.window_latents(val, val_starts, window)
                gp = model.latent_gp().eval()
                terms["open_loop"] = float(open_loop_error(z, a, gp).mean())
                terms["hold"] = float(hold_last_error(z).mean())
            return terms

        def step(batch):
            return model.elbo_terms(batch, num_data=n_pairs)

        optimizer = torch.optim.Adam([{"params": model.network_parameters(), "lr": lr},
                                      {"params": list(model.gp.parameters()), "lr": lr_gp if lr_gp else lr}])
        select = "open_loop"
    else:
        raise ModelError(f"unknown world model {type(model).__name__}")
    stage = TrainingStage("world_model", model, optimizer, epochs=epochs, seed=seed, batches=batches,
                          batches_per_epoch=n_batches, step=step, validate=validate, val_every=val_every,
                          select=select, checkpoint=checkpoint, fingerprint=fingerprint or {}, logger=logger,
                          progress=progress, grad_clip=grad_clip, on_epoch_end=on_epoch_end)
    result = stage.run(resume)
    model.load_state_dict(result.best_state)
    model.eval()
    fit_latent_normalization(model, train, window)
    return result


def latent_transitions(model: WorldModelBase, frames: EpisodeFrames, window: int, stride: int):
    """Normalised latent transitions of ``frames``' windows: ``x`` ``[N, n_x]``, ``u`` ``[N, n_u]``, ``x_next``."""
    starts = frames.window_starts(window, stride)
    if starts.numel() == 0:
        raise ModelError(f"no window of {window} frames in the training data", key="data.window")
    z, a = model.window_latents(frames, starts, window)
    n_x, n_u = z.shape[-1], a.shape[-1]
    return z[:, :-1].reshape(-1, n_x), a[:, 1:].reshape(-1, n_u), z[:, 1:].reshape(-1, n_x)


def fit_latent_gp(model: WorldModelBase, train: EpisodeFrames, val: EpisodeFrames, *, window: int = 50,
                  stride: int | None = None, num_inducing: int = 100, epochs: int = 40, lr: float = 5e-3,
                  batch_size: int = 512, val_every: int = 2, val_sequences: int | None = 1000,
                  predicts_increment: bool = True, noise_floor: float = 1e-6, reverse: bool = True,
                  noise_std: torch.Tensor | None = None, seed: int = 0, checkpoint: Path | None = None,
                  fingerprint: Mapping[str, Any] | None = None, logger: Any | None = None, progress: bool = True,
                  resume: bool = False, batches_per_epoch: int | None = None,
                  on_epoch_end: Callable[[int, dict], None] | None = None) -> tuple[LatentSVGP, StageResult]:
    """Train a float64 :class:`LatentSVGP` on ``model``'s normalised latent trajectories of ``train``
    (augmented as the world model was, windows every ``stride`` frames, default ``window``); validation is the
    open-loop metric on ``val`` windows. Returns the GP (best validation epoch, eval mode) and the history."""
    model.eval()
    frames = train.augmented(reverse, noise_std, seed)
    x, u, x_next = latent_transitions(model, frames, window, stride or window)
    x, u, x_next = x.double(), u.double(), x_next.double()
    xu = torch.cat([x, u], -1)
    shift, scale = xu.mean(0), xu.std(0).clamp_min(1e-6)
    n = x.shape[0]
    g = torch.Generator().manual_seed(int(seed))
    pick = torch.randperm(n, generator=g)[:num_inducing]
    if pick.numel() < num_inducing:
        pick = torch.cat([pick, torch.randint(n, (num_inducing - pick.numel(),), generator=g)])
    torch.manual_seed(int(seed))
    gp = LatentSVGP(model.latent_dim, model.action_dim, num_inducing, predicts_increment=predicts_increment,
                    noise_floor=noise_floor, inducing_init=((xu[pick] - shift) / scale).float()).double()
    gp.set_input_normalization(shift, scale)
    targets = gp.targets(x, x_next)
    gp.init_hyperparameters(gp.gp_inputs(x, u), targets)
    mll = gpytorch.mlls.VariationalELBO(gp.likelihood, gp.model, num_data=n)
    n_batches = batches_per_epoch or max(1, math.ceil(n / batch_size))

    def batches(epoch: int):
        perm = torch.randperm(n)
        for i in range(n_batches):
            yield perm[(i * batch_size) % n:][:batch_size]

    def step(idx):
        loss = -mll(gp(x[idx], u[idx]), targets[idx])
        return {"loss": loss, "nll": loss.detach()}

    val_starts = select_windows(val, window, val_sequences, seed=0)
    z_val, a_val = model.window_latents(val, val_starts, window)
    z_val, a_val = z_val.double(), a_val.double()
    xv, uv, xvn = z_val[:, :-1].reshape(-1, model.latent_dim), a_val[:, 1:].reshape(-1, model.action_dim), \
        z_val[:, 1:].reshape(-1, model.latent_dim)
    hold = float(hold_last_error(z_val).mean())

    def validate(epoch: int) -> dict[str, float]:
        gp.eval()
        mean, var = gp.predict(xv, uv)
        nll = 0.5 * (((xvn - mean).pow(2) / var) + var.log() + math.log(2 * math.pi)).sum(-1).mean()
        return {"open_loop": float(open_loop_error(z_val, a_val, gp).mean()), "hold": hold, "nll": float(nll)}

    optimizer = torch.optim.Adam(gp.parameters(), lr=lr)
    stage = TrainingStage("latent_gp", gp, optimizer, epochs=epochs, seed=seed, batches=batches,
                          batches_per_epoch=n_batches, step=step, validate=validate, val_every=val_every,
                          select="open_loop", checkpoint=checkpoint, fingerprint=fingerprint or {}, logger=logger,
                          progress=progress, grad_clip=None, on_epoch_end=on_epoch_end)
    result = stage.run(resume)
    gp.load_state_dict(result.best_state)
    gp.eval()
    return gp, result


@torch.no_grad()
def evaluate_open_loop(model: WorldModelBase, gp: LatentSVGP, frames: EpisodeFrames,
                       windows: Sequence[int] = (30, 40, 50), sequences: int | None = 50_000, seed: int = 0,
                       chunk: int = 4096) -> tuple[dict[int, tuple[torch.Tensor, torch.Tensor]], dict, torch.Tensor]:
    """§3.4.5: per-window open-loop and hold errors on up to ``sequences`` distinct ``max(windows)``-frame
    windows of ``frames`` (the validation split), each window length using the first frames of each sequence.

    Returns ``(errors {window: (err [K], hold [K])}, summary {"30": {...}}, starts [K])``.
    """
    model.eval()
    gp.eval()
    w_max = max(int(w) for w in windows)
    starts = select_windows(frames, w_max, sequences, seed)
    feats = model.frame_features(frames.frames.get("observation"))
    parts: dict[int, list] = {int(w): ([], []) for w in windows}
    for c in range(0, starts.numel(), chunk):
        z, a = model.window_latents(frames, starts[c:c + chunk], w_max, features=feats)
        for w, (e, h) in window_errors(z.to(gp.dtype), a.to(gp.dtype), gp, windows).items():
            parts[w][0].append(e)
            parts[w][1].append(h)
    errors = {w: (torch.cat(e), torch.cat(h)) for w, (e, h) in parts.items()}
    return errors, summarize_errors(errors), starts
