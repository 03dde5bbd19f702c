"""Replay buffers on memmap storage whose slice sampler yields fixed-length sequences (§3.4.2)."""

from __future__ import annotations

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
    """Memmap-backed buffer whose samples are ``slice_len``-step windows of one trajectory.

    Sampled batches are flat ``[batch_size]`` (``batch_size`` a multiple of ``slice_len``); reshape to
    ``[-1, slice_len]`` for sequences. Windows never cross a trajectory boundary (``strict_length``).
    """
    if capacity < 1:
        raise ValueError(f"capacity must be >= 1, got {capacity}")
    if slice_len < 1:
        raise ValueError(f"slice_len must be >= 1, got {slice_len}")
    storage = LazyMemmapStorage(capacity, scratch_dir=None if storage_dir is None else str(storage_dir))
    sampler = SliceSampler(slice_len=slice_len, traj_key=traj_key, strict_length=True)
    return TensorDictReplayBuffer(storage=storage, sampler=sampler,
                                  batch_size=batch_size if batch_size is not None else 4 * slice_len)
