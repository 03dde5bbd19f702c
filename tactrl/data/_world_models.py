"""The world-model jobs behind ``recipes/train_world_model.py``, ``train_latent_gp.py`` and
``compare_world_models.py``: data -> frames -> trained models -> §3.4.5 metric, checkpoints, plots, summary.

Run folder (DESIGN §6): ``checkpoints/`` (``world_model_train.pt`` / ``latent_gp_train.pt``: per-epoch training
state for ``resume=true``; ``world_model.pt`` / ``latent_gp.pt``: the trained models), ``metrics/`` (TorchRL
logger), ``plots/``, ``validation_errors.pt`` (per-sequence errors for fig. 3.11) and ``summary.json``.
"""

from __future__ import annotations

import io
import json
import logging
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from ..config import validate_threads
from ..models import (EpisodeFrames, LatentSVGP, ModelError, build_world_model, evaluate_open_loop, fit_latent_gp,
                      fit_world_model, load_world_model, open_loop_rollout, resolve_noise_std, save_latent_gp,
                      save_world_model, state_hash)
from ..runs import RunDir, atomic_write_bytes, guard_run_folder
from ._buffers import load_sequence_buffer

log = logging.getLogger(__name__)

WM_TRAIN = "world_model_train.pt"
GP_TRAIN = "latent_gp_train.pt"
ERRORS_FILE = "validation_errors.pt"
TRAIN_KEYS = ("epochs", "lr", "lr_gp", "batch_size", "val_every", "grad_clip", "batches_per_epoch", "obs_std_init")


# ---- config checks ----------------------------------------------------------------------------------------------
def _require(cond: bool, key: str, message: str) -> None:
    if not cond:
        raise ModelError(message, key=key)


def check_world_model_config(wm: dict) -> None:
    """Ranges and agreement of a ``world_model`` config, naming the key."""
    _require(wm.get("kind") in ("rssm", "static"), "world_model.kind", f"must be rssm or static, got {wm.get('kind')!r}")
    for k in ("obs_dim", "action_dim", "latent_dim", "epochs", "batch_size", "val_every"):
        _require(int(wm[k]) >= 1, f"world_model.{k}", f"must be >= 1, got {wm[k]}")
    for k in ("lr",) + (("lr_gp",) if wm["kind"] == "static" else ()):
        _require(float(wm[k]) > 0, f"world_model.{k}", f"must be > 0, got {wm[k]}")
    for k in ("encoder_cells", "decoder_cells"):
        _require(len(wm[k]) >= 1 and all(int(c) >= 1 for c in wm[k]), f"world_model.{k}",
                 f"must be a non-empty list of widths >= 1, got {wm[k]}")
    _require(wm.get("grad_clip") is None or float(wm["grad_clip"]) > 0, "world_model.grad_clip",
             f"must be > 0 or null, got {wm.get('grad_clip')}")
    _require(wm.get("batches_per_epoch") is None or int(wm["batches_per_epoch"]) >= 1, "world_model.batches_per_epoch",
             f"must be >= 1 or null, got {wm.get('batches_per_epoch')}")
    _require(wm["latent_norm"] in ("isotropic", "per_dim"), "world_model.latent_norm",
             f"must be isotropic or per_dim, got {wm['latent_norm']!r}")
    if wm["obs_std_init"] != "noise":
        try:
            ok = float(wm["obs_std_init"]) > 0
        except ValueError:
            ok = False
        _require(ok, "world_model.obs_std_init", f"must be 'noise' or a positive number, got {wm['obs_std_init']!r}")
    if wm["obs_std"] != "learned":
        try:
            ok = float(wm["obs_std"]) > 0
        except ValueError:
            ok = False
        _require(ok, "world_model.obs_std", f"must be 'learned' or a positive number, got {wm['obs_std']!r}")
    if wm["kind"] == "rssm":
        for k in ("belief_dim", "hidden_dim"):
            _require(int(wm[k]) >= 1, f"world_model.{k}", f"must be >= 1, got {wm[k]}")
        _require(float(wm["scale_lb"]) > 0, "world_model.scale_lb", f"must be > 0, got {wm['scale_lb']}")
        _require(float(wm["free_nats"]) >= 0, "world_model.free_nats", f"must be >= 0, got {wm['free_nats']}")
        _require(float(wm["kl_weight"]) >= 0, "world_model.kl_weight", f"must be >= 0, got {wm['kl_weight']}")
    else:
        _require(int(wm["num_inducing"]) >= 1, "world_model.num_inducing", f"must be >= 1, got {wm['num_inducing']}")
        _require(float(wm["noise_floor"]) > 0, "world_model.noise_floor", f"must be > 0, got {wm['noise_floor']}")


def check_latent_gp_config(gp: dict) -> None:
    for k in ("num_inducing", "epochs", "val_every", "batch_size"):
        _require(int(gp[k]) >= 1, f"latent_gp.{k}", f"must be >= 1, got {gp[k]}")
    _require(float(gp["lr"]) > 0, "latent_gp.lr", f"must be > 0, got {gp['lr']}")
    _require(float(gp["noise_floor"]) > 0, "latent_gp.noise_floor", f"must be > 0, got {gp['noise_floor']}")
    _require(gp.get("stride") is None or int(gp["stride"]) >= 1, "latent_gp.stride",
             f"must be >= 1 or null, got {gp.get('stride')}")
    _require(gp.get("batches_per_epoch") is None or int(gp["batches_per_epoch"]) >= 1, "latent_gp.batches_per_epoch",
             f"must be >= 1 or null, got {gp.get('batches_per_epoch')}")


def check_seed(value: Any, key: str) -> None:
    """A seed: an integer >= 0 (torch's and numpy's generators take no negative seed)."""
    _require(isinstance(value, int) and not isinstance(value, bool) and value >= 0, key,
             f"must be an integer seed >= 0, got {value!r}")


def check_data_config(data: dict, eval_cfg: dict) -> None:
    _require((data.get("buffer") is None) != (data.get("recordings") is None), "data.buffer",
             "give exactly one of data.buffer=<collect run>/buffer or data.recordings=<collect run>/recordings")
    _require(int(data["window"]) >= 2, "data.window", f"must be >= 2 frames, got {data['window']}")
    _require(0 < float(data["val_fraction"]) < 1, "data.val_fraction", f"must lie in (0, 1), got {data['val_fraction']}")
    _require(int(data["val_sequences"]) >= 1, "data.val_sequences", f"must be >= 1, got {data['val_sequences']}")
    _require(data.get("max_episodes") is None or int(data["max_episodes"]) >= 2, "data.max_episodes",
             f"must be >= 2 (a train/validation split by episode) or null, got {data.get('max_episodes')}")
    std = data["augment"].get("noise_std_mm")
    _require(std is None or float(std) >= 0, "data.augment.noise_std_mm", f"must be >= 0 or null, got {std}")
    check_seed(data["split_seed"], "data.split_seed")
    check_seed(eval_cfg["seed"], "eval.seed")
    ws = list(eval_cfg["windows"])
    _require(len(ws) >= 1 and all(int(w) >= 2 for w in ws), "eval.windows", f"must be window lengths >= 2, got {ws}")
    _require(int(eval_cfg["sequences"]) >= 1, "eval.sequences", f"must be >= 1, got {eval_cfg['sequences']}")


# ---- data -------------------------------------------------------------------------------------------------------
def load_model_frames(data: dict, obs_dim: int, action_dim: int) -> tuple[EpisodeFrames, dict[str, Any]]:
    """Frames of ``data.buffer`` (a collect buffer) or ``data.recordings`` (MCAP recordings via McapDataset),
    checked against the model's sizes and the window length (:class:`ModelError` naming the key)."""
    key = "buffer" if data.get("buffer") is not None else "recordings"
    path = Path(data[key])
    if not path.exists():
        raise ModelError(f"{path} does not exist", key=f"data.{key}")
    if key == "buffer":
        rows = load_sequence_buffer(path)[:]
    else:
        from ..record import McapDataset

        rows = McapDataset(path)[:]
    source = {key: str(path.resolve())}
    name = f"data.{key}={path}"
    action_key = data.get("action_key", "action")
    frames = EpisodeFrames.from_transitions(rows, action_key=tuple(action_key.split("/")) if "/" in action_key
                                            else action_key, obs_dim=obs_dim, action_dim=action_dim, source=name)
    if data.get("max_episodes") is not None and frames.num_episodes > int(data["max_episodes"]):
        frames = frames.select(range(int(data["max_episodes"])))
    frames.require_window(int(data["window"]))
    source.update(episodes=frames.num_episodes, frames=len(frames))
    return frames, source


def _split(frames: EpisodeFrames, data: dict) -> tuple[EpisodeFrames, EpisodeFrames, torch.Tensor | None]:
    train, val = frames.split(float(data["val_fraction"]), int(data["split_seed"]))
    aug = data["augment"]
    noise = None
    if aug["noise"]:
        noise = resolve_noise_std(train, "auto" if aug.get("noise_std_mm") is None else float(aug["noise_std_mm"]))
    return train, val, noise


def _model_kwargs(wm: dict) -> dict[str, Any]:
    kw = {k: v for k, v in wm.items() if k not in TRAIN_KEYS and k != "kind"}
    if kw.get("obs_std") != "learned":
        kw["obs_std"] = float(kw["obs_std"])
    return kw


def _set_threads(threads: int | None) -> None:
    if validate_threads(threads) is not None:
        torch.set_num_threads(threads)


_OWN_ENTRIES = {".hydra", "checkpoints", "metrics", "plots", "summary.json", ERRORS_FILE}  # what a model run writes


def _guard_fresh(run: RunDir, files: list[str], resume: bool) -> None:
    """Refuse a run folder this job would overwrite files in that it did not write (nothing is written yet):
    :func:`~tactrl.runs.guard_run_folder`; one holding a training checkpoint ``files`` needs ``resume=true``."""
    guard_run_folder(run.root, "world-model", _OWN_ENTRIES, files, resume)
    existing = [f for f in files if (run.root / "checkpoints" / f).is_file()]
    if existing and not resume:
        raise FileExistsError(f"{run.root / 'checkpoints'} already holds {existing}: pass resume=true to continue "
                              "this run, or run in a new folder")


# ---- train_world_model --------------------------------------------------------------------------------------------
def train_world_model_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run ``recipes/train_world_model.py`` in ``run_dir``; returns (and writes) ``summary.json``."""
    start = time.perf_counter()
    c = OmegaConf.to_container(cfg, resolve=True)
    wm, gp_cfg, data, ev = c["world_model"], c["latent_gp"], c["data"], c["eval"]
    check_seed(c["seed"], "seed")
    check_world_model_config(wm)
    check_latent_gp_config(gp_cfg)
    check_data_config(data, ev)
    _set_threads(c.get("threads"))
    run = RunDir(run_dir)
    _guard_fresh(run, [WM_TRAIN, GP_TRAIN], bool(c["resume"]))
    seed = int(c["seed"])
    frames, source = load_model_frames(data, int(wm["obs_dim"]), int(wm["action_dim"]))
    train, val, noise = _split(frames, data)
    window = int(data["window"])
    val.require_window(max(int(w) for w in ev["windows"]), key="eval.windows")
    torch.manual_seed(seed)
    model = build_world_model(wm["kind"], **_model_kwargs(wm))
    logger = run.logger(c["logger"]["kind"])
    fingerprint = {"kind": wm["kind"], "model": model.config(), "seed": seed, "source": source,
                   "train": {k: wm.get(k) for k in TRAIN_KEYS if k != "epochs"},
                   "data": {k: v for k, v in data.items() if k not in ("buffer", "recordings")}}
    log.info("training %s on %d train / %d validation episodes (%s)", wm["kind"], train.num_episodes,
             val.num_episodes, source)
    wm_result = fit_world_model(
        model, train, val, window=window, epochs=int(wm["epochs"]), lr=float(wm["lr"]), lr_gp=wm.get("lr_gp"),
        batch_size=int(wm["batch_size"]), val_every=int(wm["val_every"]), val_sequences=int(data["val_sequences"]),
        grad_clip=wm.get("grad_clip"), batches_per_epoch=wm.get("batches_per_epoch"),
        obs_std_init=wm["obs_std_init"] if wm["obs_std_init"] == "noise" else float(wm["obs_std_init"]),
        reverse=bool(data["augment"]["reverse"]), noise_std=noise, seed=seed, checkpoint=run.checkpoints / WM_TRAIN,
        fingerprint=fingerprint, logger=logger, progress=bool(c["progress"]), resume=bool(c["resume"]))
    model.provenance = {"run": str(run.root)}
    save_world_model(run.checkpoints / "world_model.pt", model, run=str(run.root), best_epoch=wm_result.best_epoch,
                     data=data, source=source, seed=seed)
    gp_result = None
    if wm["kind"] == "rssm":
        gp, gp_result = _fit_gp(model, train, val, noise, data, gp_cfg, seed, run, logger, bool(c["progress"]),
                                bool(c["resume"]), source)
    else:
        gp = model.latent_gp().double().eval()
    save_latent_gp(run.checkpoints / "latent_gp.pt", gp, model, run=str(run.root), seed=seed,
                   trained="jointly (static model)" if wm["kind"] == "static" else "train_latent_gp stage")
    summary = _evaluate_and_report(run, model, gp, val, ev, c["plots"], wm["kind"], seed, wm_result, gp_result)
    summary.update(_data_summary(source, train, val, noise, data))
    summary["wall_seconds"] = time.perf_counter() - start
    summary["threads"] = torch.get_num_threads()
    run.write_summary(summary)
    log.info("%s: validation %s -> %s", wm["kind"], {w: round(v["median"], 4) for w, v in summary["validation"].items()},
             run.root)
    return summary


def _fit_gp(model, train, val, noise, data, gp_cfg, seed, run, logger, progress, resume, source):
    fingerprint = {"latent_gp": {k: v for k, v in gp_cfg.items() if k != "epochs"}, "world_model": state_hash(model),
                   "seed": seed, "source": source,
                   "data": {k: v for k, v in data.items() if k not in ("buffer", "recordings")}}
    return fit_latent_gp(
        model, train, val, window=int(data["window"]), stride=gp_cfg.get("stride"),
        num_inducing=int(gp_cfg["num_inducing"]), epochs=int(gp_cfg["epochs"]), lr=float(gp_cfg["lr"]),
        batch_size=int(gp_cfg["batch_size"]), val_every=int(gp_cfg["val_every"]),
        val_sequences=int(data["val_sequences"]), predicts_increment=bool(gp_cfg["predicts_increment"]),
        noise_floor=float(gp_cfg["noise_floor"]), reverse=bool(data["augment"]["reverse"]) and gp_cfg["augmented"],
        noise_std=noise if gp_cfg["augmented"] else None, seed=seed, checkpoint=run.checkpoints / GP_TRAIN,
        fingerprint=fingerprint, logger=logger, progress=progress, resume=resume,
        batches_per_epoch=gp_cfg.get("batches_per_epoch"))


def _data_summary(source, train, val, noise, data) -> dict[str, Any]:
    return {"data": {**source, "train_episodes": train.num_episodes, "val_episodes": val.num_episodes,
                     "window": int(data["window"]), "reverse": bool(data["augment"]["reverse"]),
                     "noise_std_mm_median": None if noise is None else float(noise.median())}}


# ---- train_latent_gp ------------------------------------------------------------------------------------------------
def train_latent_gp_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run ``recipes/train_latent_gp.py checkpoint=<world model run>`` in ``run_dir``."""
    start = time.perf_counter()
    c = OmegaConf.to_container(cfg, resolve=True)
    gp_cfg, ev = c["latent_gp"], c["eval"]
    check_seed(c["seed"], "seed")
    check_latent_gp_config(gp_cfg)
    _set_threads(c.get("threads"))
    wm_run = Path(c["checkpoint"])
    if not (wm_run / "checkpoints" / "world_model.pt").is_file():
        raise ModelError(f"{wm_run} holds no checkpoints/world_model.pt (give a train_world_model run folder)",
                         key="checkpoint")
    model = load_world_model(wm_run)
    data = dict(model.provenance["data"])
    if c.get("buffer") is not None or c.get("recordings") is not None:
        data.update(buffer=c.get("buffer"), recordings=c.get("recordings"))
    check_data_config(data, ev)
    run = RunDir(run_dir)
    _guard_fresh(run, [GP_TRAIN], bool(c["resume"]))
    seed = int(c["seed"])
    frames, source = load_model_frames(data, model.obs_dim, model.action_dim)
    train, val, noise = _split(frames, data)
    val.require_window(max(int(w) for w in ev["windows"]), key="eval.windows")
    torch.manual_seed(seed)
    logger = run.logger(c["logger"]["kind"])
    model.provenance["run"] = str(wm_run.resolve())
    gp, gp_result = _fit_gp(model, train, val, noise, data, gp_cfg, seed, run, logger, bool(c["progress"]),
                            bool(c["resume"]), source)
    save_latent_gp(run.checkpoints / "latent_gp.pt", gp, model, run=str(run.root), seed=seed,
                   world_model_run=str(wm_run.resolve()))
    summary = _evaluate_and_report(run, model, gp, val, ev, c["plots"], model.kind, seed, None, gp_result)
    summary.update(_data_summary(source, train, val, noise, data))
    summary["world_model_run"] = str(wm_run.resolve())
    summary["wall_seconds"] = time.perf_counter() - start
    run.write_summary(summary)
    return summary


# ---- evaluation, plots, summary -----------------------------------------------------------------------------------
def _evaluate_and_report(run: RunDir, model, gp: LatentSVGP, val: EpisodeFrames, ev: dict, plots: dict, kind: str,
                         seed: int, wm_result, gp_result) -> dict[str, Any]:
    windows = [int(w) for w in ev["windows"]]
    errors, summ, starts = evaluate_open_loop(model, gp, val, windows, int(ev["sequences"]), int(ev["seed"]))
    buf = io.BytesIO()
    torch.save({"model": kind, "seed": seed, "starts": starts,
                "windows": {w: {"errors": e, "hold": h} for w, (e, h) in errors.items()}}, buf)
    atomic_write_bytes(run.root / ERRORS_FILE, buf.getvalue())
    history = {}
    summary: dict[str, Any] = {"model": kind, "seed": seed, "validation": summ}
    if wm_result is not None:
        history["world_model"] = wm_result.history
        summary["world_model"] = {"best_epoch": wm_result.best_epoch, "best_value": wm_result.best_value,
                                  "epochs": len(wm_result.history), "resumed_from_epoch": wm_result.resumed_from}
    if gp_result is not None:
        history["latent_gp"] = gp_result.history
        summary["latent_gp"] = {"best_epoch": gp_result.best_epoch, "best_open_loop": gp_result.best_value,
                                "epochs": len(gp_result.history), "resumed_from_epoch": gp_result.resumed_from,
                                "num_inducing": gp.num_inducing}
    summary["history"] = history
    if plots["enabled"]:
        try:
            world_model_plots(run.plots, model, gp, val, starts, errors, history, kind, seed, plots)
        except Exception as err:  # noqa: BLE001 - plots never lose a finished training
            log.warning("plots failed (%s: %s); the models and summary are saved", type(err).__name__, err)
    return summary


def _grid(obs_dim: int) -> np.ndarray:
    """Marker positions (mm) for plots: the default GelSight grid when it has the right size."""
    from ..sensors import GelSightParams, marker_grid_mm

    p = GelSightParams()
    if int(p.rows) * int(p.cols) * 2 == obs_dim:
        return marker_grid_mm(int(p.rows), int(p.cols), p.spacing_mm)
    m = obs_dim // 2
    cols = int(math.ceil(math.sqrt(m)))
    return np.stack(np.meshgrid(np.arange(cols), np.arange(-(-m // cols))), -1).reshape(-1, 2)[:m].astype(float)


@torch.no_grad()
def world_model_plots(folder: Path, model, gp: LatentSVGP, val: EpisodeFrames, starts: torch.Tensor, errors: dict,
                      history: dict, kind: str, seed: int, plots: dict) -> None:
    """Learning curves, latent space, field reconstruction and the per-run box plot under ``folder``."""
    from ..viz import plot_field_reconstruction, plot_latent_space, plot_training_curves, plot_open_loop_boxes

    label = f"{kind} seed {seed}"
    if "world_model" in history and kind == "static":
        plot_training_curves({label: history["world_model"]}, [
            ("train_recon", "(I) reconstruction NLL"), ("train_transition", "(II) GP transition NLL"),
            ("train_neg_entropy", "(III) negative entropy"), (["val_open_loop", "val_hold"], "validation: open-loop")],
            folder / "learning_curves.png", title="static model (fig. 3.5)")
    else:
        panels = [("train_nll", "latent SVGP: negative ELBO"), (["val_open_loop", "val_hold"], "validation: open-loop")]
        hist = {label: history.get("latent_gp", [])}
        if "world_model" in history:
            plot_training_curves({label: history["world_model"]}, [
                (["train_recon", "val_recon"], "(I) reconstruction NLL"), (["train_kl", "val_kl"], "(II) KL")],
                folder / "learning_curves_rssm.png", title="RSSM (fig. 3.8, left)")
        plot_training_curves(hist, panels, folder / "learning_curves.png", title="latent SVGP (fig. 3.8)")
    w_max = max(errors)
    n_traj = min(int(plots["trajectories"]), starts.numel())
    pick = starts[torch.linspace(0, starts.numel() - 1, n_traj).round().long()]
    z, a = model.window_latents(val, pick, w_max)
    rec = open_loop_rollout(z[:, 0].to(gp.dtype), a.to(gp.dtype), gp).float()
    err_pick = (rec[:, 1:] - z[:, 1:]).norm(dim=-1).mean(-1)
    hi = int(err_pick.argsort()[len(err_pick) // 2])  # a median trajectory, not a cherry-picked one
    cloud_starts = val.window_starts(w_max, stride=w_max)
    zc, _ = model.window_latents(val, cloud_starts, w_max)
    idx = (cloud_starts.reshape(-1, 1) + torch.arange(w_max)).reshape(-1)
    st = val.frames.get("state", None) if val.has_state else None
    d = None if st is None else st.get("cable_length")[idx].numpy()
    al = None if st is None else st.get("cable_angle")[idx].numpy()
    plot_latent_space(zc.reshape(-1, model.latent_dim).numpy(), d, al, z.numpy(), rec.numpy(),
                      folder / "latent_space.png", highlight=hi,
                      title=f"{label}: latent space (validation) and open-loop reconstructions")
    # marker fields of the highlighted window: original, decoded GP mean, decoded GP samples
    win = val.windows(pick[hi:hi + 1], w_max)
    obs = win.get("observation")[0]
    act = a[hi:hi + 1].to(gp.dtype)
    zm = rec[hi:hi + 1]
    g = torch.Generator().manual_seed(seed)
    samples = [z[hi:hi + 1, 0].to(gp.dtype).expand(int(plots["gp_samples"]), -1)]
    for t in range(1, w_max):
        mean, var = gp.predict(samples[-1], act[:, t].expand(samples[-1].shape[0], -1))
        samples.append(mean + var.sqrt() * torch.randn(mean.shape, generator=g, dtype=mean.dtype))
    zs = torch.stack(samples, 1).float()  # [S, W, n_x]
    if kind == "rssm":
        _, _, beliefs = model.filter_embedded(model.embed(obs[None, :1]), win.get("action")[:, :1])
        h0 = beliefs[:, 0]
        hm = model.beliefs_along(zm, win.get("action"), h0)
        hs = model.beliefs_along(zs, win.get("action").expand(zs.shape[0], -1, -1), h0.expand(zs.shape[0], -1))
        fm, fs = model.decode(zm, hm)[0], model.decode(zs, hs)
    else:
        fm, fs = model.decode(zm)[0], model.decode(zs)
    k = np.linspace(0, w_max - 1, int(plots["fields"])).round().astype(int)
    grid = _grid(model.obs_dim)
    shape = (-1, model.obs_dim // 2, 2)
    plot_field_reconstruction(grid, obs[k].reshape(shape).numpy(), fm[k].reshape(shape).numpy(),
                              fs[:, k].reshape(fs.shape[0], len(k), -1, 2).numpy(), [0.2 * float(i) for i in k],
                              folder / "field_reconstruction.png",
                              title=f"{label}: original (top) vs decoded open-loop GP prediction (bottom)")
    plot_open_loop_boxes({kind: {w: e.numpy() for w, (e, _) in errors.items()}}, folder / "open_loop_errors.png",
                         hold={kind: {w: h.numpy() for w, (_, h) in errors.items()}},
                         title=f"{label}: open-loop latent error on {starts.numel()} validation sequences")


# ---- compare_world_models ----------------------------------------------------------------------------------------
def check_sweep_folder(sweep: str | Path) -> None:
    """Refuse a sweep folder whose ``summary.json`` or figures compare_world_models would replace but did not
    write (its summary holds ``validation``, ``per_seed`` and ``runs``): ``FileExistsError`` naming the file."""
    sweep = Path(sweep)
    try:
        prev = json.loads((sweep / "summary.json").read_text()) if (sweep / "summary.json").is_file() else None
    except (OSError, ValueError):
        prev = {}
    ours = isinstance(prev, dict) and {"validation", "per_seed", "runs"} <= set(prev)
    figures = [p for p in (sweep / "plots").glob("*") if p.is_file()] if (sweep / "plots").is_dir() else []
    if not ours and (prev is not None or figures):
        raise FileExistsError(f"{sweep / 'summary.json' if prev is not None else figures[0]} was not written by "
                              "compare_world_models: refusing to replace it; choose a new hydra.sweep.dir")


def compare_world_model_runs(runs: list[Path], out_dir: str | Path) -> dict[str, Any]:
    """Pool the per-sequence errors of finished ``train_world_model`` runs by model over seeds; write fig. 3.11
    (``plots/fig3_11_open_loop_errors.png``), per-model learning curves over seeds and ``summary.json``."""
    from ..models import summarize_errors
    from ..viz import plot_training_curves, plot_open_loop_boxes

    check_sweep_folder(out_dir)
    out = RunDir(out_dir)
    pooled: dict[str, dict[int, list]] = {}
    hold: dict[str, dict[int, list]] = {}
    per_seed: dict[str, dict[str, Any]] = {}
    histories: dict[str, dict[str, list]] = {}
    paths: dict[str, list[str]] = {}
    for r in sorted(runs):
        f = r / ERRORS_FILE
        if not f.is_file() or not (r / "summary.json").is_file():
            log.warning("compare: %s has no finished results; skipped", r)
            continue
        res = torch.load(f, weights_only=False)
        summ = json.loads((r / "summary.json").read_text())
        kind, seed = res["model"], int(res["seed"])
        for w, d in res["windows"].items():
            pooled.setdefault(kind, {}).setdefault(int(w), []).append(d["errors"])
            hold.setdefault(kind, {}).setdefault(int(w), []).append(d["hold"])
        per_seed.setdefault(kind, {})[str(seed)] = summ["validation"]
        hist = summ.get("history", {})
        histories.setdefault(kind, {})[f"seed {seed}"] = hist.get("world_model" if kind == "static" else "latent_gp", [])
        paths.setdefault(kind, []).append(str(r))
    if not pooled:
        raise ModelError(f"no finished train_world_model runs among {[str(r) for r in runs]}")
    err = {k: {w: torch.cat(v) for w, v in d.items()} for k, d in pooled.items()}
    hld = {k: {w: torch.cat(v) for w, v in d.items()} for k, d in hold.items()}
    validation = {k: summarize_errors({w: (err[k][w], hld[k][w]) for w in err[k]}) for k in err}
    summary: dict[str, Any] = {"validation": validation, "per_seed": per_seed, "runs": paths}
    if "rssm" in validation and "static" in validation:
        summary["rssm_over_static_median"] = {
            w: validation["rssm"][w]["median"] / validation["static"][w]["median"]
            for w in validation["rssm"] if w in validation["static"] and validation["static"][w]["median"] > 0}
    out.write_summary(summary)  # before the figures: a sweep folder with them holds our summary
    plot_open_loop_boxes({k: {w: e.numpy() for w, e in d.items()} for k, d in err.items()},
                         out.plots / "fig3_11_open_loop_errors.png",
                         hold={k: {w: h.numpy() for w, h in d.items()} for k, d in hld.items()},
                         title="fig. 3.11: open-loop latent error, validation sequences pooled over seeds")
    for kind, hist in histories.items():
        if kind == "static":
            panels = [("train_recon", "(I) reconstruction NLL"), ("train_transition", "(II) GP transition NLL"),
                      ("train_neg_entropy", "(III) negative entropy"), ("val_open_loop", "validation loss")]
            title = "static model over seeds (fig. 3.5)"
        else:
            panels = [("train_nll", "SVGP negative ELBO"), ("val_open_loop", "validation loss")]
            title = "sequential model: latent SVGP over seeds (fig. 3.8)"
        plot_training_curves(hist, panels, out.plots / f"learning_curves_{kind}.png", title=title)
    return summary


class CompareWorldModels(Callback):
    """Hydra callback: after a ``train_world_model`` multirun, pool its jobs into fig. 3.11 in the sweep folder."""

    @staticmethod
    def _or_exit(fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)``; a refusal ends the sweep with one line and exit 2 (Hydra turns a callback's exception
        into a warning and exit 0; ``SystemExit`` it lets through)."""
        try:
            return fn(*args)
        except (FileExistsError, ModelError) as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._or_exit(check_sweep_folder, config.hydra.sweep.dir)  # before any job trains

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep = Path(config.hydra.sweep.dir)
        runs = [p for p in sweep.iterdir() if p.is_dir() and (p / ".hydra").is_dir()]
        summary = self._or_exit(compare_world_model_runs, runs, sweep)
        log.info("compare_world_models: %s -> %s", {k: {w: round(v["median"], 4) for w, v in d.items()}
                                                    for k, d in summary["validation"].items()}, sweep)
