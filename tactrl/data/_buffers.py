"""Replay buffers on memmap storage whose slice sampler yields fixed-length sequences (§3.4.2)."""

from __future__ import annotations

import json
from pathlib import Path

from tensordict import TensorDict
from torchrl.data import LazyMemmapStorage, SliceSampler, TensorDictReplayBuffer

from ..runs import atomic_write_json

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


def load_sequence_buffer(
    path: str | Path, slice_len: int = 50, batch_size: int | None = None, length: int | None = None
) -> TensorDictReplayBuffer:
    """Reopen a buffer written by :func:`save_buffer` in place (torchrl's ``ReplayBuffer.loads``): its memmaps
    stay on disk and writable, further ``extend`` calls append after the saved rows, and :func:`save_buffer`
    to the same ``path`` only refreshes metadata.

    ``length``: keep only the first ``length`` rows (a resumed run drops a partly written tail); the cut is
    made on disk, so it holds for every later reopening.
    """
    path = Path(path)
    meta = path / "storage" / "storage_metadata.json"
    if not meta.is_file():
        raise FileNotFoundError(f"{path}: not a saved tactrl buffer (missing {meta.relative_to(path)})")
    try:
        saved = int(json.loads(meta.read_text())["len"])
    except (ValueError, KeyError) as err:
        if length is None:
            raise ValueError(f"{meta}: unreadable buffer metadata ({err}); the buffer was not saved completely "
                             "(pass length= from a checkpoint to reopen its first rows)") from err
        saved = int(length)  # torchrl writes this file in place: a kill mid-write leaves it cut short
    rows = TensorDict.load_memmap(path / "storage").shape[0]
    n = saved if length is None else int(length)
    if not 0 <= n <= min(saved, rows):
        raise ValueError(f"{path}: length must be in [0, {saved}], got {length}")
    if length is not None:
        cut_saved_buffer(path, n)
    buffer = sequence_buffer(path, capacity=rows, slice_len=slice_len, batch_size=batch_size)
    buffer.loads(path)
    return buffer


def cut_saved_buffer(path: str | Path, n: int) -> None:
    """Make the buffer saved at ``path`` hold its first ``n`` rows, with the writer appending at row ``n``.

    Upstream gap: torchrl (0.15) has no public call to shorten a storage (``Storage`` has no ``set_len`` /
    ``truncate``, only ``empty``; its length lives in the private ``_len``, the writer's position in
    ``_cursor``). The one public route is the checkpoint that ``ReplayBuffer.loads`` reads, so this rewrites
    its length fields: ``storage/storage_metadata.json`` ``len`` and ``writer/metadata.json`` ``cursor`` and
    ``write_count``. Each file is replaced atomically, the two one after the other: a kill between them leaves
    a half cut that the next call completes (a resumed collect run makes that call every time).
    ``tests/data/test_collect_buffer.py::test_when_torchrl_changes_the_checkpoint_fields_cut_saved_buffer_edits_expect_failure``
    fails if torchrl renames these files or fields or stops reading them.
    """
    path = Path(path)
    storage, writer = path / "storage" / "storage_metadata.json", path / "writer" / "metadata.json"
    try:
        meta = json.loads(storage.read_text())
    except ValueError:  # cut short by a kill mid-write: torchrl's other fields are fixed for a TensorDict storage
        meta = {"metadata": {}, "is_pytree": False}
    rows = TensorDict.load_memmap(path / "storage").shape[0]
    atomic_write_json(storage, {**meta, "len": int(n)})
    wmeta = json.loads(writer.read_text()) if writer.is_file() else {}
    atomic_write_json(writer, {**wmeta, "cursor": int(n) % rows, "write_count": int(n)})
