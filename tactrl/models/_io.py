"""Trained models on disk: ``checkpoints/world_model.pt`` and ``checkpoints/latent_gp.pt`` of a run folder.

Both are written atomically (temp file + rename). A world model file records its kind, constructor config,
weights and a content hash of its state; a latent GP file records the hash and run folder of the world model
whose latents it was trained on, so :func:`load_latent_gp` can check that a world model and a GP belong
together.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch

from ._common import WorldModelBase
from ._errors import CheckpointMismatchError, ModelError
from ._svgp import LatentSVGP
from ._training import load_checkpoint, save_checkpoint

WORLD_MODEL_FILE = "world_model.pt"
LATENT_GP_FILE = "latent_gp.pt"
WORLD_MODEL_FORMAT = "tactrl.world_model/1"
LATENT_GP_FORMAT = "tactrl.latent_gp/1"


def state_hash(module: torch.nn.Module) -> str:
    """SHA-1 (16 hex digits) of a module's state dict: names, dtypes, shapes and values."""
    h = hashlib.sha1()
    for name, t in sorted(module.state_dict().items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.float().numpy().tobytes())
    return h.hexdigest()[:16]


def _file(path: str | Path, name: str) -> Path:
    p = Path(path)
    if p.is_dir():
        for cand in (p / "checkpoints" / name, p / name):
            if cand.is_file():
                return cand
        raise FileNotFoundError(f"{p}: no checkpoints/{name} in this folder (give a run folder or the file)")
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such file or run folder")
    return p


def save_world_model(path: str | Path, model: WorldModelBase, **extra: Any) -> Path:
    """Write ``model`` (kind, config, weights, state hash, ``extra``) atomically to ``path``."""
    return save_checkpoint(Path(path), {"format": WORLD_MODEL_FORMAT, "kind": model.kind, "config": model.config(),
                                        "state_dict": model.state_dict(), "state_hash": state_hash(model),
                                        "extra": extra})


def load_world_model(run_dir: str | Path) -> WorldModelBase:
    """The trained world model (``RSSMWorldModel`` or ``StaticVAESVGP``, eval mode) of a ``train_world_model``
    run folder (``checkpoints/world_model.pt``) or of that file. ``model.provenance`` holds what was saved with
    it (run folder, best epoch, state hash)."""
    from ._pipeline import build_world_model

    path = _file(run_dir, WORLD_MODEL_FILE)
    ckpt = load_checkpoint(path)
    if ckpt.get("format") != WORLD_MODEL_FORMAT:
        raise ModelError(f"{path} is not a tactrl world model (format {ckpt.get('format')!r})", key=str(path))
    model = build_world_model(ckpt["kind"], **ckpt["config"])
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    model.provenance = {"path": str(path), "state_hash": ckpt["state_hash"], **ckpt.get("extra", {})}
    return model


def save_latent_gp(path: str | Path, gp: LatentSVGP, world_model: WorldModelBase | None = None,
                   **extra: Any) -> Path:
    """Write ``gp`` (config, float64 weights, and the hash of the ``world_model`` it belongs to) to ``path``."""
    wm = None if world_model is None else {"kind": world_model.kind, "state_hash": state_hash(world_model),
                                           "config": world_model.config(),
                                           "run": getattr(world_model, "provenance", {}).get("run")}
    return save_checkpoint(Path(path), {"format": LATENT_GP_FORMAT, "config": gp.config(),
                                        "state_dict": gp.state_dict(), "dtype": str(gp.dtype), "world_model": wm,
                                        "extra": extra})


def load_latent_gp(run_dir: str | Path, world_model: WorldModelBase | None = None) -> LatentSVGP:
    """The :class:`LatentSVGP` (float64, eval mode) of a ``train_latent_gp`` run folder, of a
    ``train_world_model`` run (its latent GP), or of the file. With ``world_model``, check it is the one the GP
    was trained on (:class:`CheckpointMismatchError` otherwise). ``gp.provenance`` says which world model
    (kind, run folder, state hash) it belongs to."""
    path = _file(run_dir, LATENT_GP_FILE)
    ckpt = load_checkpoint(path)
    if ckpt.get("format") != LATENT_GP_FORMAT:
        raise ModelError(f"{path} is not a tactrl latent GP (format {ckpt.get('format')!r})", key=str(path))
    gp = LatentSVGP(**ckpt["config"]).double()
    state = {k: (v.double() if v.is_floating_point() else v) for k, v in ckpt["state_dict"].items()}
    gp.load_state_dict(state)
    gp.eval()
    gp.provenance = {"path": str(path), "world_model": ckpt.get("world_model"), **ckpt.get("extra", {})}
    if world_model is not None:
        saved = (ckpt.get("world_model") or {}).get("state_hash")
        have = state_hash(world_model)
        if saved != have:
            raise CheckpointMismatchError(f"{path} was trained on the world model with state hash {saved}, not on "
                                          f"this one ({have})", key="world_model")
    return gp
