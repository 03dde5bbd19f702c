"""Replay buffers on memmap storage whose slice sampler yields fixed-length sequences (§3.4.2)."""

from __future__ import annotations

import json
from pathlib import Path

from torchrl.data import LazyMemmapStorage, SliceSampler, TensorDictReplayBuffer

TRAJ_KEY = ("collector", "traj_ids")


def sequence_buffer(
    storage_dir: str | Path | None,
    capacity: int,
    slice_len: int = 50,
    batch_size: int | None = None,
    traj_key: str | tuple[str, ...] = TRAJ_KEY,
) -> TensorDictReplayBuffer:
    """Memmap-backed buffer (memmaps under ``storage_dir/storage``) whose samples are ``slice_len``-step windows of one trajectory.

    Sampled batches are flat ``[batch_size]`` (``batch_size`` a multiple of ``slice_len``); reshape to
    ``[-1, slice_len]`` for sequences. Windows never cross a trajectory boundary (``strict_length``).
    """
    if capacity < 1:
        raise ValueError(f"capacity must be >= 1, got {capacity}")
    if slice_len < 1:
        raise ValueError(f"slice_len must be >= 1, got {slice_len}")
    scratch = None if storage_dir is None else str(Path(storage_dir) / "storage")
    storage = LazyMemmapStorage(capacity, scratch_dir=scratch)
    sampler = SliceSampler(slice_len=slice_len, traj_key=traj_key, strict_length=True)
    return TensorDictReplayBuffer(storage=storage, sampler=sampler,
                                  batch_size=batch_size if batch_size is not None else 4 * slice_len)


def save_buffer(buffer: TensorDictReplayBuffer, path: str | Path) -> Path:
    """Checkpoint ``buffer`` (storage, sampler, writer) to ``path``; in place when its memmaps live there."""
    path = Path(path)
    buffer.dumps(path)
    return path


def load_sequence_buffer(path: str | Path, slice_len: int = 50, batch_size: int | None = None) -> TensorDictReplayBuffer:
    """Reopen a buffer written by :func:`save_buffer` (memory-mapped, not read into RAM)."""
    path = Path(path)
    meta = path / "storage" / "storage_metadata.json"
    if not meta.is_file():
        raise FileNotFoundError(f"{path}: not a saved tactrl buffer (missing {meta.relative_to(path)})")
    length = int(json.loads(meta.read_text())["len"])
    buffer = sequence_buffer(None, capacity=max(length, 1), slice_len=slice_len, batch_size=batch_size)
    buffer.loads(path)
    return buffer
