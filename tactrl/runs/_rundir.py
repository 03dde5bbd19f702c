"""A run's output folder (DESIGN §6): metrics/, checkpoints/, recordings/, plots/, summary.json."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from torchrl.record.loggers import Logger


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temp file + fsync + rename: readers see old or new, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, default=_jsonable) + "\n").encode())


def _jsonable(x: Any) -> Any:
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def guard_run_folder(root: str | Path, kind: str, own: Iterable[str], checkpoints: Iterable[str] = (),
                     resume: bool = False) -> None:
    """Refuse, before a run writes anything, a folder it could overwrite files in that tactrl did not write.

    Apart from Hydra's ``.hydra/``, ``*.log``, empty folders and the temp files of a killed atomic write,
    ``root`` must be empty, or hold only the entries a ``kind`` run writes (``own``) and be one to continue: one
    of its ``checkpoints`` (``checkpoints/<name>``) is there, or (``resume=true``) it stopped before its first
    checkpoint and wrote no ``summary.json``. ``FileExistsError`` naming the folder and what it holds otherwise."""
    root, own, checkpoints = Path(root), set(own), list(checkpoints)
    temp = [f".{name}." for name in own]  # what a killed atomic_write_bytes leaves: .<name>.<random>.tmp
    entries = sorted(p.name for p in root.iterdir() if p.name != ".hydra" and p.suffix != ".log" and
                     not (p.suffix == ".tmp" and p.name.startswith(tuple(temp))) and
                     (p.is_file() or any(q.is_file() for q in p.rglob("*")))) if root.is_dir() else []
    if not entries:
        return
    foreign = [e for e in entries if e not in own]
    if not foreign and any((root / "checkpoints" / f).is_file() for f in checkpoints):
        return
    if not foreign and checkpoints and "summary.json" not in entries:  # ours, stopped before its first checkpoint
        if resume:
            return
        raise FileExistsError(f"{root} holds an unfinished {kind} run: pass resume=true to continue it, or choose a "
                              "new hydra.run.dir")
    what = " to continue" if checkpoints else " (it does not resume: each run needs a folder of its own)"
    raise FileExistsError(f"{root} is not empty and not a {kind} run folder{what} (it holds {(foreign or entries)[:6]}): "
                          "refusing to write into it (tactrl overwrites no file it did not write); choose a new "
                          "hydra.run.dir")


class RunDir:
    """Paths and writers of one run folder; sub-folders are made on first use."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def _sub(self, name: str) -> Path:
        p = self.root / name
        p.mkdir(parents=True, exist_ok=True)
        return p

    @property
    def plots(self) -> Path:
        return self._sub("plots")

    @property
    def checkpoints(self) -> Path:
        return self._sub("checkpoints")

    @property
    def recordings(self) -> Path:
        return self._sub("recordings")

    @property
    def summary_path(self) -> Path:
        return self.root / "summary.json"

    def write_summary(self, summary: dict[str, Any]) -> Path:
        return atomic_write_json(self.summary_path, summary)

    def logger(self, kind: str = "csv") -> Logger:
        """A TorchRL logger writing under ``metrics/`` (``csv`` or ``tensorboard``)."""
        from ..config import ConfigError, validate_logger  # here: the config module sits above this room

        validate_logger(kind)
        if kind == "csv":
            from torchrl.record.loggers.csv import CSVLogger

            return CSVLogger(exp_name="metrics", log_dir=str(self.root))
        try:  # torchrl imports its tensorboard logger without tensorboard and fails when it is made
            from torchrl.record.loggers.tensorboard import TensorboardLogger

            return TensorboardLogger(exp_name="metrics", log_dir=str(self.root))
        except ImportError as err:
            raise ConfigError("logger.kind: tensorboard needs `pip install tensorboard`") from err
