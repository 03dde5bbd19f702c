"""Reading recordings back: one walk over mcap's ``StreamReader`` that keeps every intact chunk.

mcap's seeking reader (``make_reader``) raises at the first chunk whose CRC fails and cannot read a file
without a footer, and mcap checks no summary CRC, so a killed writer's file, a flipped bit or a damaged
summary (whose channel copies could name the wrong key) would be lost or misread through it. :func:`scan`
walks the file with mcap's ``StreamReader`` (chunks whole), decodes each chunk with mcap's
``breakup_chunk`` (skipping a bad one with a warning) and stops at a cut keeping every record before it;
chunks outside a time window are skipped undecompressed by their own time bounds. Measured on an 8 MB
cable recording it reads faster than ``make_reader(...).iter_messages`` (0.6 s against 1.4 s). Finished
files still give their channels from the summary, when its CRC checks out, and ``read_meta`` reads
metadata and attachments through mcap's index.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
import zlib
from array import array
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from google.protobuf.message import DecodeError
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from tensordict import TensorDict

from ._errors import (
    CorruptChunkError, MissingChannelError, RecordingError, RecordingLossWarning, ShapeMismatchError,
    TruncatedRecordingError, UnknownSchemaError,
)
from ._schema import (
    ENCODING, EPISODE_METADATA, EPISODE_SCHEMA, Episode, TensorView, from_wire, parse_shape, schema_wire,
    shape_bytes, torch_dtype,
)

Key = tuple[str, ...]
_MAGIC = b"\x89MCAP0\r\n"
_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError, MemoryError)


def recording_files(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """A file, a folder (its ``*.mcap``, recursively, sorted) or a list of either -> files."""
    out: list[Path] = []
    for item in [paths] if isinstance(paths, (str, Path)) else list(paths):
        p = Path(item)
        if p.is_dir():
            found = sorted(p.rglob("*.mcap"))
            if not found:
                raise RecordingError("folder holds no .mcap recordings", path=p)
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise RecordingError("no such recording", path=p)
    return out


@dataclass
class ChannelInfo:
    """A channel as tactrl understands it (``known=False``: not a tactrl tensor channel, ``why_unknown``)."""

    id: int
    topic: str
    schema_name: str
    message_encoding: str
    known: bool = False
    role: str = ""
    key: Key = ()
    dtype: torch.dtype | None = None
    shape: tuple[int, ...] = ()      # per step
    samples: int = 0                 # multi-rate: messages per step (``shape[axis]``), else 0
    axis: int | None = None
    wire: np.dtype | None = None
    msg_shape: tuple[int, ...] = ()
    msg_nbytes: int = 0
    shape_bytes: bytes = b""
    why_unknown: str = ""

    @classmethod
    def build(cls, channel: Channel, schema: Schema | None) -> ChannelInfo:
        info = cls(channel.id, channel.topic, schema.name if schema else "", channel.message_encoding)
        if schema is not None and schema.name == EPISODE_SCHEMA:
            info.known, info.role = True, "episode"
            return info
        wire = schema_wire(schema.name) if schema is not None else None
        if wire is None or channel.message_encoding != ENCODING or schema.encoding != ENCODING:
            info.why_unknown = (f"schema {schema.name!r} ({schema.encoding})" if schema is not None
                                else "no schema") + f", message encoding {channel.message_encoding!r}"
            return info
        meta = channel.metadata
        try:
            info.key, info.role = tuple(json.loads(meta["tactrl.key"])), meta["tactrl.role"]
            info.dtype = torch_dtype(meta["tactrl.dtype"])
            info.shape = info.msg_shape = tuple(int(s) for s in json.loads(meta["tactrl.shape"]))
            if "tactrl.sample_axis" in meta:
                info.axis = int(meta["tactrl.sample_axis"])
                info.samples = info.shape[info.axis]
                info.msg_shape = info.shape[:info.axis] + info.shape[info.axis + 1:]
        except (KeyError, ValueError, TypeError, IndexError) as err:
            info.why_unknown = f"schema {schema.name} without valid tactrl channel metadata ({err})"
            return info
        if info.role not in ("state", "root", "next"):
            info.why_unknown = f"unknown role {info.role!r}"
            return info
        info.wire, info.shape_bytes, info.known = wire, shape_bytes(info.msg_shape), True
        info.msg_nbytes = int(np.prod(info.msg_shape, dtype=np.int64)) * wire.itemsize
        return info


class BadChunk(NamedTuple):
    offset: int
    reason: str
    compressed_bytes: int
    start_ns: int
    end_ns: int


@dataclass
class ScanReport:
    """What a read found: whether the file was finished, where reading stopped, what was lost, and what the
    data section holds (channels, metadata, attachments, episode markers; ``log_times`` per channel id where
    asked for with ``log_times={}``)."""

    path: Path
    size: int = 0
    complete: bool = False           # footer and closing magic read
    end_offset: int = 0              # end of the last record read whole
    error: str | None = None         # why reading stopped early
    chunks: int = 0
    messages: int = 0
    bad_chunks: list[BadChunk] = field(default_factory=list)
    summary_error: str | None = None  # the summary section failed its CRC: the data section was read instead
    dropped: list[tuple[int, int, int]] = field(default_factory=list)  # (episode, steps kept, steps seen)
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    begun: set[int] = field(default_factory=set)
    ended: set[int] = field(default_factory=set)
    log_times: dict[int, array] | None = None
    message_bytes: int = 0           # with ``log_times``: message records' bytes, as in a chunk before compression

    @property
    def lost_bytes(self) -> int:
        return 0 if self.complete else self.size - self.end_offset

    @property
    def status(self) -> str:
        return "complete" if self.complete and not self.bad_chunks and not self.summary_error else "recoverable"

    def loss_messages(self) -> list[str]:
        out = [] if self.complete else [
            f"{self.path}: recording not finished ({self.error}); read {self.messages} messages in {self.chunks} "
            f"chunks up to byte {self.end_offset} of {self.size}; the {self.lost_bytes} bytes after it (at most the "
            "chunk open when the writer stopped) are lost"]
        if self.summary_error:
            out.append(f"{self.path}: {self.summary_error}; read the data section instead of the summary")
        return out + [f"{self.path}: chunk at byte {b.offset} ({b.compressed_bytes} bytes, log time "
                      f"{b.start_ns / 1e9:.6f}..{b.end_ns / 1e9:.6f} s) skipped: {b.reason}" for b in self.bad_chunks]


def check_summary(path: Path) -> tuple[Any, str | None]:
    """``(summary, None)`` of a finished file whose summary CRC matches (``summary`` None if it has none);
    ``(None, why)`` where the summary's CRC does not match or the footer is unreadable (mcap checks neither)."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size < 2 * len(_MAGIC) + 29:
                return None, None
            f.seek(size - 37)
            tail = f.read(37)
            if tail[-8:] != _MAGIC or tail[0] != 0x02:
                return None, None
            start, _, crc = struct.unpack_from("<QQI", tail, 9)
            if start == 0:
                return None, None
            f.seek(start)
            if crc and (got := zlib.crc32(f.read(size - 12 - start))) != crc:
                return None, f"summary section CRC mismatch (footer says {crc:#010x}, bytes {start}..{size} give {got:#010x})"
            f.seek(0)
            return make_reader(f).get_summary(), None
    except (*_READ_ERRORS, OSError) as err:
        return None, f"unreadable summary section ({err})"


def scan(path: str | Path, report: ScanReport | None = None, *, validate_crcs: bool = True,
         start_ns: int | None = None, end_ns: int | None = None, strict: bool = False,
         decode_chunks: bool = True) -> Iterator[tuple[Any, int]]:
    """``(record, offset)`` for the data section's Schema, Channel, Message, Metadata and Attachment records in
    file order (``offset``: the record's byte offset, a chunk's for what it holds). A cut ends the scan and a
    bad chunk is skipped, both noted in ``report``; ``strict`` raises."""
    path = Path(path)
    report = report if report is not None else ScanReport(path)
    with open(path, "rb") as f:
        report.size = os.fstat(f.fileno()).st_size
        head = f.read(len(_MAGIC))
        if head != _MAGIC:
            if len(head) < len(_MAGIC) and _MAGIC.startswith(head):
                raise TruncatedRecordingError(f"file ends after {len(head)} bytes, before the MCAP header",
                                              path=path, offset=len(head))
            raise RecordingError("not an MCAP file (bad magic)", path=path, offset=0)
        f.seek(0)
        records = StreamReader(f, emit_chunks=True, validate_crcs=False, record_size_limit=1 << 30).records
        pos, in_summary = len(_MAGIC), False
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except _READ_ERRORS as err:
                report.error = (f"the file ends after its last whole record, at byte {pos}, without a footer"
                                if pos >= report.size else
                                f"the file ends inside a record starting at byte {pos} ({type(err).__name__})")
                if strict:
                    raise TruncatedRecordingError(f"recording not finished: {report.error}", path=path,
                                                  offset=pos) from err
                break
            start, pos = pos, f.tell()
            report.end_offset = pos
            if isinstance(rec, Chunk):
                if ((start_ns is not None and rec.message_end_time < start_ns) or not decode_chunks
                        or (end_ns is not None and rec.message_start_time >= end_ns)):
                    continue
                try:
                    inner = breakup_chunk(rec, validate_crc=validate_crcs)
                except Exception as err:  # CRCValidationError, a zstd/lz4 error, a malformed record inside
                    if strict:
                        raise CorruptChunkError(f"chunk skipped: {err or type(err).__name__}", path=path,
                                                offset=start) from err
                    report.bad_chunks.append(BadChunk(start, str(err) or type(err).__name__, len(rec.data),
                                                      rec.message_start_time, rec.message_end_time))
                    continue
                report.chunks += 1
                for r in inner:
                    report.messages += isinstance(r, Message)
                    yield r, start
            elif isinstance(rec, DataEnd):
                in_summary = True  # the summary's copies of schemas and channels are not read here
            elif isinstance(rec, Footer):
                report.complete = True
            elif isinstance(rec, (Message, Metadata, Attachment)) or not in_summary and isinstance(rec, (Schema, Channel)):
                report.messages += isinstance(rec, Message)
                yield rec, start
        if not report.complete and report.error is None:
            report.error = f"the file ends after byte {pos} without a footer"


@dataclass
class EpisodeData:
    """One recorded episode (or the intact piece of a damaged one) as a TensorDict ``[L]``; ``complete`` is
    False where steps were lost (a cut-off or damaged recording)."""

    path: Path
    episode: int
    piece: int
    td: TensorDict | None
    length: int
    complete: bool
    reason: str
    traj_id: int
    mode: str
    roles: dict[Key, tuple[str, str]] = field(default_factory=dict)  # key -> (role, topic)


@dataclass
class _EpBuf:
    id: int
    begin: Any = None                # the Episode messages
    end: Any = None
    data: dict[int, dict[int, bytes | None]] = field(default_factory=dict)  # channel -> step * n + sample -> data
    dups: Counter = field(default_factory=Counter)


class _Assembler:
    """Messages -> episodes: every instant of every channel an episode writes, or the intact pieces."""

    def __init__(self, path: Path, report: ScanReport, want: set[str] | None, window, count_only: bool,
                 strict: bool) -> None:
        self.path, self.report, self.channels, self.want, self.window = path, report, report.channels, want, window
        self.count_only, self.strict, self.time_filtered = count_only, strict, window != (None, None)
        self.open: dict[int, _EpBuf] = {}
        self.ep_meta: dict[int, dict[str, str]] = {}
        self.warned: set[int] = set()
        self.orphans = 0

    def _wanted(self, ch: ChannelInfo) -> bool:
        return self.want is None or ch.topic in self.want

    def message(self, msg: Message, offset: int) -> list[EpisodeData]:
        ch = self.channels.get(msg.channel_id)
        if ch is None:
            self.orphans += 1
            return []
        if ch.role == "episode":
            try:
                ev = Episode.FromString(msg.data)
            except DecodeError as err:
                raise RecordingError(f"undecodable episode marker: {err}", path=self.path, channel=ch.topic,
                                     offset=offset) from err
            buf = self.open.setdefault(ev.episode, _EpBuf(ev.episode))
            if ev.event == "begin":
                buf.begin = ev
                self.report.begun.add(ev.episode)
                return []
            buf.end = ev
            self.report.ended.add(ev.episode)
            return self.finalize(self.open.pop(ev.episode))
        lo, hi = self.window
        if (lo is not None and msg.log_time < lo) or (hi is not None and msg.log_time >= hi) or not self._wanted(ch):
            return []
        if not ch.known:
            if ch.id not in self.warned:
                self.warned.add(ch.id)
                if self.strict or self.want is not None:
                    raise UnknownSchemaError(f"not a tactrl tensor channel: {ch.why_unknown}", path=self.path,
                                             channel=ch.topic, offset=offset)
                warnings.warn(RecordingLossWarning(f"{self.path}: channel {ch.topic} skipped at byte {offset}: not "
                                                   f"a tactrl tensor channel ({ch.why_unknown})"), stacklevel=4)
            return []
        try:
            v = TensorView.FromString(msg.data)
        except DecodeError as err:
            raise ShapeMismatchError(f"undecodable message (log time {msg.log_time}): {err}", path=self.path,
                                     channel=ch.topic, offset=offset) from err
        if (v.shape != ch.shape_bytes or len(v.data) != ch.msg_nbytes or
                (v.sample >= ch.samples if ch.samples else v.sample)):
            raise ShapeMismatchError(
                f"message (log time {msg.log_time}) has shape {parse_shape(v.shape)}, {len(v.data)} data bytes, "
                f"sample {v.sample}; the channel's schema says shape {list(ch.msg_shape)}, {ch.msg_nbytes} bytes"
                + (f", {ch.samples} samples" if ch.samples else ""), path=self.path, channel=ch.topic, offset=offset)
        buf = self.open.get(v.episode) or self.open.setdefault(v.episode, _EpBuf(v.episode))
        d, k = buf.data.setdefault(ch.id, {}), v.step * max(ch.samples, 1) + v.sample
        if k in d:
            buf.dups[ch.id] += 1
        else:
            d[k] = None if self.count_only else v.data
        return []

    def finish(self) -> list[EpisodeData]:
        out = [e for ep in sorted(self.open) for e in self.finalize(self.open[ep])]
        self.open.clear()
        return out

    def finalize(self, buf: _EpBuf) -> list[EpisodeData]:
        meta, begin, end, chans = self.ep_meta.get(buf.id, {}), buf.begin, buf.end, self.channels
        mode = (begin.mode if begin else "") or (end.mode if end else "") or meta.get("mode") or \
            ("transitions" if {chans[c].role for c in buf.data} & {"root", "next"} else "instants")
        if begin is not None:
            by_topic = {c.topic: c.id for c in chans.values()}
            ids = [by_topic.get(t) for t in begin.topics] if begin.topics else list(begin.channels)
            expected = [c for c in ids if c in chans and chans[c].known and self._wanted(chans[c])]
        else:
            expected = sorted(buf.data)
        want_steps = end.steps if end is not None else (int(meta["steps"]) if "steps" in meta else None)
        reason = (end.reason if end is not None else "") or meta.get("reason", "")
        if not expected:
            if want_steps and not self.time_filtered:
                self._warn(buf, f"all {want_steps} steps lost (no messages of its channels were readable)")
                self.report.dropped.append((buf.id, 0, want_steps))
            return []
        full = {}  # channel -> per step: every sample of it is here
        for c in expected:
            d, n = buf.data.get(c, {}), max(chans[c].samples, 1)
            full[c] = np.bincount(np.fromiter(d, np.int64, len(d)) // n) == n
            if buf.dups[c]:
                self._warn(buf, f"{buf.dups[c]} duplicate messages on {chans[c].topic} ignored")
        seen = max(max(len(f) for f in full.values()) - (mode == "transitions"), 0)
        n_steps = max(seen, want_steps or 0)

        def has(c: int, lo: int) -> np.ndarray:  # steps lo .. lo + n_steps - 1 complete on channel c
            return np.concatenate([full[c], np.zeros(max(lo + n_steps - len(full[c]), 0), bool)])[lo:lo + n_steps]

        ok = np.ones(n_steps, dtype=bool)
        for c in expected:
            role = chans[c].role
            if mode == "instants" or role in ("root", "state"):
                ok &= has(c, 0)
            if mode == "transitions" and role in ("state", "next"):
                ok &= has(c, 1)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        runs = list(zip(edges[::2].tolist(), edges[1::2].tolist()))
        kept = sum(b - a for a, b in runs)
        complete = end is not None and kept == n_steps and len(runs) <= 1
        if not self.time_filtered and not complete:
            unit = "transitions" if mode == "transitions" else "steps"
            self.report.dropped.append((buf.id, kept, n_steps if end is not None else max(seen, kept)))
            self._warn(buf, f"no end marker (the recording was cut off): kept {kept} {unit} in {len(runs)} intact "
                            "piece(s)" if end is None else
                       f"kept {kept} of {n_steps} {unit} in {len(runs)} intact piece(s); {n_steps - kept} lost")
        roles = {chans[c].key: (chans[c].role, chans[c].topic) for c in expected}
        traj = begin.traj_id if begin is not None else -1
        return [EpisodeData(self.path, buf.id, piece, None if self.count_only else self._build(buf, expected, mode, a, b),
                            b - a, complete, reason, traj, mode, roles) for piece, (a, b) in enumerate(runs)]

    def _warn(self, buf: _EpBuf, what: str) -> None:
        warnings.warn(RecordingLossWarning(f"{self.path}: episode {buf.id}: {what}"), stacklevel=5)

    def _values(self, buf: _EpBuf, c: int, lo: int, hi: int) -> torch.Tensor:
        ch, d = self.channels[c], buf.data[c]
        n = max(ch.samples, 1)
        arr = np.frombuffer(bytearray().join(d[k] for k in range(lo * n, hi * n)), dtype=ch.wire)  # writable
        if ch.samples:
            arr = np.moveaxis(arr.reshape(hi - lo, n, *ch.msg_shape), 1, 1 + ch.axis)
        return from_wire(np.ascontiguousarray(arr.reshape(hi - lo, *ch.shape)), ch.dtype)

    def _build(self, buf: _EpBuf, expected: list[int], mode: str, a: int, b: int) -> TensorDict:
        td = TensorDict({}, batch_size=[b - a])
        for c in expected:
            ch = self.channels[c]
            if mode == "instants" or ch.role == "root":
                td.set(ch.key, self._values(buf, c, a, b))
            elif ch.role == "state":
                v = self._values(buf, c, a, b + 1)
                td.set(ch.key, v[:-1])
                td.set(("next", *ch.key), v[1:].clone())
            else:
                td.set(("next", *ch.key), self._values(buf, c, a + 1, b + 1))
        return td


def iter_episodes(paths: str | Path | Iterable[str | Path], *, topics: Iterable[str | Iterable[str]] | None = None,
                  start_s: float | None = None, end_s: float | None = None, strict: bool = False,
                  validate_crcs: bool = True, count_only: bool = False,
                  report: ScanReport | None = None) -> Iterator[EpisodeData]:
    """Stream the episodes of one recording, a folder of them or a list, file by file.

    Args:
        topics: keep only these channels (``"/tactile/markers"``, ``"tactile/markers"`` or a key tuple;
            ``/next/...`` for next-only keys). A topic the file lacks raises :class:`MissingChannelError`.
        start_s, end_s: keep messages with ``start_s <= log_time < end_s`` (seconds on the recording's
            timeline, as a viewer shows it); chunks outside are skipped undecompressed.
        strict: raise on any damage instead of warning and returning the intact part.
        count_only: lengths only (``td`` is ``None``): a cheap pass to size a buffer.
        report: filled with what was read and lost (single file).

    Episodes come out when their end marker is read, so memory holds only the episodes still open.
    Damage (a cut-off file, a bad chunk, lost steps) gives :class:`RecordingLossWarning` naming it.
    """
    window = tuple(None if s is None else int(round(s * 1e9)) for s in (start_s, end_s))
    want = None if topics is None else {(t if t.startswith("/") else "/" + t) if isinstance(t, str) else
                                        "/" + "/".join(t) for t in topics}
    for path in recording_files(paths):
        yield from _iter_file(path, want, window, strict, validate_crcs, count_only,
                              report if report is not None else ScanReport(path))


def _iter_file(path: Path, want, window, strict, validate_crcs, count_only, report: ScanReport):
    summary, report.summary_error = check_summary(path)
    if report.summary_error and strict:
        raise RecordingError(report.summary_error, path=path)
    # a summary that passed its CRC gives every channel up front (a damaged chunk may hold their definitions)
    schemas: dict[int, Schema] = dict(summary.schemas) if summary is not None else {}
    for c in summary.channels.values() if summary is not None else ():
        report.channels[c.id] = ChannelInfo.build(c, schemas.get(c.schema_id))
    if summary is not None:
        _check_topics(path, report.channels, want)
    asm = _Assembler(path, report, want, window, count_only, strict)
    for rec, offset in scan(path, report, validate_crcs=validate_crcs, start_ns=window[0], end_ns=window[1],
                            strict=strict):
        if isinstance(rec, Message):
            if report.log_times is not None:
                report.log_times.setdefault(rec.channel_id, array("q")).append(rec.log_time)
                report.message_bytes += len(rec.data) + 31  # opcode, length, 22 bytes of fixed fields
            yield from asm.message(rec, offset)
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel) and rec.id not in report.channels:
            report.channels[rec.id] = ChannelInfo.build(rec, schemas.get(rec.schema_id))
        elif isinstance(rec, Metadata):
            report.metadata.append(rec)
            if rec.name == EPISODE_METADATA and rec.metadata.get("episode", "").isdigit():
                asm.ep_meta[int(rec.metadata["episode"])] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            report.attachments.append(rec)
    for msg in report.loss_messages():
        warnings.warn(RecordingLossWarning(msg), stacklevel=3)
    if asm.orphans:
        warnings.warn(RecordingLossWarning(f"{path}: {asm.orphans} messages skipped: their channel definition "
                                           "was in a lost chunk"), stacklevel=3)
    _check_topics(path, report.channels, want)
    yield from asm.finish()


def _check_topics(path: Path, channels: dict[int, ChannelInfo], want: set[str] | None) -> None:
    """A requested topic the recording lacks, or one that is not a tactrl tensor channel, raises."""
    for c in channels.values() if want is not None else ():
        if c.topic in want and not c.known:
            raise UnknownSchemaError(f"requested topic is not a tactrl tensor channel: {c.why_unknown}",
                                     path=path, channel=c.topic)
    missing = sorted((want or set()) - {c.topic for c in channels.values()})
    if missing:
        have = sorted(c.topic for c in channels.values() if c.known and c.role != "episode")
        raise MissingChannelError(f"no channel {missing} in the recording (it has {have})", path=path,
                                  channel=missing[0])


@dataclass
class RecordingMeta:
    """What a recording says about itself: ``info`` (tactrl version, git revision, ...), the resolved
    ``config``, other metadata records by name, attachments by name, and per-episode end records."""

    path: Path
    info: dict[str, str]
    config: dict[str, Any] | None
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    episodes: list[dict[str, str]]
    complete: bool


def read_meta(path: str | Path) -> RecordingMeta:
    """Metadata and attachments of a recording (mcap's index where the file is finished; else a scan)."""
    path = Path(path)
    summary, _ = check_summary(path)
    if summary is not None:
        with open(path, "rb") as f:
            reader = make_reader(f)
            records, attached, complete = list(reader.iter_metadata()), list(reader.iter_attachments()), True
    else:
        report = ScanReport(path)
        items = [rec for rec, _ in scan(path, report, decode_chunks=False)]
        records, attached = [r for r in items if isinstance(r, Metadata)], [r for r in items if isinstance(r, Attachment)]
        complete = report.complete
    metadata = {m.name: dict(m.metadata) for m in records if m.name != EPISODE_METADATA}
    config = None
    if "tactrl.config" in metadata:
        try:
            config = json.loads(metadata["tactrl.config"]["json"])
        except (KeyError, json.JSONDecodeError) as err:
            raise RecordingError(f"metadata tactrl.config is not JSON: {err}", path=path) from err
    return RecordingMeta(path, metadata.get("tactrl", {}), config, metadata, {a.name: a.data for a in attached},
                         [dict(m.metadata) for m in records if m.name == EPISODE_METADATA], complete)
