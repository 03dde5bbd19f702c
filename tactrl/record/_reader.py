"""Reading recordings back: a damage-tolerant scan over mcap's readers, episodes -> TensorDicts.

The scan walks records with :class:`mcap.stream_reader.StreamReader` (chunks emitted whole, then
split and CRC-checked with mcap's ``breakup_chunk``), so a file whose writer was killed — no summary,
a cut-off last chunk — still yields every complete chunk, and a chunk with a bad CRC is skipped with a
warning while the chunks after it are read. Where the file is complete, its summary (mcap's
``SeekingReader``) supplies the channels up front and lets a topic filter skip chunks unread.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from tensordict import TensorDict

from ._errors import (
    CorruptChunkError, MissingChannelError, RecordingError, RecordingLossWarning, ShapeMismatchError,
    TruncatedRecordingError, UnknownSchemaError,
)
from ._schema import (
    ENCODING, EPISODE_METADATA, EPISODE_SCHEMA, decode_episode, from_wire, kind_of_schema, parse_fields,
    shape_field, torch_dtype,
)

Key = tuple[str, ...]
_RECORD_LIMIT = 1 << 30
_MAGIC = b"\x89MCAP0\r\n"


def recording_files(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """A file, a folder (its ``*.mcap``, recursively, sorted) or a list of either -> files."""
    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    out: list[Path] = []
    for item in items:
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


# ------------------------------------------------------------------ channels
@dataclass
class ChannelInfo:
    """A channel as tactrl understands it (``known=False``: not a tactrl tensor channel)."""

    id: int
    topic: str
    schema_name: str
    message_encoding: str
    metadata: dict[str, str]
    known: bool = False
    role: str = ""
    key: Key = ()
    dtype: torch.dtype | None = None
    shape: tuple[int, ...] = ()
    samples: int = 0
    axis: int | None = None
    rate_hz: float | None = None
    wire: np.dtype | None = None
    msg_shape: tuple[int, ...] = ()
    msg_nbytes: int = 0
    shape_bytes: bytes = b""
    why_unknown: str = ""

    @classmethod
    def build(cls, channel: Channel, schema: Schema | None) -> ChannelInfo:
        info = cls(channel.id, channel.topic, schema.name if schema else "", channel.message_encoding,
                   dict(channel.metadata))
        meta = channel.metadata
        if schema is not None and schema.name == EPISODE_SCHEMA:
            info.known, info.role = True, "episode"
            return info
        kind = kind_of_schema(schema.name) if schema is not None else None
        if kind is None or channel.message_encoding != ENCODING or schema.encoding != ENCODING:
            info.why_unknown = (f"schema {schema.name!r} ({schema.encoding})" if schema is not None
                                else "no schema") + f", message encoding {channel.message_encoding!r}"
            return info
        try:
            info.key = tuple(json.loads(meta["tactrl.key"]))
            info.role = meta["tactrl.role"]
            info.dtype = torch_dtype(meta["tactrl.dtype"])
            info.shape = tuple(int(s) for s in json.loads(meta["tactrl.shape"]))
            if "tactrl.sample_axis" in meta:
                info.axis = int(meta["tactrl.sample_axis"])
                info.rate_hz = float(meta["tactrl.rate_hz"])
                info.samples = info.shape[info.axis]
                info.msg_shape = info.shape[:info.axis] + info.shape[info.axis + 1:]
            else:
                info.msg_shape = info.shape
        except (KeyError, ValueError, TypeError, IndexError) as err:
            info.why_unknown = f"schema {schema.name} without valid tactrl channel metadata ({err})"
            return info
        if info.role not in ("state", "root", "next"):
            info.why_unknown = f"unknown role {info.role!r}"
            return info
        info.wire = kind.wire
        info.msg_nbytes = int(np.prod(info.msg_shape, dtype=np.int64)) * kind.wire.itemsize
        info.shape_bytes = shape_field(info.msg_shape)
        info.known = True
        return info


# ------------------------------------------------------------------ scan
@dataclass
class BadChunk:
    offset: int
    reason: str
    compressed_bytes: int
    start_ns: int
    end_ns: int


@dataclass
class ScanReport:
    """What a scan found: whether the file was finished, where reading stopped, what was lost."""

    path: Path
    size: int = 0
    complete: bool = False           # footer and closing magic read
    has_summary: bool = False
    end_offset: int = 0              # end of the last record read whole
    error: str | None = None         # why reading stopped early
    chunks: int = 0
    messages: int = 0
    bad_chunks: list[BadChunk] = field(default_factory=list)

    @property
    def lost_bytes(self) -> int:
        return 0 if self.complete else self.size - self.end_offset

    @property
    def status(self) -> str:
        if self.complete and not self.bad_chunks:
            return "complete"
        return "recoverable"

    def loss_messages(self) -> list[str]:
        out = []
        if not self.complete:
            out.append(f"{self.path}: recording not finished ({self.error}); read {self.messages} messages in "
                       f"{self.chunks} chunks up to byte {self.end_offset} of {self.size}; the "
                       f"{self.lost_bytes} bytes after it (at most the chunk open when the writer stopped) are lost")
        for bc in self.bad_chunks:
            out.append(f"{self.path}: chunk at byte {bc.offset} ({bc.compressed_bytes} bytes, log time "
                       f"{bc.start_ns / 1e9:.6f}..{bc.end_ns / 1e9:.6f} s) skipped: {bc.reason}")
        return out


def _summary(path: Path):
    """The summary of a finished file (``None`` when it has none or the footer is unreadable)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < 2 * len(_MAGIC) + 29:
                return None
            f.seek(-len(_MAGIC), os.SEEK_END)
            if f.read(len(_MAGIC)) != _MAGIC:
                return None
            f.seek(0)
            return SeekingReader(f, record_size_limit=_RECORD_LIMIT).get_summary()
    except (McapError, struct.error, ValueError, OSError, EOFError, UnicodeDecodeError):
        return None


def scan(path: str | Path, report: ScanReport | None = None, *, validate_crcs: bool = True,
         start_ns: int | None = None, end_ns: int | None = None,
         wanted_channels: set[int] | None = None, chunk_channels: dict[int, set[int]] | None = None,
         strict: bool = False, decode_chunks: bool = True) -> Iterator[tuple]:
    """Records of ``path`` in file order: ``("schema", Schema)``, ``("channel", Channel)``,
    ``("message", Message, chunk_offset)``, ``("metadata", Metadata, offset)``,
    ``("attachment", Attachment, offset)``. Damage ends the scan (truncation) or skips a chunk (CRC),
    noted in ``report``; ``strict`` raises instead. ``chunk_channels`` (chunk offset -> channel ids,
    from the summary) lets ``wanted_channels`` skip chunks without decompressing them.
    """
    path = Path(path)
    report = report if report is not None else ScanReport(path)
    report.path = path
    with open(path, "rb") as f:
        report.size = os.fstat(f.fileno()).st_size
        head = f.read(len(_MAGIC))
        if head != _MAGIC:
            if len(head) < len(_MAGIC) and _MAGIC.startswith(head):
                raise TruncatedRecordingError(f"file ends after {len(head)} bytes, before the MCAP header",
                                              path=path, offset=len(head))
            raise RecordingError("not an MCAP file (bad magic)", path=path, offset=0)
        f.seek(0)
        records = StreamReader(f, emit_chunks=True, validate_crcs=False, record_size_limit=_RECORD_LIMIT).records
        pos = len(_MAGIC)
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError, MemoryError) as err:
                report.error = f"{type(err).__name__} {err}".strip() if str(err) else \
                    f"file ends mid-record after byte {pos}"
                if strict:
                    raise TruncatedRecordingError(f"recording not finished: {report.error}", path=path,
                                                  offset=pos) from err
                break
            start, pos = pos, f.tell()
            report.end_offset = pos
            if isinstance(rec, Chunk):
                if start_ns is not None and rec.message_end_time < start_ns:
                    continue
                if end_ns is not None and rec.message_start_time >= end_ns:
                    continue
                if (wanted_channels is not None and chunk_channels is not None and start in chunk_channels
                        and not (chunk_channels[start] & wanted_channels)):
                    continue
                if not decode_chunks:
                    continue
                try:
                    inner = breakup_chunk(rec, validate_crc=validate_crcs)
                except Exception as err:  # CRCValidationError, a zstd/lz4 error, a malformed record inside
                    reason = str(err) or type(err).__name__
                    if strict:
                        raise CorruptChunkError(f"chunk skipped: {reason}", path=path, offset=start) from err
                    report.bad_chunks.append(BadChunk(start, reason, len(rec.data), rec.message_start_time,
                                                      rec.message_end_time))
                    continue
                report.chunks += 1
                for r in inner:
                    if isinstance(r, Message):
                        report.messages += 1
                        yield ("message", r, start)
                    elif isinstance(r, Schema):
                        yield ("schema", r)
                    elif isinstance(r, Channel):
                        yield ("channel", r)
            elif isinstance(rec, Message):
                report.messages += 1
                yield ("message", rec, start)
            elif isinstance(rec, Schema):
                yield ("schema", rec)
            elif isinstance(rec, Channel):
                yield ("channel", rec)
            elif isinstance(rec, Metadata):
                yield ("metadata", rec, start)
            elif isinstance(rec, Attachment):
                yield ("attachment", rec, start)
            elif isinstance(rec, DataEnd):
                pass
            elif isinstance(rec, Footer):
                report.complete = True
                report.has_summary = rec.summary_start != 0
        if not report.complete and report.error is None:
            report.error = f"file ends after byte {pos} without a footer"


# ------------------------------------------------------------------ episodes
@dataclass
class EpisodeData:
    """One recorded episode (or the intact piece of a damaged one) as a TensorDict ``[L]``.

    ``td`` has the recorded keys (with ``"next"`` for transition recordings) exactly as written;
    ``complete`` is False where steps were lost (a cut-off or damaged recording).
    """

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
    begin: dict | None = None
    end: dict | None = None
    data: dict[int, list] = field(default_factory=dict)


class _Assembler:
    def __init__(self, path: Path, channels: dict[int, ChannelInfo], wanted: set[int] | None,
                 count_only: bool, time_filtered: bool, strict: bool) -> None:
        self.path, self.channels, self.wanted = path, channels, wanted
        self.count_only, self.time_filtered, self.strict = count_only, time_filtered, strict
        self.open: dict[int, _EpBuf] = {}
        self.ep_meta: dict[int, dict[str, str]] = {}
        self.unknown_warned: set[int] = set()
        self.orphans = 0

    def message(self, msg: Message, offset: int) -> list[EpisodeData]:
        ch = self.channels.get(msg.channel_id)
        if ch is None:
            self.orphans += 1
            return []
        if ch.role == "episode":
            try:
                ev = decode_episode(msg.data)
            except (ValueError, IndexError) as err:
                raise RecordingError(f"undecodable episode marker: {err}", path=self.path, channel=ch.topic,
                                     offset=offset) from err
            buf = self.open.setdefault(ev["episode"], _EpBuf(ev["episode"]))
            if ev["event"] == "begin":
                buf.begin = ev
                return []
            buf.end = ev
            del self.open[ev["episode"]]
            return self.finalize(buf)
        if not ch.known:
            if ch.id not in self.unknown_warned and (self.wanted is None or ch.id in self.wanted):
                self.unknown_warned.add(ch.id)
                if self.strict:
                    raise UnknownSchemaError(f"not a tactrl tensor channel: {ch.why_unknown}", path=self.path,
                                             channel=ch.topic, offset=offset)
                warnings.warn(RecordingLossWarning(
                    f"{self.path}: channel {ch.topic} skipped at byte {offset}: not a tactrl tensor channel "
                    f"({ch.why_unknown})"), stacklevel=4)
            return []
        if self.wanted is not None and ch.id not in self.wanted:
            return []
        try:
            fields = parse_fields(msg.data)
        except (ValueError, IndexError) as err:
            raise ShapeMismatchError(f"undecodable message (log time {msg.log_time}): {err}", path=self.path,
                                     channel=ch.topic, offset=offset) from err
        data = fields.get(5, b"")
        shape = fields.get(4, b"")
        sample = int(fields.get(3, 0))
        if (bytes(shape) != ch.shape_bytes or len(data) != ch.msg_nbytes or
                (ch.samples and sample >= ch.samples) or (not ch.samples and sample)):
            got = list(parse_fields_shape(shape))
            raise ShapeMismatchError(
                f"message (log time {msg.log_time}) has shape {got}, {len(data)} data bytes, sample {sample}; "
                f"the channel's schema says shape {list(ch.msg_shape)}, {ch.msg_nbytes} bytes"
                + (f", {ch.samples} samples" if ch.samples else ""), path=self.path, channel=ch.topic, offset=offset)
        ep = int(fields.get(1, 0))
        buf = self.open.get(ep)
        if buf is None:
            buf = self.open[ep] = _EpBuf(ep)
        buf.data.setdefault(ch.id, []).append((int(fields.get(2, 0)), sample, None if self.count_only else data))
        return []

    def finish(self) -> list[EpisodeData]:
        out = []
        for ep in sorted(self.open):
            out.extend(self.finalize(self.open[ep]))
        self.open.clear()
        return out

    def finalize(self, buf: _EpBuf) -> list[EpisodeData]:
        meta = self.ep_meta.get(buf.id, {})
        mode = (buf.begin or {}).get("mode") or (buf.end or {}).get("mode") or meta.get("mode")
        if not mode:
            roles = {self.channels[c].role for c in buf.data}
            mode = "transitions" if roles & {"root", "next"} else "instants"
        if buf.begin is not None:
            expected = [c for c in buf.begin["channels"] if c in self.channels and self.channels[c].known
                        and (self.wanted is None or c in self.wanted)]
        else:
            expected = sorted(buf.data)
        expected_steps = int(buf.end["steps"]) if buf.end else (int(meta["steps"]) if "steps" in meta else None)
        reason = (buf.end or {}).get("reason") or meta.get("reason", "")
        traj_id = int((buf.begin or {}).get("traj_id", -1))
        if not expected:
            if expected_steps and not self.time_filtered:
                self._warn(buf, f"all {expected_steps} steps lost (no messages of its channels were readable)")
            return []
        # presence of every step on every expected channel
        tables = {}
        n_max = 0
        for c in expected:
            entries = buf.data.get(c, [])
            ch = self.channels[c]
            n = max(ch.samples, 1)
            if entries:
                steps = np.fromiter((e[0] for e in entries), dtype=np.int64, count=len(entries))
                samples = np.fromiter((e[1] for e in entries), dtype=np.int64, count=len(entries))
                keys = steps * n + samples
                order = np.argsort(keys, kind="stable")
                keys = keys[order]
                uniq = np.ones(len(keys), dtype=bool)
                uniq[1:] = keys[1:] != keys[:-1]
                if not uniq.all():
                    self._warn(buf, f"{int((~uniq).sum())} duplicate messages on {ch.topic} ignored")
                order, keys = order[uniq], keys[uniq]
                full = np.bincount(keys // n)
                n_max = max(n_max, len(full))
            else:
                order, keys, full = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
            tables[c] = (order, keys, full, n)
        if mode == "transitions":
            n_steps = max(n_max - 1, 0)
        else:
            n_steps = n_max
        if expected_steps is not None:
            n_steps = max(n_steps, expected_steps)
        ok = np.ones(n_steps, dtype=bool)

        def has(c, lo, hi):  # steps lo..hi-1 fully present on channel c
            full, n = tables[c][2], tables[c][3]
            pad = np.zeros(max(hi - len(full), 0), dtype=np.int64)
            return np.concatenate([full, pad])[lo:hi] == n

        for c in expected:
            role = self.channels[c].role
            if mode == "instants":
                ok &= has(c, 0, n_steps)
            elif role == "state":
                ok &= has(c, 0, n_steps) & has(c, 1, n_steps + 1)
            elif role == "root":
                ok &= has(c, 0, n_steps)
            else:
                ok &= has(c, 1, n_steps + 1)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        runs = list(zip(edges[::2].tolist(), edges[1::2].tolist()))
        kept = sum(b - a for a, b in runs)
        complete = buf.end is not None and kept == n_steps and len(runs) <= 1
        if not self.time_filtered:
            unit = "transitions" if mode == "transitions" else "steps"
            if buf.end is None:
                self._warn(buf, f"no end marker (the recording was cut off): kept {kept} {unit} in {len(runs)} "
                                f"intact piece(s)")
            elif kept < n_steps:
                self._warn(buf, f"kept {kept} of {n_steps} {unit} in {len(runs)} intact piece(s); "
                                f"{n_steps - kept} lost")
        out = []
        for piece, (a, b) in enumerate(runs):
            td = None if self.count_only else self._build(buf, expected, tables, mode, a, b)
            roles = {self.channels[c].key: (self.channels[c].role, self.channels[c].topic) for c in expected}
            out.append(EpisodeData(self.path, buf.id, piece, td, b - a, complete, reason, traj_id, mode, roles))
        return out

    def _warn(self, buf: _EpBuf, what: str) -> None:
        warnings.warn(RecordingLossWarning(f"{self.path}: episode {buf.id}: {what}"), stacklevel=5)

    def _values(self, buf, c, tables, lo: int, hi: int) -> torch.Tensor:
        ch = self.channels[c]
        order, keys, _, n = tables[c]
        p0 = int(np.searchsorted(keys, lo * n))
        p1 = p0 + (hi - lo) * n
        entries = buf.data[c]
        raw = bytearray().join(entries[i][2] for i in order[p0:p1])  # writable: tensors own it
        arr = np.frombuffer(raw, dtype=ch.wire)
        if ch.samples:
            arr = arr.reshape(hi - lo, ch.samples, *ch.msg_shape)
            arr = np.moveaxis(arr, 1, 1 + ch.axis)
        arr = np.ascontiguousarray(arr.reshape(hi - lo, *ch.shape))
        return from_wire(arr, ch.dtype)

    def _build(self, buf, expected, tables, mode: str, a: int, b: int) -> TensorDict:
        td = TensorDict({}, batch_size=[b - a])
        for c in expected:
            ch = self.channels[c]
            if mode == "instants":
                td.set(ch.key, self._values(buf, c, tables, a, b))
            elif ch.role == "state":
                v = self._values(buf, c, tables, a, b + 1)
                td.set(ch.key, v[:-1])
                td.set(("next", *ch.key), v[1:].clone())
            elif ch.role == "root":
                td.set(ch.key, self._values(buf, c, tables, a, b))
            else:
                td.set(("next", *ch.key), self._values(buf, c, tables, a + 1, b + 1))
        return td


def parse_fields_shape(mv) -> tuple[int, ...]:
    from ._schema import parse_packed_varints

    try:
        return parse_packed_varints(memoryview(mv))
    except (ValueError, IndexError):
        return ()


def _topic_of(t: str | Iterable[str]) -> str:
    if isinstance(t, str):
        return t if t.startswith("/") else "/" + t
    return "/" + "/".join(t)


def iter_episodes(
    paths: str | Path | Iterable[str | Path],
    *,
    topics: Iterable[str | Iterable[str]] | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    strict: bool = False,
    validate_crcs: bool = True,
    count_only: bool = False,
) -> Iterator[EpisodeData]:
    """Stream the episodes of one recording, a folder of them or a list, file by file.

    Args:
        topics: keep only these channels (``"/tactile/markers"``, ``"tactile/markers"`` or a key tuple;
            ``/next/...`` for next-only keys). A topic the file lacks raises :class:`MissingChannelError`.
        start_s, end_s: keep messages with ``start_s <= log_time < end_s`` (seconds on the recording's
            timeline, as a viewer shows it); chunks outside are skipped unread.
        strict: raise on any damage instead of warning and returning the intact part.
        count_only: lengths only (``td`` is ``None``): a cheap pass to size a buffer.

    Episodes come out when their end marker is read, so memory holds only the episodes still open.
    Damage (a cut-off file, a bad chunk, lost steps) gives :class:`RecordingLossWarning` naming it.
    """
    start_ns = None if start_s is None else int(round(start_s * 1e9))
    end_ns = None if end_s is None else int(round(end_s * 1e9))
    want_topics = None if topics is None else {_topic_of(t) for t in topics}
    for path in recording_files(paths):
        yield from _iter_file(path, want_topics, start_ns, end_ns, strict, validate_crcs, count_only)


def _iter_file(path: Path, want_topics, start_ns, end_ns, strict, validate_crcs, count_only):
    summary = _summary(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, ChannelInfo] = {}
    chunk_channels = None
    wanted: set[int] | None = None
    if summary is not None:
        schemas.update(summary.schemas)
        for ch in summary.channels.values():
            channels[ch.id] = ChannelInfo.build(ch, schemas.get(ch.schema_id))
        chunk_channels = {ci.chunk_start_offset: set(ci.message_index_offsets) for ci in summary.chunk_indexes
                          if ci.message_index_offsets}
    if want_topics is not None:
        wanted = set()
        if summary is not None:
            _resolve_wanted(path, channels, want_topics, wanted, final=True)
    report = ScanReport(path)
    asm = _Assembler(path, channels, wanted, count_only, start_ns is not None or end_ns is not None, strict)
    it = scan(path, report, validate_crcs=validate_crcs, start_ns=start_ns, end_ns=end_ns,
              wanted_channels=None if wanted is None else wanted | {c.id for c in channels.values()
                                                                       if c.role == "episode"},
              chunk_channels=chunk_channels, strict=strict)
    for item in it:
        kind = item[0]
        if kind == "message":
            msg = item[1]
            if (start_ns is not None and msg.log_time < start_ns) or (end_ns is not None and msg.log_time >= end_ns):
                if channels.get(msg.channel_id) is None or channels[msg.channel_id].role != "episode":
                    continue
            yield from asm.message(msg, item[2])
        elif kind == "schema":
            schemas[item[1].id] = item[1]
        elif kind == "channel":
            ch = item[1]
            if ch.id not in channels:
                channels[ch.id] = ChannelInfo.build(ch, schemas.get(ch.schema_id))
                if want_topics is not None and summary is None:
                    _resolve_wanted(path, channels, want_topics, wanted, final=False)
        elif kind == "metadata" and item[1].name == EPISODE_METADATA:
            md = item[1].metadata
            try:
                asm.ep_meta[int(md["episode"])] = dict(md)
            except (KeyError, ValueError):
                pass
    for msg in report.loss_messages():
        warnings.warn(RecordingLossWarning(msg), stacklevel=3)
    if asm.orphans:
        warnings.warn(RecordingLossWarning(f"{path}: {asm.orphans} messages skipped: their channel definition "
                                           "was in a lost chunk"), stacklevel=3)
    if want_topics is not None and summary is None:
        _resolve_wanted(path, channels, want_topics, wanted, final=True)
    yield from asm.finish()


def _resolve_wanted(path, channels: dict[int, ChannelInfo], want_topics: set[str], wanted: set[int],
                    final: bool) -> None:
    for c in channels.values():
        if c.topic in want_topics:
            if not c.known:
                raise UnknownSchemaError(f"requested topic is not a tactrl tensor channel: {c.why_unknown}",
                                         path=path, channel=c.topic)
            wanted.add(c.id)
    if final:
        missing = want_topics - {c.topic for c in channels.values()}
        if missing:
            have = sorted(c.topic for c in channels.values() if c.known and c.role != "episode")
            raise MissingChannelError(f"no channel {sorted(missing)} in the recording (it has {have})",
                                      path=path, channel=sorted(missing)[0])


# ------------------------------------------------------------------ metadata, attachments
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
    """Metadata and attachments of a recording (finished or not; chunks are not decompressed)."""
    path = Path(path)
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    episodes: list[dict[str, str]] = []
    report = ScanReport(path)
    for item in scan(path, report, decode_chunks=False):
        if item[0] == "metadata":
            md = item[1]
            if md.name == EPISODE_METADATA:
                episodes.append(dict(md.metadata))
            else:
                metadata[md.name] = dict(md.metadata)
        elif item[0] == "attachment":
            attachments[item[1].name] = item[1].data
    config = None
    if "tactrl.config" in metadata:
        try:
            config = json.loads(metadata["tactrl.config"]["json"])
        except (KeyError, json.JSONDecodeError) as err:
            raise RecordingError(f"metadata tactrl.config is not JSON: {err}", path=path) from err
    return RecordingMeta(path, metadata.get("tactrl", {}), config, metadata, attachments, episodes, report.complete)
