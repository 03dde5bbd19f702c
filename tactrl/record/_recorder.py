"""``Recorder``: any stream of TensorDicts -> one MCAP file, one channel per leaf key, crash-safe.

Data model. A TensorDict with ``"next"`` holds transitions: root leaves at instant k, ``("next", ...)``
leaves at instant k+1. Keys present in both (observations, time, done flags) are *state* channels,
written once per instant on ``/<key path>`` (TorchRL puts next[k] == root[k+1], so nothing is stored
twice); root-only keys (``action``) are *root* channels on ``/<key path>`` at instant k; next-only keys
(``reward``) are *next* channels on ``/next/<key path>`` at instant k+1. A TensorDict without ``"next"``
holds instants (state channels only). An episode ends where ``("next","done")`` is set, where the
states stop chaining (next[k] != root[k+1], bit for bit), on :meth:`Recorder.end_episode` or on close;
each begin and end is a message on ``/tactrl/episode`` (and each end a ``tactrl.episode`` metadata
record). ``log_time`` is ``base_ns + round(t * 1e9)`` with ``t`` the time key (s): with
``timeline="episodes"`` episodes are laid end to end (1 s apart) so a viewer plays them in turn; with
``timeline="absolute"`` ``base_ns = 0`` (wall-clock time keys). Without a time key, the wall clock.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import signal
import threading
import time
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
from tensordict import TensorDictBase

from ._errors import RecorderClosedError, RecordingError, ShapeMismatchError
from ._provenance import git_revision, mjcf_files, tactrl_version
from ._schema import (
    ENCODING, EPISODE_METADATA, EPISODE_SCHEMA, EPISODE_TOPIC, channel_metadata, encode_episode,
    file_descriptor_set, sample_field, step_prefix, tensor_head, to_wire, wire_kind,
)

log = logging.getLogger(__name__)

Key = tuple[str, ...]
TRAJ_KEY: Key = ("collector", "traj_ids")  # same as tactrl.data.TRAJ_KEY (record sits below data)
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE,
                "": CompressionType.NONE}


def as_key(key: str | Iterable[str]) -> Key:
    """``"tactile/markers"`` or ``("tactile","markers")`` -> ``("tactile","markers")``."""
    if isinstance(key, str):
        return tuple(p for p in key.split("/") if p)
    return tuple(key)


@dataclass(frozen=True)
class MultiRate:
    """A leaf whose ``axis`` (of the per-step shape) holds sub-step samples at ``rate_hz``.

    Each sample is its own message; sample j of n gets ``log_time = t_step + (j - (n-1)) / rate_hz``
    (``align="end"``: the last sample at the step's time, as a sensor buffer read at the step) or
    ``t_step + j / rate_hz`` (``align="start"``).
    """

    axis: int
    rate_hz: float
    align: str = "end"

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"MultiRate.rate_hz must be > 0, got {self.rate_hz}")
        if self.align not in ("end", "start"):
            raise ValueError(f"MultiRate.align must be 'end' or 'start', got {self.align!r}")


def _multirate(spec: Mapping[Any, Any] | None) -> dict[Key, MultiRate]:
    out: dict[Key, MultiRate] = {}
    for key, v in (spec or {}).items():
        if isinstance(v, MultiRate):
            mr = v
        elif isinstance(v, Mapping):
            mr = MultiRate(int(v["axis"]), float(v["rate_hz"]), str(v.get("align", "end")))
        else:
            axis, rate = v
            mr = MultiRate(int(axis), float(rate))
        out[as_key(key)] = mr
    return out


@dataclass
class RecorderStats:
    """Counts so far: ``messages_durable`` were in chunks already handed to the OS (survive SIGKILL)."""

    messages: int = 0
    messages_durable: int = 0
    payload_bytes: int = 0
    episodes: int = 0
    writes: int = 0


@dataclass
class _Channel:
    id: int
    key: Key
    role: str
    topic: str
    dtype: torch.dtype
    shape: tuple[int, ...]          # per step
    samples: int                    # 0: one message per step; n: n messages per step
    axis: int | None
    step_bytes: int                 # wire bytes per step
    msg_bytes: int                  # wire bytes per message
    head: bytes
    offsets_ns: tuple[int, ...] = ()
    seq: int = 0
    sample_heads: tuple[bytes, ...] = ()   # sample field + head, per sample


@dataclass
class _Stream:
    episode: int | None = None
    signature: tuple | None = None
    mode: str = ""
    step: int = -1                  # index of the last instant written
    carry: dict[Key, bytes] = field(default_factory=dict)
    done: bool = False
    base_ns: int = 0
    last_ns: int = 0
    last_t_ns: int | None = None


class _DurableStream:
    """Write-through output: every ``write`` goes straight to the OS (no user-space buffer), so what
    mcap's writer has written — whole chunks, as each closes — survives SIGKILL. ``fsync=True`` also
    survives power loss, at a cost per chunk."""

    def __init__(self, path: Path, fsync: bool) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0
        self._fsync = fsync
        self.writes = 0

    def write(self, data) -> int:
        mv = memoryview(data).cast("B")
        n = len(mv)
        done = 0
        while done < n:
            done += os.write(self._fd, mv[done:])
        if n:
            self._pos += n
            self.writes += 1
            if self._fsync:
                os.fsync(self._fd)
        return n

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        if self._fsync:
            os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = -1


def _on_signal(signum: int, frame) -> None:
    """The one SIGINT/SIGTERM handler of every recorder (a plain function, so ``getsignal(...) is`` it)."""
    _GUARD.handle(signum, frame)


class _SignalGuard:
    """One process-wide handler for all open recorders (``handle_signals=True``).

    The first recorder registered from the main thread installs :func:`_on_signal` for SIGINT and
    SIGTERM (not where the current handler is ``SIG_IGN`` or not Python's); the last one closed on
    the main thread puts the saved handlers back (closed on another thread, the handler stays and,
    with no recorder open, just passes signals on). On a signal the handler marks every open recorder
    pending and closes those whose lock it can take without blocking; a recorder busy in ``write`` /
    ``close`` (on any thread) closes itself when it releases its lock. Once every recorder open at the
    signal is closed, the signal is re-delivered (``os.kill``) with the guard in pass-through for it,
    so the main-thread handler hands it, exactly once, to the previous handler (``default_int_handler``
    -> ``KeyboardInterrupt``; ``SIG_DFL`` -> reset and re-kill), whichever thread did the last close.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self._mutex = threading.RLock()
        self._depth = 0                               # > 0: inside a critical section (on the holder's thread)
        self._late: list[tuple[int, Any]] = []        # signals that arrived inside one (main thread)
        self._open: dict[int, Recorder] = {}          # id -> open recorder
        self._waiting: dict[int, set[int]] = {}       # signum -> ids of recorders to close before passing it on
        self._passthrough: set[int] = set()           # signums re-delivered: hand the next one to the previous handler
        self._pid = os.getpid()
        if not hasattr(self, "_saved"):
            self._saved: dict[int, Any] = {}          # signum -> handler before ours (present while ours is installed)

    def _after_fork_in_child(self) -> None:  # the parent's recorders are not the child's to close
        self._reset()

    # critical sections: an RLock, so the main-thread handler interrupting one of them on its own
    # thread gets in; ``_depth`` tells it so, and it leaves the signal for the section's end
    def _enter(self) -> None:
        self._mutex.acquire()
        self._depth += 1

    def _leave(self) -> None:
        self._depth -= 1
        late: list[tuple[int, Any]] = []
        if self._depth == 0 and self._late:
            late, self._late = self._late, []
        self._mutex.release()
        for signum, frame in late:
            self.handle(signum, frame)

    @staticmethod
    def _main_thread() -> bool:
        return threading.current_thread() is threading.main_thread()

    def register(self, rec: Recorder) -> None:
        self._enter()
        try:
            self._open[id(rec)] = rec
            if self._main_thread():
                self._install()
        finally:
            self._leave()

    def unregister(self, rec: Recorder) -> None:
        """``rec`` is closed: forget it, restore the handlers if it was the last (main thread), and pass on
        every signal that was only waiting for it."""
        due: list[int] = []
        self._enter()
        try:
            if self._open.pop(id(rec), None) is None:
                return
            for signum in list(self._waiting):
                ids = self._waiting[signum]
                ids.discard(id(rec))
                if not ids:
                    del self._waiting[signum]
                    due.append(signum)
            if not self._open and self._main_thread():
                self._restore()
            for signum in due:
                if signum in self._saved:  # ours is still installed: let it pass this one on
                    self._passthrough.add(signum)
        finally:
            self._leave()
        for signum in due:
            os.kill(os.getpid(), signum)

    def _install(self) -> None:
        for sig in self.SIGNALS:
            cur = signal.getsignal(sig)
            if cur is _on_signal:
                continue
            if cur is signal.SIG_IGN or cur is None:
                self._saved.pop(sig, None)
                continue
            self._saved[sig] = cur
            signal.signal(sig, _on_signal)

    def _restore(self) -> None:
        for sig, prev in list(self._saved.items()):
            if signal.getsignal(sig) is _on_signal:  # not where someone installed another handler since
                signal.signal(sig, prev)
            del self._saved[sig]
        self._passthrough.clear()

    def _pass_on(self, signum: int, frame) -> None:
        prev = self._saved.get(signum, signal.SIG_DFL)
        if callable(prev):
            prev(signum, frame)
        elif prev == signal.SIG_DFL:
            signal.signal(signum, signal.SIG_DFL)
            self._saved.pop(signum, None)
            os.kill(os.getpid(), signum)

    def handle(self, signum: int, frame) -> None:
        """The handler (always on the main thread)."""
        if os.getpid() != self._pid:  # a forked child: nothing of ours to close
            self._pass_on(signum, frame)
            return
        recs: list[Recorder] = []
        through = False
        with self._mutex:
            if self._depth:  # we interrupted a critical section on this thread: act at its end
                self._late.append((signum, frame))
                return
            self._depth += 1
            try:
                if signum in self._passthrough:
                    self._passthrough.discard(signum)
                    through = True
                else:
                    recs = list(self._open.values())
                    if recs:
                        self._waiting.setdefault(signum, set()).update(id(r) for r in recs)
                        for r in recs:
                            r._pending_close = "signal"
            finally:
                self._depth -= 1
        if through or not recs:
            self._pass_on(signum, frame)
            return
        name = signal.Signals(signum).name
        for r in recs:
            r._close_on_signal(name)


_GUARD = _SignalGuard()
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_GUARD._after_fork_in_child)


class Recorder:
    """Write TensorDicts to an MCAP file (a context manager; also closes on SIGINT/SIGTERM).

    Args:
        path: the ``.mcap`` file (parent folders are made; an existing file is replaced).
        chunk_size: bytes of messages per chunk (64 KiB: a SIGKILL loses at most that much).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.
        crc: write chunk and summary CRCs.
        chunked: ``False`` writes bare messages (each reaches the OS at once; no compression).
        time_key: leaf holding seconds (``("time","sim")``); absent from the data: wall clock.
        timeline: ``"episodes"`` (lay episodes end to end) or ``"absolute"`` (log_time = time key).
        multirate: key -> :class:`MultiRate` (or ``(axis, rate_hz)`` / ``{"axis", "rate_hz"}``).
        exclude: keys (or key prefixes) not to record.
        config: the run's resolved config (a mapping or a ``DictConfig``) -> metadata ``tactrl.config``.
        params: world/sensor parameters -> attachment ``params.json``.
        model_path: MJCF scene; it and every ``<include>`` become ``mjcf/<name>`` attachments.
        attachments: more files (paths) or ``(name, bytes, media_type)`` triples.
        metadata: more metadata records, ``name -> {str: str}``.
        handle_signals: close the file with its summary on SIGINT/SIGTERM (at once, or when a ``write``
            in progress on any thread finishes), then let the signal act as it would have (one guard
            for all recorders; see :class:`_SignalGuard`). ``False``: no handler.
        fsync: fsync every chunk (power-loss safety; slower).

    ``write(td)`` takes a single step (batch ``[]``), a sequence ``[T]``, a batch of sequences
    ``[N, T]`` (row n is env n; a Collector's batch) or more leading dims (flattened into rows).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = 64 * 1024,
        compression: str = "zstd",
        crc: bool = True,
        chunked: bool = True,
        time_key: str | Iterable[str] | None = ("time", "sim"),
        timeline: str = "episodes",
        multirate: Mapping[Any, Any] | None = None,
        exclude: Iterable[str | Iterable[str]] = (),
        config: Any = None,
        params: Mapping[str, Any] | None = None,
        model_path: str | Path | None = None,
        attachments: Iterable[str | Path | tuple[str, bytes, str]] = (),
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        handle_signals: bool = True,
        fsync: bool = False,
        episode_gap_s: float = 1.0,
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"Recorder: compression must be one of zstd, lz4, none; got {compression!r}")
        if timeline not in ("episodes", "absolute"):
            raise ValueError(f"Recorder: timeline must be 'episodes' or 'absolute', got {timeline!r}")
        if chunk_size < 1:
            raise ValueError(f"Recorder: chunk_size must be >= 1 byte, got {chunk_size}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.time_key = None if time_key is None else as_key(time_key)
        self.timeline = timeline
        self.multirate = _multirate(multirate)
        self.exclude = tuple(as_key(k) for k in exclude)
        self.stats = RecorderStats()
        self._gap_ns = int(round(episode_gap_s * 1e9))
        self._timeline_ns = 0
        self._channels: dict[tuple[str, Key], _Channel] = {}
        self._schemas: dict[str, int] = {}
        self._streams: dict[int, _Stream] = {}
        self._next_episode = 0
        self._warned: set[Key] = set()
        self._closed = False
        self._lock = threading.Lock()     # held for the whole of write / end_episode / close
        self._owner: int | None = None    # thread id of the holder
        self._pending_close: str | None = None  # a close asked for while the lock was held (a signal)
        self._guarded = False
        self._out = _DurableStream(self.path, fsync)
        self._seen_writes = 0
        try:
            self._writer = Writer(self._out, chunk_size=int(chunk_size), compression=_COMPRESSION[compression],
                                  use_chunking=bool(chunked), enable_crcs=bool(crc))
            version = tactrl_version()
            self._writer.start(profile="", library=f"tactrl/{version}; {LIBRARY_IDENTIFIER}")
            self._write_provenance(version, config, params, model_path, attachments, metadata,
                                   chunk_size, compression, crc, chunked)
            self._episode_channel = self._writer.register_channel(
                EPISODE_TOPIC, ENCODING, self._schema(EPISODE_SCHEMA), {"tactrl.role": "episode"})
        except BaseException:
            self._out.close()
            raise
        if handle_signals:
            self._guarded = True
            _GUARD.register(self)

    # ------------------------------------------------------------------ provenance
    def _write_provenance(self, version, config, params, model_path, attachments, metadata,
                          chunk_size, compression, crc, chunked) -> None:
        git = git_revision()
        info = {
            "tactrl_version": version, "git_revision": git["revision"], "git_dirty": git["dirty"],
            "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "time_key": "/".join(self.time_key) if self.time_key else "", "timeline": self.timeline,
            "chunk_size": str(chunk_size), "compression": compression, "crc": str(bool(crc)).lower(),
            "chunked": str(bool(chunked)).lower(), "torch": torch.__version__,
            "multirate": json.dumps({"/".join(k): [v.axis, v.rate_hz, v.align] for k, v in self.multirate.items()}),
        }
        self._writer.add_metadata("tactrl", info)
        if config is not None:
            if not isinstance(config, Mapping) or type(config).__module__.startswith("omegaconf"):
                from omegaconf import OmegaConf

                config = OmegaConf.to_container(config, resolve=True)
            self._writer.add_metadata("tactrl.config", {"json": json.dumps(config, sort_keys=True, default=str)})
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(str(name), {str(k): str(v) for k, v in data.items()})
        now = time.time_ns()
        if params is not None:
            self._writer.add_attachment(now, now, "params.json", "application/json",
                                        json.dumps(params, indent=2, sort_keys=True, default=str).encode())
        if model_path is not None:
            files = mjcf_files(model_path)
            if not files:
                raise RecordingError(f"model_path {model_path} is not a file", path=self.path)
            root = files[0].parent
            for f in files:
                name = f.relative_to(root).as_posix() if f.is_relative_to(root) else f.name
                self._writer.add_attachment(now, now, f"mjcf/{name}", "application/xml", f.read_bytes())
        for item in attachments:
            if isinstance(item, tuple):
                name, data, media = item
                self._writer.add_attachment(now, now, str(name), str(media), bytes(data))
            else:
                p = Path(item)
                media = {".xml": "application/xml", ".json": "application/json", ".yaml": "application/yaml",
                         ".txt": "text/plain"}.get(p.suffix, "application/octet-stream")
                self._writer.add_attachment(now, now, p.name, media, p.read_bytes())

    def _schema(self, name: str) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(name, ENCODING, file_descriptor_set())
        return self._schemas[name]

    # ------------------------------------------------------------------ locking, signals
    def _acquire(self) -> None:
        if self._owner == threading.get_ident():  # e.g. a signal handler of the caller's calling write
            raise RecordingError("Recorder used re-entrantly (from a signal handler?) while writing or closing",
                                 path=self.path)
        self._lock.acquire()
        self._owner = threading.get_ident()

    def _release(self) -> None:
        """Release the lock; then act on what happened meanwhile: a close asked for (a signal) is done
        now, and a closed recorder leaves the signal guard (which may pass a waiting signal on)."""
        self._owner = None
        self._lock.release()
        if self._closed:
            if self._guarded:
                self._guarded = False
                _GUARD.unregister(self)
        elif self._pending_close is not None:
            log.warning("%s: closing the recording on a signal received while it was writing", self.path)
            try:
                self.close(self._pending_close)
            except Exception:  # the signal still acts; don't hide the exception of the write in flight
                log.exception("%s: closing on a signal failed", self.path)

    def _close_on_signal(self, name: str) -> None:
        """From the signal guard's handler: close now if no write/close holds the lock, else leave it
        to the holder (which sees ``_pending_close`` when it releases)."""
        if self._closed or not self._lock.acquire(blocking=False):
            return
        self._owner = threading.get_ident()
        try:
            log.warning("%s: closing the recording on %s", self.path, name)
            self._close_locked("signal")
        except Exception:
            log.exception("%s: closing on %s failed", self.path, name)
        finally:
            self._release()

    # ------------------------------------------------------------------ channels
    def _excluded(self, key: Key) -> bool:
        return any(key[:len(e)] == e for e in self.exclude)

    def _channel(self, role: str, key: Key, t: torch.Tensor) -> _Channel:
        shape = tuple(int(s) for s in t.shape[2:])
        ch = self._channels.get((role, key))
        topic = ch.topic if ch else None
        if ch is not None:
            if ch.shape != shape or ch.dtype != t.dtype:
                raise ShapeMismatchError(
                    f"key {key}: written {list(shape)} {t.dtype}, the channel was registered as "
                    f"{list(ch.shape)} {ch.dtype}", path=self.path, channel=topic)
            return ch
        kind = wire_kind(t.dtype)
        from ._schema import key_topic

        topic = key_topic(key, role)
        mr = self.multirate.get(key)
        itemsize = kind.wire.itemsize
        step_bytes = int(np.prod(shape, dtype=np.int64)) * itemsize
        if mr is not None:
            if not shape:
                raise ShapeMismatchError(f"multirate key {key} has no sample axis (per-step shape [])",
                                         path=self.path, channel=topic)
            axis = mr.axis % len(shape)
            n = shape[axis]
            msg_shape = shape[:axis] + shape[axis + 1:]
            msg_bytes = int(np.prod(msg_shape, dtype=np.int64)) * itemsize
            if mr.align == "end":
                offsets = tuple(int(round((j - (n - 1)) / mr.rate_hz * 1e9)) for j in range(n))
            else:
                offsets = tuple(int(round(j / mr.rate_hz * 1e9)) for j in range(n))
            meta = channel_metadata(key, role, t.dtype, shape, axis, mr.rate_hz)
        else:
            axis, n, msg_shape, msg_bytes, offsets = None, 0, shape, step_bytes, ()
            meta = channel_metadata(key, role, t.dtype, shape)
        cid = self._writer.register_channel(topic, ENCODING, self._schema(kind.schema), meta)
        head = tensor_head(msg_shape, msg_bytes)
        ch = _Channel(cid, key, role, topic, t.dtype, shape, n, axis, step_bytes, msg_bytes, head, offsets,
                      sample_heads=tuple(sample_field(j) + head for j in range(n)))
        self._channels[(role, key)] = ch
        return ch

    def _leaves(self, td: TensorDictBase) -> tuple[dict[Key, torch.Tensor], dict[Key, torch.Tensor], bool]:
        root: dict[Key, torch.Tensor] = {}
        nxt: dict[Key, torch.Tensor] = {}
        has_next = "next" in td.keys()
        for key, v in td.items(include_nested=True, leaves_only=True):
            key = (key,) if isinstance(key, str) else tuple(key)
            is_next = has_next and key[0] == "next"
            k = key[1:] if is_next else key
            if self._excluded(k) or self._excluded(key):
                continue
            if not isinstance(v, torch.Tensor):
                if key not in self._warned:
                    self._warned.add(key)
                    warnings.warn(f"Recorder {self.path}: key {key} is not a tensor ({type(v).__name__}); "
                                  "not recorded", stacklevel=3)
                continue
            (nxt if is_next else root)[k] = v
        return root, nxt, has_next

    # ------------------------------------------------------------------ writing
    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(reason="closed" if exc_type is None else "error")

    def _check_open(self) -> None:
        if self._closed:
            raise RecorderClosedError("the recorder is closed", path=self.path)

    def write(self, td: TensorDictBase) -> None:
        """Record ``td`` (batch ``[]``, ``[T]``, ``[N, T]`` or more); see the class docstring."""
        self._acquire()
        try:
            self._write(td)
        finally:
            self._release()

    def _write(self, td: TensorDictBase) -> None:
        self._check_open()
        if not isinstance(td, TensorDictBase):
            raise TypeError(f"Recorder.write expects a TensorDict, got {type(td).__name__}")
        if td.device is not None and td.device.type != "cpu":
            td = td.cpu()
        if td.batch_dims == 0:
            td = td.unsqueeze(0).unsqueeze(0)
        elif td.batch_dims == 1:
            td = td.unsqueeze(0)
        elif td.batch_dims > 2:
            td = td.reshape(-1, td.shape[-1])
        n_rows, n_steps = td.shape
        if n_rows == 0 or n_steps == 0:
            return
        root, nxt, has_next = self._leaves(td)
        if has_next:
            mode = "transitions"
            state_keys = [k for k in root if k in nxt]
            root_keys = [k for k in root if k not in nxt]
            next_keys = [k for k in nxt if k not in root]
        else:
            mode, state_keys, root_keys, next_keys = "instants", list(root), [], []
        groups: dict[str, list[tuple[_Channel, Any, Any]]] = {"state": [], "root": [], "next": []}
        plan = [("state", k, root[k], nxt.get(k)) for k in state_keys] + \
               [("root", k, root[k], None) for k in root_keys] + [("next", k, None, nxt[k]) for k in next_keys]
        wire: dict[tuple[str, Key], tuple[np.ndarray | None, np.ndarray | None]] = {}
        for role, key, rt, nt in plan:
            ch = self._channel(role, key, rt if rt is not None else nt)
            if role == "state" and nt is not None and (nt.shape != rt.shape or nt.dtype != rt.dtype):
                raise ShapeMismatchError(f"key {key}: root {list(rt.shape)} {rt.dtype} but next "
                                         f"{list(nt.shape)} {nt.dtype}", path=self.path, channel=ch.topic)
            arrs = []
            for t in (rt, nt):
                if t is None:
                    arrs.append(None)
                    continue
                a = to_wire(t)
                if ch.axis is not None:
                    a = np.ascontiguousarray(np.moveaxis(a, 2 + ch.axis, 2))
                arrs.append(a.reshape(n_rows, n_steps, -1))
            wire[(role, key)] = (arrs[0], arrs[1])
            groups[role].append((ch, arrs[0], arrs[1]))
        signature = tuple(sorted((c.id for g in groups.values() for c, _, _ in g)))
        times = self._times(root, nxt, n_rows, n_steps)
        done = self._done(root, nxt, has_next, n_rows, n_steps)
        traj = root.get(TRAJ_KEY)
        traj = traj.reshape(n_rows, n_steps, -1)[..., 0].numpy() if traj is not None else None
        for row in range(n_rows):
            self._write_row(row, mode, groups, signature, times, done, traj, n_steps)
        self.stats.writes += 1

    def _times(self, root, nxt, n_rows: int, n_steps: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Root and next time of each transition (int ns) ``[N, T]``; ``(None, None)``: wall clock."""
        out = []
        for d in (root, nxt):
            t = d.get(self.time_key) if self.time_key else None
            if t is None:
                out.append(None)
                continue
            sec = t.detach().to(torch.float64).reshape(n_rows, n_steps, -1)[..., 0].numpy()
            if not np.isfinite(sec).all():
                raise RecordingError(f"time key {self.time_key} holds non-finite values", path=self.path)
            out.append(np.round(sec * 1e9).astype(np.int64))
        return out[0], out[1]

    @staticmethod
    def _done(root, nxt, has_next: bool, n_rows: int, n_steps: int) -> np.ndarray:
        d = nxt if has_next else root
        flags = [d[k] for k in (("done",), ("terminated",), ("truncated",)) if k in d]
        if not flags:
            return np.zeros((n_rows, n_steps), dtype=bool)
        flag = flags[0] if ("done",) in d else torch.stack([f.reshape(n_rows, n_steps, -1).any(-1) for f in flags]).any(0)
        return flag.reshape(n_rows, n_steps, -1).any(-1).numpy()

    def _write_row(self, row: int, mode: str, groups, signature, times, done, traj, n_steps: int) -> None:
        stream = self._streams.setdefault(row, _Stream())
        states = groups["state"]
        transitions = mode == "transitions"
        # where the chain of states breaks inside the row (a reset, a done flag)
        cut = done[row, :-1].copy()
        if transitions:
            for _, ra, na in states:
                if ra.shape[2]:
                    cut |= ~(ra[row, 1:].view(np.uint8) == na[row, :-1].view(np.uint8)).all(-1)
        elif times[0] is not None:
            cut |= times[0][row, 1:] < times[0][row, :-1]
        bounds = [0, *(np.flatnonzero(cut) + 1).tolist(), n_steps]
        for a, b in zip(bounds[:-1], bounds[1:]):
            cont = (a == 0 and stream.episode is not None and stream.signature == signature
                    and stream.mode == mode and not stream.done)
            if cont and transitions:
                cont = all(ra[row, 0].view(np.uint8).tobytes() == stream.carry.get(ch.key) for ch, ra, _ in states)
            elif cont and times[0] is not None:
                cont = stream.last_t_ns is None or int(times[0][row, 0]) >= stream.last_t_ns
            self._write_segment(row, stream, cont, mode, groups, signature, times, traj, a, b)
            if done[row, b - 1]:
                stream.done = True
                self._end_episode(row, "done")

    def _instant_times(self, times, row: int, a: int, b: int, transitions: bool) -> np.ndarray:
        rt, nt = times
        if not transitions:
            if rt is None:
                return np.full(b - a, time.time_ns(), dtype=np.int64)
            return rt[row, a:b]
        if rt is not None and nt is not None:
            return np.concatenate([rt[row, a:b], nt[row, b - 1:b]])
        if rt is not None:
            return np.concatenate([rt[row, a:b], rt[row, b - 1:b]])
        if nt is not None:
            return np.concatenate([nt[row, a:a + 1], nt[row, a:b]])
        return np.full(b - a + 1, time.time_ns(), dtype=np.int64)

    def _write_segment(self, row, stream: _Stream, cont: bool, mode, groups, signature, times, traj,
                       a: int, b: int) -> None:
        transitions = mode == "transitions"
        t_ns = self._instant_times(times, row, a, b, transitions)
        wall = times[0] is None and times[1] is None
        if not cont:
            if stream.episode is not None:
                self._end_episode(row, "break")
            base = 0 if (wall or self.timeline == "absolute") else self._timeline_ns + self._gap_ns - int(t_ns[0])
            stream.episode, stream.signature, stream.mode = self._next_episode, signature, mode
            stream.step, stream.carry, stream.done, stream.base_ns = -1, {}, False, base
            self._next_episode += 1
            self.stats.episodes += 1
            log0 = base + int(t_ns[0])
            self._check_log_time(log0 + min((min(c.offsets_ns, default=0) for g in groups.values() for c, _, _ in g),
                                            default=0))
            self._marker(log0, encode_episode(
                episode=stream.episode, event="begin", stream=row, base_ns=base, channels=list(signature),
                mode=mode, traj_id=int(traj[row, a]) if traj is not None else -1))
        ep, base = stream.episode, stream.base_ns
        # instant j takes state values from root[a] (j = 0) or next[a + j - 1]; root-only from root[a + j];
        # next-only from next[a + j - 1]. Instants mode: instant j is row a + j. A continued transition
        # segment's instant 0 is the episode's last instant, already written.
        n_inst = (b - a + 1) if transitions else (b - a)
        first = 1 if (cont and transitions) else 0
        s_base = stream.step if (cont and transitions) else stream.step + 1
        st = [(c, memoryview(ra[row]).cast("B"), memoryview(na[row]).cast("B") if na is not None else None)
              for c, ra, na in groups["state"]]
        ro = [(c, memoryview(ra[row]).cast("B")) for c, ra, _ in groups["root"]]
        nx = [(c, memoryview(na[row]).cast("B")) for c, _, na in groups["next"]]
        add = self._writer.add_message
        out = self._out
        stats = self.stats
        for j in range(n_inst):
            step = s_base + j
            pre = step_prefix(ep, step)
            t_log = base + int(t_ns[j])
            before = stats.messages
            w0 = out.writes
            msgs = []
            if j >= first:
                for c, rmv, nmv in st:
                    if not transitions or j == 0:
                        msgs.append((c, rmv, a + j))
                    else:
                        msgs.append((c, nmv, a + j - 1))
            if transitions:
                if j < n_inst - 1:
                    msgs.extend((c, mv, a + j) for c, mv in ro)
                if j > 0:
                    msgs.extend((c, mv, a + j - 1) for c, mv in nx)
            n_msgs, n_bytes = 0, 0
            for c, mv, i in msgs:
                cid, seq = c.id, c.seq
                if c.samples:
                    off, nb, heads, offs = i * c.step_bytes, c.msg_bytes, c.sample_heads, c.offsets_ns
                    for s in range(c.samples):
                        o = off + s * nb
                        data = pre + heads[s] + mv[o:o + nb]
                        tl = t_log + offs[s]
                        add(cid, tl, data, tl, seq & 0xFFFFFFFF)
                        seq += 1
                        n_bytes += len(data)
                    n_msgs += c.samples
                else:
                    o = i * c.step_bytes
                    data = pre + c.head + mv[o:o + c.step_bytes]
                    add(cid, t_log, data, t_log, seq & 0xFFFFFFFF)
                    seq += 1
                    n_msgs += 1
                    n_bytes += len(data)
                c.seq = seq & 0xFFFFFFFF
            stats.messages += n_msgs
            stats.payload_bytes += n_bytes
            if out.writes != w0:  # a chunk closed during this instant: everything before it is on disk
                stats.messages_durable = before
            stream.last_ns = max(stream.last_ns, t_log)
            self._timeline_ns = max(self._timeline_ns, t_log + max((max(c.offsets_ns, default=0) for c, _, _ in msgs),
                                                                   default=0))
        stream.step = s_base + n_inst - 1
        stream.last_t_ns = int(t_ns[-1])
        if transitions:
            stream.carry = {c.key: (nmv[(b - 1) * c.step_bytes: b * c.step_bytes].tobytes()) for c, _, nmv in st}

    def _marker(self, log_ns: int, data: bytes) -> None:
        self._writer.add_message(self._episode_channel, log_ns, data, log_ns)
        self.stats.messages += 1
        self.stats.payload_bytes += len(data)

    def _check_log_time(self, log_ns: int) -> None:
        if log_ns < 0:
            raise RecordingError(f"log_time {log_ns} ns is before the epoch (time key {self.time_key}, "
                                 f"timeline={self.timeline!r}); use timeline='episodes'", path=self.path)

    def _end_episode(self, row: int, reason: str) -> None:
        stream = self._streams.get(row)
        if stream is None or stream.episode is None:
            return
        steps = stream.step + (0 if stream.mode == "transitions" else 1)
        self._marker(stream.last_ns, encode_episode(episode=stream.episode, event="end", stream=row, steps=steps,
                                                    reason=reason, mode=stream.mode))
        self._writer.flush()  # close the chunk: a finished episode is on disk before anything else happens
        self._writer.add_metadata(EPISODE_METADATA, {
            "episode": str(stream.episode), "steps": str(steps), "mode": stream.mode, "reason": reason,
            "stream": str(row), "end_ns": str(stream.last_ns)})
        self.stats.messages_durable = self.stats.messages
        self._seen_writes = self._out.writes
        stream.episode = None
        stream.carry = {}

    def end_episode(self, row: int | None = None) -> None:
        """End the open episode of batch row ``row`` (all rows: ``None``); the next write starts anew."""
        self._acquire()
        try:
            self._check_open()
            for r in ([row] if row is not None else list(self._streams)):
                self._end_episode(r, "explicit")
        finally:
            self._release()

    def close(self, reason: str = "closed") -> None:
        """End open episodes, write the summary (index, statistics) and close the file. Idempotent;
        waits for a ``write`` in progress on another thread."""
        if self._closed:
            return
        if self._owner == threading.get_ident():  # from a signal handler interrupting our own write/close
            self._pending_close = reason          # done as soon as that releases the lock
            return
        self._acquire()
        try:
            self._close_locked(reason)
        finally:
            self._release()

    def _close_locked(self, reason: str) -> None:
        if self._closed:
            return
        try:
            for r in list(self._streams):
                self._end_episode(r, reason)
            self._writer.finish()
        finally:
            self._out.close()
            self._closed = True
            self._pending_close = None

    @property
    def closed(self) -> bool:
        return self._closed

    def __repr__(self) -> str:
        return f"Recorder({str(self.path)!r}, messages={self.stats.messages}, episodes={self.stats.episodes})"


def open_run_recorder(options: Mapping[str, Any], folder: str | Path, **provenance: Any) -> Recorder:
    """A :class:`Recorder` from a recipe's ``recorder`` config (``tactrl.config.RecorderConfig`` fields)
    in ``folder``; an existing file (a resumed run) is kept and the new one numbered ``<stem>.1.mcap``, ...
    ``provenance``: ``config``, ``params``, ``model_path``, ``attachments``, ``metadata``."""
    folder = Path(folder)
    name = Path(str(options.get("file", "recording.mcap")))
    path = folder / name
    k = 0
    while path.exists():
        k += 1
        path = folder / f"{name.stem}.{k}{name.suffix or '.mcap'}"
    return Recorder(
        path, chunk_size=int(options.get("chunk_kib", 64)) * 1024, compression=str(options.get("compression", "zstd")),
        crc=bool(options.get("crc", True)), fsync=bool(options.get("fsync", False)),
        time_key=options.get("time_key") or None, exclude=list(options.get("exclude") or ()),
        multirate=dict(options.get("multirate") or {}), **provenance)
