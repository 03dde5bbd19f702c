"""``Recorder``: any stream of TensorDicts -> one MCAP file (and, optionally, a live Foxglove view).

Data model. A TensorDict with ``"next"`` holds transitions: root leaves at instant k, ``("next", ...)``
leaves at instant k+1. Keys in both (observations, time, done flags) are *state* channels, written once
per instant on ``/<key path>`` (TorchRL puts next[k] == root[k+1]); root-only keys (``action``) are *root*
channels at instant k; next-only keys (``reward``) are *next* channels on ``/next/<key path>`` at instant
k+1. A TensorDict without ``"next"`` holds instants (state channels only). An episode ends where
``("next","done")`` is set or the ``("collector","traj_ids")`` change, on :meth:`Recorder.end_episode`
or on close; and, as a guard that keeps the once-per-instant storage lossless, where the states stop
chaining (next[k] != root[k+1]). Each begin and end is a message on ``/tactrl/episode`` (each end also a
``tactrl.episode`` metadata record). ``log_time = base_ns + round(t * 1e9)`` with ``t`` the time key (s):
``timeline="episodes"`` lays episodes end to end (``episode_gap_s`` apart), ``"absolute"`` uses
``base_ns = 0``. Without a time key, the wall clock.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import operator
import os
import signal
import subprocess
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import foxglove
import numpy as np
import torch
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from tensordict import NonTensorData, NonTensorStack, TensorDictBase, is_tensor_collection

from .._mjcf import mjcf_attachments
from .._signals import install, pass_on, restore
from ._errors import RecorderClosedError, RecordingError, ShapeMismatchError
from ._schema import (
    ENCODING, EPISODE_METADATA, EPISODE_SCHEMA, EPISODE_TOPIC, SCHEMA_DATA, Episode, TensorView, as_key,
    as_topic, tensor_head, to_wire, wire_schema,
)

log = logging.getLogger(__name__)
Key = tuple[str, ...]
TRAJ_KEY: Key = ("collector", "traj_ids")  # same as tactrl.data.TRAJ_KEY (record sits below data)
_BINARY = "application/octet-stream"
_MEDIA = {".xml": "application/xml", ".json": "application/json", ".yaml": "application/yaml", ".txt": "text/plain"}
_COMPRESSION = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}


@dataclass(frozen=True)
class MultiRate:
    """A leaf whose ``axis`` (of the per-step shape) holds sub-step samples at ``rate_hz``: each sample is
    its own message, sample j of n at ``t_step + (j - (n-1)) / rate_hz`` (``align="end"``: the last at the
    step's time) or ``t_step + j / rate_hz`` (``align="start"``)."""

    axis: int
    rate_hz: float
    align: str = "end"

    def __post_init__(self) -> None:
        if not self.rate_hz > 0 or self.align not in ("end", "start"):
            raise ValueError(f"MultiRate: rate_hz must be > 0 and align 'end' or 'start', got {self}")

    @classmethod
    def of(cls, v: Any) -> MultiRate:
        """A :class:`MultiRate`, a ``{"axis", "rate_hz"[, "align"]}`` mapping or an ``(axis, rate_hz)`` pair."""
        if isinstance(v, MultiRate):
            return v
        if isinstance(v, Mapping):  # operator.index: an axis of 1.7 is refused, not truncated
            return cls(operator.index(v["axis"]), float(v["rate_hz"]), str(v.get("align", "end")))
        return cls(operator.index(v[0]), float(v[1]))


@dataclass
class RecorderStats:
    """Counts so far: ``messages_durable`` were handed to the OS (flushed) and survive SIGKILL."""

    messages: int = 0
    messages_durable: int = 0
    payload_bytes: int = 0
    episodes: int = 0


@dataclass
class _Channel:
    key: Key
    topic: str
    dtype: torch.dtype
    shape: tuple[int, ...]          # per step
    axis: int | None                # multi-rate sample axis
    step_bytes: int                 # wire bytes per step
    parts: tuple[tuple[bytes, int, int, int], ...]  # per message of a step: constant head (sample field, shape,
    #                                 data header), log-time offset (ns), its bytes' span in the step's bytes
    part_bytes: int                 # the heads' and data bytes of one step's messages
    log: Callable[[bytes, int], None]


@dataclass
class _Stream:
    """The open episode of one batch row."""

    episode: int | None = None
    signature: tuple = ()
    mode: str = ""
    step: int = -1                  # index of the last instant written
    carry: dict[Key, bytes] = field(default_factory=dict)  # the last instant's states: a write must chain on
    traj: int | None = None
    base_ns: int = 0
    last_ns: int = 0                # log time of the last instant


class _Sink:
    """foxglove-sdk's MCAP writer (Rust) and the optional WebSocket server (``live``), on a ``foxglove.Context``
    of this recorder's own, so several recorders never share channels."""

    def __init__(self, path: Path, chunk_size: int, compression: str, crc: bool, chunked: bool,
                 live: tuple[str, int] | None) -> None:
        self.context, self.server = foxglove.Context(), None
        if live is not None:
            try:
                self.server = foxglove.start_server(name=f"tactrl {path.name}", host=live[0], port=live[1],
                                                    context=self.context)
            except RuntimeError as err:
                raise RecordingError(f"live view: cannot serve on {live[0]}:{live[1]} (port {live[1]}): {err}; "
                                     "choose another recorder.live_port", path=path) from None
        # zstd level 1 on this thread: on the cable data 1.3x the payload rate of the SDK's default (its level,
        # one compression thread per core: 64 KiB chunks cost more to hand over than to compress), same file size
        opts = MCAPWriteOptions(compression=_COMPRESSION[compression], chunk_size=chunk_size, use_chunks=chunked,
                                profile="", calculate_chunk_crcs=crc, calculate_data_section_crc=crc,
                                calculate_summary_section_crc=crc, calculate_attachment_crcs=crc,
                                compression_level=int(compression == "zstd"), compression_threads=0)
        try:
            self.writer = foxglove.open_mcap(path, allow_overwrite=True, context=self.context, writer_options=opts)
        except BaseException:
            if self.server is not None:  # the port goes back with the failed recorder
                self.server.stop()
            raise
        self.metadata, self.flush = self.writer.write_metadata, self.writer.flush  # flush: close the chunk, to the OS

    def channel(self, topic: str, schema: str, metadata: dict[str, str]) -> Callable[[bytes, int], None]:
        # the raw ``log(bytes, log_time)``: Channel.log adds type checks per message
        return foxglove.Channel(topic, schema=foxglove.Schema(name=schema, encoding=ENCODING, data=SCHEMA_DATA),
                                message_encoding=ENCODING, context=self.context, metadata=metadata).base.log

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        now = time.time_ns()
        self.writer.attach(log_time=now, create_time=now, name=name, media_type=media_type, data=data)

    def close(self) -> None:
        try:
            self.writer.close()
        finally:
            if self.server is not None:
                self.server.stop()


@lru_cache(maxsize=1)
def _git_revision() -> dict[str, str]:
    """``{"revision": sha or "unknown", "dirty": "true"/"false"/"unknown"}`` of the tactrl checkout."""
    git = ["git", "-C", str(Path(__file__).resolve().parents[2])]
    try:
        rev, dirty = (subprocess.run(git + args, capture_output=True, text=True, timeout=10, check=True).stdout.strip()
                      for args in (["rev-parse", "HEAD"], ["status", "--porcelain", "--untracked-files=no"]))
    except (OSError, subprocess.SubprocessError):
        return {"revision": "unknown", "dirty": "unknown"}
    return {"revision": rev, "dirty": str(bool(dirty)).lower()}


# ---------------------------------------------------------------- signals: one handler for every open recorder
_OPEN: dict[int, Recorder] = {}
_SAVED: dict[int, Any] = {}       # signum -> the handler before ours, while ours is in the chain
_DEFERRED: list[tuple] = []       # (signum, frame, handler before ours) not acted on yet: see _settle
_HANDLING = [0]                   # our handlers running (their closes must not act on _DEFERRED midway)
if hasattr(os, "register_at_fork"):  # a forked child has no recorder of its own to close, nor signals to pass on
    os.register_at_fork(after_in_child=lambda: (_OPEN.clear(), _DEFERRED.clear()))


def _leaf(cls: type) -> bool:
    """Leaves of a written TensorDict: tensors, and non-tensor data (so it is warned about, not skipped unseen)."""
    return not is_tensor_collection(cls) or issubclass(cls, (NonTensorData, NonTensorStack))


def _on_signal(signum: int, frame) -> None:
    """Close every open recorder (waiting for a write in progress on another thread), then pass the signal
    on to the handler before ours. A recorder whose write or close this handler interrupted, on this very
    thread, is closed by that call as it returns; the signal acts once no such call is left."""
    _DEFERRED.append((signum, frame, _SAVED.get(signum, signal.SIG_DFL)))
    recs, errors = list(_OPEN.values()), []
    _HANDLING[0] += 1
    try:
        for r in recs:
            r._pending_close = "signal"
        for r in recs:
            log.warning("%s: closing the recording on %s", r.path, signal.Signals(signum).name)
            try:
                r.close("signal")  # returns at once where the handler interrupted that recorder's own call
            except Exception as err:  # the other files still get closed
                errors.append(err)
    finally:
        _HANDLING[0] -= 1
    _settle()
    if errors:
        raise errors[0]


def _settle() -> None:
    """Pass on, in order, the signals our handlers deferred (each acts once: a SIGINT does not mask a SIGTERM), once
    this is the main thread, no handler of ours is still closing files and no recorder call of it is open; then,
    with no recorder open and nothing left, put the handlers before ours back (not before: a second signal in
    between would find them)."""
    pending, raised = [], None
    if _DEFERRED and not _HANDLING[0] and threading.current_thread() is threading.main_thread() and \
            not any(r._held_here() for r in list(_OPEN.values())):
        pending = _DEFERRED[:]
        del _DEFERRED[:]
    for sig in pending:
        try:
            pass_on(*sig, _SAVED)
        except BaseException as err:
            raised = raised or err
    if not _OPEN and not _DEFERRED and not _HANDLING[0]:
        restore(_on_signal, _SAVED)
    if raised is not None:
        raise raised


class Recorder:
    """Write TensorDicts to an MCAP file (a context manager; also closes on SIGINT/SIGTERM).

    Args:
        path: the ``.mcap`` file (parent folders are made; an existing file is refused, see ``overwrite``).
        chunk_size: bytes of messages per chunk, before compression (a SIGKILL loses the open chunk).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.  crc: write chunk, data and summary CRCs.
        chunked: ``False`` writes bare messages (no compression).
        time_key: leaf holding seconds (``("time","sim")``); absent from the data: wall clock.
        timeline: ``"episodes"`` or ``"absolute"`` (see the module docstring).
        multirate: key -> :class:`MultiRate` (or ``(axis, rate_hz)`` / ``{"axis", "rate_hz"}``).
        exclude: keys (or key prefixes) not to record.
        config: the run's resolved config (a mapping or ``DictConfig``) -> metadata ``tactrl.config``.
        params: world/sensor parameters -> attachment ``params.json``.
        model_path: MJCF scene; it and every ``<include>`` become ``mjcf/<name>`` attachments.
        attachments: more files (paths) or ``(name, bytes, media_type)`` triples.
        metadata: more metadata records, ``name -> {str: str}``.
        handle_signals: on SIGINT/SIGTERM close the file with its summary (at once, or when a ``write`` in
            progress finishes), then let the signal act as before. ``False``: no handler.
        fsync: fsync the file at every episode end and on close (power-loss safety).
        overwrite: replace a file already at ``path`` (else :class:`FileExistsError`, the file left as it was).
        flush_s: close the open chunk after a ``write`` when this much wall time passed since the last flush,
            so a SIGKILL loses at most the writes of the last ``flush_s`` seconds (plus the one in flight; a
            5 Hz robot loop loses no finished step, ``tools/bench/recorder_kill.py``). ``None``: chunks close
            only when full, at episode ends and on close.
        live: also serve every channel over Foxglove's WebSocket protocol on ``live_host:live_port``
            (Foxglove app: Open connection -> Foxglove WebSocket -> ``ws://localhost:8765``); a taken port
            raises :class:`RecordingError` naming it. ``live_port=0`` picks a free port (``live_url``).
    """

    def __init__(self, path: str | Path, *, chunk_size: int = 64 * 1024, compression: str = "zstd",
                 crc: bool = True, chunked: bool = True, time_key: str | Iterable[str] | None = ("time", "sim"),
                 timeline: str = "episodes", multirate: Mapping[Any, Any] | None = None,
                 exclude: Iterable[str | Iterable[str]] = (), config: Any = None,
                 params: Mapping[str, Any] | None = None, model_path: str | Path | None = None,
                 attachments: Iterable[str | Path | tuple[str, bytes, str]] = (),
                 metadata: Mapping[str, Mapping[str, str]] | None = None, handle_signals: bool = True,
                 fsync: bool = False, episode_gap_s: float = 1.0, live: bool = False,
                 live_host: str = "127.0.0.1", live_port: int = 8765, flush_s: float | None = 0.2,
                 overwrite: bool = False) -> None:
        if compression not in _COMPRESSION or timeline not in ("episodes", "absolute") or not chunk_size >= 1:
            raise ValueError("Recorder: compression must be zstd, lz4 or none, timeline 'episodes' or 'absolute', "
                             f"chunk_size >= 1 byte; got {compression!r}, {timeline!r}, {chunk_size!r}")
        self.path = Path(path)
        if self.path.exists() and not overwrite:  # never replace a file tactrl was not told to
            raise FileExistsError(f"{self.path}: exists; the Recorder writes a new file only "
                                  "(choose another path, or pass overwrite=True to replace it)")
        self.time_key = None if time_key is None else as_key(time_key)
        self.timeline, self.fsync, self.flush_s, self._flushed_at = timeline, fsync, flush_s, time.monotonic()
        self.multirate = {as_key(k): MultiRate.of(v) for k, v in (multirate or {}).items()}
        self.exclude = tuple(as_key(k) for k in exclude)
        self.stats = RecorderStats()
        self._gap_ns, self._timeline_ns, self._next_episode = int(round(episode_gap_s * 1e9)), 0, 0
        self._channels: dict[tuple[str, Key], _Channel] = {}
        self._streams: dict[int, _Stream] = {}
        self._warned: set[Key] = set()
        self._closed, self._live_host = False, live_host
        # held for the whole of write / end_episode / flush / close; an RLock only to ask whether this thread
        # holds it (``_is_owned``, atomic with taking it), never taken twice: a handler on top of the call defers
        self._lock = threading.RLock()
        self._pending_close = None  # a close a signal asked for, done as the call it interrupted returns
        if handle_signals and threading.current_thread() is not threading.main_thread() and \
                signal.getsignal(signal.SIGINT) is not _on_signal:
            log.warning("%s: made on a worker thread, the recorder is not closed on SIGINT/SIGTERM until one is "
                        "made on the main thread (only it may set signal handlers)", self.path)
        if model_path is not None and not Path(model_path).is_file():
            raise RecordingError(f"model_path {model_path} is not a file", path=self.path)
        files: dict[str, tuple[bytes, str]] = {}  # name -> (data, media type), read before the file is made
        for a in [*(() if model_path is None else mjcf_attachments(model_path)), *attachments]:
            if not isinstance(a, tuple):
                a = (p := Path(a)).name, p.read_bytes(), _MEDIA.get(p.suffix, _BINARY)
            if len(a) != 3 or not isinstance(a[1], (bytes, bytearray, memoryview)):
                raise TypeError(f"Recorder: attachment {a!r:.80}: expected a path or a (name, bytes, media_type) triple")
            if str(a[0]) in files or (params is not None and str(a[0]) == "params.json"):
                raise ValueError(f"Recorder: attachment name {str(a[0])!r} given twice")
            files[str(a[0])] = (bytes(a[1]), str(a[2]))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._sink = self._open_sink(chunk_size, compression, crc, chunked,
                                     (live_host, int(live_port)) if live else None)
        try:
            self._write_provenance(config, params, files, metadata,
                                   dict(chunk_size=chunk_size, compression=compression, crc=crc, chunked=chunked))
            self._episode_log = self._sink.channel(EPISODE_TOPIC, EPISODE_SCHEMA, {"tactrl.role": "episode"})
        except BaseException:
            self._sink.close()
            raise
        if handle_signals:
            _OPEN[id(self)] = self
            install(_on_signal, _SAVED)

    def _open_sink(self, chunk_size, compression, crc, chunked, live):  # the seam tools/bench/recorder.py swaps
        return _Sink(self.path, chunk_size, compression, crc, chunked, live)

    @property
    def live_url(self) -> str | None:
        """``ws://host:port`` of the live view (None without ``live``)."""
        server = getattr(self._sink, "server", None)
        return None if server is None else f"ws://{self._live_host}:{server.port}"

    def _write_provenance(self, config, params, attachments, metadata, options) -> None:
        import tactrl  # a stale editable install may import a namespace package (no __version__)

        git = _git_revision()
        self._sink.metadata("tactrl", {
            "tactrl_version": str(getattr(tactrl, "__version__", "unknown")), "git_revision": git["revision"],
            "git_dirty": git["dirty"], "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "time_key": "/".join(self.time_key or ()), "timeline": self.timeline, "torch": torch.__version__,
            "writer": f"foxglove-sdk {getattr(foxglove, '__version__', '')}".strip(),
            "multirate": json.dumps({"/".join(k): [v.axis, v.rate_hz, v.align] for k, v in self.multirate.items()}),
            **{k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in options.items()}})
        if config is not None:
            if not isinstance(config, Mapping) or type(config).__module__.startswith("omegaconf"):
                from omegaconf import OmegaConf

                config = OmegaConf.to_container(config, resolve=True)
            self._sink.metadata("tactrl.config", {"json": json.dumps(config, sort_keys=True, default=str)})
        for name, data in (metadata or {}).items():
            self._sink.metadata(str(name), {str(k): str(v) for k, v in data.items()})
        if params is not None:
            self._sink.attach("params.json", "application/json",
                              json.dumps(params, indent=2, sort_keys=True, default=str).encode())
        for name, (data, media) in attachments.items():
            self._sink.attach(name, media, data)

    @contextmanager
    def _locked(self):
        """Hold the recorder for one call; on the way out, a close a signal asked for meanwhile is done, and the
        signals deferred because their handler interrupted this call act (:func:`_settle`)."""
        if self._held_here():  # e.g. a signal handler of the caller's calling write
            raise RecordingError("Recorder used re-entrantly (from a signal handler?) while writing or closing",
                                 path=self.path)
        self._lock.acquire()
        try:
            yield
        finally:
            self._lock.release()
            if self._pending_close is not None and not self._closed:
                self.close(self._pending_close)
            if self._closed:
                _OPEN.pop(id(self), None)
            if self._closed or _DEFERRED:  # nothing to settle after an ordinary write
                _settle()

    def _channel(self, role: str, key: Key, t: torch.Tensor) -> _Channel:
        shape = tuple(int(s) for s in t.shape[2:])
        ch = self._channels.get((role, key))
        if ch is not None:
            if ch.shape != shape or ch.dtype != t.dtype:
                raise ShapeMismatchError(f"key {key}: written {list(shape)} {t.dtype}, the channel was registered "
                                         f"as {list(ch.shape)} {ch.dtype}", path=self.path, channel=ch.topic)
            return ch
        (schema, wire), mr = wire_schema(t.dtype), self.multirate.get(key)
        topic = as_topic(("next", *key) if role == "next" else key)
        if any("/" in k or not k for k in key) or topic in {EPISODE_TOPIC, *(c.topic for c in self._channels.values())}:
            raise RecordingError(f"key {key} ({role}): topic {topic} is taken (by another key, this key in another "
                                 "role, or tactrl's episodes) or a key part is empty or holds '/', the topic separator",
                                 path=self.path, channel=topic)
        axis, offsets, extra = None, (0,), {}
        if mr is not None:
            if not -len(shape) <= mr.axis < len(shape) or not shape[mr.axis]:  # no samples: no message to carry it
                raise ShapeMismatchError(f"multirate key {'/'.join(key)}: axis {mr.axis} is past the key's rank "
                                         f"{len(shape)} or holds no samples (per-step shape {list(shape)})",
                                         path=self.path, channel=topic)
            axis = mr.axis % len(shape)
            first = 0 if mr.align == "start" else 1 - shape[axis]
            offsets = tuple(int(round((first + j) / mr.rate_hz * 1e9)) for j in range(shape[axis]))
            extra = {"tactrl.sample_axis": str(axis), "tactrl.rate_hz": repr(float(mr.rate_hz))}
        step_bytes = int(np.prod(shape, dtype=np.int64)) * wire.itemsize
        nb = step_bytes // max(len(offsets), 1)
        head = tensor_head(shape if axis is None else shape[:axis] + shape[axis + 1:], nb)
        parts = tuple((TensorView(sample=j).SerializeToString() + head, off, j * nb, (j + 1) * nb)  # sample 0: b""
                      for j, off in enumerate(offsets))
        meta = {"tactrl.key": json.dumps(list(key)), "tactrl.role": role,
                "tactrl.dtype": str(t.dtype).removeprefix("torch."), "tactrl.shape": json.dumps(list(shape))}
        logger = self._sink.channel(topic, schema, meta | extra)
        ch = _Channel(key, topic, t.dtype, shape, axis, step_bytes, parts,
                      sum(len(p[0]) for p in parts) + step_bytes, logger)
        self._channels[(role, key)] = ch
        return ch

    # ------------------------------------------------------------------ writing
    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(reason="closed" if exc_type is None else "error")

    def _check_open(self) -> None:
        if self._closed:
            raise RecorderClosedError("the recorder is closed", path=self.path)

    def write(self, td: TensorDictBase) -> None:
        """Record ``td``: a single step (batch ``[]``), a sequence ``[T]``, a batch of sequences ``[N, T]`` (row n
        is env n; a Collector's batch) or more leading dims (flattened into rows); see the module docstring."""
        with self._locked():
            self._write(td)
            if self.flush_s is not None and time.monotonic() - self._flushed_at >= self.flush_s:
                self._flush()

    def _write(self, td: TensorDictBase) -> None:
        self._check_open()
        if not isinstance(td, TensorDictBase):
            raise TypeError(f"Recorder.write expects a TensorDict, got {type(td).__name__}")
        if td.batch_dims and not td.batch_size.numel():
            return
        td = td.reshape(1, 1) if td.batch_dims == 0 else td.unsqueeze(0) if td.batch_dims == 1 else \
            td.reshape(-1, td.shape[-1])
        n_rows, n_steps = td.shape
        root, nxt, has_next = {}, {}, "next" in td.keys()
        for key, v in td.items(include_nested=True, leaves_only=True, is_leaf=_leaf):
            key = (key,) if isinstance(key, str) else tuple(key)
            k = key[1:] if has_next and key[0] == "next" else key
            if any(k[:len(e)] == e or key[:len(e)] == e for e in self.exclude):
                continue
            if isinstance(v, torch.Tensor):
                (root if k is key else nxt)[k] = v
            elif key not in self._warned:
                self._warned.add(key)
                warnings.warn(f"Recorder {self.path}: key {key} is not a tensor ({type(v).__name__}); not recorded",
                              stacklevel=3)

        def wire(ch: _Channel, t: torch.Tensor) -> np.ndarray:  # [N, T, step_bytes]: multi-rate samples first
            a = to_wire(t) if ch.axis is None else np.ascontiguousarray(np.moveaxis(to_wire(t), 2 + ch.axis, 2))
            return a.reshape(n_rows, n_steps, -1).view(np.uint8)

        def seconds_ns(t: torch.Tensor | None) -> np.ndarray | None:
            sec = None if t is None else t.detach().to(torch.float64).reshape(n_rows, n_steps, -1)[..., 0].numpy()
            if sec is not None and not np.isfinite(sec).all():
                raise RecordingError(f"time key {self.time_key} holds non-finite values", path=self.path)
            return None if sec is None else np.round(sec * 1e9).astype(np.int64)

        groups: dict[str, list] = {"state": [], "root": [], "next": []}  # role -> (channel, root, next) bytes
        for key in {**root, **nxt}:
            rt, nt = root.get(key), nxt.get(key)
            role = "next" if rt is None else "state" if nt is not None or not has_next else "root"
            ch = self._channel(role, key, rt if rt is not None else nt)
            if role == "state" and nt is not None and (nt.shape != rt.shape or nt.dtype != rt.dtype):
                raise ShapeMismatchError(f"key {key}: root {list(rt.shape)} {rt.dtype} but next "
                                         f"{list(nt.shape)} {nt.dtype}", path=self.path, channel=ch.topic)
            groups[role].append((ch, *[None if t is None else wire(ch, t) for t in (rt, nt)]))
        signature = tuple(sorted(c.topic for g in groups.values() for c, _, _ in g))
        times = [seconds_ns(d.get(self.time_key) if self.time_key else None) for d in (root, nxt)]
        flags = [f for k in (("done",), ("terminated",), ("truncated",))
                 for f in [(nxt if has_next else root).get(k)] if f is not None]
        done = np.zeros((n_rows, n_steps), bool) if not flags else \
            torch.stack([f.reshape(n_rows, n_steps, -1).any(-1) for f in flags]).any(0).numpy()
        traj = root.get(TRAJ_KEY)
        traj = None if traj is None else traj.reshape(n_rows, n_steps, -1)[..., 0].numpy()
        for row in range(n_rows):
            self._write_row(row, "transitions" if has_next else "instants", groups, signature, times, done, traj,
                            n_steps)

    def _write_row(self, row: int, mode: str, groups, signature, times, done, traj, n_steps: int) -> None:
        """Cut ``row`` into episode segments and write each, beginning a new episode where it does not continue
        the stream's open one."""
        stream = self._streams.setdefault(row, _Stream())
        transitions, (rt, nt) = mode == "transitions", times
        cut = done[row, :-1].copy()  # episode ends inside the row: done flags, new trajectory ids ...
        if traj is not None:
            cut |= traj[row, 1:] != traj[row, :-1]
        if transitions:  # ... and (the lossless guard) a break in the chain of states
            for _, ra, na in groups["state"]:
                cut |= (ra[row, 1:] != na[row, :-1]).any(-1)
        elif rt is not None:
            cut |= rt[row, 1:] < rt[row, :-1]
        bounds = [0, *(np.flatnonzero(cut) + 1).tolist(), n_steps]
        for a, b in zip(bounds[:-1], bounds[1:]):
            cont = (a == 0 and stream.episode is not None and stream.signature == signature and stream.mode == mode
                    and (traj is None or stream.traj is None or int(traj[row, 0]) == stream.traj))
            if cont and transitions:
                cont = all(ra[row, 0].tobytes() == stream.carry.get(c.key) for c, ra, _ in groups["state"])
            elif cont and rt is not None:
                cont = int(rt[row, 0]) >= stream.last_ns - stream.base_ns
            if rt is None and nt is None:  # the log time of each instant written: a..b (transitions: a..b+1)
                t_ns = np.full(b - a + transitions, time.time_ns(), dtype=np.int64)
            elif not transitions:
                t_ns = rt[row, a:b] if rt is not None else nt[row, a:b]
            elif rt is None:
                t_ns = np.concatenate([nt[row, a:a + 1], nt[row, a:b]])
            else:
                t_ns = np.concatenate([rt[row, a:b], (nt if nt is not None else rt)[row, b - 1:b]])
            if not cont:
                self._end_episode(row, "break")
                t0, tid = int(t_ns[0]), None if traj is None else int(traj[row, a])
                first = min((c.parts[0][1] for g in groups.values() for c, _, _ in g if c.parts), default=0)
                base = 0 if (rt is None and nt is None) or self.timeline == "absolute" else \
                    self._timeline_ns + self._gap_ns - t0 - first  # the earliest multi-rate sample after the gap
                if base + t0 + first < 0:
                    raise RecordingError(f"log_time {base + t0} ns is before the epoch (time key {self.time_key}, "
                                         f"timeline={self.timeline!r}); use timeline='episodes'", path=self.path)
                stream = self._streams[row] = _Stream(self._next_episode, signature, mode, traj=tid, base_ns=base,
                                                      last_ns=base + t0)
                self._next_episode += 1
                self.stats.episodes += 1
                self._marker(base + t0, Episode(episode=stream.episode, event="begin", stream=row, base_ns=base,
                                                topics=list(signature), mode=mode, traj_id=-1 if tid is None else tid))
            self._write_segment(stream, cont and transitions, groups, t_ns, row, a, b)
            if done[row, b - 1]:
                self._end_episode(row, "done")

    def _write_segment(self, stream: _Stream, cont: bool, groups, t_ns: np.ndarray, row: int, a: int, b: int) -> None:
        """Steps ``a..b-1`` of ``row`` (instant log times ``t_ns``) into the stream's open episode (``cont``: it
        continues a transition segment whose last instant, this one's instant 0, is written already)."""
        # per channel: the bytes of the instants it is written at, from instant j0 on. States at every instant
        # (root[a], then next[a..b-1]; instants: root[a..b-1]); root-only keys where a transition starts,
        # next-only where it ends
        plan = [(c, na[row, a:b], 1) if cont else
                (c, ra[row, a:b] if na is None else np.concatenate([ra[row, a:a + 1], na[row, a:b]]), 0)
                for c, ra, na in groups["state"]]
        plan += [(c, ra[row, a:b], 0) for c, ra, _ in groups["root"]]
        plan += [(c, na[row, a:b], 1) for c, _, na in groups["next"]]
        plan = [(c, memoryview(np.ascontiguousarray(v).reshape(-1)), j0, len(v)) for c, v, j0 in plan]  # uint8
        s0, base = stream.step + 1 - cont, stream.base_ns
        pres = [TensorView(episode=stream.episode, step=s0 + j).SerializeToString() for j in range(len(t_ns))]
        logs = [(c.log, c.parts, mv, j0, j0 + n, c.step_bytes) for c, mv, j0, n in plan]
        for j, pre in enumerate(pres):  # the hot loop: one foxglove log call per message, nothing else per message
            t_log = base + int(t_ns[j])
            for log, parts, mv, j0, j1, nb in logs:
                if j0 <= j < j1:
                    o = (j - j0) * nb
                    for head, off, lo, hi in parts:
                        log(pre + head + mv[o + lo:o + hi], t_log + off)
        self.stats.messages += sum(n * len(c.parts) for c, _, _, n in plan)
        self.stats.payload_bytes += sum(sum(map(len, pres[j0:j0 + n])) * len(c.parts) + n * c.part_bytes
                                        for c, _, j0, n in plan)
        last_off = max((p[1] for c, *_ in plan for p in c.parts[-1:]), default=0)
        last = base + int(t_ns.max()) + last_off
        stream.step, stream.last_ns = s0 + len(t_ns) - 1, base + int(t_ns[-1])
        self._timeline_ns = max(self._timeline_ns, last, stream.last_ns)
        if stream.mode == "transitions":
            stream.carry = {c.key: mv[len(mv) - c.step_bytes:].tobytes() for c, mv, _, _ in plan[:len(groups["state"])]}

    def _marker(self, log_ns: int, event) -> None:
        data = event.SerializeToString()
        self._episode_log(data, log_ns)
        self.stats.messages += 1
        self.stats.payload_bytes += len(data)

    def _end_episode(self, row: int, reason: str) -> None:
        stream = self._streams.get(row)
        if stream is None or stream.episode is None:
            return
        steps = stream.step + (0 if stream.mode == "transitions" else 1)
        self._marker(stream.last_ns, Episode(episode=stream.episode, event="end", stream=row, steps=steps,
                                             reason=reason, mode=stream.mode))
        # a metadata record closes the chunk: a finished episode is on disk before anything else happens
        self._sink.metadata(EPISODE_METADATA, {"episode": str(stream.episode), "steps": str(steps), "mode": stream.mode,
                                               "reason": reason, "stream": str(row), "end_ns": str(stream.last_ns)})
        self._flush()
        stream.episode, stream.carry = None, {}

    def _flush(self) -> None:
        self._sink.flush()
        self._flushed_at = time.monotonic()
        if self.fsync:
            with open(self.path, "rb") as f:
                os.fsync(f.fileno())
        self.stats.messages_durable = self.stats.messages

    def end_episode(self, row: int | None = None) -> None:
        """End the open episode of batch row ``row`` (all rows: ``None``); the next write starts anew."""
        with self._locked():
            self._check_open()
            for r in ([row] if row is not None else list(self._streams)):
                self._end_episode(r, "explicit")

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS (what was written so far survives SIGKILL)."""
        with self._locked():
            self._check_open()
            self._flush()

    def close(self, reason: str = "closed") -> None:
        """End open episodes, write the summary (index, statistics) and close the file. Idempotent; waits
        for a ``write`` or ``close`` in progress on another thread."""
        if self._held_here():  # a signal handler interrupting our own write/close
            self._pending_close = reason
            return
        with self._locked():
            if not self._closed:
                try:
                    for r in list(self._streams):
                        self._end_episode(r, reason)
                finally:
                    self._closed, self._pending_close = True, None
                    self._sink.close()
                    self.stats.messages_durable = self.stats.messages

    def _held_here(self) -> bool:
        """This thread holds the lock (so a signal handler running on it must not wait for it); one that waits
        for another thread's call waits its turn."""
        return self._lock._is_owned()  # CPython's RLock (C and Python versions); threading.Condition relies on it

    @property
    def closed(self) -> bool:
        return self._closed

    def __repr__(self) -> str:
        return f"Recorder({str(self.path)!r}, messages={self.stats.messages}, episodes={self.stats.episodes})"
