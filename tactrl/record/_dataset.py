"""``McapDataset``: recordings as a TorchRL offline dataset on memmap (after ``MinariExperienceReplay``)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.data import SliceSampler, TensorStorage
from torchrl.data.datasets.common import BaseDatasetExperienceReplay
from torchrl.data.replay_buffers import ImmutableDatasetWriter, RandomSampler, Sampler

from ._errors import RecordingError, RecordingLossWarning
from ._reader import iter_episodes, recording_files
from ._recorder import TRAJ_KEY
from ._schema import as_topic

MARKER = ".tactrl-mcap-dataset"  # written into every dataset root tactrl builds


class McapDataset(BaseDatasetExperienceReplay):
    """Episodes of one recording or a folder of them, on memmap, sampled like any TorchRL buffer.

    Every episode (each intact piece of a damaged one) becomes a contiguous run of transitions with
    ``("next", ...)`` and a dataset-wide trajectory id under ``("collector","traj_ids")`` (so
    :class:`~torchrl.data.SliceSampler` never crosses episodes); ``("recording","file")`` and
    ``("recording","episode")`` say where it came from, and a recorded ``("collector","traj_ids")`` moves
    to ``("recording","traj_ids")``. Files are streamed (two passes: count, then fill), never loaded whole.

    Args:
        paths: an ``.mcap`` file, a folder of them, or a list.
        batch_size: samples per :meth:`sample` (default ``4 * slice_len``).
        slice_len: with the default sampler, sample ``slice_len``-step windows of one episode
            (``SliceSampler(strict_length=True)``); ``None``: uniform transitions.
        root: folder of the memmap (default ``$TACTRL_CACHE/mcap/<fingerprint>``, ``$TACTRL_CACHE`` defaulting
            to ``~/.cache/tactrl``), reused while the files and filters are unchanged. A rebuild (``rebuild=True``)
            replaces it only if tactrl made it or it is empty, never one holding an input recording
            (``RecordingError`` otherwise), and builds in a temporary sibling folder renamed into place.
        topics, start_s, end_s, strict: as in :func:`tactrl.record.iter_episodes`.
        min_length: drop pieces shorter than this (with a warning), e.g. ``slice_len``.
    """

    FILE_KEY, EPISODE_KEY, RECORDED_TRAJ_KEY, TRAJ_KEY = (("recording", "file"), ("recording", "episode"),
                                                          ("recording", "traj_ids"), TRAJ_KEY)

    def __init__(self, paths: str | Path | Iterable[str | Path], batch_size: int | None = None, *,
                 slice_len: int | None = None, root: str | Path | None = None,
                 topics: Iterable[str | Iterable[str]] | None = None, start_s: float | None = None,
                 end_s: float | None = None, strict: bool = False, min_length: int = 1,
                 rebuild: bool = False, sampler: Sampler | None = None, transform: Callable | None = None,
                 prefetch: int | None = None, pin_memory: bool = False) -> None:
        self.files = recording_files(paths)
        self.filters = {"topics": None if topics is None else sorted({as_topic(t) for t in topics}),
                        "start_s": start_s, "end_s": end_s, "strict": strict, "min_length": int(min_length)}
        stamps = "".join(f"{f.resolve()}|{f.stat().st_size}|{f.stat().st_mtime_ns}\n" for f in self.files)
        self.fingerprint = hashlib.sha1((json.dumps(self.filters, sort_keys=True) + stamps).encode()).hexdigest()[:16]
        cache = Path(os.environ.get("TACTRL_CACHE") or Path.home() / ".cache" / "tactrl") / "mcap"
        self.root = Path(root) if root is not None else cache / self.fingerprint
        if rebuild or not self._is_downloaded():
            self._build()
        self.episodes = self._meta()["episodes"]
        if sampler is None:
            sampler = (SliceSampler(slice_len=int(slice_len), traj_key=TRAJ_KEY, strict_length=True)
                       if slice_len else RandomSampler())
        super().__init__(storage=TensorStorage(TensorDict.load_memmap(self.data_path)), sampler=sampler,
                         writer=ImmutableDatasetWriter(), batch_size=4 * int(slice_len) if batch_size is None and
                         slice_len else batch_size, transform=transform, prefetch=prefetch, pin_memory=pin_memory)

    # BaseDatasetExperienceReplay
    @property
    def data_path_root(self) -> Path:
        return self.root

    @property
    def data_path(self) -> Path:
        return self.root / "data"

    @property
    def meta_path(self) -> Path:
        return self.root / "episodes.json"

    def _meta(self) -> dict | None:  # episodes.json, written last: a folder with it holds a whole dataset
        try:
            meta = json.loads(self.meta_path.read_text())
        except (OSError, ValueError):
            return None
        return meta if isinstance(meta, dict) and {"fingerprint", "episodes"} <= meta.keys() else None

    def _is_downloaded(self) -> bool:
        return (self._meta() or {}).get("fingerprint") == self.fingerprint

    def _episodes(self, count_only: bool):
        kw = {k: self.filters[k] for k in ("topics", "start_s", "end_s", "strict")}
        return ((i, ep) for i, f in enumerate(self.files) for ep in iter_episodes(f, count_only=count_only, **kw))

    def _check_replaceable(self) -> None:  # root may be deleted: absent, empty, or ours and holding no input
        root = self.root
        if not root.exists() and not root.is_symlink():
            return
        if inside := [f for f in self.files if f.resolve().is_relative_to(root.resolve())]:
            raise RecordingError(f"dataset root holds the input recording {inside[0]}; refusing to delete it",
                                 path=root)
        if not root.is_dir() or not ((root / MARKER).is_file() or not any(root.iterdir()) or self._meta()):
            raise RecordingError(f"not a tactrl dataset folder; refusing to delete it (it holds neither "
                                 f"{self.meta_path.name} nor {MARKER}, and is not empty)", path=root)

    def _build(self) -> None:
        self._check_replaceable()
        self.root.parent.mkdir(parents=True, exist_ok=True)
        token = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
        tmp, old = (self.root.with_name(f".{self.root.name}.{what}-{token}") for what in ("building", "old"))
        try:
            self._fill(tmp)
            self._check_replaceable()  # again: the folder may have changed while we read
            if self.root.exists() or self.root.is_symlink():
                self.root.rename(old)
            tmp.rename(self.root)  # the memmap reopens from here (TensorDict.load_memmap)
        finally:
            for p in (tmp, old):
                shutil.rmtree(p, ignore_errors=True)

    def _fill(self, root: Path) -> None:  # the memmap and episodes.json, into the new folder ``root``
        min_len = self.filters["min_length"]
        lengths = [ep.length for _, ep in self._episodes(count_only=True)]
        total, short = sum(n for n in lengths if n >= min_len), sum(n < min_len for n in lengths)
        if short:
            warnings.warn(RecordingLossWarning(f"McapDataset: {short} episode piece(s) shorter than min_length="
                                               f"{min_len} dropped"), stacklevel=4)
        if total == 0:
            raise RecordingError(f"no episodes of >= {min_len} steps in {[str(f) for f in self.files]}",
                                 path=self.files[0])
        root.mkdir()
        (root / MARKER).write_text("a tactrl McapDataset memmap; tactrl may delete this folder to rebuild it\n")
        data, idx, episodes = None, 0, []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RecordingLossWarning)
            for traj, (fi, ep) in enumerate(e for e in self._episodes(count_only=False) if e[1].length >= min_len):
                td, n = ep.td, ep.length
                if TRAJ_KEY in td.keys(include_nested=True):
                    td.set(self.RECORDED_TRAJ_KEY, td.pop(TRAJ_KEY))
                for key, value in ((TRAJ_KEY, traj), (self.FILE_KEY, fi), (self.EPISODE_KEY, ep.episode)):
                    td.set(key, torch.full((n,), value, dtype=torch.int64))
                if data is None:
                    data = td[:1].expand(total).memmap_like(root / self.data_path.name)
                    keys = set(data.keys(include_nested=True, leaves_only=True))
                if (got := set(td.keys(include_nested=True, leaves_only=True))) != keys:
                    raise RecordingError(f"episode {ep.episode} has keys {sorted(map(str, got ^ keys))} that the "
                                         "first episode does not share (or lacks them); use topics=... to pick "
                                         "common channels", path=ep.path)
                data[idx:idx + n] = td
                episodes.append({"file": str(ep.path), "episode": ep.episode, "piece": ep.piece, "start": idx,
                                 "length": n, "complete": ep.complete})
                idx += n
        if idx != total:
            raise RecordingError(f"the recordings changed while being read ({idx} != {total} steps)",
                                 path=self.files[0])
        (root / self.meta_path.name).write_text(json.dumps(  # last: a folder with it holds a whole dataset
            {"fingerprint": self.fingerprint, "files": [str(f) for f in self.files], "filters": self.filters,
             "episodes": episodes}, indent=1))

    def __repr__(self) -> str:
        return (f"McapDataset({len(self.files)} file(s), {len(self.episodes)} episodes, {len(self)} transitions, "
                f"root={str(self.root)!r})")
