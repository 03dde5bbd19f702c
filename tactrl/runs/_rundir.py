"""A run's output folder (DESIGN §6): metrics/, checkpoints/, recordings/, plots/, summary.json."""

from __future__ import annotations

import json
import os
import tempfile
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
        if kind == "csv":
            from torchrl.record.loggers.csv import CSVLogger

            return CSVLogger(exp_name="metrics", log_dir=str(self.root))
        if kind == "tensorboard":
            try:
                from torchrl.record.loggers.tensorboard import TensorboardLogger
            except ImportError as err:  # pragma: no cover - optional
                raise ImportError("logger=tensorboard needs `pip install tensorboard`") from err
            return TensorboardLogger(exp_name="metrics", log_dir=str(self.root))
        raise ValueError(f"logger.kind must be 'csv' or 'tensorboard', got {kind!r}")
