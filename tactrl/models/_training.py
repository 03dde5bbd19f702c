"""An epoch loop with atomic per-epoch checkpoints and exact resume, shared by every training stage.

Exact resume: each epoch seeds torch's global RNG from ``(seed, stage, epoch)`` before drawing batches and
reparameterisation noise, and a checkpoint written atomically after every epoch holds the module, the
optimiser, the history and the best state. A run killed mid-epoch resumes from the last finished epoch and
reproduces the uninterrupted run's parameters exactly (same data, config and thread count). The checkpoint
carries a fingerprint of everything that shapes the result; a resume under another model or config fails
naming the first key that differs.
"""

from __future__ import annotations

import copy
import io
import math
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm

from ..runs import atomic_write_bytes
from ._errors import CheckpointMismatchError, ModelError


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> ``{"a.b.c": leaf}``."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, name + "."))
        else:
            out[name] = list(v) if isinstance(v, tuple) else v
    return out


def check_fingerprint(saved: Mapping[str, Any], current: Mapping[str, Any], where: str | Path) -> None:
    """Raise :class:`CheckpointMismatchError` naming the first key whose value differs (or is missing)."""
    a, b = flatten(saved), flatten(current)
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b or a[key] != b[key]:
            have = a.get(key, "<absent>")
            want = b.get(key, "<absent>")
            raise CheckpointMismatchError(f"the checkpoint {where} was written with {key}={have!r}, this run has "
                                          f"{key}={want!r}; resume with the checkpoint's config or start a new run "
                                          "folder", key=key)


def save_checkpoint(path: Path, payload: dict) -> Path:
    buf = io.BytesIO()
    torch.save(payload, buf)
    return atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: Path) -> dict:
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # noqa: BLE001 - any unreadable file
        raise ModelError(f"cannot read checkpoint {path}: {err}", key=str(path)) from err


def epoch_seed(seed: int, stage: str, epoch: int) -> int:
    return (int(seed) * 1_000_003 + zlib.crc32(stage.encode()) + 7919 * int(epoch)) % (2**63 - 1)


@dataclass
class StageResult:
    """What a stage leaves: per-epoch records (``train_*``, ``val_*``), and the best epoch by ``select``."""

    history: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int | None = None
    best_value: float | None = None
    best_state: dict | None = None
    resumed_from: int = 0


class TrainingStage:
    """``epochs`` epochs of ``step`` over ``batches(epoch)`` with ``optimizer``; ``validate(epoch)`` every
    ``val_every`` epochs (and at the last); the best epoch by the validation value ``select`` is kept.

    Args:
        name: stage name (metrics prefix, RNG stream, progress label).
        module: everything whose state the stage owns (saved and restored).
        step: batch -> ``{"loss": tensor, term: tensor...}``; ``loss`` is minimised.
        checkpoint: the file to write after every epoch (``None``: no checkpoints, no resume).
        fingerprint: mapping compared on resume.
        grad_clip: max gradient norm (``None``: no clipping).
        on_epoch_end: called with ``(epoch, record)`` after each checkpoint (tests interrupt here).
    """

    def __init__(self, name: str, module: nn.Module, optimizer: torch.optim.Optimizer, *, epochs: int, seed: int,
                 batches: Callable[[int], Iterable[Any]], batches_per_epoch: int,
                 step: Callable[[Any], dict[str, torch.Tensor]], validate: Callable[[int], dict[str, float]] | None,
                 val_every: int, select: str | None, checkpoint: Path | None, fingerprint: Mapping[str, Any],
                 logger: Any | None = None, progress: bool = True, grad_clip: float | None = None,
                 on_epoch_end: Callable[[int, dict], None] | None = None) -> None:
        if epochs < 1 or val_every < 1 or batches_per_epoch < 1:
            raise ModelError(f"epochs, val_every and batches per epoch must be >= 1, got {epochs}, {val_every}, "
                             f"{batches_per_epoch}", key=name)
        self.name, self.module, self.optimizer = name, module, optimizer
        self.epochs, self.seed, self.val_every = int(epochs), int(seed), int(val_every)
        self.batches, self.batches_per_epoch, self.step = batches, int(batches_per_epoch), step
        self.validate, self.select = validate, select
        self.checkpoint = None if checkpoint is None else Path(checkpoint)
        self.fingerprint = dict(fingerprint)
        self.logger, self.progress, self.grad_clip = logger, progress, grad_clip
        self.on_epoch_end = on_epoch_end

    def run(self, resume: bool = False) -> StageResult:
        result = StageResult()
        start = 0
        if resume and self.checkpoint is not None and self.checkpoint.is_file():
            ckpt = load_checkpoint(self.checkpoint)
            check_fingerprint(ckpt["fingerprint"], self.fingerprint, self.checkpoint)
            if ckpt["epoch"] > self.epochs:
                raise CheckpointMismatchError(f"the checkpoint {self.checkpoint} is at epoch {ckpt['epoch']}, past "
                                              f"this run's {self.epochs} epochs", key=f"{self.name}.epochs")
            self.module.load_state_dict(ckpt["module"])
            self.optimizer.load_state_dict(ckpt["optimizer"])
            result = StageResult(list(ckpt["history"]), ckpt["best_epoch"], ckpt["best_value"], ckpt["best_state"],
                                 resumed_from=int(ckpt["epoch"]))
            start = int(ckpt["epoch"])
        params = [p for g in self.optimizer.param_groups for p in g["params"]]
        bar = tqdm(total=self.epochs * self.batches_per_epoch, initial=start * self.batches_per_epoch,
                   desc=self.name, unit="batch", disable=not self.progress, mininterval=2.0)
        try:
            for epoch in range(start + 1, self.epochs + 1):
                torch.manual_seed(epoch_seed(self.seed, self.name, epoch))
                self.module.train()
                sums: dict[str, float] = {}
                n = 0
                for i, batch in enumerate(self.batches(epoch)):
                    terms = self.step(batch)
                    loss = terms["loss"]
                    if not bool(torch.isfinite(loss)):
                        raise ModelError(f"non-finite training loss ({float(loss)}) at epoch {epoch}, batch {i}; "
                                         "lower the learning rate or check the data", key=self.name)
                    self.optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    if self.grad_clip is not None:
                        torch.nn.utils.clip_grad_norm_(params, self.grad_clip)
                    self.optimizer.step()
                    for k, v in terms.items():
                        sums[k] = sums.get(k, 0.0) + float(v.detach() if torch.is_tensor(v) else v)
                    n += 1
                    bar.update(1)
                    if n % 10 == 0:
                        bar.set_postfix(epoch=epoch, loss=f"{sums['loss'] / n:.4g}")
                record: dict[str, float] = {"epoch": epoch, **{f"train_{k}": v / max(n, 1) for k, v in sums.items()}}
                if self.validate is not None and (epoch % self.val_every == 0 or epoch == self.epochs):
                    self.module.eval()
                    with torch.random.fork_rng():
                        torch.manual_seed(epoch_seed(self.seed, self.name + "/val", epoch))
                        record.update({f"val_{k}": float(v) for k, v in self.validate(epoch).items()})
                    self.module.train()
                    key = f"val_{self.select}" if self.select else None
                    if key is not None and key in record and math.isfinite(record[key]) and (
                            result.best_value is None or record[key] < result.best_value):
                        result.best_epoch, result.best_value = epoch, record[key]
                        result.best_state = copy.deepcopy(self.module.state_dict())
                result.history.append(record)
                if self.logger is not None:
                    for k, v in record.items():
                        if k != "epoch":
                            self.logger.log_scalar(f"{self.name}/{k}", v, step=epoch)
                if self.checkpoint is not None:
                    save_checkpoint(self.checkpoint, {
                        "fingerprint": self.fingerprint, "epoch": epoch, "module": self.module.state_dict(),
                        "optimizer": self.optimizer.state_dict(), "history": result.history,
                        "best_epoch": result.best_epoch, "best_value": result.best_value,
                        "best_state": result.best_state})
                if self.on_epoch_end is not None:
                    self.on_epoch_end(epoch, record)
        finally:
            bar.close()
        if result.best_state is None:  # no validation: the last epoch is the result
            result.best_epoch = self.epochs
            result.best_state = copy.deepcopy(self.module.state_dict())
        return result
